"""The paper's "Deformed Information" analysis: computations only (no plotting, no files).

(a) the deformation sigma_max(Phi Phi^T), Phi = Phi(t, t_L), backward from the evaluation time t_L;
(b) perturbed samples at t_L propagated backward (nonlinearly) and projected on the two leading
    eigenvectors of the left Cauchy-Green tensor at a few times;
(c) per observer along the decision grid: sigma_max of the projected information with the Theorem 1
    bounds, the measurement-information eigenvalues, the alignments and the deformation.
Nondimensional units throughout (LU, TU, rad).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.kernels.information import theorem1, window_information
from sim.kernels.measurement import information_gain
from sim.kernels.propagate import propagate


@dataclass(frozen=True)
class DeformationSeries:
    """Deformation backward from ``t_ref``.

    Attributes:
        t_ref: evaluation time t_L, TU.
        times: ``(T,)`` TU, ascending, all <= t_ref.
        states: ``(T, 6)`` reference trajectory.
        stms: Phi(t, t_ref) ``(T, 6, 6)``.
        cgt_eigenvalues: eigenvalues of Phi Phi^T, descending ``(T, 6)``.
        cgt_eigenvectors: matching unit eigenvectors as columns ``(T, 6, 6)``.
    """

    t_ref: float
    times: np.ndarray
    states: np.ndarray
    stms: np.ndarray
    cgt_eigenvalues: np.ndarray
    cgt_eigenvectors: np.ndarray

    @property
    def cgt_max(self) -> np.ndarray:
        """sigma_max(Phi Phi^T) ``(T,)``."""
        return self.cgt_eigenvalues[:, 0]


def deformation_series(state_ref: np.ndarray, t_ref: float, times: np.ndarray) -> DeformationSeries:
    """Propagate ``state_ref`` ``(6,)`` (epoch ``t_ref``) backward with its STM to ``times`` ``(T,)`` (<= t_ref)."""
    times = np.sort(np.asarray(times, dtype=float))
    if times.size == 0 or times[-1] > t_ref:
        raise ValueError(f"times must be non-empty and not after t_ref = {t_ref}, got up to {times[-1:]}")
    traj = propagate(np.asarray(state_ref, dtype=float), times, t_ref)
    vals, vecs = np.linalg.eigh(traj.stms @ np.swapaxes(traj.stms, -1, -2))
    return DeformationSeries(float(t_ref), times, traj.states, traj.stms, vals[:, ::-1], vecs[:, :, ::-1])


@dataclass(frozen=True)
class SampleCloud:
    """Perturbed samples propagated backward and projected on the CGT's two leading eigenvectors.

    Attributes:
        times: snapshot times ``(S,)`` TU.
        projections: ``(S, n, 2)`` components of x_sample(t) - x_ref(t) along e1(t), e2(t).
        linear_std: ``(S, 2)`` linear prediction sigma0 sqrt(lambda_1,2(Phi Phi^T)) of their spreads.
        sigma0: isotropic 1-sigma of the perturbation at t_ref (LU and LU/TU alike).
    """

    times: np.ndarray
    projections: np.ndarray
    linear_std: np.ndarray
    sigma0: float


def sample_cloud(
    state_ref: np.ndarray,
    t_ref: float,
    snapshot_times: np.ndarray,
    samples: int,
    sigma0: float,
    rng: np.random.Generator,
) -> SampleCloud:
    """Draw ``samples`` states x_ref(t_ref) + N(0, sigma0^2 I6), propagate each back to ``snapshot_times``."""
    if samples < 2:
        raise ValueError(f"samples must be at least 2, got {samples}")
    if not sigma0 > 0.0:
        raise ValueError(f"sigma0 must be positive, got {sigma0}")
    series = deformation_series(state_ref, t_ref, snapshot_times)
    starts = np.asarray(state_ref, dtype=float) + sigma0 * rng.standard_normal((samples, 6))
    dev = np.empty((series.times.size, samples, 6))
    for idx in range(samples):
        dev[:, idx] = propagate(starts[idx], series.times, t_ref, stm=False).states - series.states
    basis = series.cgt_eigenvectors[:, :, :2]
    proj = np.einsum("snk,ska->sna", dev, basis)
    linear_std = sigma0 * np.sqrt(series.cgt_eigenvalues[:, :2])
    return SampleCloud(series.times, proj, linear_std, float(sigma0))


@dataclass(frozen=True)
class InformationSeries:
    """Theorem 1 quantities of one target seen by M observers along the decision grid (L steps).

    Attributes:
        times: measurement times t_k' ``(L,)`` TU; t_ref: evaluation time t_L.
        sigma_max, lower, upper: ``(M, L)`` sigma_max(I(t_L, t_k')) and its Theorem 1 bounds.
        gain_eigenvalues: ``(M, L, 4)`` nonzero eigenvalues of H^T R^-1 H, descending.
        alignments: ``(M, L, 4)`` alpha_i = <v_i(H^T R^-1 H), v_CGT>.
        cgt_max: ``(L,)`` sigma_max(Phi(t_k', t_L) Phi^T).
    """

    times: np.ndarray
    t_ref: float
    sigma_max: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    gain_eigenvalues: np.ndarray
    alignments: np.ndarray
    cgt_max: np.ndarray


def information_series(
    observer_states0: np.ndarray,
    target_state0: np.ndarray,
    t0: float,
    steps: int,
    exposure_tu: float,
    buffer_tu: float,
    sigma_rad: float,
) -> InformationSeries:
    """Theorem 1 along the window [t0, t_L] for observers ``(M, 6)`` and one target ``(6,)`` at epoch ``t0``."""
    win = window_information(
        observer_states0, np.asarray(target_state0, dtype=float)[None], t0, steps, exposure_tu, buffer_tu, sigma_rad
    )
    gain = information_gain(win.observer_states, win.target_states, sigma_rad, exposure_tu)
    th = theorem1(gain, np.broadcast_to(win.backward_stms, gain.shape))
    return InformationSeries(
        times=win.grid.measurement_times,
        t_ref=win.grid.evaluation_time,
        sigma_max=th.sigma_max,
        lower=th.lower,
        upper=th.upper,
        gain_eigenvalues=th.gain_eigenvalues[..., :4],
        alignments=th.alignments,
        cgt_max=th.cgt_max[0],
    )
