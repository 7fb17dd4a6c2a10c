"""Estimators: per-target ones behind one protocol (an EKF and a UKF, filterpy adapters, and our own EIF)
and the filters of all targets together (:mod:`sim.estimation.bank`).

``make_estimator(kind, mean, covariance, time, process_noise)`` builds one target's EKF, EIF or UKF; the
EKF and EIF give the same posterior on the same measurements (tests/test_estimation.py), the UKF the
Kalman filter's on a linear model (tests/test_ukf.py). ``make_filters(kind, ...)``
builds the filters of a run: ``"ekf"`` the batched EKF (filterpy's numbers, tests/test_bank.py),
``"ekf-filterpy"`` one filterpy EKF per target (its reference), ``"eif"`` one EIF per target, ``"ukf"`` the
batched UKF (filterpy's UKF equations, every target's sigma points integrated together; tests/test_ukf.py)
and ``"ukf-filterpy"`` one filterpy UKF per target (its reference). filterpy (which imports scipy.stats) is
loaded only when a filterpy filter or the UKF is built, or ``EkfEstimator`` / ``UkfEstimator`` is asked for.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sim.estimation.bank import BatchedEkf, Filters, PerTargetFilters
from sim.estimation.base import Estimator, nees
from sim.estimation.diagnostics import UpdateLog, UpdateRecord
from sim.estimation.eif import EifEstimator
from sim.kernels.process_noise import ProcessNoise

EstimatorKind = Literal["ekf", "eif", "ukf"]
ESTIMATOR_KINDS: tuple[str, ...] = ("ekf", "eif", "ukf")
FilterKind = Literal["ekf", "ekf-filterpy", "eif", "ukf", "ukf-filterpy"]
FILTER_KINDS: tuple[str, ...] = ("ekf", "ekf-filterpy", "eif", "ukf", "ukf-filterpy")


def make_estimator(
    kind: EstimatorKind,
    mean: np.ndarray,
    covariance: np.ndarray,
    time: float,
    process_noise: ProcessNoise | None = None,
) -> Estimator:
    """An estimator of ``kind`` (``"ekf"``, ``"eif"`` or ``"ukf"``) started at ``mean`` ``(6,)``, ``covariance`` ``(6, 6)``, ``time`` TU."""
    if kind == "ekf":
        from sim.estimation.ekf import EkfEstimator

        return EkfEstimator(mean, covariance, time, process_noise)
    if kind == "eif":
        return EifEstimator(mean, covariance, time, process_noise)
    if kind == "ukf":
        from sim.estimation.ukf import UkfEstimator

        return UkfEstimator(mean, covariance, time, process_noise)
    raise ValueError(f"estimator kind must be one of {ESTIMATOR_KINDS}, got {kind!r}")


def make_filters(
    kind: FilterKind,
    means: np.ndarray,
    covariance: np.ndarray,
    time: float,
    exposure_tu: float,
    process_noise: ProcessNoise | None = None,
) -> Filters:
    """The filters of ``kind`` for targets starting at ``means`` ``(N, 6)`` with ``covariance`` ``(6, 6)`` at
    ``time`` TU, measured with exposure ``exposure_tu`` TU."""
    if kind == "ekf":
        return BatchedEkf(means, covariance, time, exposure_tu, process_noise)
    if kind == "ukf":
        from sim.estimation.ukf import BatchedUkf

        return BatchedUkf(means, covariance, time, exposure_tu, process_noise)
    if kind in ("ekf-filterpy", "eif", "ukf-filterpy"):
        single = kind.removesuffix("-filterpy")
        return PerTargetFilters([make_estimator(single, x, covariance, time, process_noise) for x in means], exposure_tu)
    raise ValueError(f"filter kind must be one of {FILTER_KINDS}, got {kind!r}")


def __getattr__(name: str) -> object:
    if name == "EkfEstimator":
        from sim.estimation.ekf import EkfEstimator

        return EkfEstimator
    if name == "UkfEstimator":
        from sim.estimation.ukf import UkfEstimator

        return UkfEstimator
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "BatchedEkf",
    "ESTIMATOR_KINDS",
    "FILTER_KINDS",
    "FilterKind",
    "Filters",
    "PerTargetFilters",
    "make_filters",
    "EifEstimator",
    "EkfEstimator",
    "Estimator",
    "EstimatorKind",
    "UkfEstimator",
    "UpdateLog",
    "UpdateRecord",
    "make_estimator",
    "nees",
]

