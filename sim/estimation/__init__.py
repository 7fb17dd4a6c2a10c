"""Estimators: per-target ones behind one protocol (an EKF, the filterpy adapter, and our own EIF) and the
filters of all targets together (:mod:`sim.estimation.bank`).

``make_estimator(kind, mean, covariance, time, process_noise)`` builds one target's EKF or EIF; both
give the same posterior on the same measurements (tests/test_estimation.py). ``make_filters(kind, ...)``
builds the filters of a run: ``"ekf"`` the batched EKF (filterpy's numbers, tests/test_bank.py),
``"ekf-filterpy"`` one filterpy EKF per target (its reference), ``"eif"`` one EIF per target. filterpy (which imports scipy.stats)
is loaded only when a filterpy EKF is built or ``EkfEstimator`` is asked for.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sim.estimation.bank import BatchedEkf, Filters, PerTargetFilters
from sim.estimation.base import Estimator, nees
from sim.estimation.diagnostics import UpdateLog, UpdateRecord
from sim.estimation.eif import EifEstimator
from sim.kernels.process_noise import ProcessNoise

EstimatorKind = Literal["ekf", "eif"]
ESTIMATOR_KINDS: tuple[str, ...] = ("ekf", "eif")
FilterKind = Literal["ekf", "ekf-filterpy", "eif"]
FILTER_KINDS: tuple[str, ...] = ("ekf", "ekf-filterpy", "eif")


def make_estimator(
    kind: EstimatorKind,
    mean: np.ndarray,
    covariance: np.ndarray,
    time: float,
    process_noise: ProcessNoise | None = None,
) -> Estimator:
    """An estimator of ``kind`` (``"ekf"`` or ``"eif"``) started at ``mean`` ``(6,)``, ``covariance`` ``(6, 6)``, ``time`` TU."""
    if kind == "ekf":
        from sim.estimation.ekf import EkfEstimator

        return EkfEstimator(mean, covariance, time, process_noise)
    if kind == "eif":
        return EifEstimator(mean, covariance, time, process_noise)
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
    if kind in ("ekf-filterpy", "eif"):
        single = "ekf" if kind == "ekf-filterpy" else "eif"
        return PerTargetFilters([make_estimator(single, x, covariance, time, process_noise) for x in means], exposure_tu)
    raise ValueError(f"filter kind must be one of {FILTER_KINDS}, got {kind!r}")


def __getattr__(name: str) -> object:
    if name == "EkfEstimator":
        from sim.estimation.ekf import EkfEstimator

        return EkfEstimator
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
    "UpdateLog",
    "UpdateRecord",
    "make_estimator",
    "nees",
]

