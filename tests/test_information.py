"""Tests of sim.kernels.information: grid, symplectic inverse, backward STMs, coefficients, Theorem 1."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from sim.kernels.constants import TU_S
from sim.kernels.information import (
    SYMPLECTIC_FORM,
    backward_stm,
    coefficient_tensor,
    decision_grid,
    largest_eigenpair,
    left_cauchy_green,
    symplectic_inverse,
    theorem1,
    window_information,
)
from sim.kernels.measurement import information_gain
from sim.kernels.propagate import propagate, propagate_many

SIGMA = 1.0 * np.pi / (180.0 * 3600.0)
DT = 600.0 / TU_S
EPS = 300.0 / TU_S

# Halo-, DRO- and Lyapunov-like initial guesses (not periodic; any CR3BP states will do here).
OBSERVERS = np.array(
    [
        [1.1808, 0.0, -0.0551, 0.0, -0.1577, 0.0],
        [0.8234, 0.0, 0.0224, 0.0, 0.1343, 0.0],
        [0.8, 0.0, 0.0, 0.0, 0.52, 0.0],
    ]
)
TARGETS = np.array(
    [
        [1.1208, 0.0, 0.0185, 0.0, 0.1804, 0.0],
        [1.0, 0.0, -0.18, 0.0, -0.1, 0.0],
        [0.85, 0.0, 0.17, 0.0, 0.26, 0.0],
        [0.9, 0.0, 0.0, 0.0, 0.47, 0.0],
    ]
)


def reference_coefficients(obs, tgt, stms, stm_eval, sigma, dt, method):
    """Per-(i, j, k) loop: paper's printed H blocks, explicit R^-1, generic matmuls."""
    m, length, _ = obs.shape
    n = tgt.shape[0]
    c = np.empty((m, n, length))
    mats = np.empty((m, n, length, 6, 6))
    k_inv = np.linalg.inv(SYMPLECTIC_FORM)
    for j in range(n):
        if method == "solve":
            inv_eval = np.linalg.inv(stm_eval[j])
        else:
            inv_eval = k_inv @ stm_eval[j].T @ SYMPLECTIC_FORM
        for k in range(length):
            phi = stms[j, k] @ inv_eval
            for i in range(m):
                rel = tgt[j, k] - obs[i, k]
                r_vec, v_vec = rel[:3], rel[3:]
                r = np.linalg.norm(r_vec)
                rv = r_vec @ v_vec
                h11 = np.eye(3) / r - np.outer(r_vec, r_vec) / r**3
                h21 = (
                    -np.outer(v_vec, r_vec) / r**3
                    - (np.outer(r_vec, v_vec) + rv * np.eye(3)) / r**3
                    + 3 * rv * np.outer(r_vec, r_vec) / r**5
                )
                h = np.block([[h11, np.zeros((3, 3))], [h21, h11]])
                r_inv = np.diag([sigma**-2] * 3 + [sigma**-2 * dt**2 / 2] * 3)
                mat = phi.T @ h.T @ r_inv @ h @ phi
                mats[i, j, k] = mat
                c[i, j, k] = np.trace(mat)
    return c, mats


@lru_cache(maxsize=4)
def scenario(steps: int, horizon_scale: float = 1.0):
    grid = decision_grid(0.0, steps, DT * horizon_scale, EPS * horizon_scale)
    obs, _ = propagate_many(OBSERVERS, grid.measurement_times, 0.0, stm=False)
    tgt, stms = propagate_many(TARGETS, np.append(grid.measurement_times, grid.evaluation_time), 0.0)
    return grid, obs, tgt[:, :-1], stms[:, :-1], stms[:, -1]


def test_decision_grid() -> None:
    grid = decision_grid(2.0, 4, 0.1, 0.05)
    np.testing.assert_allclose(grid.decision_times, [2.0, 2.15, 2.3, 2.45])
    np.testing.assert_allclose(grid.measurement_times, [2.05, 2.2, 2.35, 2.5])
    assert grid.end_time == pytest.approx(2.6) and grid.evaluation_time == pytest.approx(2.6)
    assert decision_grid(0.0, 3, 0.1, 0.0, evaluation_time=9.0).evaluation_time == 9.0
    for kwargs, field in (
        (dict(steps=0, exposure_tu=0.1, buffer_tu=0.0), "steps"),
        (dict(steps=2, exposure_tu=0.0, buffer_tu=0.0), "exposure_tu"),
        (dict(steps=2, exposure_tu=0.1, buffer_tu=-1.0), "buffer_tu"),
    ):
        with pytest.raises(ValueError, match=field):
            decision_grid(0.0, **kwargs)


def test_cr3bp_stm_preserves_the_rotating_frame_symplectic_form() -> None:
    traj = propagate(TARGETS[0], np.linspace(0.2, 6.0, 30))
    phi = traj.stms
    k = SYMPLECTIC_FORM
    defect = np.abs(np.swapaxes(phi, -1, -2) @ k @ phi - k).max(axis=(1, 2))
    assert np.all(defect <= 1e-9 * np.abs(phi).max(axis=(1, 2)) ** 2)
    # the standard J is not preserved in (r, v) coordinates (Coriolis term)
    j = np.block([[np.zeros((3, 3)), np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
    assert np.abs(phi[-1].T @ j @ phi[-1] - j).max() > 1.0
    inv = symplectic_inverse(phi)
    np.testing.assert_allclose(inv @ phi, np.broadcast_to(np.eye(6), phi.shape), atol=1e-8)
    ref = np.linalg.inv(phi)
    assert np.all(np.abs(inv - ref).max(axis=(1, 2)) <= 1e-9 * np.abs(ref).max(axis=(1, 2)))
    # exact for an exactly K-symplectic matrix T^-1 S T (S standard-symplectic shear, p = v + W r)
    w = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
    t = np.block([[np.eye(3), np.zeros((3, 3))], [w, np.eye(3)]])
    t_inv = np.block([[np.eye(3), np.zeros((3, 3))], [-w, np.eye(3)]])
    s = np.eye(6)
    s[:3, 3:] = [[0.5, 0.25, 0.0], [0.25, -1.0, 0.0], [0.0, 0.0, 2.0]]
    a = t_inv @ s @ t
    assert np.abs(a.T @ k @ a - k).max() < 1e-15
    np.testing.assert_allclose(symplectic_inverse(a) @ a, np.eye(6), atol=1e-15)


def test_backward_stm_methods_agree_with_each_other_and_with_backward_integration() -> None:
    grid, _, tgt, stms, stm_eval = scenario(40)
    sym = backward_stm(stms, stm_eval, "symplectic")
    sol = backward_stm(stms, stm_eval, "solve")
    scale = np.abs(sol).max(axis=(2, 3))[..., None, None]
    assert np.all(np.abs(sym - sol) <= 1e-9 * scale)
    for j in range(TARGETS.shape[0]):
        state_end = propagate(TARGETS[j], [grid.evaluation_time], 0.0, stm=False).states[0]
        back = propagate(state_end, grid.measurement_times, grid.evaluation_time).stms
        assert np.abs(back - sym[j]).max() <= 1e-7 * np.abs(back).max()
    with pytest.raises(ValueError, match="method"):
        backward_stm(stms, stm_eval, "inv")
    with pytest.raises(ValueError, match="leading shape"):
        backward_stm(stms, stm_eval[:2])


@pytest.mark.parametrize("method", ["symplectic", "solve"])
def test_coefficient_tensor_matches_scalar_loop(method: str) -> None:
    _, obs, tgt, stms, stm_eval = scenario(25)
    ref_c, ref_m = reference_coefficients(obs, tgt, stms, stm_eval, SIGMA, DT, method)
    c = coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT, stm_method=method)
    c2, mats = coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT, stm_method=method, return_matrices=True)
    assert c.shape == (3, 4, 25) and mats.shape == (3, 4, 25, 6, 6)
    assert np.abs(c - ref_c).max() <= 1e-12 * np.abs(ref_c).max()
    assert np.abs(c2 - ref_c).max() <= 1e-12 * np.abs(ref_c).max()
    assert np.abs(mats - ref_m).max() <= 1e-12 * np.abs(ref_m).max()


def test_myopic_coefficients_and_per_look_noise() -> None:
    _, obs, tgt, stms, stm_eval = scenario(25)
    eye = np.broadcast_to(np.eye(6), stms.shape)
    eye_eval = np.broadcast_to(np.eye(6), stm_eval.shape)
    ref_c, ref_m = reference_coefficients(obs, tgt, eye, eye_eval, SIGMA, DT, "solve")
    c, mats = coefficient_tensor(obs, tgt, None, None, SIGMA, DT, at_measurement=True, return_matrices=True)
    assert np.abs(c - ref_c).max() <= 1e-12 * np.abs(ref_c).max()
    assert np.abs(mats - ref_m).max() <= 1e-12 * np.abs(ref_m).max()
    sigma = SIGMA * np.array([1.0, 2.0, 4.0])[:, None, None]
    c_scaled = coefficient_tensor(obs, tgt, stms, stm_eval, sigma, DT)
    c_unit = coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT)
    np.testing.assert_allclose(c_scaled, c_unit / np.array([1.0, 4.0, 16.0])[:, None, None], rtol=1e-13)
    with pytest.raises(ValueError, match="target_stms"):
        coefficient_tensor(obs, tgt, None, None, SIGMA, DT)
    with pytest.raises(ValueError, match="same L"):
        coefficient_tensor(obs[:, :3], tgt, stms, stm_eval, SIGMA, DT)


def test_window_information_integrates_once_and_matches_the_kernel() -> None:
    grid, obs, tgt, stms, stm_eval = scenario(30)
    win = window_information(OBSERVERS, TARGETS, 0.0, 30, DT, EPS, SIGMA, return_matrices=True)
    assert win.grid == grid
    np.testing.assert_allclose(win.observer_states, obs, rtol=0, atol=1e-14)
    np.testing.assert_allclose(win.target_states, tgt, rtol=0, atol=1e-14)
    ref = coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT)
    assert np.abs(win.c_projected - ref).max() <= 1e-12 * np.abs(ref).max()
    assert np.abs(np.trace(win.matrices, axis1=-2, axis2=-1) - win.c_projected).max() <= 1e-12 * np.abs(ref).max()
    myopic = coefficient_tensor(obs, tgt, None, None, SIGMA, DT, at_measurement=True)
    np.testing.assert_allclose(win.c_measurement, myopic, rtol=1e-14)
    assert window_information(OBSERVERS, TARGETS, 0.0, 30, DT, EPS, SIGMA).matrices is None
    # evaluating at the measurement time of step 7 makes Phi(t_7', t_eval) = I there
    at7 = window_information(OBSERVERS, TARGETS, 0.0, 30, DT, EPS, SIGMA, evaluation_time=grid.measurement_times[7])
    np.testing.assert_allclose(at7.backward_stms[:, 7], np.broadcast_to(np.eye(6), (4, 6, 6)), atol=1e-13)
    np.testing.assert_allclose(at7.c_projected[:, :, 7], at7.c_measurement[:, :, 7], rtol=1e-12)
    with pytest.raises(ValueError, match="target_initial_states"):
        window_information(OBSERVERS, TARGETS[:, :5], 0.0, 3, DT, EPS, SIGMA)


def test_cauchy_green_and_eigenpair() -> None:
    rng = np.random.default_rng(0)
    phi = rng.normal(size=(20, 6, 6))
    cgt = left_cauchy_green(phi)
    val, vec = largest_eigenpair(cgt)
    u, s, _ = np.linalg.svd(phi)
    np.testing.assert_allclose(val, s[:, 0] ** 2, rtol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(vec * u[:, :, 0], axis=1)), 1.0, rtol=1e-10)


def random_stms(rng: np.random.Generator, n: int) -> np.ndarray:
    q1 = np.linalg.qr(rng.normal(size=(n, 6, 6)))[0]
    q2 = np.linalg.qr(rng.normal(size=(n, 6, 6)))[0]
    s = np.exp(rng.uniform(-6.0, 6.0, (n, 6)))
    return q1 * s[:, None, :] @ q2


def random_gains(rng: np.random.Generator, n: int) -> np.ndarray:
    obs = np.concatenate([rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))], axis=1)
    tgt = np.concatenate([rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))], axis=1)
    dt = DT * np.exp(rng.uniform(-2.0, 6.0, n))  # also exposures where the minor pair is not tiny
    return information_gain(obs, tgt, SIGMA, dt)


def assert_bounds(th, rtol: float = 1e-10) -> None:
    assert np.all(th.lower <= th.sigma_max * (1 + rtol))
    assert np.all(th.sigma_max <= th.upper * (1 + rtol))


def test_theorem1_bounds_on_random_samples_and_the_alignment_basis() -> None:
    rng = np.random.default_rng(11)
    n = 3000
    phi = random_stms(rng, n)
    gain = random_gains(rng, n)
    th = theorem1(gain, phi)
    assert_bounds(th)
    assert np.all(th.gain_eigenvalues[:, 4:] <= 1e-13 * th.gain_eigenvalues[:, :1])
    assert np.all(np.sum(th.alignments**2, axis=1) <= 1 + 1e-12)
    # the lower bound is ||S Phi x||^2 at x = top right singular vector of Phi (the proof's step)
    _, _, vt = np.linalg.svd(phi)
    x = vt[:, 0]
    px = np.einsum("nab,nb->na", phi, x)
    rayleigh = np.einsum("na,nab,nb->n", px, gain, px)
    np.testing.assert_allclose(th.lower, rayleigh, rtol=1e-8)
    # with the right singular vector (the wrong basis: deviations at t_L) the "bound" fails
    wrong_alpha = np.einsum("nai,na->ni", np.linalg.eigh(gain)[1][:, :, ::-1][:, :, :4], x)
    wrong_lower = th.cgt_max * np.sum(wrong_alpha**2 * th.gain_eigenvalues[:, :4], axis=1)
    assert np.mean(wrong_lower > th.sigma_max * (1 + 1e-6)) > 0.05


def test_theorem1_bounds_along_orbits() -> None:
    _, obs, tgt, stms, stm_eval = scenario(60, horizon_scale=40.0)  # ~2.8 TU window
    phi = backward_stm(stms, stm_eval)
    gain = information_gain(obs[:, None], tgt[None], SIGMA, DT)
    th = theorem1(gain, np.broadcast_to(phi[None], gain.shape))
    assert th.sigma_max.shape == (3, 4, 60)
    assert_bounds(th)
    assert np.ptp(np.log10(th.cgt_max)) > 1.0  # the deformation really varies along the window


def test_theorem1_bounds_on_the_catalog_orbits() -> None:
    from sim.orbits.catalog import load_catalog

    cat = load_catalog()
    obs0 = np.stack([o.start_state(0.0) for o in cat.observers])
    tgt0 = np.stack([t.start_state(0.0) for t in cat.targets])
    win = window_information(obs0, tgt0, 0.0, 80, 0.02, 0.01, SIGMA, return_matrices=True)  # t_L = 2.4 TU
    gain = information_gain(win.observer_states[:, None], win.target_states[None], SIGMA, 0.02)
    th = theorem1(gain, np.broadcast_to(win.backward_stms[None], gain.shape))
    assert th.sigma_max.shape == (3, 7, 80)
    assert_bounds(th)
    np.testing.assert_allclose(th.sigma_max, np.linalg.eigvalsh(win.matrices)[..., -1], rtol=1e-12)
