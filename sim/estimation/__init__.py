"""Per-target estimators behind one protocol: an EKF and a UKF (filterpy adapters) and our own EIF.

``make_estimator(kind, mean, covariance, time, process_noise)`` builds any; the EKF and EIF give the same
posterior on the same measurements, the UKF the same on a linear model (tests/test_estimation.py, test_ukf.py).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sim.estimation.base import Estimator, nees
from sim.estimation.diagnostics import UpdateLog, UpdateRecord
from sim.estimation.eif import EifEstimator
from sim.estimation.ekf import EkfEstimator
from sim.estimation.ukf import UkfEstimator
from sim.kernels.process_noise import ProcessNoise

EstimatorKind = Literal["ekf", "eif", "ukf"]
ESTIMATOR_KINDS: tuple[str, ...] = ("ekf", "eif", "ukf")


def make_estimator(
    kind: EstimatorKind,
    mean: np.ndarray,
    covariance: np.ndarray,
    time: float,
    process_noise: ProcessNoise | None = None,
) -> Estimator:
    """An estimator of ``kind`` (``"ekf"``, ``"eif"`` or ``"ukf"``) started at ``mean`` ``(6,)``, ``covariance`` ``(6, 6)``, ``time`` TU."""
    if kind == "ekf":
        return EkfEstimator(mean, covariance, time, process_noise)
    if kind == "eif":
        return EifEstimator(mean, covariance, time, process_noise)
    if kind == "ukf":
        return UkfEstimator(mean, covariance, time, process_noise)
    raise ValueError(f"estimator kind must be one of {ESTIMATOR_KINDS}, got {kind!r}")


__all__ = [
    "ESTIMATOR_KINDS",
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

