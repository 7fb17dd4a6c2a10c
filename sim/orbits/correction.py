"""Single-shooting differential correction of CR3BP periodic orbits.

A shooting problem maps a vector of free variables ``X (n,)`` to a residual ``F (m,)``
that vanishes on a periodic orbit, with its Jacobian ``DF (m, n)`` from the STM:

- :class:`SymmetricSpatial` (halo orbits): ``X = [x0, z0, vy0, T/2]`` from the
  perpendicular xz-plane crossing ``[x0, 0, z0, 0, vy0, 0]``; ``F = [y, vx, vz](T/2)``.
- :class:`SymmetricPlanar` (DRO, planar Lyapunov): ``X = [x0, vy0, T/2]`` from
  ``[x0, 0, 0, 0, vy0, 0]``; ``F = [y, vx](T/2)``.
- :class:`FullState` (orbits without the xz symmetry, e.g. the Dragonfly):
  ``X = [x0 (6), T]``; ``F = [x(T) - x0 (6), f(x_ref) . (x0 - x_ref)]``. The last row is
  a phase constraint (the orbit may not slide along itself); the Jacobi integral makes
  one row of ``x(T) - x0`` redundant, so ``DF`` is rank deficient by one even with the
  period fixed, and every Newton update is the minimum-norm least-squares solution.

:func:`correct` holds some free variables fixed (e.g. ``z0`` or the period) and solves for
the rest. All quantities are nondimensional (LU, TU).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.kernels.constants import MU
from sim.kernels.dynamics import eom
from sim.kernels.propagate import PropagationError, propagate_state


class CorrectionError(RuntimeError):
    """The differential corrector did not converge; the message names the orbit and why."""


class ShootingProblem(Protocol):
    """Free variables -> residual of periodicity, with its Jacobian."""

    names: tuple[str, ...]

    def residual(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual ``(m,)`` and Jacobian ``(m, n)`` at free variables ``x (n,)``."""
        ...

    def state0(self, x: np.ndarray) -> np.ndarray:
        """Initial state ``(6,)`` of the free variables."""
        ...

    def period(self, x: np.ndarray) -> float:
        """Period, TU."""
        ...


def _flow(state0: np.ndarray, t: float, mu: float, label: str) -> tuple[np.ndarray, np.ndarray]:
    if not np.isfinite(t) or t <= 0.0:
        raise CorrectionError(f"{label}: the period went non-positive ({t:.6g} TU) during correction")
    try:
        state, phi = propagate_state(state0, t, 0.0, stm=True, mu=mu)
    except PropagationError as exc:
        raise CorrectionError(f"{label}: propagation failed during correction ({exc})") from exc
    assert phi is not None
    return state, phi


@dataclass(frozen=True)
class SymmetricSpatial:
    """xz-symmetric spatial orbit (halo): ``X = [x0, z0, vy0, T/2]``, ``F = [y, vx, vz](T/2)``."""

    mu: float = MU
    label: str = "symmetric orbit"
    names: tuple[str, ...] = ("x0", "z0", "vy0", "half_period")

    def state0(self, x: np.ndarray) -> np.ndarray:
        return np.array([x[0], 0.0, x[1], 0.0, x[2], 0.0])

    def period(self, x: np.ndarray) -> float:
        return 2.0 * float(x[3])

    def residual(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state, phi = _flow(self.state0(x), float(x[3]), self.mu, self.label)
        rows = [1, 3, 5]
        jac = np.column_stack([phi[rows, 0], phi[rows, 2], phi[rows, 4], eom(state, self.mu)[rows]])
        return state[rows], jac


@dataclass(frozen=True)
class SymmetricPlanar:
    """x-axis-symmetric planar orbit (DRO): ``X = [x0, vy0, T/2]``, ``F = [y, vx](T/2)``."""

    mu: float = MU
    label: str = "planar symmetric orbit"
    names: tuple[str, ...] = ("x0", "vy0", "half_period")

    def state0(self, x: np.ndarray) -> np.ndarray:
        return np.array([x[0], 0.0, 0.0, 0.0, x[1], 0.0])

    def period(self, x: np.ndarray) -> float:
        return 2.0 * float(x[2])

    def residual(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        state, phi = _flow(self.state0(x), float(x[2]), self.mu, self.label)
        rows = [1, 3]
        jac = np.column_stack([phi[rows, 0], phi[rows, 4], eom(state, self.mu)[rows]])
        return state[rows], jac


@dataclass(frozen=True)
class FullState:
    """Orbit without symmetry: ``X = [x0 (6), T]``, periodicity plus a phase constraint.

    Attributes:
        phase_ref: ``(6,)`` reference state; the phase row is ``f(phase_ref) . (x0 - phase_ref)``.
    """

    phase_ref: np.ndarray
    mu: float = MU
    label: str = "periodic orbit"
    names: tuple[str, ...] = ("x0", "y0", "z0", "vx0", "vy0", "vz0", "period")

    def state0(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x[:6], dtype=float).copy()

    def period(self, x: np.ndarray) -> float:
        return float(x[6])

    def residual(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x0 = self.state0(x)
        state, phi = _flow(x0, float(x[6]), self.mu, self.label)
        f_ref = eom(self.phase_ref, self.mu)
        res = np.concatenate([state - x0, [f_ref @ (x0 - self.phase_ref)]])
        jac = np.zeros((7, 7))
        jac[:6, :6] = phi - np.eye(6)
        jac[:6, 6] = eom(state, self.mu)
        jac[6, :6] = f_ref
        return res, jac


@dataclass(frozen=True)
class Correction:
    """Result of :func:`correct`: converged free variables ``x (n,)`` and diagnostics."""

    x: np.ndarray
    residual_norm: float
    iterations: int


def correct(
    problem: ShootingProblem,
    x_guess: np.ndarray,
    fixed: tuple[str, ...] = (),
    *,
    tol: float = 1e-12,
    max_iter: int = 25,
    extra: tuple[np.ndarray, float] | None = None,
) -> Correction:
    """Newton iteration with minimum-norm least-squares updates.

    Each update is damped to an infinity norm of at most 0.05 (LU, LU/TU or TU), which
    keeps a poor guess from jumping to another family; near the solution it is a full step.

    Args:
        problem: the shooting problem.
        x_guess: ``(n,)`` initial free variables.
        fixed: names (from ``problem.names``) held at their guessed values.
        tol: convergence threshold on the infinity norm of the residual.
        extra: optional linear constraint ``(a (n,), b)`` meaning ``a . x = b`` (the
            pseudo-arclength equation), appended as one more residual row.

    Raises:
        CorrectionError: no convergence within ``max_iter``, naming the problem's label.
    """
    unknown = [n for n in fixed if n not in problem.names]
    if unknown:
        raise ValueError(f"fixed: unknown variable(s) {unknown}; valid: {list(problem.names)}")
    x = np.asarray(x_guess, dtype=float).copy()
    free = np.array([n not in fixed for n in problem.names])
    norm = np.inf
    for iteration in range(max_iter + 1):
        res, jac = problem.residual(x)
        if extra is not None:
            res = np.concatenate([res, [extra[0] @ x - extra[1]]])
            jac = np.vstack([jac, extra[0]])
        norm = float(np.max(np.abs(res)))
        if not np.isfinite(norm):
            break
        if norm < tol:
            return Correction(x=x, residual_norm=norm, iterations=iteration)
        step, *_ = np.linalg.lstsq(jac[:, free], -res, rcond=1e-13)
        scale = max(1.0, float(np.max(np.abs(step))) / 0.05)
        x[free] += step / scale
    raise CorrectionError(
        f"{problem.label}: differential correction did not converge in {max_iter} iterations "
        f"(residual {norm:.3e}, tolerance {tol:.1e}; fixed {list(fixed)}); try a closer initial guess"
    )
