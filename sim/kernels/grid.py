"""The decision grid (TU): t_k = t0 + k (dt + eps), exposures [t_k, t_k + dt], measurements at t_k' = t_k + dt/2.

One grid type serves a planning window (L steps, information evaluated at ``evaluation_time``,
default the window end t_L) and a whole mission (K steps, evaluated at the mission end).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DecisionGrid:
    """Decision grid of a window or a mission (TU).

    Attributes:
        t0: start time; steps: L (or K); exposure_tu: dt; buffer_tu: eps;
        evaluation_time: where information is evaluated (default the end t0 + steps (dt + eps)).
    """

    t0: float
    steps: int
    exposure_tu: float
    buffer_tu: float
    evaluation_time: float

    @property
    def step_tu(self) -> float:
        """dt + eps, TU."""
        return self.exposure_tu + self.buffer_tu

    def decision_time(self, k: int | np.ndarray) -> float | np.ndarray:
        """t_k = t0 + k (dt + eps)."""
        return self.t0 + np.asarray(k) * self.step_tu

    @property
    def decision_times(self) -> np.ndarray:
        """t_k ``(steps,)``."""
        return self.t0 + np.arange(self.steps) * self.step_tu

    @property
    def measurement_times(self) -> np.ndarray:
        """t_k' = t_k + dt/2 ``(steps,)``."""
        return self.decision_times + 0.5 * self.exposure_tu

    @property
    def end_time(self) -> float:
        """t0 + steps (dt + eps), TU."""
        return self.t0 + self.steps * self.step_tu


def decision_grid(
    t0: float, steps: int, exposure_tu: float, buffer_tu: float, evaluation_time: float | None = None
) -> DecisionGrid:
    """A window of ``steps`` steps from ``t0``; ``evaluation_time`` defaults to its end t_L."""
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be a positive integer, got {steps}")
    if not exposure_tu > 0.0:
        raise ValueError(f"exposure_tu must be positive (TU), got {exposure_tu}")
    if not buffer_tu >= 0.0:
        raise ValueError(f"buffer_tu must be non-negative (TU), got {buffer_tu}")
    end = float(t0) + int(steps) * (float(exposure_tu) + float(buffer_tu))
    t_eval = end if evaluation_time is None else float(evaluation_time)
    return DecisionGrid(float(t0), int(steps), float(exposure_tu), float(buffer_tu), t_eval)


def mission_grid(t0: float, exposure_tu: float, buffer_tu: float, duration_tu: float) -> DecisionGrid:
    """The grid of every whole step that fits in ``duration_tu``, evaluated at its end."""
    step = exposure_tu + buffer_tu
    if not exposure_tu > 0.0 or not buffer_tu >= 0.0:
        raise ValueError(f"exposure must be > 0 and buffer >= 0 (TU), got {exposure_tu}, {buffer_tu}")
    steps = int(np.floor(duration_tu / step * (1.0 + 1e-12)))
    if steps < 1:
        raise ValueError(f"duration {duration_tu} TU is shorter than one step ({step} TU)")
    return decision_grid(t0, steps, exposure_tu, buffer_tu)
