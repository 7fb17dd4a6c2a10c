"""Per-target estimators behind one protocol: an EKF (filterpy adapter) and our own EIF.

``make_estimator(kind, mean, covariance, time, process_noise)`` builds either; both give the same
posterior on the same measurements (tests/test_estimation.py).
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from sim.estimation.base import Estimator, nees
from sim.estimation.diagnostics import UpdateLog, UpdateRecord
from sim.estimation.eif import EifEstimator
from sim.estimation.ekf import EkfEstimator
from sim.kernels.process_noise import ProcessNoise

EstimatorKind = Literal["ekf", "eif"]
ESTIMATOR_KINDS: tuple[str, ...] = ("ekf", "eif")


def make_estimator(
    kind: EstimatorKind,
    mean: np.ndarray,
    covariance: np.ndarray,
    time: float,
    process_noise: ProcessNoise | None = None,
) -> Estimator:
    """An estimator of ``kind`` (``"ekf"`` or ``"eif"``) started at ``mean`` ``(6,)``, ``covariance`` ``(6, 6)``, ``time`` TU."""
    if kind == "ekf":
        return EkfEstimator(mean, covariance, time, process_noise)
    if kind == "eif":
        return EifEstimator(mean, covariance, time, process_noise)
    raise ValueError(f"estimator kind must be one of {ESTIMATOR_KINDS}, got {kind!r}")


__all__ = [
    "ESTIMATOR_KINDS",
    "EifEstimator",
    "EkfEstimator",
    "Estimator",
    "EstimatorKind",
    "UpdateLog",
    "UpdateRecord",
    "make_estimator",
    "nees",
]

