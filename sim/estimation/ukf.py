"""Unscented Kalman filter: the adapter around filterpy's ``UnscentedKalmanFilter`` (one target,
:class:`UkfEstimator`, the reference) and its equations on stacks of targets (:class:`BatchedUkf`, the
run's filter: every sigma point of a step's targets integrated in one batched call).

The transition is the CR3BP flow itself: each of the 2n + 1 = 13 sigma points (Van der Merwe's
scaled points, alpha = 1, beta = 2, kappa = 0: spread sqrt(6) sigma, centre weights 0 / 2) is
integrated from the estimate's epoch to the prediction time, so the predicted mean and covariance
carry the flow's second-order terms that the EKF's P^- = Phi P Phi^T drops (these matter at an
NRHO's perilune). P^- = sum_i W_i (X_i - x^-)(X_i - x^-)^T + Q.

filterpy's update reuses the sigma points of the last predict; here they are redrawn from the
current (x, P) before every update, so P^- includes Q and several looks at one time are folded in
one after the other correctly. The update is filterpy's (P^+ = P^- - K S K^T). The ``propagated``
argument of :meth:`UkfEstimator.predict` (a mean and STM already integrated) is not needed: the
sigma points are integrated instead. :class:`BatchedUkf` does the same per target, in filterpy's order of
operations, so the two differ only where heyoka's batch mode rounds a sigma point's last bit differently.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from sim.estimation.bank import StackedFilters, positive_definite_stack
from sim.estimation.base import FilterpyAdapter, Propagated, positive_definite
from sim.kernels.measurement import measure, measure_rows, noise_covariance
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import propagate_batch, propagate_state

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


class BatchedUkf(StackedFilters):
    """The UKF of every target as stacks: :class:`UkfEstimator`'s equations (filterpy's) with the CR3BP flow.

    A prediction integrates the 13 sigma points of all the targets it moves in one batched call
    (:func:`sim.kernels.propagate.propagate_batch`, each target from its own epoch); an update evaluates
    the measurement of all their sigma points at once. Sigma points and weights are filterpy's
    (:class:`MerweScaledSigmaPoints`: x, x + columns of chol(6 P), x - columns); R's diagonal is built once
    per noise level; each covariance is kept positive definite after every predict and update as the
    per-target filter does, with one stacked Cholesky. The numbers equal :class:`UkfEstimator`'s to
    rounding (batched integration and stacked products round differently in the last bits).

    Arguments as :class:`~sim.estimation.bank.StackedFilters`.
    """

    def __init__(
        self, means: np.ndarray, covariance: np.ndarray, time: float, exposure_tu: float,
        process_noise: ProcessNoise | None = None,
    ) -> None:
        super().__init__(means, covariance, time, exposure_tu, process_noise)
        self._p = positive_definite_stack(self._p)
        points = _sigma_points()
        self._wm, self._wc = points.Wm.copy(), points.Wc.copy()
        self._spread = points.n + points.alpha**2 * (points.n + points.kappa) - points.n  # n + lambda

    def _sigmas(self, idx: np.ndarray) -> np.ndarray:
        """Sigma points ``(B, 13, 6)`` of ``idx``'s current estimates, in filterpy's order."""
        scaled = self._spread * self._p[idx]
        try:
            lower = np.linalg.cholesky(scaled)
        except np.linalg.LinAlgError:  # rounding broke positive definiteness of some n P: filterpy's sqrt floors it
            lower = np.stack([np.linalg.cholesky(positive_definite(m)) for m in scaled])
        cols = np.swapaxes(lower, -1, -2)  # row k: column k of the lower factor
        x = self._x[idx][:, None, :]
        return np.concatenate([x, x + cols, x - cols], axis=1)

    def _transform(self, sigmas: np.ndarray, noise: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """filterpy's unscented transform of each target's ``(13, 6)`` points ``(B, 13, 6)``: means ``(B, 6)``,
        covariances ``(B, 6, 6)`` (+ noise) and the deviations ``(B, 13, 6)`` (one target at a time, in its
        order of operations: the covariances subtract nearly equal numbers in the update, so the order shows)."""
        mean = np.stack([np.dot(self._wm, pts) for pts in sigmas])
        dev = sigmas - mean[:, None, :]
        weights = np.diag(self._wc)
        cov = np.stack([np.dot(d.T, np.dot(weights, d)) for d in dev])
        return mean, (cov if noise is None else cov + noise), dev

    def predict(self, targets: np.ndarray, t: float, states: np.ndarray, stms: np.ndarray) -> None:
        """Move ``targets`` to ``t``: their sigma points integrated together (``states`` and ``stms``, the
        EKF's linearisation, are not used)."""
        idx = np.asarray(targets, dtype=np.int64)
        dts = float(t) - self._t[idx]
        if dts.min(initial=0.0) < 0.0:
            raise ValueError(f"cannot predict backward to t = {t:.12g} TU (epochs up to {self._t[idx].max():.12g})")
        idx, dts = idx[dts > 0.0], dts[dts > 0.0]
        if idx.size == 0:
            return
        sigmas = self._sigmas(idx)
        count = sigmas.shape[1]
        flown, _ = propagate_batch(sigmas.reshape(-1, 6), np.repeat(self._t[idx], count), np.array([float(t)]), stm=False)
        noise = None if self._noise is None or self._noise.accel_psd == 0.0 else self._noise.covariances(dts)
        mean, cov, _ = self._transform(flown.reshape(idx.size, count, 6), noise)
        self._x[idx], self._p[idx], self._t[idx] = mean, positive_definite_stack(cov), float(t)

    def update(self, targets: np.ndarray, z: np.ndarray, observer_states: np.ndarray, sigma_rad: np.ndarray) -> None:
        idx = np.asarray(targets, dtype=np.int64)
        if len(set(idx.tolist())) != idx.size:
            raise ValueError("update takes each target at most once per call (one call per look of a target)")
        sigmas = self._sigmas(idx)
        count = sigmas.shape[1]
        obs = np.repeat(np.asarray(observer_states, dtype=float).reshape(-1, 6), count, axis=0)
        seen = measure_rows(obs, sigmas.reshape(-1, 6)).reshape(idx.size, count, 6)
        r = np.zeros((idx.size, 6, 6))
        r[:, range(6), range(6)] = self._r_diag(sigma_rad)
        zp, s, dz = self._transform(seen, r)
        x = self._x[idx]
        dx = sigmas - x[:, None, :]
        pxz = np.zeros((idx.size, 6, 6))
        for i, w in enumerate(self._wc.tolist()):  # filterpy's cross variance: sum of outer products in order
            pxz += w * (dx[:, i, :, None] * dz[:, i, None, :])
        nu = np.asarray(z, dtype=float).reshape(-1, 6) - zp
        inv_s = np.linalg.inv(s)
        p = self._p[idx]
        for b in range(idx.size):  # filterpy's gain and update, in its order of operations
            gain = np.dot(pxz[b], inv_s[b])
            x[b] = x[b] + np.dot(gain, nu[b])
            p[b] = p[b] - np.dot(gain, np.dot(s[b], gain.T))
        self._x[idx] = x
        self._p[idx] = positive_definite_stack(p)

    def settle(self, targets: np.ndarray) -> None:
        """Nothing to do: every predict and update leaves the covariances positive definite."""
