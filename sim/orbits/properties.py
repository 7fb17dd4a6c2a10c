"""Properties of a periodic orbit: stability index, synodic resonance, the PeriodicOrbit value."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.kernels.constants import MU, SYNODIC_MONTH_TU, tu_to_days
from sim.kernels.dynamics import jacobi_constant
from sim.kernels.propagate import propagate_state

RESONANCE_MAX_Q: int = 5
"""Largest q tried for the synodic resonance p:q."""

RESONANCE_REL_TOL: float = 0.01
"""A ratio p:q is accepted when |p T - q T_syn| <= this * q T_syn."""


@dataclass(frozen=True)
class PeriodicOrbit:
    """One periodic orbit of a family.

    Attributes:
        family: ``"halo"``, ``"dro"`` or ``"dragonfly"``.
        libration_point: ``"L1"``, ``"L2"`` or None.
        branch: ``"N"``, ``"S"`` or None (planar).
        state0: ``(6,)`` phase-0 state, LU and LU/TU.
        period_tu: period, TU.
        jacobi: Jacobi constant.
        stability_index: nu = (|lambda_max| + 1/|lambda_max|) / 2 of the monodromy matrix.
        resonance: synodic resonance ``(p, q)`` with p T ~ q T_syn.
        closure: ``|x(T) - x(0)|`` of ``state0`` (max abs), LU or LU/TU.
    """

    family: str
    libration_point: str | None
    branch: str | None
    state0: np.ndarray
    period_tu: float
    jacobi: float
    stability_index: float
    resonance: tuple[int, int]
    closure: float

    @property
    def period_days(self) -> float:
        """Period in days."""
        return tu_to_days(self.period_tu)

    @property
    def label(self) -> str:
        """Human name, e.g. ``"L2 Halo Southern"``."""
        return orbit_label(self.family, self.libration_point, self.branch)


def orbit_label(family: str, libration_point: str | None, branch: str | None) -> str:
    """Human name of an orbit, e.g. ``"L1 Halo Northern"``, ``"DRO"``, ``"Dragonfly Northern"``."""
    names = {"halo": "Halo", "dro": "DRO", "dragonfly": "Dragonfly"}
    parts = [libration_point] if libration_point else []
    parts.append(names.get(family, family))
    if branch:
        parts.append({"N": "Northern", "S": "Southern"}[branch])
    return " ".join(parts)


def stability_index(monodromy: np.ndarray) -> float:
    """nu = (|lambda_max| + 1/|lambda_max|) / 2 of a monodromy matrix ``(6, 6)``."""
    lam = float(np.max(np.abs(np.linalg.eigvals(monodromy))))
    return 0.5 * (lam + 1.0 / lam)


def synodic_resonance(period_tu: float, synodic_tu: float = SYNODIC_MONTH_TU) -> tuple[int, int]:
    """Nearest small ratio ``(p, q)`` with p T ~ q T_syn.

    The smallest q <= RESONANCE_MAX_Q whose best p matches within RESONANCE_REL_TOL;
    if none does, the best match over all q <= RESONANCE_MAX_Q.
    """
    if not period_tu > 0.0:
        raise ValueError(f"period_tu must be positive, got {period_tu}")
    ratio = synodic_tu / period_tu
    best: tuple[float, tuple[int, int]] | None = None
    for q in range(1, RESONANCE_MAX_Q + 1):
        p = max(1, round(q * ratio))
        err = abs(p * period_tu - q * synodic_tu) / (q * synodic_tu)
        if err <= RESONANCE_REL_TOL:
            return p, q
        if best is None or err < best[0]:
            best = (err, (p, q))
    assert best is not None
    return best[1]


def make_orbit(
    family: str, libration_point: str | None, branch: str | None, state0: np.ndarray, period_tu: float, mu: float = MU
) -> PeriodicOrbit:
    """Evaluate the properties of a corrected orbit (one propagation with the STM)."""
    state0 = np.asarray(state0, dtype=float).copy()
    state_t, monodromy = propagate_state(state0, period_tu, 0.0, stm=True, mu=mu)
    assert monodromy is not None
    return PeriodicOrbit(
        family=family,
        libration_point=libration_point,
        branch=branch,
        state0=state0,
        period_tu=float(period_tu),
        jacobi=float(jacobi_constant(state0, mu)),
        stability_index=stability_index(monodromy),
        resonance=synodic_resonance(period_tu),
        closure=float(np.max(np.abs(state_t - state0))),
    )
