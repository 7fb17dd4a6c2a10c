"""Tests of sim.kernels.measurement: finite differences, null space, exact eigen-structure, paper forms."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.constants import TU_S
from sim.kernels.measurement import (
    information_eigenvalues,
    information_gain,
    information_trace,
    jacobian,
    measure,
    noise_covariance,
    weighted_information_trace,
)

SIGMA = 1.0 * np.pi / (180.0 * 3600.0)  # 1 arcsec
DT = 600.0 / TU_S  # 600 s exposure
K = 0.5 * DT * DT


def random_geometry(rng: np.random.Generator, n: int, radial: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Observer and target states ``(n, 6)`` in the cislunar box; ``radial`` makes v_rel nearly along r_rel."""
    obs = np.concatenate([rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))], axis=1)
    tgt = np.concatenate([rng.uniform(-1.5, 1.5, (n, 3)), rng.uniform(-1.0, 1.0, (n, 3))], axis=1)
    if radial:
        rel = tgt[:, :3] - obs[:, :3]
        tgt[:, 3:] = obs[:, 3:] + rng.uniform(-2.0, 2.0, (n, 1)) * rel + 1e-9 * rng.normal(size=(n, 3))
    return obs, tgt


def los_frame(obs: np.ndarray, tgt: np.ndarray):
    rel = tgt - obs
    r = np.linalg.norm(rel[:, :3], axis=1)
    u = rel[:, :3] / r[:, None]
    rho = np.sum(u * rel[:, 3:], axis=1) / r
    w = (rel[:, 3:] - (rho * r)[:, None] * u) / r[:, None]
    return r, u, rho, w


def paper_h21(obs: np.ndarray, tgt: np.ndarray) -> np.ndarray:
    """H21 exactly as printed in the paper (eq. obs-jacobian-ij-11)."""
    rel = tgt - obs
    r_vec, v_vec = rel[:3], rel[3:]
    r = np.linalg.norm(r_vec)
    rv = r_vec @ v_vec
    return (
        -np.outer(v_vec, r_vec) / r**3
        - (np.outer(r_vec, v_vec) + rv * np.eye(3)) / r**3
        + 3.0 * rv * np.outer(r_vec, r_vec) / r**5
    )


def direct_gain(obs: np.ndarray, tgt: np.ndarray, sigma, dt) -> np.ndarray:
    h = jacobian(obs, tgt)
    r_inv = np.linalg.inv(noise_covariance(sigma, dt))
    return np.swapaxes(h, -1, -2) @ r_inv @ h


def fd_jacobian(obs: np.ndarray, tgt: np.ndarray, step: float = 1e-6) -> np.ndarray:
    out = np.empty((6, 6))
    for col in range(6):
        d = np.zeros(6)
        d[col] = step
        out[:, col] = (measure(obs, tgt + d) - measure(obs, tgt - d)) / (2.0 * step)
    return out


def test_measure_is_unit_direction_and_its_time_derivative() -> None:
    rng = np.random.default_rng(0)
    obs, tgt = random_geometry(rng, 50)
    y = measure(obs, tgt)
    np.testing.assert_allclose(np.linalg.norm(y[:, :3], axis=1), 1.0, rtol=1e-15)
    np.testing.assert_allclose(np.sum(y[:, :3] * y[:, 3:], axis=1), 0.0, atol=1e-14)
    # ydot is d/dt of y along the relative motion r(t) = r + t v
    h = 1e-5
    shift = np.concatenate([tgt[:, 3:] - obs[:, 3:], np.zeros((50, 3))], axis=1)
    y_dot_fd = (measure(obs, tgt + h * shift)[:, :3] - measure(obs, tgt - h * shift)[:, :3]) / (2 * h)
    np.testing.assert_allclose(y_dot_fd, y[:, 3:], rtol=0, atol=1e-8 * np.abs(y[:, 3:]).max())


@pytest.mark.parametrize("radial", [False, True])
def test_jacobian_matches_central_differences(radial: bool) -> None:
    rng = np.random.default_rng(1 + radial)
    obs, tgt = random_geometry(rng, 200, radial=radial)
    h = jacobian(obs, tgt)
    worst = 0.0
    for idx in range(obs.shape[0]):
        fd = fd_jacobian(obs[idx], tgt[idx])
        worst = max(worst, np.linalg.norm(fd - h[idx]) / np.linalg.norm(h[idx]))
    assert worst < 1e-6


def test_paper_h21_and_block_structure_are_right() -> None:
    rng = np.random.default_rng(3)
    obs, tgt = random_geometry(rng, 100)
    h = jacobian(obs, tgt)
    np.testing.assert_array_equal(h[:, :3, 3:], 0.0)
    np.testing.assert_allclose(h[:, 3:, 3:], h[:, :3, :3], rtol=0, atol=0)
    for idx in range(100):
        ref = paper_h21(obs[idx], tgt[idx])
        np.testing.assert_allclose(h[idx, 3:, :3], ref, rtol=0, atol=1e-13 * np.abs(ref).max())
    # H21 is symmetric: -(rho P + w u^T + u w^T)/r
    np.testing.assert_allclose(h[:, 3:, :3], np.swapaxes(h[:, 3:, :3], -1, -2), atol=1e-14)


def test_information_gain_equals_direct_product_and_corrects_the_paper_block_form() -> None:
    rng = np.random.default_rng(4)
    obs, tgt = random_geometry(rng, 300)
    gain = information_gain(obs, tgt, SIGMA, DT)
    ref = direct_gain(obs, tgt, SIGMA, DT)
    scale = np.abs(ref).max(axis=(1, 2))[:, None, None]
    assert np.all(np.abs(gain - ref) <= 1e-13 * scale)
    np.testing.assert_array_equal(gain, np.swapaxes(gain, -1, -2))

    h = jacobian(obs, tgt)
    h11, h21, h22 = h[:, :3, :3], h[:, 3:, :3], h[:, 3:, 3:]
    t = lambda m: np.swapaxes(m, -1, -2)  # noqa: E731
    s = SIGMA**-2
    corrected = s * np.block(
        [[t(h11) @ h11 + K * t(h21) @ h21, K * t(h21) @ h22], [K * t(h22) @ h21, K * t(h22) @ h22]]
    )
    assert np.all(np.abs(corrected - ref) <= 1e-13 * scale)
    printed = s * np.block(
        [[t(h11) @ h11 + t(h21) @ h21, K * t(h21) @ h11], [K * t(h22) @ h21, K**2 * t(h22) @ h22]]
    )
    # the printed form is wrong: upper-left misses dt^2/2 on H21^T H21, lower-right has dt^4/4
    def block_error(rows: slice, cols: slice) -> float:
        diff = np.abs(printed[:, rows, cols] - ref[:, rows, cols]).max(axis=(1, 2))
        return float(np.max(diff / np.abs(ref[:, rows, cols]).max(axis=(1, 2))))

    assert block_error(slice(3, 6), slice(3, 6)) > 0.99
    assert block_error(slice(0, 3), slice(0, 3)) > 1.0


def test_broadcasting_observers_targets_time_and_noise_per_look() -> None:
    rng = np.random.default_rng(5)
    m, n, length = 3, 4, 5
    obs = rng.normal(size=(m, 1, length, 6))
    tgt = rng.normal(size=(1, n, length, 6))
    sigma = SIGMA * rng.uniform(0.5, 2.0, (m, n, length))
    dt = DT * rng.uniform(0.5, 2.0, (m, 1, 1))
    gain = information_gain(obs, tgt, sigma, dt)
    h = jacobian(obs, tgt)
    y = measure(obs, tgt)
    assert gain.shape == h.shape == (m, n, length, 6, 6) and y.shape == (m, n, length, 6)
    tr = information_trace(obs, tgt, sigma, dt)
    assert tr.shape == (m, n, length)
    for i in range(m):
        for j in range(n):
            for k in range(length):
                ref = direct_gain(obs[i, 0, k], tgt[0, j, k], sigma[i, j, k], dt[i, 0, 0])
                np.testing.assert_allclose(gain[i, j, k], ref, rtol=0, atol=1e-13 * np.abs(ref).max())
                assert tr[i, j, k] == pytest.approx(np.trace(ref), rel=1e-13)


def test_noise_covariance_values_and_shape() -> None:
    r = noise_covariance(SIGMA, DT)
    np.testing.assert_allclose(np.diag(r), [SIGMA**2] * 3 + [2 * SIGMA**2 / DT**2] * 3, rtol=1e-15)
    assert np.count_nonzero(r - np.diag(np.diag(r))) == 0
    assert noise_covariance(np.full((2, 3), SIGMA), np.full((3,), DT)).shape == (2, 3, 6, 6)


def test_weighted_trace_equals_trace_of_projected_information() -> None:
    rng = np.random.default_rng(6)
    obs, tgt = random_geometry(rng, 100)
    phi = rng.normal(size=(100, 6, 6)) * np.exp(rng.uniform(-3, 3, (100, 1, 6)))
    c = phi @ np.swapaxes(phi, -1, -2)
    got = weighted_information_trace(obs, tgt, SIGMA, DT, c)
    ref = np.trace(np.swapaxes(phi, -1, -2) @ direct_gain(obs, tgt, SIGMA, DT) @ phi, axis1=-2, axis2=-1)
    np.testing.assert_allclose(got, ref, rtol=1e-12)


def test_null_space_and_rank() -> None:
    rng = np.random.default_rng(7)
    for radial in (False, True):
        obs, tgt = random_geometry(rng, 200, radial=radial)
        rel = tgt - obs
        h = jacobian(obs, tgt)
        v1 = rel
        v2 = np.concatenate([np.zeros((200, 3)), rel[:, :3]], axis=1)
        hn = np.linalg.norm(h, ord=2, axis=(1, 2))
        for v in (v1, v2):
            res = np.linalg.norm(np.einsum("nab,nb->na", h, v), axis=1)
            assert np.all(res <= 1e-14 * hn * np.linalg.norm(v, axis=1))
        sv = np.linalg.svd(h, compute_uv=False)
        assert np.all(sv[:, 3] > 1e-6 * sv[:, 0]) and np.all(sv[:, 4] < 1e-14 * sv[:, 0])
        assert np.all(np.linalg.matrix_rank(h) == 4)
        ev = np.linalg.eigvalsh(direct_gain(obs, tgt, SIGMA, DT))[:, ::-1]
        assert np.all(np.abs(ev[:, 4:]) < 1e-14 * ev[:, :1])
        assert np.all(ev[:, 3] > 1e-8 * ev[:, 0])


def test_exact_eigenvalues_match_numerical_ones() -> None:
    rng = np.random.default_rng(8)
    obs, tgt = random_geometry(rng, 500)
    exact = information_eigenvalues(obs, tgt, SIGMA, DT)
    num = np.linalg.eigvalsh(direct_gain(obs, tgt, SIGMA, DT))[:, ::-1]
    np.testing.assert_allclose(exact[:, :2], num[:, :2], rtol=1e-13)
    # eigvalsh resolves the minor pair to ~eps * lambda_max absolutely
    np.testing.assert_allclose(exact[:, 2:4], num[:, 2:4], rtol=1e-8)
    assert np.all(exact[:, 4:] == 0.0)
    # also at a large exposure where the two scales mix (k ~ 1)
    obs2, tgt2 = random_geometry(rng, 200)
    ex2 = information_eigenvalues(obs2, tgt2, SIGMA, 1.3)
    num2 = np.linalg.eigvalsh(direct_gain(obs2, tgt2, SIGMA, 1.3))[:, ::-1]
    np.testing.assert_allclose(ex2[:, :4], num2[:, :4], rtol=1e-10)


def test_informative_space_claims_hold_to_the_stated_tolerance() -> None:
    """Two major eigenvalues sigma^-2/r^2 (1 + [0, k(1 + rho^2 + 2 omega^2)]) spanning ~[r_perp; 0];
    two minor ones ~ sigma^-2 k / r^2 and sigma^-2 k (1 + omega^2) / r^2 (k = dt^2/2), not the paper's
    sigma^-2 dt^4 / (4 r^2); eigenspaces within k (1 + |rho| + omega)(1 + omega) of the exact frames."""
    rng = np.random.default_rng(9)
    n = 1000
    obs, tgt = random_geometry(rng, n)
    r, u, rho, w, = los_frame(obs, tgt)
    om = np.linalg.norm(w, axis=1)
    gain = direct_gain(obs, tgt, SIGMA, DT)
    vals, vecs = np.linalg.eigh(gain)
    vals, vecs = vals[:, ::-1], vecs[:, :, ::-1]
    base = SIGMA**-2 / r**2
    major = vals[:, :2] / base[:, None] - 1.0
    assert np.all(major >= -1e-13) and np.all(major <= (K * (1 + rho**2 + 2 * om**2))[:, None] * (1 + 1e-9))
    minor_a = np.min(vals[:, 2:4], axis=1) / (base * K)
    minor_b = np.max(vals[:, 2:4], axis=1) / (base * K * (1 + om**2))
    np.testing.assert_allclose(minor_a, 1.0, rtol=3 * K * (1 + rho**2 + 2 * om**2).max())
    np.testing.assert_allclose(minor_b, 1.0, rtol=3 * K * (1 + rho**2 + 2 * om**2).max())
    paper_minor = SIGMA**-2 * DT**4 / (4 * r**2)
    assert np.all(np.min(vals[:, 2:4], axis=1) / paper_minor > 1e5)  # the printed dt^4/4 is off by 2/dt^2

    e1 = w / om[:, None]
    e2 = np.cross(u, e1)
    z = np.zeros_like(u)
    major_frame = np.stack([np.concatenate([e1, z], 1), np.concatenate([e2, z], 1)], -1)
    minor_frame = np.stack(
        [np.concatenate([z, e2], 1), np.concatenate([-om[:, None] * u, e1], 1) / np.sqrt(1 + om**2)[:, None]], -1
    )
    tol = K * (1 + np.abs(rho) + om) * (1 + om)

    def proj(v: np.ndarray) -> np.ndarray:
        return v @ np.swapaxes(v, -1, -2)

    d_major = np.linalg.norm(proj(vecs[:, :, :2]) - proj(major_frame), ord=2, axis=(1, 2))
    d_minor = np.linalg.norm(proj(vecs[:, :, 2:4]) - proj(minor_frame), ord=2, axis=(1, 2))
    assert np.all(d_major <= tol) and np.all(d_minor <= tol)
    # the paper's example vectors: Rayleigh quotients
    q_e2 = np.einsum("na,nab,nb->n", major_frame[:, :, 1], gain, major_frame[:, :, 1])
    np.testing.assert_allclose(q_e2 / base, 1 + K * rho**2, rtol=1e-12)
    q_v = np.einsum("na,nab,nb->n", minor_frame[:, :, 0], gain, minor_frame[:, :, 0])
    np.testing.assert_allclose(q_v / (base * K), 1.0, rtol=1e-6)


@pytest.mark.parametrize(
    ("obs", "tgt", "sigma", "dt", "match"),
    [
        (np.zeros(6), np.zeros(6), SIGMA, DT, "coincide"),
        (np.zeros(5), np.ones(6), SIGMA, DT, "axis of 6"),
        (np.zeros(6), np.ones(6), -1.0, DT, "sigma_rad"),
        (np.zeros(6), np.ones(6), SIGMA, 0.0, "exposure_tu"),
    ],
)
def test_bad_input_raises_clear_error(obs, tgt, sigma, dt, match) -> None:
    with pytest.raises(ValueError, match=match):
        information_gain(obs, tgt, sigma, dt)
