"""Optical angles-only measurement: direction cosine and its rate, Jacobian, noise, information gain.

Paper section "Measurement Model and Uncertainty Deformation". With r = r_j - r_i, v = v_j - v_i
(target minus observer), the measurement is ``y = r / |r|`` and ``ydot = v/|r| - (r.v) r/|r|^3``.
Everything is nondimensional (LU, TU, radians) and broadcasts over leading axes: observers
``(M, 1, L, 6)`` against targets ``(1, N, L, 6)`` give ``(M, N, L, 6)`` measurements and
``(M, N, L, 6, 6)`` Jacobians / information matrices.

Closed forms used (u = r/|r|, P = I - u u^T, rho = u.v/|r| the range-rate ratio and
w = (v - (u.v) u)/|r| the line-of-sight angular-rate vector, |w| = omega):

    H11 = H22 = P/|r|,    H21 = -(rho P + w u^T + u w^T)/|r|   (symmetric)

H21 agrees with the paper's printed block (checked against finite differences in the tests).
With R^-1 = sigma^-2 diag(I, (dt^2/2) I), s1 = sigma^-2 and s2 = sigma^-2 dt^2/2,

    H^T R^-1 H = [[s1 H11^T H11 + s2 H21^T H21, s2 H21^T H22],
                  [s2 H22^T H21,                s2 H22^T H22]]
               = |r|^-2 [[s1 P + s2 (rho^2 P + rho (w u^T + u w^T) + w w^T + omega^2 u u^T), -s2 (rho P + u w^T)],
                         [-s2 (rho P + w u^T),                                              s2 P]].

The paper's printed block form (eq. obs-info-gain) is wrong in its dt powers: it drops the factor
dt^2/2 on H21^T H21 in the upper-left block and has dt^4/4 instead of dt^2/2 in the lower-right one
(its H21^T H11 upper-right block equals H21^T H22 because H11 = H22). Its eigenvalue claim for the
velocity directions (sigma^-2 dt^4 / (4 r^2)) inherits the error; see :func:`information_eigenvalues`.
"""

from __future__ import annotations

import numpy as np

ArrayLike = np.ndarray | float


def _geometry(
    observer_state: np.ndarray, target_state: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Line-of-sight quantities: u ``(..., 3)``, 1/r ``(...)``, rho ``(...)``, w ``(..., 3)``, P ``(..., 3, 3)``."""
    obs = np.asarray(observer_state, dtype=float)
    tgt = np.asarray(target_state, dtype=float)
    if obs.shape[-1] != 6 or tgt.shape[-1] != 6:
        raise ValueError(
            f"observer_state and target_state must end in an axis of 6 (position, velocity); "
            f"got {obs.shape} and {tgt.shape}"
        )
    rel = tgt - obs
    r_vec, v_vec = rel[..., :3], rel[..., 3:]
    rng = np.linalg.norm(r_vec, axis=-1)
    if np.any(rng <= 0.0):
        raise ValueError("observer and target positions coincide: the line of sight is undefined")
    inv_r = 1.0 / rng
    u = r_vec * inv_r[..., None]
    v_r = np.sum(u * v_vec, axis=-1)
    rho = v_r * inv_r
    w = (v_vec - v_r[..., None] * u) * inv_r[..., None]
    proj = np.eye(3) - u[..., :, None] * u[..., None, :]
    return u, inv_r, rho, w, proj


def measure(observer_state: np.ndarray, target_state: np.ndarray) -> np.ndarray:
    """Direction cosine and its rate ``[y, ydot]`` ``(..., 6)`` (rate in 1/TU) of the target seen by the observer."""
    u, _, _, w, _ = _geometry(observer_state, target_state)
    return np.concatenate([u, w], axis=-1)


def jacobian(observer_state: np.ndarray, target_state: np.ndarray) -> np.ndarray:
    """Analytic Jacobian H = d[y, ydot]/d(target state), ``(..., 6, 6)``; observer state known."""
    u, inv_r, rho, w, proj = _geometry(observer_state, target_state)
    h11 = proj * inv_r[..., None, None]
    wu = w[..., :, None] * u[..., None, :]
    h21 = -(rho[..., None, None] * proj + wu + np.swapaxes(wu, -1, -2)) * inv_r[..., None, None]
    shape = np.broadcast_shapes(u.shape[:-1]) + (6, 6)
    h = np.zeros(shape)
    h[..., :3, :3] = h11
    h[..., 3:, :3] = h21
    h[..., 3:, 3:] = h11
    return h


def _weights(sigma_rad: ArrayLike, exposure_tu: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal of R^-1: s1 = sigma^-2 (direction cosine), s2 = sigma^-2 dt^2 / 2 (rate)."""
    sigma = np.asarray(sigma_rad, dtype=float)
    dt = np.asarray(exposure_tu, dtype=float)
    if np.any(~np.isfinite(sigma)) or np.any(sigma <= 0.0):
        raise ValueError(f"sigma_rad must be positive and finite (radians), got {sigma_rad}")
    if np.any(~np.isfinite(dt)) or np.any(dt <= 0.0):
        raise ValueError(f"exposure_tu must be positive and finite (TU), got {exposure_tu}")
    s1 = 1.0 / (sigma * sigma)
    return s1, s1 * (0.5 * dt * dt)


def noise_covariance(sigma_rad: ArrayLike, exposure_tu: ArrayLike) -> np.ndarray:
    """R = sigma^2 diag(I3, (2/dt^2) I3), ``(..., 6, 6)`` over the broadcast shape of the two inputs."""
    s1, s2 = _weights(sigma_rad, exposure_tu)
    s1, s2 = np.broadcast_arrays(s1, s2)
    diag = np.concatenate([np.repeat((1.0 / s1)[..., None], 3, -1), np.repeat((1.0 / s2)[..., None], 3, -1)], -1)
    return diag[..., :, None] * np.eye(6)


def information_gain(
    observer_state: np.ndarray, target_state: np.ndarray, sigma_rad: ArrayLike, exposure_tu: ArrayLike
) -> np.ndarray:
    """Measurement information H^T R^-1 H ``(..., 6, 6)`` by the closed form of the module docstring.

    ``sigma_rad`` and ``exposure_tu`` are scalars or arrays broadcasting against the leading axes.
    """
    u, inv_r, rho, w, proj = _geometry(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    q = inv_r * inv_r
    a1 = (s1 * q)[..., None, None]
    a2 = (s2 * q)[..., None, None]
    rho_ = rho[..., None, None]
    wu = w[..., :, None] * u[..., None, :]
    uu = u[..., :, None] * u[..., None, :]
    ww = w[..., :, None] * w[..., None, :]
    omega2 = np.sum(w * w, axis=-1)[..., None, None]
    rho_p = rho_ * proj
    j11 = a1 * proj + a2 * (rho_ * rho_p + rho_ * (wu + np.swapaxes(wu, -1, -2)) + ww + omega2 * uu)
    j21 = -a2 * (rho_p + wu)
    shape = np.broadcast_shapes(j11.shape[:-2], j21.shape[:-2], a2.shape[:-2]) + (6, 6)
    out = np.empty(shape)
    out[..., :3, :3] = j11
    out[..., 3:, :3] = j21
    out[..., :3, 3:] = np.swapaxes(j21, -1, -2)
    out[..., 3:, 3:] = a2 * proj
    return out


def information_trace(
    observer_state: np.ndarray, target_state: np.ndarray, sigma_rad: ArrayLike, exposure_tu: ArrayLike
) -> np.ndarray:
    """tr(H^T R^-1 H) ``(...)`` = (2 s1 + s2 (2 + 2 rho^2 + 2 omega^2)) / r^2, without forming matrices."""
    _, inv_r, rho, w, _ = _geometry(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    return 2.0 * (s1 + s2 * (1.0 + rho * rho + np.sum(w * w, axis=-1))) * inv_r * inv_r


def weighted_information_trace(
    observer_state: np.ndarray,
    target_state: np.ndarray,
    sigma_rad: ArrayLike,
    exposure_tu: ArrayLike,
    weight: np.ndarray,
) -> np.ndarray:
    """tr(H^T R^-1 H C) ``(...)`` for symmetric C ``(..., 6, 6)`` without forming H^T R^-1 H.

    With C = Phi Phi^T this is tr(Phi^T H^T R^-1 H Phi), the projected-information coefficient. It
    expands the closed form into quadratic forms of the 3x3 blocks of C with u and w (only
    ``(..., 3)`` intermediates besides C).
    """
    u, inv_r, rho, w, _ = _geometry(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    c = np.asarray(weight, dtype=float)
    c11, c21, c22 = c[..., :3, :3], c[..., 3:, :3], c[..., 3:, 3:]
    c11u = np.einsum("...ab,...b->...a", c11, u)
    c21u = np.einsum("...ab,...b->...a", c21, u)
    c22u = np.einsum("...ab,...b->...a", c22, u)
    u_c11_u = np.sum(u * c11u, axis=-1)
    tr_p_c11 = np.trace(c11, axis1=-2, axis2=-1) - u_c11_u
    tr_p_c21 = np.trace(c21, axis1=-2, axis2=-1) - np.sum(u * c21u, axis=-1)
    tr_p_c22 = np.trace(c22, axis1=-2, axis2=-1) - np.sum(u * c22u, axis=-1)
    w_c11_w = np.einsum("...a,...ab,...b->...", w, c11, w)
    omega2 = np.sum(w * w, axis=-1)
    term11 = s1 * tr_p_c11 + s2 * (
        rho * rho * tr_p_c11 + 2.0 * rho * np.sum(w * c11u, axis=-1) + w_c11_w + omega2 * u_c11_u
    )
    term21 = -s2 * (rho * tr_p_c21 + np.sum(w * c21u, axis=-1))
    return (term11 + 2.0 * term21 + s2 * tr_p_c22) * inv_r * inv_r


def information_eigenvalues(
    observer_state: np.ndarray, target_state: np.ndarray, sigma_rad: ArrayLike, exposure_tu: ArrayLike
) -> np.ndarray:
    """Exact eigenvalues of H^T R^-1 H, descending, ``(..., 6)`` (the last two are zero).

    In the line-of-sight frame (u, e1 = w/omega, e2 = u x e1) with k = dt^2/2, the matrix splits
    into two 2x2 blocks in units of sigma^-2 / r^2:
      (position e2, velocity e2): trace 1 + k (1 + rho^2),            determinant k;
      (position e1, velocity e1 after removing the null direction):
                                   trace 1 + k (1 + rho^2 + 2 omega^2), determinant k (1 + omega^2)(1 + k omega^2).
    Each block has one major eigenvalue in [1, trace] (position-like, close to sigma^-2/r^2) and one
    minor eigenvalue det/major (velocity-like, close to sigma^-2 k / r^2 and sigma^-2 k (1+omega^2) / r^2).
    """
    _, inv_r, rho, w, _ = _geometry(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    k = s2 / s1
    omega2 = np.sum(w * w, axis=-1)
    scale = s1 * inv_r * inv_r
    blocks = []
    for trace, det in (
        (1.0 + k * (1.0 + rho * rho), k),
        (1.0 + k * (1.0 + rho * rho + 2.0 * omega2), k * (1.0 + omega2) * (1.0 + k * omega2)),
    ):
        major = 0.5 * (trace + np.sqrt(np.maximum(trace * trace - 4.0 * det, 0.0)))
        blocks.append((major, det / major))
    (maj_a, min_a), (maj_b, min_b) = blocks
    vals = np.stack(np.broadcast_arrays(maj_a, maj_b, min_a, min_b), axis=-1)
    vals = -np.sort(-vals, axis=-1)
    zeros = np.zeros(vals.shape[:-1] + (2,))
    return np.concatenate([vals, zeros], axis=-1) * np.asarray(scale)[..., None]
