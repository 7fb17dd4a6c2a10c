"""The simulated world: observers on known orbits, true target trajectories, noisy measurements.

Everything random is keyed so that runs with one seed share it whatever the policy does (common
random numbers):

- the initial error of target ``j`` by ``(seed, INITIAL_ERROR, target id)``;
- the measurement noise of observer ``i`` on target ``j`` in mission step ``k`` by
  ``(seed, MEASUREMENT_NOISE, observer id, target id, k // NOISE_CHUNK)``, element ``k % NOISE_CHUNK``
  of a chunk of standard normals drawn on first use (cheap, and independent of the looks taken);
- the process-noise kicks of target ``j`` by ``(seed, PROCESS_NOISE, target id)``.

The mission grid is the decision grid t_k = t0 + k (dt + eps), k = 0..K-1, with measurement times
t_k' = t_k + dt/2 and end t_K. Observers and truth are integrated once, at setup, on the measurement
times and the end (with the truth's STMs, used for the Fisher-information metrics); with process
noise the truth receives, after each measurement time, a kick drawn from Q(dt + eps) and is integrated
step by step (its STM composes the segments' STMs).

The truth's STMs are kept whole up to :data:`TRUTH_STM_BUDGET_BYTES` (a 7-target 28-day run needs 14 MB,
200 targets 390 MB); beyond it each target's are integrated again when read at the executed looks,
by the same integration, so the numbers are the same.

The truth's dynamics is a propagator handed in by the composition root: the CR3BP (the filters' own
model) or the Sun-perturbed BCR4BP (:mod:`sim.kernels.bcr4bp`); measurements are always taken on
the truth, so the filters, which predict with the CR3BP, see the model error.

Units: nondimensional (LU, TU, rad) throughout; shapes ``(M, K, 6)`` observers, ``(N, K, 6)``
truth, ``(N, K, 6, 6)`` truth STMs Phi(t_k', t0) (read through :class:`TruthStms`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from sim.kernels.grid import DecisionGrid
from sim.kernels.measurement import measure, measure_rows
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import Trajectory, propagate

INITIAL_ERROR: int = 1
MEASUREMENT_NOISE: int = 2
PROCESS_NOISE: int = 3
NOISE_CHUNK: int = 256
"""Steps per lazily drawn block of measurement noise."""
TRUTH_STM_BUDGET_BYTES: int = 128 * 2**20
"""Truth STMs ``(N, K, 6, 6)`` up to this size are kept; larger ones are integrated again when read."""


def keyed_rng(seed: int, *key: int) -> np.random.Generator:
    """A generator determined by ``(seed, *key)`` alone (numpy SeedSequence entropy)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), *map(int, key)]))


@dataclass
class NoiseSource:
    """Standard-normal measurement noise keyed by (seed, observer id, target id, step), drawn in chunks."""

    seed: int
    _cache: dict[tuple[int, int, int], np.ndarray] = field(default_factory=dict, repr=False)

    def draw(self, observer_id: int, target_id: int, step: int) -> np.ndarray:
        """The ``(6,)`` standard normals of this look."""
        chunk, offset = divmod(int(step), NOISE_CHUNK)
        key = (int(observer_id), int(target_id), chunk)
        block = self._cache.get(key)
        if block is None:
            block = keyed_rng(self.seed, MEASUREMENT_NOISE, *key).standard_normal((NOISE_CHUNK, 6))
            self._cache[key] = block
        return block[offset]

    def forget_before(self, step: int) -> None:
        """Drop chunks that end before ``step`` (the loop only moves forward)."""
        first = int(step) // NOISE_CHUNK
        for key in [k for k in self._cache if k[2] < first]:
            del self._cache[key]


@dataclass(frozen=True)
class Spacecraft:
    """One observer or target: identifier, family label, and its (nominal) state at the start time."""

    id: int
    family: str
    label: str
    state: np.ndarray


@dataclass(frozen=True)
class World:
    """Truth and observers on the mission grid, with the measurement model.

    Attributes:
        grid: the :class:`DecisionGrid`.
        observers, targets: the spacecraft (targets' ``state`` is the nominal, i.e. the estimators' start).
        observer_states: ``(M, K, 6)`` at t_k'.
        truth_initial: ``(N, 6)`` true target states at t0 (nominal + initial error).
        truth_states: ``(N, K, 6)`` true target states at t_k'.
        truth_stms: Phi(t_k', t0) along the truth, read at (target, step) pairs (:class:`TruthStms`).
        truth_end: ``(N, 6)`` at t_K; truth_end_stm: ``(N, 6, 6)`` Phi(t_K, t0).
        sigma_rad: ``(M,)`` angle noise per observer; exposure_tu: dt.
        noise_on: add measurement noise.
        seed: the seed of every draw.
    """

    grid: DecisionGrid
    observers: tuple[Spacecraft, ...]
    targets: tuple[Spacecraft, ...]
    observer_states: np.ndarray
    truth_initial: np.ndarray
    truth_states: np.ndarray
    truth_stms: TruthStms
    truth_end: np.ndarray
    truth_end_stm: np.ndarray
    sigma_rad: np.ndarray
    noise_on: bool
    seed: int
    noise: NoiseSource = field(repr=False, compare=False)

    @property
    def exposure_tu(self) -> float:
        """dt, TU."""
        return self.grid.exposure_tu

    @property
    def observer_ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.observers)

    @property
    def target_ids(self) -> tuple[int, ...]:
        return tuple(s.id for s in self.targets)

    def measurement(self, i: int, j: int, step: int, sigma_scale: float = 1.0) -> np.ndarray:
        """Measurement ``(6,)`` of observer index ``i`` on target index ``j`` at mission step ``step``:
        the true direction cosine and rate at t_k' plus noise from R = sigma^2 diag(I, 2/dt^2 I), with
        sigma = ``sigma_scale`` times the observer's sigma (a faint target's noise growth)."""
        z = measure(self.observer_states[i, step], self.truth_states[j, step])
        if not self.noise_on:
            return z
        std = self.sigma_rad[i] * sigma_scale * np.array([1.0, 1.0, 1.0] + [np.sqrt(2.0) / self.exposure_tu] * 3)
        return z + std * self.noise.draw(self.observers[i].id, self.targets[j].id, step)

    def measurements(self, i: np.ndarray, j: np.ndarray, step: int, sigma_scale: np.ndarray | None = None) -> np.ndarray:
        """:meth:`measurement` of the looks ``(B,)`` of observer indices ``i`` on target indices ``j`` at one
        mission step, ``(B, 6)`` (the same numbers, one line-of-sight evaluation); ``sigma_scale`` ``(B,)`` or None."""
        z = measure_rows(self.observer_states[i, step], self.truth_states[j, step])
        if not self.noise_on:
            return z
        sigma = self.sigma_rad[i] if sigma_scale is None else self.sigma_rad[i] * sigma_scale
        unit = np.array([1.0, 1.0, 1.0] + [np.sqrt(2.0) / self.exposure_tu] * 3)
        draws = np.stack([self.noise.draw(self.observers[a].id, self.targets[b].id, step) for a, b in zip(i.tolist(), j.tolist())])
        return z + (sigma[:, None] * unit) * draws


def initial_errors(seed: int, target_ids: tuple[int, ...], covariance: np.ndarray) -> np.ndarray:
    """Initial errors ``(N, 6)``: Cholesky(covariance) times normals keyed by (seed, target id)."""
    chol = np.linalg.cholesky(covariance)
    return np.stack([chol @ keyed_rng(seed, INITIAL_ERROR, tid).standard_normal(6) for tid in target_ids])


Propagator = Callable[..., Trajectory]
"""The truth's dynamics: :func:`sim.kernels.propagate.propagate`'s signature ``(state0, times, t0, *, stm)``."""


def _truth_with_process_noise(
    state0: np.ndarray, grid: DecisionGrid, noise: ProcessNoise, rng: np.random.Generator, dynamics: Propagator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Truth with a kick from Q(dt + eps) after each measurement time, integrated segment by segment."""
    times = np.append(grid.measurement_times, grid.end_time)
    chol = np.linalg.cholesky(noise.covariance(grid.step_tu)) if noise.accel_psd > 0 else np.zeros((6, 6))
    kicks = rng.standard_normal((grid.steps, 6)) @ chol.T
    states = np.empty((times.size, 6))
    stms = np.empty((times.size, 6, 6))
    x, phi, t = np.asarray(state0, float), np.eye(6), grid.t0
    for k, tk in enumerate(times):
        seg = dynamics(x, np.array([tk]), t, stm=True)
        x = seg.states[0]
        phi = seg.stms[0] @ phi
        states[k], stms[k], t = x, phi, tk
        if k < grid.steps:
            x = x + kicks[k]
    return states[:-1], stms[:-1], states[-1], stms[-1]


@dataclass(frozen=True)
class TruthIntegration:
    """How target ``j``'s truth is integrated from its start ``truth0[j]`` over the mission grid (every
    measurement time and the end, with STMs): one integration, or segments with process-noise kicks
    keyed by ``(seed, PROCESS_NOISE, target id)``. Calling it again gives the same numbers."""

    truth0: np.ndarray
    target_ids: tuple[int, ...]
    grid: DecisionGrid
    seed: int
    process_noise: ProcessNoise | None
    dynamics: Propagator

    def __call__(self, j: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """States ``(K, 6)`` and STMs ``(K, 6, 6)`` at the measurement times, state and STM at the end."""
        grid, noise = self.grid, self.process_noise
        if noise is not None and noise.accel_psd > 0:
            rng = keyed_rng(self.seed, PROCESS_NOISE, self.target_ids[j])
            return _truth_with_process_noise(self.truth0[j], grid, noise, rng, self.dynamics)
        traj = self.dynamics(self.truth0[j], np.append(grid.measurement_times, grid.end_time), grid.t0, stm=True)
        assert traj.stms is not None
        return traj.states[:-1], traj.stms[:-1], traj.states[-1], traj.stms[-1]


class TruthStms:
    """Phi(t_k', t0) along the truth ``(N, K, 6, 6)``, read at (target, step) pairs.

    ``stms``: the whole array when it was kept, else None: then each target read is integrated again
    by ``integrate`` (:class:`TruthIntegration`) and only the requested matrices are kept; the last
    request's answer is remembered (the metrics read the executed looks more than once).
    """

    def __init__(self, shape: tuple[int, int], stms: np.ndarray | None, integrate: TruthIntegration) -> None:
        self.shape = shape
        self.stms = stms
        self.integrate = integrate
        self._last: tuple[bytes, bytes, np.ndarray] | None = None

    def at(self, targets: np.ndarray, steps: np.ndarray) -> np.ndarray:
        """Phi(t_k', t0) of target index ``targets[p]`` at step ``steps[p]``, ``(P, 6, 6)`` (read-only when
        integrated again: the remembered answer itself)."""
        targets = np.asarray(targets, dtype=np.int64)
        steps = np.asarray(steps, dtype=np.int64)
        if self.stms is not None:
            return self.stms[targets, steps]
        key = (targets.tobytes(), steps.tobytes())
        if self._last is not None and self._last[:2] == key:
            return self._last[2]
        out = np.empty((targets.size, 6, 6))
        for j in np.unique(targets).tolist():
            rows = np.flatnonzero(targets == j)
            out[rows] = self.integrate(j)[1][steps[rows]]
        out.flags.writeable = False
        self._last = (*key, out)
        return out


def build_world(
    grid: DecisionGrid,
    observers: tuple[Spacecraft, ...],
    targets: tuple[Spacecraft, ...],
    *,
    sigma_rad: np.ndarray,
    initial_covariance: np.ndarray,
    seed: int,
    noise_on: bool = True,
    process_noise: ProcessNoise | None = None,
    initial_error: bool = True,
    dynamics: Propagator = propagate,
    observer_states: np.ndarray | None = None,
    stm_budget_bytes: int = TRUTH_STM_BUDGET_BYTES,
) -> World:
    """Integrate observers and truth on the mission grid (one integration per spacecraft without process noise).

    Args:
        grid: mission grid; observers, targets: spacecraft with states at ``grid.t0``.
        sigma_rad: ``(M,)`` angle noise per observer.
        initial_covariance: ``(6, 6)`` covariance of the initial error (nondimensional).
        seed: seed of every random draw.
        process_noise: white acceleration noise on the truth, or None.
        initial_error: offset the truth from the nominal by a draw from ``initial_covariance``.
        dynamics: the truth's propagator (the CR3BP's, or e.g. the BCR4BP's with its Sun bound).
        observer_states: ``(M, K, 6)`` observers at the measurement times when they are known otherwise
            (e.g. periodic BCR4BP orbits); by default each observer's state is integrated with ``dynamics``.
        stm_budget_bytes: keep the truth STMs when they fit, else integrate them again when read (:class:`TruthStms`).
    """
    sigma = np.asarray(sigma_rad, dtype=float).reshape(len(observers))
    t_meas = grid.measurement_times
    if observer_states is None:
        obs_states = np.stack([dynamics(s.state, t_meas, grid.t0, stm=False).states for s in observers])
    else:
        obs_states = np.asarray(observer_states, dtype=float).reshape(len(observers), grid.steps, 6)
    errors = initial_errors(seed, tuple(t.id for t in targets), np.asarray(initial_covariance, dtype=float))
    if not initial_error:
        errors = np.zeros_like(errors)
    truth0 = np.stack([t.state for t in targets]) + errors
    n, k = len(targets), grid.steps
    integrate = TruthIntegration(truth0, tuple(t.id for t in targets), grid, int(seed), process_noise, dynamics)
    keep = n * k * 36 * 8 <= stm_budget_bytes
    states, stms = np.empty((n, k, 6)), np.empty((n, k, 6, 6)) if keep else None
    end, end_stm = np.empty((n, 6)), np.empty((n, 6, 6))
    for j in range(n):
        states[j], stm_j, end[j], end_stm[j] = integrate(j)
        if stms is not None:
            stms[j] = stm_j
    return World(
        grid=grid,
        observers=observers,
        targets=targets,
        observer_states=obs_states,
        truth_initial=truth0,
        truth_states=states,
        truth_stms=TruthStms((n, k), stms, integrate),
        truth_end=end,
        truth_end_stm=end_stm,
        sigma_rad=sigma,
        noise_on=bool(noise_on),
        seed=int(seed),
        noise=NoiseSource(int(seed)),
    )
