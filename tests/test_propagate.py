"""Propagation with STMs: finite differences over one period of every catalog orbit,
Jacobi drift, det(Phi), heyoka against the scipy DOP853 reference, grid handling."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.dynamics import jacobi_constant
from sim.orbits.catalog import OrbitRecord, load_catalog
from sim.kernels.propagate import propagate, propagate_many, propagate_state

CATALOG = load_catalog()
RECORDS = CATALOG.records
IDS = [f"{r.role}{r.id}-{r.label.replace(' ', '_')}" for r in RECORDS]


def _fd_stm(state0: np.ndarray, tf: float, h: float) -> np.ndarray:
    """Central-difference Phi(tf, 0) ``(6, 6)`` from 12 perturbed propagations."""
    perturbed = np.concatenate([state0 + h * np.eye(6), state0 - h * np.eye(6)])
    final, _ = propagate_many(perturbed, np.array([tf]), stm=False)
    return (final[:6, 0] - final[6:, 0]).T / (2.0 * h)


@pytest.mark.parametrize("direction", [1.0, -1.0], ids=["forward", "backward"])
@pytest.mark.parametrize("rec", RECORDS, ids=IDS)
def test_stm_matches_central_differences_over_one_period(rec: OrbitRecord, direction: float) -> None:
    tf = direction * rec.period_tu
    _, phi = propagate_state(rec.state0, tf)
    fd = _fd_stm(rec.state0, tf, h=1e-7)
    scale = max(1.0, float(np.max(np.abs(phi))))
    assert np.max(np.abs(phi - fd)) < 1e-6 * scale


@pytest.mark.parametrize("rec", RECORDS, ids=IDS)
def test_jacobi_drift_below_1e_10_over_10_tu(rec: OrbitRecord) -> None:
    traj = propagate(rec.state0, np.linspace(0.0, 10.0, 401), stm=False)
    drift = np.max(np.abs(jacobi_constant(traj.states) - jacobi_constant(rec.state0)))
    assert drift < 1e-10


@pytest.mark.parametrize("rec", RECORDS, ids=IDS)
def test_det_phi_is_one_over_a_period(rec: OrbitRecord) -> None:
    """The issue requires |det Phi - 1| < 1e-8 for nu < 10; it holds for every catalog orbit.

    Measured (heyoka): <= 2e-13 for nu < 10, 1e-11 for target 1 (nu 291) and 4e-11 for
    target 7 (nu 233), where it measures integration error amplified by |Phi| ~ 500.
    """
    _, phi = propagate_state(rec.state0, rec.period_tu)
    assert abs(np.linalg.det(phi) - 1.0) < 1e-8


@pytest.mark.parametrize("key", [("observer", 2), ("target", 1)], ids=["L1-halo-nu2", "L2-halo-nu291"])
def test_heyoka_agrees_with_scipy_dop853(key: tuple[str, int]) -> None:
    rec = CATALOG.get(*key)
    times = np.linspace(0.0, rec.period_tu, 7)
    fast = propagate(rec.state0, times, backend="heyoka")
    ref = propagate(rec.state0, times, backend="scipy")
    assert np.max(np.abs(fast.states - ref.states)) < 1e-9
    scale = max(1.0, float(np.max(np.abs(ref.stms))))
    assert np.max(np.abs(fast.stms - ref.stms)) < 1e-7 * scale


def test_grid_on_both_sides_in_any_order_matches_single_propagations() -> None:
    rec = CATALOG.get("observer", 1)
    times = np.array([0.7, -0.4, 0.0, 1.3, -1.1, 0.2])
    traj = propagate(rec.state0, times, t0=0.0)
    for k, t in enumerate(times):
        state, phi = propagate_state(rec.state0, t)
        np.testing.assert_allclose(traj.states[k], state, atol=1e-13)
        np.testing.assert_allclose(traj.stms[k], phi, atol=1e-11)
    # Phi(t, t0) composes: Phi(t2, 0) = Phi(t2, t1) Phi(t1, 0)
    s1, phi1 = propagate_state(rec.state0, 0.7)
    _, phi21 = propagate_state(s1, 1.3, t0=0.7)
    np.testing.assert_allclose(phi21 @ phi1, traj.stms[3], atol=1e-9 * np.max(np.abs(traj.stms[3])))
