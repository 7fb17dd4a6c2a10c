"""White-acceleration (SNC) process noise: power spectral density ``q`` (LU^2/TU^3) on each axis.

Discretised over an interval ``dt`` (TU) without the dynamics (the usual small-interval model):
``Q(dt) = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]]`` ``(6, 6)``. The truth's random accelerations
and the filters' predicted covariance growth use the same model.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ProcessNoise:
    """White acceleration noise, power spectral density ``accel_psd`` (LU^2/TU^3) per axis."""

    accel_psd: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.accel_psd) and self.accel_psd >= 0.0):
            raise ValueError(f"accel_psd must be finite and >= 0 (LU^2/TU^3), got {self.accel_psd}")

    def covariance(self, dt: float) -> np.ndarray:
        """Discrete process-noise covariance Q(dt) ``(6, 6)`` over an interval ``dt`` >= 0 (TU)."""
        q = self.accel_psd
        eye = np.eye(3)
        return q * np.block([[dt**3 / 3.0 * eye, dt**2 / 2.0 * eye], [dt**2 / 2.0 * eye, dt * eye]])


def process_covariance(noise: ProcessNoise | None, dt: float) -> np.ndarray | None:
    """Q(dt) ``(6, 6)``, or None when there is no process noise (or ``dt`` is 0)."""
    if noise is None or noise.accel_psd == 0.0 or dt == 0.0:
        return None
    return noise.covariance(dt)
