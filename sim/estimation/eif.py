"""Extended information filter (our own; filterpy's information filter is linear only).

State: the mean x ``(6,)`` and the information matrix Lambda = P^-1 ``(6, 6)``.

Prediction (paper eqs. eif-prediction-noiseless and the Woodbury form): with the backward STM
Phi(t_prev, t) = Phi(t, t_prev)^-1 (exact symplectic inverse, :func:`sim.kernels.information.symplectic_inverse`),
M = Phi(t_prev, t)^T Lambda Phi(t_prev, t); without process noise Lambda^- = M, with it
Lambda^- = (M^-1 + Q)^-1 = (I + M Q)^-1 M (the Woodbury result M - M (Q^-1 + M)^-1 M without Q^-1,
which is ill-conditioned in nondimensional units).

Update (paper eq. eif-update): Lambda^+ = Lambda^- + H^T R^-1 H, and the information vector of the
error state about the prior mean (the linearisation point), whose prior value is zero, gains
H^T R^-1 nu with nu = z - h(x^-); the mean moves by Lambda^+^-1 H^T R^-1 nu. Carrying the
information vector of the error state instead of y = Lambda x avoids recovering x from y = Lambda x,
which loses ~cond(Lambda) * eps of the absolute state (kilometres at these information levels);
both are the same filter in exact arithmetic.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from sim.estimation.base import (
    EstimatorEpoch,
    Propagated,
    inverse_spd,
    positive_definite,
    propagate_mean,
    symmetrize,
)
from sim.kernels.information import symplectic_inverse
from sim.kernels.measurement import (
    information_gain,
    jacobian,
    measure,
    noise_covariance,
)
from sim.kernels.process_noise import ProcessNoise


class EifEstimator(EstimatorEpoch):
    """EIF on one target (nondimensional units).

    Args:
        mean: ``(6,)`` initial mean at ``time`` (TU).
        covariance: ``(6, 6)`` initial covariance (stored as its inverse).
        process_noise: optional white acceleration noise added in each prediction.
    """

    def __init__(
        self, mean: np.ndarray, covariance: np.ndarray, time: float, process_noise: ProcessNoise | None = None
    ) -> None:
        super().__init__(time, process_noise)
        self._x = np.asarray(mean, dtype=float).reshape(6).copy()
        self._info = inverse_spd(np.asarray(covariance, dtype=float).reshape(6, 6))

    @property
    def mean(self) -> np.ndarray:
        return self._x.copy()

    @property
    def covariance(self) -> np.ndarray:
        return inverse_spd(self._info)

    @property
    def information(self) -> np.ndarray:
        return self._info.copy()

    def predict(self, t: float, propagated: Propagated | None = None) -> None:
        """Propagate the mean to ``t`` and the information with the backward STM."""
        dt, q = self._prediction_noise(t)
        if dt == 0.0:
            return
        state, stm = propagate_mean(self._x, t, self._time, propagated)
        back = symplectic_inverse(stm)
        m = symmetrize(back.T @ self._info @ back)
        self._info = m if q is None else symmetrize(np.linalg.solve(np.eye(6) + m @ q, m))
        self._x = state
        self._time = float(t)

    def update(self, z: np.ndarray, observer_state: np.ndarray, sigma_rad: float, exposure_tu: float) -> None:
        """Additive information update with one measurement ``z`` ``(6,)``."""
        obs = np.asarray(observer_state, dtype=float).reshape(6)
        h = jacobian(obs, self._x)
        r = noise_covariance(sigma_rad, exposure_tu)
        nu = np.asarray(z, dtype=float).reshape(6) - measure(obs, self._x)
        r_inv_nu = np.linalg.solve(r, nu)
        info_post = positive_definite(self._info + information_gain(obs, self._x, sigma_rad, exposure_tu))
        factor = cho_factor(info_post)
        self._x = self._x + cho_solve(factor, h.T @ r_inv_nu)
        self._info = info_post
