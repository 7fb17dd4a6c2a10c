"""BCR4BP kernel: Sun term and Jacobian against finite differences, STM against finite differences of the
flow, heyoka against the scipy reference, Sun mass zero = the CR3BP, the visibility model's Sun."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.kernels.constants import MU
from sim.kernels.dynamics import eom as cr3bp_eom
from sim.kernels import bcr4bp
from sim.kernels.bcr4bp import Sun
from sim.kernels.propagate import propagate as cr3bp_propagate
from sim.kernels.visibility import sun_position

HALO = np.array([1.102127562388885, 0.0, -0.19821751353352782, 0.0, -0.21715351387751758, 0.0])


def _states_and_times(n: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    states = np.column_stack(
        [rng.uniform(0.7, 1.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.3, 0.3, n), rng.uniform(-0.5, 0.5, (n, 3))]
    )
    far = np.linalg.norm(states[:, :3] - [1.0 - MU, 0.0, 0.0], axis=1) > 0.05
    return states[far], rng.uniform(-10.0, 10.0, far.sum())


def test_sun_matches_the_visibility_model() -> None:
    t = np.linspace(-3.0, 30.0, 50)
    for angle0 in (0.0, 1.234):
        np.testing.assert_allclose(Sun(angle0=angle0).position(t), sun_position(t, angle0), rtol=0, atol=1e-12)
    assert Sun().period_tu == pytest.approx(29.530589 * 86400.0 / 382981.289129055, rel=1e-12)


def test_sun_acceleration_is_direct_minus_indirect_and_minus_grad_potential() -> None:
    states, times = _states_and_times(30)
    sun = Sun(angle0=0.4)
    r = states[:, :3]
    acc = bcr4bp.sun_acceleration(times, r, sun)
    rs = sun.position(times)
    d = np.linalg.norm(r - rs, axis=1)[:, None]
    naive = -sun.mass * ((r - rs) / d**3 + rs / sun.distance**3)
    np.testing.assert_allclose(acc, naive, rtol=0, atol=1e-11)  # the naive form loses ~3 digits to cancellation

    def potential(rr: np.ndarray) -> np.ndarray:
        return sun.mass / np.linalg.norm(rr - rs, axis=1) - sun.mass * np.sum(rr * rs, axis=1) / sun.distance**3

    h = 1e-4
    grad = np.stack([(potential(r + h * e) - potential(r - h * e)) / (2 * h) for e in np.eye(3)], axis=1)
    np.testing.assert_allclose(acc, grad, rtol=0, atol=1e-8)
    # tidal size: ~ m_s / a_s^3 * |r| (a few 1e-3 LU/TU^2), far below the 2.2 LU/TU^2 of each term
    assert np.all(np.linalg.norm(acc, axis=1) < 3.5 * sun.mass / sun.distance**3 * np.linalg.norm(r, axis=1))


def test_flow_jacobian_matches_central_differences() -> None:
    states, times = _states_and_times(40)
    sun = Sun(angle0=2.0)
    jac = bcr4bp.flow_jacobian(times, states, sun=sun)
    h = 1e-6
    fd = np.empty_like(jac)
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = h
        fd[:, :, k] = (bcr4bp.eom(times, states + dx, sun=sun) - bcr4bp.eom(times, states - dx, sun=sun)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-7 * max(1.0, np.max(np.abs(jac))))


@pytest.mark.parametrize("backend", ["heyoka", "scipy"])
def test_stm_matches_finite_differences_of_the_flow(backend: str) -> None:
    sun = Sun(angle0=0.7)
    t0, tf = 0.3, 1.8
    _, phi = bcr4bp.propagate_state(HALO, tf, t0, backend=backend, sun=sun)
    h = 1e-7
    fd = np.empty((6, 6))
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = h
        plus, _ = bcr4bp.propagate_state(HALO + dx, tf, t0, stm=False, backend=backend, sun=sun)
        minus, _ = bcr4bp.propagate_state(HALO - dx, tf, t0, stm=False, backend=backend, sun=sun)
        fd[:, k] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(phi, fd, rtol=0, atol=2e-6 * np.max(np.abs(phi)))


def test_heyoka_matches_scipy_reference_both_directions() -> None:
    times = np.array([-1.5, -0.2, 0.4, 1.1, 2.6])
    sun = Sun(angle0=-0.5)
    a = bcr4bp.propagate(HALO, times, 0.2, sun=sun)
    b = bcr4bp.propagate(HALO, times, 0.2, backend="scipy", sun=sun)
    np.testing.assert_allclose(a.states, b.states, rtol=0, atol=1e-10)
    np.testing.assert_allclose(a.stms, b.stms, rtol=0, atol=1e-8 * np.max(np.abs(a.stms)))


@pytest.mark.parametrize("backend", ["heyoka", "scipy"])
def test_sun_mass_zero_is_the_cr3bp(backend: str) -> None:
    times = np.array([-0.7, 0.5, 1.3, 2.66])
    massless = Sun(mass=0.0, angle0=1.0)
    a = bcr4bp.propagate(HALO, times, 0.1, backend=backend, sun=massless)
    b = cr3bp_propagate(HALO, times, 0.1, backend=backend)
    np.testing.assert_allclose(a.states, b.states, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(a.stms, b.stms, rtol=1e-13, atol=1e-14)
    states, t = _states_and_times(10)
    np.testing.assert_array_equal(bcr4bp.eom(t, states, sun=massless), cr3bp_eom(states))


def test_the_sun_perturbs_a_halo_measurably() -> None:
    # one 11.8-day revolution of the observers' L2 halo: the Sun moves it by thousands of km
    a = bcr4bp.propagate(HALO, np.array([2.66]), 0.0, stm=False).states[0]
    b = cr3bp_propagate(HALO, np.array([2.66]), 0.0, stm=False).states[0]
    assert 1e-3 < np.linalg.norm(a[:3] - b[:3]) < 1.0


def test_bad_sun_is_refused() -> None:
    with pytest.raises(ValueError, match="mass"):
        Sun(mass=-1.0)
    with pytest.raises(ValueError, match="distance"):
        Sun(distance=0.0)
    with pytest.raises(ValueError, match="finite"):
        Sun(rate=math.inf)
