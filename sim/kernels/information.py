"""Measurement information projected to the evaluation time, the left Cauchy-Green tensor, Theorem 1.

Paper: I_ij(t_L, t_k') = Phi_j(t_k', t_L)^T H_ijk^T R^-1 H_ijk Phi_j(t_k', t_L), with the backward STM
taken from forward STMs of one integration, Phi(t_k', t_L) = Phi(t_k', t_ref) Phi(t_L, t_ref)^-1.

The inverse uses the symplectic structure of the CR3BP flow. In the (r, v) coordinates of the
rotating frame the STM is not symplectic for the standard J (the Coriolis term breaks it); with the
canonical momenta p = v + W r, W = [[0, -1, 0], [1, 0, 0], [0, 0, 0]], it preserves the form
K = [[2 W, I], [-I, 0]], i.e. Phi^T K Phi = K, hence Phi^-1 = K^-1 Phi^T K exactly
(K^-1 = [[0, -I], [I, 2 W]]). That costs two signed permutations of Phi^T plus a 3x3 update: cheap
and free of the rounding growth of a general solve. ``method="solve"`` (LU solve) is the check.

Shapes: M observers, N targets, L measurement times; states ``(M, L, 6)`` / ``(N, L, 6)``, target
STMs ``(N, L, 6, 6)``; coefficients ``(M, N, L)``; matrices ``(M, N, L, 6, 6)``. Units: LU, TU, rad.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from sim.kernels.constants import MU
from sim.kernels.grid import DecisionGrid, decision_grid
from sim.kernels.measurement import (
    information_factor,
    information_gain,
    information_trace,
    weight_components,
    weighted_information_trace_of_components,
)
from sim.kernels.propagate import Backend, propagate_many

StmMethod = Literal["symplectic", "solve"]

_W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])
SYMPLECTIC_FORM: np.ndarray = np.block([[2.0 * _W, np.eye(3)], [-np.eye(3), np.zeros((3, 3))]])
"""K ``(6, 6)`` with Phi^T K Phi = K for every CR3BP STM in rotating-frame (r, v) coordinates."""


def symplectic_inverse(stm: np.ndarray) -> np.ndarray:
    """Phi^-1 = K^-1 Phi^T K ``(..., 6, 6)`` for CR3BP STMs ``(..., 6, 6)`` (see module docstring)."""
    phi = np.asarray(stm, dtype=float)
    a, b = phi[..., :3, :3], phi[..., :3, 3:]
    c, d = phi[..., 3:, :3], phi[..., 3:, 3:]
    at, bt = np.swapaxes(a, -1, -2), np.swapaxes(b, -1, -2)
    ct, dt = np.swapaxes(c, -1, -2), np.swapaxes(d, -1, -2)
    # Phi^T K = [[2 A^T W - C^T, A^T], [2 B^T W - D^T, B^T]]; K^-1 = [[0, -I], [I, 2W]].
    top_left = 2.0 * at @ _W - ct
    bottom_left = 2.0 * bt @ _W - dt
    out = np.empty(phi.shape)
    out[..., :3, :3] = -bottom_left
    out[..., :3, 3:] = -bt
    out[..., 3:, :3] = top_left + 2.0 * _W @ bottom_left
    out[..., 3:, 3:] = at + 2.0 * _W @ bt
    return out


def backward_stm(stms: np.ndarray, stm_eval: np.ndarray, method: StmMethod = "symplectic") -> np.ndarray:
    """Phi(t_k', t_L) = Phi(t_k', t_ref) Phi(t_L, t_ref)^-1, ``(N, L, 6, 6)``.

    Args:
        stms: Phi(t_k', t_ref) ``(N, L, 6, 6)`` (any leading shape ``(..., L, 6, 6)``).
        stm_eval: Phi(t_L, t_ref) ``(N, 6, 6)`` (leading shape ``(...)``).
        method: ``"symplectic"`` (K^-1 Phi^T K) or ``"solve"`` (LU solve of Phi(t_L)^T X^T = Phi(t_k')^T).
    """
    stms = np.asarray(stms, dtype=float)
    stm_eval = np.asarray(stm_eval, dtype=float)
    if stms.shape[-2:] != (6, 6) or stm_eval.shape[-2:] != (6, 6) or stms.shape[:-3] != stm_eval.shape[:-2]:
        raise ValueError(
            f"stms must be (..., L, 6, 6) and stm_eval (..., 6, 6) with the same leading shape; "
            f"got {stms.shape} and {stm_eval.shape}"
        )
    if method == "symplectic":
        return stms @ symplectic_inverse(stm_eval)[..., None, :, :]
    if method == "solve":
        lhs = np.swapaxes(stm_eval, -1, -2)[..., None, :, :]
        return np.swapaxes(np.linalg.solve(lhs, np.swapaxes(stms, -1, -2)), -1, -2)
    raise ValueError(f"method must be 'symplectic' or 'solve', got {method!r}")


def left_cauchy_green(stm: np.ndarray) -> np.ndarray:
    """Left Cauchy-Green tensor Phi Phi^T ``(..., 6, 6)``."""
    stm = np.asarray(stm, dtype=float)
    return stm @ np.swapaxes(stm, -1, -2)


def largest_eigenpair(symmetric: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Largest eigenvalue ``(...)`` and its unit eigenvector ``(..., 6)`` of symmetric matrices ``(..., 6, 6)``."""
    vals, vecs = np.linalg.eigh(symmetric)
    return vals[..., -1], vecs[..., :, -1]


def _check_states(name: str, arr: np.ndarray, ndim: int) -> np.ndarray:
    arr = np.asarray(arr, dtype=float)
    if arr.ndim != ndim or arr.shape[-1] != 6:
        want = "(M, L, 6)" if ndim == 3 else "(N, L, 6)"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    return arr


def coefficient_tensor(
    observer_states: np.ndarray,
    target_states: np.ndarray,
    target_stms: np.ndarray | None,
    target_stm_eval: np.ndarray | None,
    sigma_rad: float | np.ndarray,
    exposure_tu: float | np.ndarray,
    *,
    at_measurement: bool = False,
    return_matrices: bool = False,
    stm_method: StmMethod = "symplectic",
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Tasking coefficients c[i, j, k] = tr(I_ij(t_L, t_k')) ``(M, N, L)``.

    Args:
        observer_states: ``(M, L, 6)`` at the measurement times t_k'.
        target_states: ``(N, L, 6)`` at t_k'.
        target_stms: Phi_j(t_k', t_ref) ``(N, L, 6, 6)``; unused (may be None) with ``at_measurement``.
        target_stm_eval: Phi_j(t_L, t_ref) ``(N, 6, 6)``; unused (may be None) with ``at_measurement``.
        sigma_rad, exposure_tu: scalars or arrays broadcasting against ``(M, N, L)``.
        at_measurement: give the myopic coefficients tr(H^T R^-1 H) at t_k' instead.
        return_matrices: also return the information matrices ``(M, N, L, 6, 6)``.

    Returns:
        c ``(M, N, L)``, or (c, matrices) with ``return_matrices``.
    """
    obs = _check_states("observer_states", observer_states, 3)
    tgt = _check_states("target_states", target_states, 3)
    if obs.shape[1] != tgt.shape[1]:
        raise ValueError(f"observer_states and target_states need the same L, got {obs.shape} and {tgt.shape}")
    obs_b, tgt_b = obs[:, None], tgt[None]
    if at_measurement:
        c = information_trace(obs_b, tgt_b, sigma_rad, exposure_tu)
        if not return_matrices:
            return c
        return c, information_gain(obs_b, tgt_b, sigma_rad, exposure_tu)
    if target_stms is None or target_stm_eval is None:
        raise ValueError("target_stms and target_stm_eval are required unless at_measurement=True")
    phi = backward_stm(target_stms, target_stm_eval, stm_method)
    if phi.shape[:2] != tgt.shape[:2]:
        raise ValueError(f"target_stms must have shape (N, L, 6, 6) = {tgt.shape[:2] + (6, 6)}, got {phi.shape}")
    if not return_matrices:
        return _projected_traces(obs, tgt, left_cauchy_green(phi), sigma_rad, exposure_tu)
    gain = information_gain(obs_b, tgt_b, sigma_rad, exposure_tu)
    mats = np.swapaxes(phi, -1, -2)[None] @ gain @ phi[None]
    return np.trace(mats, axis1=-2, axis2=-1), mats


def projected_factors(
    observer_states: np.ndarray,
    target_states: np.ndarray,
    backward_stms: np.ndarray,
    sigma_rad: float | np.ndarray,
    exposure_tu: float | np.ndarray,
) -> np.ndarray:
    """Rank-4 factors ``F = Phi^T G`` ``(M, N, L, 6, 4)`` with ``F F^T = I_ij(t_eval, t_k')``.

    Args:
        observer_states: ``(M, L, 6)``; target_states: ``(N, L, 6)`` at t_k'.
        backward_stms: Phi_j(t_k', t_eval) ``(N, L, 6, 6)``.
        sigma_rad, exposure_tu: scalars or arrays broadcasting against ``(M, N, L)``.

    Memory: 24 floats a look, two thirds of the 6 x 6 matrices (at 20 x 200 x 1000: 768 MB in float64).
    """
    obs = _check_states("observer_states", observer_states, 3)
    tgt = _check_states("target_states", target_states, 3)
    g = information_factor(obs[:, None], tgt[None], sigma_rad, exposure_tu)
    return np.einsum("jlba,mjlbr->mjlar", np.asarray(backward_stms, dtype=float), g, optimize=True)


def _projected_traces(
    obs: np.ndarray,
    tgt: np.ndarray,
    cgt: np.ndarray,
    sigma_rad: float | np.ndarray,
    exposure_tu: float | np.ndarray,
) -> np.ndarray:
    """tr(J C) ``(M, N, L)`` one observer at a time (peak memory O(N L), not O(M N L) temporaries)."""
    shape = (obs.shape[0],) + tgt.shape[:2]
    sigma = np.broadcast_to(np.asarray(sigma_rad, dtype=float), shape)
    dt = np.broadcast_to(np.asarray(exposure_tu, dtype=float), shape)
    components = weight_components(cgt)  # laid out once for every observer
    out = np.empty(shape)
    for i in range(shape[0]):
        out[i] = weighted_information_trace_of_components(obs[i][None], tgt, sigma[i], dt[i], components)
    return out


@dataclass(frozen=True)
class Theorem1:
    """Theorem 1 quantities for I = Phi^T J Phi with J = H^T R^-1 H (all ``(...)`` unless noted).

    Attributes:
        sigma_max: sigma_max(Phi^T J Phi).
        lower: sigma_max(Phi Phi^T) sum_{i<=4} alpha_i^2 lambda_i(J).
        upper: sigma_max(Phi Phi^T) sigma_max(J).
        cgt_max: sigma_max(Phi Phi^T).
        cgt_vector: v_CGT, top eigenvector of Phi Phi^T (top left singular vector of Phi) ``(..., 6)``.
        gain_eigenvalues: lambda_1..lambda_6 of J, descending ``(..., 6)``.
        alignments: alpha_i = <v_i(J), v_CGT>, i = 1..4 ``(..., 4)`` (sign is arbitrary).
    """

    sigma_max: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    cgt_max: np.ndarray
    cgt_vector: np.ndarray
    gain_eigenvalues: np.ndarray
    alignments: np.ndarray


def theorem1(gain: np.ndarray, stm: np.ndarray) -> Theorem1:
    """Theorem 1 for measurement information J = ``gain`` ``(..., 6, 6)`` and Phi = Phi(t_k', t_L) ``(..., 6, 6)``.

    Both J and Phi Phi^T act on deviations at t_k', so v_i(J) and v_CGT live in the same basis; the
    lower bound is ||S Phi x||^2 at x = the top right singular vector of Phi (S^T S = J), which the
    proof rewrites as sigma_max(Phi)^2 ||S v_CGT||^2 = sigma_max(Phi Phi^T) sum_i alpha_i^2 lambda_i(J).
    """
    gain = np.asarray(gain, dtype=float)
    stm = np.asarray(stm, dtype=float)
    projected = np.swapaxes(stm, -1, -2) @ gain @ stm
    sigma_max = np.linalg.eigvalsh(projected)[..., -1]
    cgt_max, cgt_vec = largest_eigenpair(left_cauchy_green(stm))
    vals, vecs = np.linalg.eigh(gain)
    vals, vecs = vals[..., ::-1], vecs[..., :, ::-1]
    alpha = np.einsum("...ai,...a->...i", vecs[..., :, :4], cgt_vec)
    lower = cgt_max * np.sum(alpha * alpha * vals[..., :4], axis=-1)
    upper = cgt_max * vals[..., 0]
    return Theorem1(sigma_max, lower, upper, cgt_max, cgt_vec, vals, alpha)


@dataclass(frozen=True)
class WindowInformation:
    """Information coefficients of one planning window.

    Attributes:
        grid: the :class:`DecisionGrid`.
        observer_states: ``(M, L, 6)`` at t_k'.
        target_states: ``(N, L, 6)`` at t_k'.
        backward_stms: Phi_j(t_k', t_eval) ``(N, L, 6, 6)``.
        c_projected: tr(I_ij(t_eval, t_k')) ``(M, N, L)`` (predictive coefficients).
        c_measurement: tr(H^T R^-1 H) at t_k' ``(M, N, L)`` (myopic coefficients).
        matrices: I_ij(t_eval, t_k') ``(M, N, L, 6, 6)``, or None unless requested.
    """

    grid: DecisionGrid
    observer_states: np.ndarray
    target_states: np.ndarray
    backward_stms: np.ndarray
    c_projected: np.ndarray
    c_measurement: np.ndarray
    matrices: np.ndarray | None


def window_information(
    observer_initial_states: np.ndarray,
    target_initial_states: np.ndarray,
    t0: float,
    steps: int,
    exposure_tu: float,
    buffer_tu: float,
    sigma_rad: float | np.ndarray,
    evaluation_time: float | None = None,
    *,
    return_matrices: bool = False,
    backend: Backend = "heyoka",
    mu: float = MU,
) -> WindowInformation:
    """Propagate every trajectory once on {t_k'} U {t_eval} and build both coefficient tensors.

    Args:
        observer_initial_states: ``(M, 6)`` at epoch ``t0`` (TU).
        target_initial_states: ``(N, 6)`` at ``t0`` (e.g. the filters' estimates).
        steps, exposure_tu, buffer_tu, evaluation_time: see :func:`decision_grid`.
        sigma_rad: scalar or array broadcasting against ``(M, N, L)``.
    """
    grid = decision_grid(t0, steps, exposure_tu, buffer_tu, evaluation_time)
    obs0 = np.atleast_2d(np.asarray(observer_initial_states, dtype=float))
    tgt0 = np.atleast_2d(np.asarray(target_initial_states, dtype=float))
    for name, arr in (("observer_initial_states", obs0), ("target_initial_states", tgt0)):
        if arr.ndim != 2 or arr.shape[1] != 6:
            raise ValueError(f"{name} must have shape (count, 6), got {arr.shape}")
    t_meas = grid.measurement_times
    obs_states, _ = propagate_many(obs0, t_meas, grid.t0, stm=False, backend=backend, mu=mu)
    # one integration per target on {t_k'} U {t_eval} (t_eval may coincide with a t_k')
    times, where = np.unique(np.append(t_meas, grid.evaluation_time), return_inverse=True)
    tgt_all, stm_all = propagate_many(tgt0, times, grid.t0, stm=True, backend=backend, mu=mu)
    tgt_states, stms, stm_eval = tgt_all[:, where[:-1]], stm_all[:, where[:-1]], stm_all[:, where[-1]]
    c_meas = coefficient_tensor(obs_states, tgt_states, None, None, sigma_rad, grid.exposure_tu, at_measurement=True)
    if return_matrices:
        c_proj, mats = coefficient_tensor(obs_states, tgt_states, stms, stm_eval, sigma_rad, grid.exposure_tu,
                                          return_matrices=True)
    else:
        c_proj, mats = coefficient_tensor(obs_states, tgt_states, stms, stm_eval, sigma_rad, grid.exposure_tu), None
    phi = backward_stm(stms, stm_eval)
    return WindowInformation(grid, obs_states, tgt_states, phi, c_proj, c_meas, mats)
