"""What the closed loop produces: per-window planner records, the window record recorders see, and the
run's result over the completed mission steps (assembled from per-window columns once, at the end)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from policies.base import PlanningContext, Schedule
from sim.loop.feasibility import VisibilityRecord


@dataclass(frozen=True)
class PlannerRecord:
    """One window's plan: where it sat and what the solver reported (objective, bound in nondimensional units)."""

    window: int
    start_step: int
    steps: int
    executed_steps: int
    t_start: float
    t_eval: float
    status: str
    objective: float
    bound: float | None
    gap: float | None
    wall_time_s: float
    backend: str
    relaxed: dict[int, int]


@dataclass(frozen=True)
class WindowRecord:
    """What a recorder sees after each window.

    Attributes:
        index: window number; steps: executed mission steps ``(E,)``.
        context: the planning context; schedule: the policy's answer (whole window).
        executed: executed looks ``(M, N, E)`` bool.
        means: ``(N, E, 6)``; covariances: ``(N, E, 6, 6)`` at the executed t_k' (after updates).
        looks: looks per target and executed step ``(N, E)`` int.
        planner: the :class:`PlannerRecord`.
    """

    index: int
    steps: np.ndarray
    context: PlanningContext
    schedule: Schedule
    executed: np.ndarray
    means: np.ndarray
    covariances: np.ndarray
    looks: np.ndarray
    planner: PlannerRecord


@dataclass(frozen=True)
class LoopResult:
    """Everything a run produced, over the ``steps_done`` completed mission steps.

    Attributes:
        steps_done: K' completed steps (K unless interrupted).
        means: ``(N, K', 6)``; covariances: ``(N, K', 6, 6)`` at t_k'.
        looks: ``(N, K')`` int looks per target and step.
        allocation: executed looks ``(M, N, K')`` bool.
        look_information: the plan's projected tr(I) of each executed look ``(M, N, K')`` (0 elsewhere).
        look_information_measurement: tr(H^T R^-1 H) at t_k' of each executed look ``(M, N, K')``.
        planner: one :class:`PlannerRecord` per window.
        final_information: each filter's information matrix at its last epoch ``(N, 6, 6)``.
        timings: wall-clock seconds (integration, coefficients, planning, filtering, total; visibility
            when a feasibility model is on).
        interrupted: Ctrl-C stopped the run.
        visibility: refusals and dropped looks of the feasibility model, or None without one.
    """

    steps_done: int
    means: np.ndarray
    covariances: np.ndarray
    looks: np.ndarray
    allocation: np.ndarray
    look_information: np.ndarray
    look_information_measurement: np.ndarray
    planner: tuple[PlannerRecord, ...]
    final_information: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False
    visibility: VisibilityRecord | None = None


class History:
    """The loop's own recorder of what it executed: per-window columns, joined once into a :class:`LoopResult`.

    ``m``, ``n``: observers and targets (so an interrupted run before its first window still has shapes).
    """

    def __init__(self, m: int, n: int) -> None:
        self.m, self.n = m, n
        self.windows: list[WindowRecord] = []
        self.information: list[np.ndarray] = []
        self.information_measurement: list[np.ndarray] = []

    def add(self, record: WindowRecord, c_projected: np.ndarray, c_measurement: np.ndarray) -> None:
        """Keep one executed window and the coefficients ``(M, N, >= E)`` its executed looks earned."""
        executed = record.executed
        span = executed.shape[2]
        self.windows.append(record)
        self.information.append(np.where(executed, c_projected[:, :, :span], 0.0))
        self.information_measurement.append(np.where(executed, c_measurement[:, :, :span], 0.0))

    def result(self, final_information: np.ndarray, timings: dict[str, float], interrupted: bool,
               visibility: VisibilityRecord | None) -> LoopResult:
        """The :class:`LoopResult` over every kept window."""
        m, n, w = self.m, self.n, self.windows

        def join(parts: list[np.ndarray], axis: int, empty: tuple[int, ...], dtype: type = float) -> np.ndarray:
            return np.concatenate(parts, axis=axis) if parts else np.zeros(empty, dtype=dtype)

        return LoopResult(
            steps_done=sum(r.executed.shape[2] for r in w),
            means=join([r.means for r in w], 1, (n, 0, 6)),
            covariances=join([r.covariances for r in w], 1, (n, 0, 6, 6)),
            looks=join([r.looks for r in w], 1, (n, 0), np.int64),
            allocation=join([r.executed for r in w], 2, (m, n, 0), bool),
            look_information=join(self.information, 2, (m, n, 0)),
            look_information_measurement=join(self.information_measurement, 2, (m, n, 0)),
            planner=tuple(r.planner for r in w),
            final_information=final_information,
            timings=timings,
            interrupted=interrupted,
            visibility=visibility,
        )
