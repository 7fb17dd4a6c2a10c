"""CR3BP kernels: libration points, Jacobians against finite differences, variational system."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.constants import MU
from sim.kernels.dynamics import (
    eom,
    eom_with_stm,
    flow_jacobian,
    jacobi_constant,
    libration_points,
    potential_gradient,
    potential_hessian,
)


def _random_states(n: int) -> np.ndarray:
    """States ``(n, 6)`` in the cislunar region, away from both primaries."""
    rng = np.random.default_rng(20240611)
    states = np.column_stack(
        [
            rng.uniform(0.7, 1.3, n),
            rng.uniform(-0.3, 0.3, n),
            rng.uniform(-0.3, 0.3, n),
            rng.uniform(-0.5, 0.5, (n, 3)),
        ]
    )
    moon = np.array([1.0 - MU, 0.0, 0.0])
    far = np.linalg.norm(states[:, :3] - moon, axis=1) > 0.05
    return states[far]


def test_libration_points_are_equilibria() -> None:
    pts = libration_points()
    assert pts.shape == (5, 3)
    np.testing.assert_allclose(potential_gradient(pts), 0.0, atol=1e-12)
    # collinear ordering and the equilateral triangles of L4/L5
    assert pts[2, 0] < -MU < pts[0, 0] < 1.0 - MU < pts[1, 0]
    for k in (3, 4):
        assert np.linalg.norm(pts[k] - [-MU, 0, 0]) == pytest.approx(1.0, abs=1e-14)
        assert np.linalg.norm(pts[k] - [1.0 - MU, 0, 0]) == pytest.approx(1.0, abs=1e-14)
    # the equilibrium states have zero time derivative
    np.testing.assert_allclose(eom(np.hstack([pts, np.zeros((5, 3))])), 0.0, atol=1e-12)


def test_flow_jacobian_matches_central_differences_of_eom() -> None:
    states = _random_states(40)
    jac = flow_jacobian(states)
    h = 1e-6
    fd = np.empty_like(jac)
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = h
        fd[:, :, k] = (eom(states + dx) - eom(states - dx)) / (2.0 * h)
    np.testing.assert_allclose(jac, fd, rtol=0.0, atol=1e-7 * max(1.0, np.max(np.abs(jac))))


def test_potential_hessian_is_gradient_derivative_and_symmetric() -> None:
    r = _random_states(20)[:, :3]
    hess = potential_hessian(r)
    np.testing.assert_allclose(hess, np.swapaxes(hess, -1, -2), atol=1e-14)
    h = 1e-6
    for k in range(3):
        dr = np.zeros(3)
        dr[k] = h
        fd = (potential_gradient(r + dr) - potential_gradient(r - dr)) / (2.0 * h)
        np.testing.assert_allclose(hess[:, :, k], fd, atol=1e-7 * max(1.0, np.max(np.abs(hess))))


def test_eom_with_stm_is_state_and_jacobian_product() -> None:
    state = _random_states(1)[0]
    phi = np.random.default_rng(3).normal(size=(6, 6))
    out = eom_with_stm(np.concatenate([state, phi.ravel()]))
    np.testing.assert_allclose(out[:6], eom(state), atol=0)
    np.testing.assert_allclose(out[6:].reshape(6, 6), flow_jacobian(state) @ phi, atol=1e-15)


def test_jacobi_constant_gradient_is_orthogonal_to_flow() -> None:
    """dC/dt = grad C . f = 0 pointwise (central differences of C)."""
    states = _random_states(30)
    h = 1e-6
    grad = np.empty_like(states)
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = h
        grad[:, k] = (jacobi_constant(states + dx) - jacobi_constant(states - dx)) / (2.0 * h)
    rate = np.sum(grad * eom(states), axis=1)
    np.testing.assert_allclose(rate, 0.0, atol=1e-7)
