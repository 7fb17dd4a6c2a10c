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

Units: nondimensional (LU, TU, rad) throughout; shapes ``(M, K, 6)`` observers, ``(N, K, 6)``
truth, ``(N, K, 6, 6)`` truth STMs Phi(t_k', t0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.kernels.grid import DecisionGrid
from sim.kernels.measurement import measure, measure_rows
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import propagate, propagate_state

INITIAL_ERROR: int = 1
MEASUREMENT_NOISE: int = 2
PROCESS_NOISE: int = 3
NOISE_CHUNK: int = 256
"""Steps per lazily drawn block of measurement noise."""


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
        truth_stms: ``(N, K, 6, 6)`` Phi(t_k', t0) along the truth.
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
    truth_stms: np.ndarray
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


def _truth_with_process_noise(
    state0: np.ndarray, grid: DecisionGrid, noise: ProcessNoise, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Truth with a kick from Q(dt + eps) after each measurement time, integrated segment by segment."""
    times = np.append(grid.measurement_times, grid.end_time)
    chol = np.linalg.cholesky(noise.covariance(grid.step_tu)) if noise.accel_psd > 0 else np.zeros((6, 6))
    kicks = rng.standard_normal((grid.steps, 6)) @ chol.T
    states = np.empty((times.size, 6))
    stms = np.empty((times.size, 6, 6))
    x, phi, t = np.asarray(state0, float), np.eye(6), grid.t0
    for k, tk in enumerate(times):
        x, seg = propagate_state(x, tk, t)
        phi = seg @ phi
        states[k], stms[k], t = x, phi, tk
        if k < grid.steps:
            x = x + kicks[k]
    return states[:-1], stms[:-1], states[-1], stms[-1]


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
) -> World:
    """Integrate observers and truth on the mission grid (one integration per spacecraft without process noise).

    Args:
        grid: mission grid; observers, targets: spacecraft with states at ``grid.t0``.
        sigma_rad: ``(M,)`` angle noise per observer.
        initial_covariance: ``(6, 6)`` covariance of the initial error (nondimensional).
        seed: seed of every random draw.
        process_noise: white acceleration noise on the truth, or None.
        initial_error: offset the truth from the nominal by a draw from ``initial_covariance``.
    """
    sigma = np.asarray(sigma_rad, dtype=float).reshape(len(observers))
    t_meas = grid.measurement_times
    times = np.append(t_meas, grid.end_time)
    obs_states = np.stack([propagate(s.state, t_meas, grid.t0, stm=False).states for s in observers])
    errors = initial_errors(seed, tuple(t.id for t in targets), np.asarray(initial_covariance, dtype=float))
    if not initial_error:
        errors = np.zeros_like(errors)
    truth0 = np.stack([t.state for t in targets]) + errors
    n, k = len(targets), grid.steps
    states, stms = np.empty((n, k, 6)), np.empty((n, k, 6, 6))
    end, end_stm = np.empty((n, 6)), np.empty((n, 6, 6))
    for j, tgt in enumerate(targets):
        if process_noise is not None and process_noise.accel_psd > 0:
            states[j], stms[j], end[j], end_stm[j] = _truth_with_process_noise(
                truth0[j], grid, process_noise, keyed_rng(seed, PROCESS_NOISE, tgt.id)
            )
        else:
            traj = propagate(truth0[j], times, grid.t0, stm=True)
            assert traj.stms is not None
            states[j], stms[j], end[j], end_stm[j] = traj.states[:-1], traj.stms[:-1], traj.states[-1], traj.stms[-1]
    return World(
        grid=grid,
        observers=observers,
        targets=targets,
        observer_states=obs_states,
        truth_initial=truth0,
        truth_states=states,
        truth_stms=stms,
        truth_end=end,
        truth_end_stm=end_stm,
        sigma_rad=sigma,
        noise_on=bool(noise_on),
        seed=int(seed),
        noise=NoiseSource(int(seed)),
    )
