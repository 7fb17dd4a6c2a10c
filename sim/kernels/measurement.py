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

from dataclasses import dataclass

import numpy as np

ArrayLike = np.ndarray | float


@dataclass(frozen=True)
class _LineOfSight:
    """Line-of-sight quantities as component lists (structure of arrays over the broadcast shape ``(...)``).

    u[a], w[a]: components of u and w; inv_r = 1/|r|; rho = u.v/|r|; omega2 = |w|^2.
    """

    u: tuple[np.ndarray, np.ndarray, np.ndarray]
    w: tuple[np.ndarray, np.ndarray, np.ndarray]
    inv_r: np.ndarray
    rho: np.ndarray
    omega2: np.ndarray

    def proj(self, a: int, b: int) -> np.ndarray:
        """Entry (a, b) of P = I - u u^T."""
        return (1.0 if a == b else 0.0) - self.u[a] * self.u[b]


def _line_of_sight(observer_state: np.ndarray, target_state: np.ndarray) -> _LineOfSight:
    obs = np.asarray(observer_state, dtype=float)
    tgt = np.asarray(target_state, dtype=float)
    if obs.shape[-1] != 6 or tgt.shape[-1] != 6:
        raise ValueError(
            f"observer_state and target_state must end in an axis of 6 (position, velocity); "
            f"got {obs.shape} and {tgt.shape}"
        )
    rel = [tgt[..., a] - obs[..., a] for a in range(6)]  # contiguous components over the broadcast shape
    r2 = rel[0] * rel[0] + rel[1] * rel[1] + rel[2] * rel[2]
    if np.any(r2 <= 0.0):
        raise ValueError("observer and target positions coincide: the line of sight is undefined")
    inv_r = 1.0 / np.sqrt(r2)
    u = (rel[0] * inv_r, rel[1] * inv_r, rel[2] * inv_r)
    v_r = u[0] * rel[3] + u[1] * rel[4] + u[2] * rel[5]
    w = tuple((rel[3 + a] - v_r * u[a]) * inv_r for a in range(3))
    omega2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
    return _LineOfSight(u, w, inv_r, v_r * inv_r, omega2)


def measure(observer_state: np.ndarray, target_state: np.ndarray) -> np.ndarray:
    """Direction cosine and its rate ``[y, ydot]`` ``(..., 6)`` (rate in 1/TU) of the target seen by the observer."""
    los = _line_of_sight(observer_state, target_state)
    return np.stack(los.u + los.w, axis=-1)


def jacobian(observer_state: np.ndarray, target_state: np.ndarray) -> np.ndarray:
    """Analytic Jacobian H = d[y, ydot]/d(target state), ``(..., 6, 6)``; observer state known."""
    return _jacobian(_line_of_sight(observer_state, target_state))


def _rows_line_of_sight(observer_states: np.ndarray, target_states: np.ndarray) -> tuple[np.ndarray, ...]:
    """u, w ``(B, 3)`` and inv_r, rho ``(B,)`` of B looks ``(B, 6)``, in the operations of :func:`_line_of_sight`
    (so the same numbers) but on whole rows: a few numpy calls however small B is."""
    obs = np.asarray(observer_states, dtype=float)
    tgt = np.asarray(target_states, dtype=float)
    if obs.ndim != 2 or obs.shape != tgt.shape or obs.shape[1] != 6:
        raise ValueError(f"observer and target states must both be (B, 6); got {obs.shape} and {tgt.shape}")
    rel = tgt - obs
    r2 = rel[:, 0] * rel[:, 0] + rel[:, 1] * rel[:, 1] + rel[:, 2] * rel[:, 2]
    if np.any(r2 <= 0.0):
        raise ValueError("observer and target positions coincide: the line of sight is undefined")
    inv_r = 1.0 / np.sqrt(r2)
    u = rel[:, :3] * inv_r[:, None]
    v_r = u[:, 0] * rel[:, 3] + u[:, 1] * rel[:, 4] + u[:, 2] * rel[:, 5]
    w = (rel[:, 3:] - v_r[:, None] * u) * inv_r[:, None]
    return u, w, inv_r, v_r * inv_r


def measure_rows(observer_states: np.ndarray, target_states: np.ndarray) -> np.ndarray:
    """:func:`measure` of B looks ``(B, 6)`` -> ``(B, 6)``, the same numbers in fewer numpy calls."""
    u, w, _, _ = _rows_line_of_sight(observer_states, target_states)
    return np.concatenate([u, w], axis=1)


def measure_and_jacobian(observer_states: np.ndarray, target_states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`measure` ``(B, 6)`` and :func:`jacobian` ``(B, 6, 6)`` of B looks ``(B, 6)`` from one line-of-sight
    evaluation on whole rows (the same numbers as the two kernels)."""
    u, w, inv_r, rho = _rows_line_of_sight(observer_states, target_states)
    proj = np.eye(3) - u[:, :, None] * u[:, None, :]
    diag = proj * inv_r[:, None, None]
    cross = -(rho[:, None, None] * proj + w[:, :, None] * u[:, None, :] + u[:, :, None] * w[:, None, :]) * inv_r[:, None, None]
    h = np.zeros((u.shape[0], 6, 6))
    h[:, :3, :3] = h[:, 3:, 3:] = diag
    h[:, 3:, :3] = cross
    return np.concatenate([u, w], axis=1), h


def _jacobian(los: _LineOfSight) -> np.ndarray:
    h = np.zeros(los.inv_r.shape + (6, 6))
    for a in range(3):
        for b in range(3):
            p_ab = los.proj(a, b)
            h[..., a, b] = h[..., 3 + a, 3 + b] = p_ab * los.inv_r
            h[..., 3 + a, b] = -(los.rho * p_ab + los.w[a] * los.u[b] + los.u[a] * los.w[b]) * los.inv_r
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
    los = _line_of_sight(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    q = los.inv_r * los.inv_r
    a1, a2 = s1 * q, s2 * q
    a2_rho = a2 * los.rho
    a2_rho2 = a2_rho * los.rho
    a2_om2 = a2 * los.omega2
    out = np.empty(np.broadcast_shapes(q.shape, a2.shape) + (6, 6))
    u, w = los.u, los.w
    for a in range(3):
        for b in range(a, 3):
            p_ab = los.proj(a, b)
            j11 = (a1 + a2_rho2) * p_ab + a2_rho * (w[a] * u[b] + u[a] * w[b]) + a2 * w[a] * w[b] + a2_om2 * u[a] * u[b]
            j22 = a2 * p_ab
            out[..., a, b] = out[..., b, a] = j11
            out[..., 3 + a, 3 + b] = out[..., 3 + b, 3 + a] = j22
        for b in range(3):
            out[..., 3 + a, b] = out[..., b, 3 + a] = -(a2_rho * los.proj(a, b) + a2 * w[a] * u[b])
    return out


def information_factor(
    observer_state: np.ndarray, target_state: np.ndarray, sigma_rad: ArrayLike, exposure_tu: ArrayLike
) -> np.ndarray:
    """Rank-4 factor ``G (..., 6, 4)`` with ``G G^T = H^T R^-1 H`` (angles-only information has rank 4).

    With E = (e1, e2) an orthonormal basis of the plane normal to u and omega = E^T w (the line-of-sight
    rate lies in that plane): ``s1 H11^T H11 + s2 (u^T H2)^T (u^T H2) = r^-2 E (s1 I + s2 omega omega^T) E^T``
    on position (``u^T H2 = [-w^T / r, 0]``), and ``s2 (E^T H2)^T (E^T H2)`` with
    ``E^T H2 = [-(rho E^T + omega u^T) / r, E^T / r]``. Columns: ``[E C / r; 0]`` with C the Cholesky
    factor of ``s1 I + s2 omega omega^T``, then ``sqrt(s2) [-(rho e_a + u omega_a) / r; e_a / r]``.
    """
    los = _line_of_sight(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    u = np.stack(los.u, axis=-1)
    w = np.stack(los.w, axis=-1)
    shape = np.broadcast_shapes(u.shape[:-1], np.shape(s1))
    u, w = np.broadcast_to(u, shape + (3,)), np.broadcast_to(w, shape + (3,))
    s1, s2 = np.broadcast_to(s1, shape), np.broadcast_to(s2, shape)
    inv_r, rho = np.broadcast_to(los.inv_r, shape), np.broadcast_to(los.rho, shape)
    # e1 from the coordinate axis least aligned with u
    axis = np.zeros(shape + (3,))
    least = np.argmin(np.abs(u), axis=-1)
    np.put_along_axis(axis, least[..., None], 1.0, axis=-1)
    e1 = axis - np.sum(axis * u, axis=-1, keepdims=True) * u
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(u, e1)
    om1, om2 = np.sum(e1 * w, axis=-1), np.sum(e2 * w, axis=-1)
    c11 = np.sqrt(s1 + s2 * om1 * om1)
    c21 = s2 * om1 * om2 / c11
    c22 = np.sqrt(np.maximum(s1 + s2 * om2 * om2 - c21 * c21, 0.0))
    g = np.zeros(shape + (6, 4))
    r_ = inv_r[..., None]
    g[..., :3, 0] = (e1 * c11[..., None] + e2 * c21[..., None]) * r_
    g[..., :3, 1] = e2 * (c22[..., None] * r_)
    root = np.sqrt(s2)[..., None] * r_
    for col, (e, om) in enumerate(((e1, om1), (e2, om2)), start=2):
        g[..., :3, col] = -(rho[..., None] * e + u * om[..., None]) * root
        g[..., 3:, col] = e * root
    return g


def information_trace(
    observer_state: np.ndarray, target_state: np.ndarray, sigma_rad: ArrayLike, exposure_tu: ArrayLike
) -> np.ndarray:
    """tr(H^T R^-1 H) ``(...)`` = (2 s1 + s2 (2 + 2 rho^2 + 2 omega^2)) / r^2, without forming matrices."""
    los = _line_of_sight(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    return 2.0 * (s1 + s2 * (1.0 + los.rho * los.rho + los.omega2)) * los.inv_r * los.inv_r


def weighted_information_trace(
    observer_state: np.ndarray,
    target_state: np.ndarray,
    sigma_rad: ArrayLike,
    exposure_tu: ArrayLike,
    weight: np.ndarray,
) -> np.ndarray:
    """tr(H^T R^-1 H C) ``(...)`` for symmetric C ``(..., 6, 6)`` without forming H^T R^-1 H.

    With C = Phi Phi^T this is tr(Phi^T H^T R^-1 H Phi), the projected-information coefficient. The
    closed form expands into quadratic forms of the 3x3 blocks of C with u and w:
    r^2 tr(J C) = (s1 + s2 rho^2) tr(P C11) + s2 (2 rho w.C11 u + w.C11 w + omega^2 u.C11 u)
                  - 2 s2 (rho tr(P C21) + w.C21 u) + s2 tr(P C22),   tr(P A) = tr A - u.A u,
    evaluated component-wise (only ``(...)`` intermediates; C may broadcast, e.g. ``(N, L, 6, 6)``
    against geometry ``(M, N, L)``).
    """
    return weighted_information_trace_of_components(observer_state, target_state, sigma_rad, exposure_tu,
                                                    weight_components(weight))


def weight_components(weight: np.ndarray) -> np.ndarray:
    """C ``(..., 6, 6)`` laid out component-major ``(6, 6, ...)`` (contiguous), as
    :func:`weighted_information_trace_of_components` reads it (lay out once, evaluate for many observers)."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(weight, dtype=float), (-2, -1), (0, 1)))


def weighted_information_trace_of_components(
    observer_state: np.ndarray,
    target_state: np.ndarray,
    sigma_rad: ArrayLike,
    exposure_tu: ArrayLike,
    c: np.ndarray,
) -> np.ndarray:
    """:func:`weighted_information_trace` with C given as :func:`weight_components` ``(6, 6, ...)``."""
    los = _line_of_sight(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    u, w = los.u, los.w
    c11u = [c[a, 0] * u[0] + c[a, 1] * u[1] + c[a, 2] * u[2] for a in range(3)]
    c21u = [c[3 + a, 0] * u[0] + c[3 + a, 1] * u[1] + c[3 + a, 2] * u[2] for a in range(3)]
    u_c11_u = u[0] * c11u[0] + u[1] * c11u[1] + u[2] * c11u[2]
    w_c11_u = w[0] * c11u[0] + w[1] * c11u[1] + w[2] * c11u[2]
    u_c21_u = u[0] * c21u[0] + u[1] * c21u[1] + u[2] * c21u[2]
    w_c21_u = w[0] * c21u[0] + w[1] * c21u[1] + w[2] * c21u[2]
    w_c11_w = (
        c[0, 0] * w[0] * w[0] + c[1, 1] * w[1] * w[1] + c[2, 2] * w[2] * w[2]
        + 2.0 * (c[0, 1] * w[0] * w[1] + c[0, 2] * w[0] * w[2] + c[1, 2] * w[1] * w[2])
    )
    u_c22_u = (
        c[3, 3] * u[0] * u[0] + c[4, 4] * u[1] * u[1] + c[5, 5] * u[2] * u[2]
        + 2.0 * (c[3, 4] * u[0] * u[1] + c[3, 5] * u[0] * u[2] + c[4, 5] * u[1] * u[2])
    )
    tr_p_c11 = c[0, 0] + c[1, 1] + c[2, 2] - u_c11_u
    tr_p_c21 = c[3, 0] + c[4, 1] + c[5, 2] - u_c21_u
    tr_p_c22 = c[3, 3] + c[4, 4] + c[5, 5] - u_c22_u
    rho = los.rho
    total = (s1 + s2 * rho * rho) * tr_p_c11 + s2 * (
        2.0 * rho * (w_c11_u - tr_p_c21) + w_c11_w + los.omega2 * u_c11_u - 2.0 * w_c21_u + tr_p_c22
    )
    return total * los.inv_r * los.inv_r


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
    los = _line_of_sight(observer_state, target_state)
    s1, s2 = _weights(sigma_rad, exposure_tu)
    k = s2 / s1
    rho, omega2 = los.rho, los.omega2
    scale = s1 * los.inv_r * los.inv_r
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
