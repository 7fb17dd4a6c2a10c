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

from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy.integrate import solve_ivp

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


@lru_cache(maxsize=8)
def _heyoka_integrator(mu: float, with_stm: bool):  # noqa: ANN202 - heyoka type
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
    if with_stm:
        sys = hy.var_ode_sys(sys, hy.var_args.vars, order=1)
    return hy.taylor_adaptive(sys, [1.0, 0.0, 0.0, 0.0, 0.5, 0.0], compact_mode=True)


def _run_heyoka(state0: np.ndarray, t0: float, grid: np.ndarray, with_stm: bool, mu: float) -> np.ndarray:
    """Integrate along a monotonic grid (starting at or after t0 in its direction); ``(G, 6 or 42)``."""
    ta = _heyoka_integrator(mu, with_stm)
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
        raise PropagationError(f"heyoka stopped with {outcome} near t = {ta.time:.6g} TU")
    return res[drop:]


def _run_scipy(state0: np.ndarray, t0: float, grid: np.ndarray, with_stm: bool, mu: float) -> np.ndarray:
    y0 = np.concatenate([state0, np.eye(6).ravel()]) if with_stm else state0
    rhs = (lambda t, y: eom_with_stm(y, mu)) if with_stm else (lambda t, y: eom(y, mu))
    sol = solve_ivp(
        rhs, (t0, grid[-1]), y0, method="DOP853", t_eval=grid, rtol=SCIPY_TOLERANCE, atol=SCIPY_TOLERANCE
    )
    if not sol.success:
        raise PropagationError(f"DOP853 failed: {sol.message}")
    return sol.y.T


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
    state0 = np.asarray(state0, dtype=float).reshape(6)
    times = np.atleast_1d(np.asarray(times, dtype=float))
    if not np.all(np.isfinite(state0)):
        raise ValueError(f"state0 must be finite, got {state0}")
    if backend not in ("heyoka", "scipy"):
        raise ValueError(f"backend must be 'heyoka' or 'scipy', got {backend!r}")
    run = _run_heyoka if backend == "heyoka" else _run_scipy
    width = 42 if stm else 6
    out = np.empty((times.size, width))
    order = np.argsort(times, kind="stable")
    sorted_t = times[order]
    split = np.searchsorted(sorted_t, t0, side="left")
    backward_idx = order[:split][::-1]
    forward_idx = order[split:]
    if forward_idx.size:
        out[forward_idx] = run(state0, t0, times[forward_idx], stm, mu)
    if backward_idx.size:
        out[backward_idx] = run(state0, t0, times[backward_idx], stm, mu)
    states = out[:, :6].copy()
    stms = out[:, 6:].reshape(-1, 6, 6).copy() if stm else None
    return Trajectory(times=times.copy(), states=states, stms=stms, t0=float(t0))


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
