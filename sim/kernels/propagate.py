"""CR3BP trajectories with state-transition matrices, sampled on a time grid.

One integration per trajectory and direction: the integrator stops on the requested
grid (heyoka's Taylor integrator, whose dense output makes the grid free), never restarts
per sample. The compiled heyoka integrators are built once per process and mu and cached
on disk by heyoka; ``backend="scipy"`` is the slower DOP853 reference used in tests.

Shapes: a grid of L times gives states ``(L, 6)`` and STMs ``Phi(t_k, t0)`` ``(L, 6, 6)``,
``t0`` being the epoch of the initial state. Times are in TU and may lie on either side of
``t0`` (forward and backward propagation).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from sim.kernels.constants import MU
from sim.kernels.dynamics import eom, eom_with_stm

Backend = Literal["heyoka", "scipy"]

SCIPY_TOLERANCE: float = 1e-12
"""Relative and absolute tolerance of the scipy DOP853 reference path."""


class PropagationError(RuntimeError):
    """The integrator could not reach the requested time (e.g. a collision with a primary)."""


@dataclass(frozen=True)
class Trajectory:
    """A trajectory sampled on a time grid.

    Attributes:
        times: ``(L,)`` TU.
        states: ``(L, 6)`` LU, LU/TU.
        stms: ``(L, 6, 6)`` Phi(t_k, t0), or None when not requested.
        t0: epoch of the initial state, TU.
    """

    times: np.ndarray
    states: np.ndarray
    stms: np.ndarray | None
    t0: float


@dataclass(frozen=True)
class Model:
    """Equations of motion for the shared driver (:func:`propagate_model`).

    Attributes:
        name: in error messages, e.g. ``"CR3BP"``.
        heyoka: ``with_stm -> heyoka.taylor_adaptive`` of the 6- or 42-state system, its parameters set.
        rhs: ``(t, y (6,)) -> dy/dt`` for the scipy reference.
        rhs_stm: ``(t, y (42,)) -> dy/dt`` of the state and its STM (row-major) for the scipy reference.
    """

    name: str
    heyoka: Callable[[bool], Any]
    rhs: Callable[[float, np.ndarray], np.ndarray]
    rhs_stm: Callable[[float, np.ndarray], np.ndarray]


def cr3bp_equations(mu: float) -> tuple[list, list]:
    """The CR3BP equations of motion as heyoka expressions: the variables ``[x, y, z, vx, vy, vz]`` and
    the ``(variable, derivative)`` pairs, for other models to add their terms to."""
    import heyoka as hy

    x, y, z, vx, vy, vz = hy.make_vars("x", "y", "z", "vx", "vy", "vz")
    r1 = hy.sqrt((x + mu) ** 2 + y**2 + z**2)
    r2 = hy.sqrt((x - 1.0 + mu) ** 2 + y**2 + z**2)
    k1 = (1.0 - mu) / r1**3
    k2 = mu / r2**3
    sys = [
        (x, vx),
        (y, vy),
        (z, vz),
        (vx, 2.0 * vy + x - k1 * (x + mu) - k2 * (x - 1.0 + mu)),
        (vy, -2.0 * vx + y - k1 * y - k2 * y),
        (vz, -k1 * z - k2 * z),
    ]
    return [x, y, z, vx, vy, vz], sys


def with_variational(sys: list, with_stm: bool) -> list:
    """``sys`` with its first-order variational equations in the state when ``with_stm``."""
    import heyoka as hy

    return hy.var_ode_sys(sys, hy.var_args.vars, order=1) if with_stm else sys


def _cr3bp_system(mu: float, with_stm: bool) -> list:
    return with_variational(cr3bp_equations(mu)[1], with_stm)


@lru_cache(maxsize=8)
def _heyoka_integrator(mu: float, with_stm: bool):  # noqa: ANN202 - heyoka type
    import heyoka as hy

    return hy.taylor_adaptive(_cr3bp_system(mu, with_stm), [1.0, 0.0, 0.0, 0.0, 0.5, 0.0], compact_mode=True)


BATCH_WIDTH: int = 4
"""Trajectories integrated together by heyoka's batch mode (fixed, so results never depend on the machine)."""
_IDENTITY_COLUMN = np.eye(6).reshape(36, 1)


@lru_cache(maxsize=8)
def _heyoka_batch_integrator(mu: float, with_stm: bool):  # noqa: ANN202 - heyoka type
    import heyoka as hy

    width = 42 if with_stm else 6
    state = np.zeros((width, BATCH_WIDTH))
    state[:6] = np.array([1.0, 0.0, 0.0, 0.0, 0.5, 0.0])[:, None]
    return hy.taylor_adaptive_batch(_cr3bp_system(mu, with_stm), state, compact_mode=True)


def cr3bp_model(mu: float = MU) -> Model:
    """The CR3BP for :func:`propagate_model`."""
    return Model(
        "CR3BP",
        lambda with_stm: _heyoka_integrator(mu, with_stm),
        lambda t, y: eom(y, mu),
        lambda t, y: eom_with_stm(y, mu),
    )


def _run_heyoka(
    ta: Any, state0: np.ndarray, t0: float, grid: np.ndarray, with_stm: bool, name: str  # noqa: ANN401 - heyoka type
) -> np.ndarray:
    """Integrate along a monotonic grid (starting at or after t0 in its direction); ``(G, 6 or 42)``."""
    ta.time = t0
    ta.state[:6] = state0
    if with_stm:
        ta.state[6:] = np.eye(6).ravel()
    if grid[0] != t0:
        grid = np.concatenate([[t0], grid])
        drop = 1
    else:
        drop = 0
    out = ta.propagate_grid(grid)
    outcome, res = out[0], out[-1]
    if str(outcome) != "taylor_outcome.time_limit":
        raise PropagationError(f"heyoka ({name}) stopped with {outcome} near t = {ta.time:.6g} TU")
    return res[drop:]


def _run_scipy(model: Model, state0: np.ndarray, t0: float, grid: np.ndarray, with_stm: bool) -> np.ndarray:
    from scipy.integrate import solve_ivp  # the reference path only: scipy.integrate costs ~1 CPU-s to import

    y0 = np.concatenate([state0, np.eye(6).ravel()]) if with_stm else state0
    rhs = model.rhs_stm if with_stm else model.rhs
    sol = solve_ivp(
        rhs, (t0, grid[-1]), y0, method="DOP853", t_eval=grid, rtol=SCIPY_TOLERANCE, atol=SCIPY_TOLERANCE
    )
    if not sol.success:
        raise PropagationError(f"DOP853 ({model.name}) failed: {sol.message}")
    return sol.y.T


def propagate_model(
    model: Model, state0: np.ndarray, times: np.ndarray, t0: float = 0.0, *, stm: bool = True,
    backend: Backend = "heyoka",
) -> Trajectory:
    """Propagate one state with ``model`` to every time of ``times`` (any order, either side of ``t0``).

    One integration per direction, stopping on the grid. Arguments as :func:`propagate`'s.
    """
    state0 = np.asarray(state0, dtype=float).reshape(6)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if not np.all(np.isfinite(state0)):
        raise ValueError(f"state0 must be finite, got {state0}")
    if backend not in ("heyoka", "scipy"):
        raise ValueError(f"backend must be 'heyoka' or 'scipy', got {backend!r}")
    out = np.empty((times.size, 42 if stm else 6))
    order = np.argsort(times, kind="stable")
    split = np.searchsorted(times[order], t0, side="left")
    for idx in (order[split:], order[:split][::-1]):
        if not idx.size:
            continue
        if backend == "heyoka":
            out[idx] = _run_heyoka(model.heyoka(stm), state0, t0, times[idx], stm, model.name)
        else:
            out[idx] = _run_scipy(model, state0, t0, times[idx], stm)
    states = out[:, :6].copy()
    stms = out[:, 6:].reshape(-1, 6, 6).copy() if stm else None
    return Trajectory(times=times.copy(), states=states, stms=stms, t0=float(t0))


def propagate(
    state0: np.ndarray,
    times: np.ndarray,
    t0: float = 0.0,
    *,
    stm: bool = True,
    backend: Backend = "heyoka",
    mu: float = MU,
) -> Trajectory:
    """Propagate one state to every time of ``times`` (any order, either side of ``t0``).

    Args:
        state0: ``(6,)`` state at epoch ``t0``.
        times: ``(L,)`` TU.
        t0: epoch of ``state0``, TU.
        stm: also return Phi(t_k, t0) ``(L, 6, 6)``.
        backend: ``"heyoka"`` (fast) or ``"scipy"`` (DOP853 reference, tol 1e-12).

    Returns:
        The sampled :class:`Trajectory`, in the order of ``times``.
    """
    return propagate_model(cr3bp_model(mu), state0, times, t0, stm=stm, backend=backend)


def propagate_many(
    states0: np.ndarray,
    times: np.ndarray,
    t0: float = 0.0,
    *,
    stm: bool = True,
    backend: Backend = "heyoka",
    mu: float = MU,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Propagate N states on one grid.

    Args:
        states0: ``(N, 6)`` states at epoch ``t0``.
        times: ``(L,)`` TU.

    Returns:
        states ``(N, L, 6)`` and STMs Phi(t_k, t0) ``(N, L, 6, 6)`` (None if ``stm`` is False).
    """
    states0 = np.atleast_2d(np.asarray(states0, dtype=float))
    times = np.atleast_1d(np.asarray(times, dtype=float))
    n, length = states0.shape[0], times.size
    states = np.empty((n, length, 6))
    stms = np.empty((n, length, 6, 6)) if stm else None
    for idx in range(n):
        traj = propagate(states0[idx], times, t0, stm=stm, backend=backend, mu=mu)
        states[idx] = traj.states
        if stms is not None:
            stms[idx] = traj.stms
    return states, stms


def propagate_state(
    state0: np.ndarray, tf: float, t0: float = 0.0, *, stm: bool = True, backend: Backend = "heyoka", mu: float = MU
) -> tuple[np.ndarray, np.ndarray | None]:
    """State ``(6,)`` at ``tf`` and Phi(tf, t0) ``(6, 6)`` (None if ``stm`` is False)."""
    traj = propagate(state0, np.array([tf]), t0, stm=stm, backend=backend, mu=mu)
    return traj.states[0], (traj.stms[0] if traj.stms is not None else None)


def propagate_batch(
    states0: np.ndarray,
    epochs: np.ndarray,
    times: np.ndarray,
    *,
    stm: bool = True,
    backend: Backend = "heyoka",
    mu: float = MU,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Propagate B states, each from its own epoch, forward to one increasing grid of times.

    heyoka's batch mode integrates :data:`BATCH_WIDTH` trajectories per call, each with its own steps;
    a trajectory's numbers do not depend on the others in its batch, and equal :func:`propagate`'s one
    state at a time except for the last bit of a few trajectories (its vector code rounds differently).

    Args:
        states0: ``(B, 6)`` at ``epochs`` ``(B,)`` TU; times: ``(L,)`` increasing, none before an epoch.

    Returns:
        states ``(B, L, 6)`` and STMs Phi(t_k, epoch_b) ``(B, L, 6, 6)`` (None if ``stm`` is False).
    """
    states0 = np.asarray(states0, dtype=float).reshape(-1, 6)
    epochs = np.asarray(epochs, dtype=float).reshape(-1)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    count, length = states0.shape[0], times.size
    if epochs.size != count:
        raise ValueError(f"need one epoch per state, got {epochs.size} epochs for {count} states")
    if not np.all(np.isfinite(states0)):
        raise ValueError("states0 must be finite")
    if length > 1 and np.any(times[1:] <= times[:-1]):
        raise ValueError("times must be strictly increasing")
    if count and length and times[0] < epochs.max():
        raise ValueError(f"times start at {times[0]:.12g} TU, before an epoch ({epochs.max():.12g} TU)")
    width = 42 if stm else 6
    out = np.empty((count, length, width))
    if backend == "scipy" or count == 0 or length == 0:
        for b in range(count):
            traj = propagate(states0[b], times, float(epochs[b]), stm=stm, backend=backend, mu=mu)
            out[b, :, :6] = traj.states
            if stm:
                out[b, :, 6:] = traj.stms.reshape(length, 36)
    elif backend == "heyoka":
        # heyoka's batch grid starts at each lane's epoch and must be strictly increasing: a state whose
        # epoch is the first time, or one left alone in its chunk, goes the one-state way.
        one_by_one = epochs == times[0]
        rest = np.flatnonzero(~one_by_one)
        if rest.size % BATCH_WIDTH == 1:
            one_by_one[rest[-1]] = True
            rest = rest[:-1]
        for b in np.flatnonzero(one_by_one):
            out[b] = _run_heyoka(_heyoka_integrator(mu, stm), states0[b], float(epochs[b]), times, stm, "CR3BP")
        import heyoka as hy

        ta = _heyoka_batch_integrator(mu, stm)
        state = ta.state  # a view of the integrator's state (n_eq, BATCH_WIDTH)
        grid = np.empty((length + 1, BATCH_WIDTH))
        grid[1:] = times[:, None]
        for first in range(0, rest.size, BATCH_WIDTH):
            chunk = rest[first : first + BATCH_WIDTH]
            lanes = chunk.tolist()
            lanes += lanes[-1:] * (BATCH_WIDTH - len(lanes))
            t0 = epochs[lanes]
            ta.set_time(t0)
            state[:6] = states0[lanes].T
            if stm:
                state[6:] = _IDENTITY_COLUMN
            grid[0] = t0
            res = ta.propagate_grid(grid)[-1]
            for lane, (outcome, *_) in enumerate(ta.propagate_res):
                if outcome != hy.taylor_outcome.time_limit:
                    raise PropagationError(f"heyoka stopped with {outcome} near t = {ta.time[lane]:.6g} TU")
            out[chunk] = res[1:, :, : chunk.size].transpose(2, 0, 1)
    else:
        raise ValueError(f"backend must be 'heyoka' or 'scipy', got {backend!r}")
    states = out[:, :, :6].copy()
    stms = out[:, :, 6:].reshape(count, length, 6, 6).copy() if stm else None
    return states, stms
