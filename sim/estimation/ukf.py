"""Unscented Kalman filter: the adapter around filterpy's ``UnscentedKalmanFilter``.

The transition is the CR3BP flow itself: each of the 2n + 1 = 13 sigma points (Van der Merwe's
scaled points, alpha = 1, beta = 2, kappa = 0: spread sqrt(6) sigma, centre weights 0 / 2) is
integrated from the estimate's epoch to the prediction time, so the predicted mean and covariance
carry the flow's second-order terms that the EKF's P^- = Phi P Phi^T drops (these matter at an
NRHO's perilune). P^- = sum_i W_i (X_i - x^-)(X_i - x^-)^T + Q.

filterpy's update reuses the sigma points of the last predict; here they are redrawn from the
current (x, P) before every update, so P^- includes Q and several looks at one time are folded in
one after the other correctly. The update is filterpy's (P^+ = P^- - K S K^T). The ``propagated``
argument of :meth:`UkfEstimator.predict` (a mean and STM already integrated) is not needed: the
sigma points are integrated instead.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from sim.estimation.base import FilterpyAdapter, Propagated, positive_definite
from sim.kernels.measurement import measure, noise_covariance
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import propagate_state

Flow = Callable[[np.ndarray, float, float], np.ndarray]
"""A transition ``(state (6,), t_from, t_to) -> state (6,)``."""

Measurement = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""A measurement function ``(observer_state (6,), target_state (6,)) -> z (6,)``."""

SIGMA_ALPHA: float = 1.0
SIGMA_BETA: float = 2.0
SIGMA_KAPPA: float = 0.0


def cr3bp_flow(state: np.ndarray, t_from: float, t_to: float) -> np.ndarray:
    """The CR3BP flow of one state ``(6,)``."""
    out, _ = propagate_state(state, t_to, t_from, stm=False)
    return out


def _sigma_points() -> MerweScaledSigmaPoints:
    return MerweScaledSigmaPoints(6, alpha=SIGMA_ALPHA, beta=SIGMA_BETA, kappa=SIGMA_KAPPA,
                                  sqrt_method=lambda p: np.linalg.cholesky(positive_definite(p)).T)


class UkfEstimator(FilterpyAdapter):
    """UKF on one target (nondimensional units).

    Args:
        mean: ``(6,)`` initial mean at ``time`` (TU).
        covariance: ``(6, 6)`` initial covariance.
        process_noise: optional white acceleration noise added in each prediction.
        flow, measurement: the transition and measurement model (the CR3BP and :func:`sim.measurement.measure`
            by default; other models only in tests).
    """

    def __init__(
        self,
        mean: np.ndarray,
        covariance: np.ndarray,
        time: float,
        process_noise: ProcessNoise | None = None,
        *,
        flow: Flow = cr3bp_flow,
        measurement: Measurement = measure,
    ) -> None:
        kf = UnscentedKalmanFilter(dim_x=6, dim_z=6, dt=0.0, hx=None, fx=None, points=_sigma_points())
        super().__init__(kf, time, process_noise)
        self._kf.x = np.asarray(mean, dtype=float).reshape(6).copy()
        self._kf.P = positive_definite(np.asarray(covariance, dtype=float).reshape(6, 6))
        self._flow = flow
        self._measurement = measurement

    def predict(self, t: float, propagated: Propagated | None = None) -> None:
        """Integrate the sigma points to ``t``; P^- = their weighted scatter + Q(t - time)."""
        if not self._begin_prediction(t):
            return
        t_from, t_to = self._time, float(t)
        self._kf.predict(fx=lambda x, _dt: self._flow(x, t_from, t_to))
        self._end_prediction(t_to)

    def update(self, z: np.ndarray, observer_state: np.ndarray, sigma_rad: float, exposure_tu: float) -> None:
        """Unscented update with one measurement ``z`` ``(6,)`` (sigma points redrawn from the current x, P)."""
        obs = np.asarray(observer_state, dtype=float).reshape(6)
        r = noise_covariance(sigma_rad, exposure_tu)
        kf = self._kf
        kf.sigmas_f = kf.points_fn.sigma_points(kf.x, kf.P)
        kf.update(np.asarray(z, dtype=float).reshape(6), R=r, hx=lambda x: self._measurement(obs, x))
        kf.P = positive_definite(kf.P)
