"""Extended Kalman filter: the adapter around filterpy's ``ExtendedKalmanFilter`` (the only filterpy import).

filterpy's prediction is linear (x = F x); here the mean is propagated with the CR3BP flow and F is
set to its STM Phi(t, t_prev) before predicting, so P^- = Phi P Phi^T + Q. The update is filterpy's
(Joseph form, P = (I - K H) P (I - K H)^T + K R K^T) with the analytic measurement Jacobian. As
filterpy's own notes advise, predict() and update() are called separately (predict_update()
evaluates the Jacobian at the old state).
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from sim.estimation.base import FilterpyAdapter, Propagated, positive_definite, propagate_mean
from sim.kernels.measurement import jacobian, measure, noise_covariance
from sim.kernels.process_noise import ProcessNoise


class _CR3BPExtendedKalmanFilter(ExtendedKalmanFilter):
    """filterpy's EKF whose state prediction is a precomputed CR3BP propagation."""

    def __init__(self) -> None:
        super().__init__(dim_x=6, dim_z=6)
        self.next_x = np.zeros((6, 1))

    def predict_x(self, u: float = 0) -> None:
        self.x = self.next_x.copy()


class EkfEstimator(FilterpyAdapter):
    """EKF on one target (nondimensional units).

    Args:
        mean: ``(6,)`` initial mean at ``time`` (TU).
        covariance: ``(6, 6)`` initial covariance.
        process_noise: optional white acceleration noise added in each prediction.
    """

    def __init__(
        self, mean: np.ndarray, covariance: np.ndarray, time: float, process_noise: ProcessNoise | None = None
    ) -> None:
        super().__init__(_CR3BPExtendedKalmanFilter(), time, process_noise)
        self._kf.x = np.asarray(mean, dtype=float).reshape(6, 1).copy()
        self._kf.P = np.asarray(covariance, dtype=float).reshape(6, 6).copy()

    def predict(self, t: float, propagated: Propagated | None = None) -> None:
        """Propagate the mean to ``t`` and P^- = Phi P Phi^T + Q(t - time)."""
        if not self._begin_prediction(t):
            return
        state, stm = propagate_mean(self.mean, t, self._time, propagated)
        self._kf.next_x = state.reshape(6, 1)
        self._kf.F = stm
        self._kf.predict()
        self._end_prediction(t)

    def update(self, z: np.ndarray, observer_state: np.ndarray, sigma_rad: float, exposure_tu: float) -> None:
        """Joseph-form EKF update with one measurement ``z`` ``(6,)``."""
        obs = np.asarray(observer_state, dtype=float).reshape(6)
        r = noise_covariance(sigma_rad, exposure_tu)
        self._kf.update(
            np.asarray(z, dtype=float).reshape(6, 1),
            HJacobian=lambda x: jacobian(obs, x[:, 0]),
            Hx=lambda x: measure(obs, x[:, 0]).reshape(6, 1),
            R=r,
        )
        self._kf.P = positive_definite(self._kf.P)
