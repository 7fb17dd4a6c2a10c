"""Estimator protocol and the numerical helpers shared by the EKF, the EIF and the UKF.

One estimator tracks one target: mean ``(6,)`` (LU, LU/TU) at ``time`` (TU) with covariance
``(6, 6)``. ``predict(t)`` moves it to a later time with the CR3BP flow (the mean propagated with its
STM Phi(t, time)); ``update(z, observer_state, sigma_rad, exposure_tu)`` folds in one optical
measurement ``z = [y, ydot]`` ``(6,)`` taken by an observer whose state is known. Filters keep no
history: :class:`sim.estimation.diagnostics.UpdateLog` records updates from outside when asked.

Process noise (:mod:`sim.kernels.process_noise`) enters each prediction as ``Q(dt)``.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from sim.kernels.process_noise import ProcessNoise, process_covariance
from sim.kernels.propagate import propagate_state

Propagated = tuple[np.ndarray, np.ndarray]
"""A mean propagated to the prediction time and its STM Phi(t, estimator time): ``(6,)``, ``(6, 6)``."""


@runtime_checkable
class Estimator(Protocol):
    """A per-target estimator (EKF or EIF); nondimensional units."""

    @property
    def time(self) -> float:
        """Epoch of the current estimate, TU."""
        ...

    @property
    def mean(self) -> np.ndarray:
        """Current mean ``(6,)``."""
        ...

    @property
    def covariance(self) -> np.ndarray:
        """Current covariance ``(6, 6)``."""
        ...

    @property
    def information(self) -> np.ndarray:
        """Current information matrix (inverse covariance) ``(6, 6)``."""
        ...

    def predict(self, t: float, propagated: Propagated | None = None) -> None:
        """Move the estimate to time ``t`` >= ``time``; ``propagated`` reuses an integration already done."""
        ...

    def update(self, z: np.ndarray, observer_state: np.ndarray, sigma_rad: float, exposure_tu: float) -> None:
        """Fold in one measurement ``z`` ``(6,)`` of an observer at ``observer_state`` ``(6,)``."""
        ...


def propagate_mean(mean: np.ndarray, t: float, t0: float, propagated: Propagated | None) -> Propagated:
    """The mean at ``t`` and Phi(t, t0): ``propagated`` when given, else one CR3BP integration."""
    if propagated is not None:
        state, stm = propagated
        return np.asarray(state, dtype=float).reshape(6), np.asarray(stm, dtype=float).reshape(6, 6)
    state, stm = propagate_state(mean, t, t0, stm=True)
    assert stm is not None
    return state, stm


def check_time(current: float, t: float) -> float:
    """The prediction interval t - current (TU); predictions go forward only."""
    dt = float(t) - float(current)
    if dt < 0.0:
        raise ValueError(f"cannot predict backward: estimate at t = {current:.12g} TU, requested t = {t:.12g} TU")
    return dt


def symmetrize(matrix: np.ndarray) -> np.ndarray:
    """(A + A^T) / 2."""
    return 0.5 * (matrix + matrix.T)


EIGENVALUE_FLOOR: float = 1e-15
"""Smallest eigenvalue kept, relative to the largest, when rounding has made a covariance indefinite."""


def positive_definite(matrix: np.ndarray) -> np.ndarray:
    """The symmetrized ``(6, 6)`` matrix, unchanged when Cholesky succeeds; otherwise its eigenvalues floored at
    :data:`EIGENVALUE_FLOOR` times the largest.

    Thousands of looks at one target make its covariance so ill-conditioned (cond ~1e16 in LU, LU/TU)
    that rounding in an update can leave an eigenvalue of -1e-21 where the true one is +1e-21: the
    floor restores positive definiteness without touching a well-conditioned matrix.
    """
    sym = symmetrize(matrix)
    try:
        np.linalg.cholesky(sym)
        return sym
    except np.linalg.LinAlgError:
        w, v = np.linalg.eigh(sym)
        w = np.maximum(w, EIGENVALUE_FLOOR * max(float(w[-1]), np.finfo(float).tiny))
        return symmetrize((v * w) @ v.T)


def inverse_spd(matrix: np.ndarray) -> np.ndarray:
    """Inverse ``(6, 6)`` of a symmetric positive-definite matrix by Cholesky (after :func:`positive_definite`)."""
    return symmetrize(cho_solve(cho_factor(positive_definite(matrix)), np.eye(matrix.shape[0])))


def nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared e^T P^-1 e ``(...)`` for errors ``(..., 6)`` and covariances ``(..., 6, 6)``."""
    error = np.asarray(error, dtype=float)
    covariance = np.asarray(covariance, dtype=float)
    try:
        sol = np.linalg.solve(covariance, error[..., None])[..., 0]
    except np.linalg.LinAlgError:  # a numerically singular covariance somewhere in the stack
        sol = (np.linalg.pinv(covariance, hermitian=True) @ error[..., None])[..., 0]
    return np.sum(error * sol, axis=-1)


class EstimatorEpoch:
    """What every estimator here keeps besides its mean and spread: the estimate's epoch (TU) and the
    process noise of its predictions."""

    def __init__(self, time: float, process_noise: ProcessNoise | None) -> None:
        self._time = float(time)
        self._noise = process_noise

    @property
    def time(self) -> float:
        return self._time

    def _prediction_noise(self, t: float) -> tuple[float, np.ndarray | None]:
        """The interval t - time (TU, forward only) and its process covariance Q ``(6, 6)`` (None without noise)."""
        dt = check_time(self._time, t)
        return dt, process_covariance(self._noise, dt)


class FilterpyAdapter(EstimatorEpoch):
    """What the adapters around filterpy's Kalman filters share: the filter object ``_kf`` (its ``x``
    and ``P``) and the :class:`Estimator` properties read from it.

    Subclasses set ``_kf.x`` (``(6,)`` or ``(6, 1)``) and ``_kf.P`` ``(6, 6)`` and implement the
    prediction between :meth:`_begin_prediction` and :meth:`_end_prediction`.
    """

    def __init__(self, kf: object, time: float, process_noise: ProcessNoise | None) -> None:
        super().__init__(time, process_noise)
        self._kf = kf

    @property
    def mean(self) -> np.ndarray:
        return self._kf.x.reshape(6).copy()

    @property
    def covariance(self) -> np.ndarray:
        return self._kf.P.copy()

    @property
    def information(self) -> np.ndarray:
        return inverse_spd(self._kf.P)

    def _begin_prediction(self, t: float) -> bool:
        """Set ``_kf.Q`` to Q(t - time); False when ``t`` is the estimate's epoch (nothing to predict)."""
        dt, q = self._prediction_noise(t)
        if dt == 0.0:
            return False
        self._kf.Q = np.zeros((6, 6)) if q is None else q
        return True

    def _end_prediction(self, t: float) -> None:
        self._kf.P = positive_definite(self._kf.P)
        self._time = float(t)
