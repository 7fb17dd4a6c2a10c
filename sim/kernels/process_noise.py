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
        return self.covariances(np.array([dt], dtype=float))[0]

    def covariances(self, dts: np.ndarray) -> np.ndarray:
        """Q(dt) ``(B, 6, 6)`` of each interval of ``dts`` ``(B,)`` >= 0 (TU), Q(0) = 0."""
        q = self.accel_psd
        steps = np.asarray(dts, dtype=float).reshape(-1).tolist()
        # the powers in Python floats: numpy's vectorised power may round differently from libm's pow
        cubic = q * np.array([dt**3 / 3.0 for dt in steps])
        square = q * np.array([dt**2 / 2.0 for dt in steps])
        linear = q * np.array(steps)
        out = np.zeros((len(steps), 6, 6))
        for a in range(3):
            out[:, a, a], out[:, a + 3, a + 3] = cubic, linear
            out[:, a, a + 3] = out[:, a + 3, a] = square
        return out


def process_covariance(noise: ProcessNoise | None, dt: float) -> np.ndarray | None:
    """Q(dt) ``(6, 6)``, or None when there is no process noise (or ``dt`` is 0)."""
    if noise is None or noise.accel_psd == 0.0 or dt == 0.0:
        return None
    return noise.covariance(dt)
