"""What the closed loop produces: per-window planner records, the window record recorders see, and the
run's result over the completed mission steps (written into whole-mission arrays as windows finish)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from policies.base import PlanningContext, Schedule
from sim.estimation.base import nees
from sim.loop.feasibility import VisibilityRecord


@dataclass(frozen=True)
class PlannerRecord:
    """One window's plan: where it sat and what the solver reported (objective, bound in nondimensional units;
    ``iterations``: the solver's iterations (Frank-Wolfe, column generation), None for one-shot solvers)."""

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
    iterations: int | None = None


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


class LookValues:
    """One number per executed look, read like an ``(M, N, K)`` array that is 0 elsewhere.

    Stored per look in step-major order (``step``, ``observer``, ``target`` index arrays ``(L,)``), so a run
    keeps O(looks) numbers instead of O(M N K). ``values[i_idx, j_idx, k_idx]`` gives ``(B,)``.
    """

    def __init__(self, shape: tuple[int, int, int], step: np.ndarray, observer: np.ndarray, target: np.ndarray,
                 values: np.ndarray) -> None:
        self.shape = shape
        self.step, self.observer, self.target = step, observer, target
        self.values = values
        m, n, _ = shape
        self._keys = (step * m + observer) * n + target  # increasing: step-major, then observer, then target

    def __getitem__(self, index: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
        i_idx, j_idx, k_idx = (np.asarray(a, dtype=np.int64) for a in index)
        m, n, _ = self.shape
        keys = (k_idx * m + i_idx) * n + j_idx
        if self._keys.size == 0:
            return np.zeros(keys.shape)
        pos = np.minimum(np.searchsorted(self._keys, keys), self._keys.size - 1)
        return np.where(self._keys[pos] == keys, self.values[pos], 0.0)

    def dense(self) -> np.ndarray:
        """The ``(M, N, K)`` array (for small runs and tests)."""
        out = np.zeros(self.shape)
        out[self.observer, self.target, self.step] = self.values
        return out


@dataclass(frozen=True)
class LoopResult:
    """Everything a run produced, over the ``steps_done`` completed mission steps.

    Attributes:
        steps_done: K' completed steps (K unless interrupted).
        means: ``(N, K', 6)`` at t_k' (after that step's updates).
        position_covariances: P_rr ``(N, K', 3, 3)`` at t_k' (LU^2).
        velocity_variance: tr P_vv ``(N, K')`` at t_k' ((LU/TU)^2).
        nees: e^T P^-1 e ``(N, K')`` of the full 6-D error against the truth at t_k'.
        looks: ``(N, K')`` int looks per target and step.
        allocation: executed looks ``(M, N, K')`` bool.
        look_information: the plan's projected tr(I) of each executed look, indexed like an ``(M, N, K')``
            array (0 elsewhere) but stored per look (:class:`LookValues`).
        look_information_measurement: tr(H^T R^-1 H) at t_k' of each executed look, likewise.
        planner: one :class:`PlannerRecord` per window.
        final_information: each filter's information matrix at its last epoch ``(N, 6, 6)``.
        timings: wall-clock seconds (integration, coefficients, planning, filtering, total; visibility
            when a feasibility model is on).
        interrupted: Ctrl-C stopped the run.
        visibility: refusals and dropped looks of the feasibility model, or None without one.
    """

    steps_done: int
    means: np.ndarray
    position_covariances: np.ndarray
    velocity_variance: np.ndarray
    nees: np.ndarray
    looks: np.ndarray
    allocation: np.ndarray
    look_information: LookValues
    look_information_measurement: LookValues
    planner: tuple[PlannerRecord, ...]
    final_information: np.ndarray
    timings: dict[str, float] = field(default_factory=dict)
    interrupted: bool = False
    visibility: VisibilityRecord | None = None


class History:
    """The loop's own recorder of what it executed, written into arrays of the whole mission as windows
    finish and returned over the completed steps (no copies, no per-window objects kept).

    Of each step's covariance it keeps what the records read (the position block, the velocity
    variance and the NEES against the truth, computed here per window with the same per-matrix
    arithmetic as on the whole history), 11 numbers instead of 36.

    ``m``, ``n``, ``k``: observers, targets and mission steps.
    """

    def __init__(self, m: int, n: int, k: int) -> None:
        self.m, self.n, self.k = m, n, k
        self.done = 0
        self.means = np.zeros((n, k, 6))
        self.position_covariances = np.zeros((n, k, 3, 3))
        self.velocity_variance = np.zeros((n, k))
        self.nees = np.zeros((n, k))
        self.looks = np.zeros((n, k), dtype=np.int64)
        self.allocation = np.zeros((m, n, k), dtype=bool)
        self.planner: list[PlannerRecord] = []
        self._looks: list[tuple[np.ndarray, ...]] = []

    def add(self, record: WindowRecord, c_projected: np.ndarray, c_measurement: np.ndarray,
            truth: np.ndarray) -> None:
        """Keep one executed window, the coefficients ``(M, N, >= E)`` its executed looks earned and the
        NEES against the ``truth`` ``(N, E, 6)`` at its steps."""
        executed = record.executed
        span = executed.shape[2]
        sl = slice(self.done, self.done + span)
        cov = record.covariances
        self.means[:, sl] = record.means
        self.position_covariances[:, sl] = cov[..., :3, :3]
        self.velocity_variance[:, sl] = np.trace(cov[..., 3:, 3:], axis1=-2, axis2=-1)
        self.nees[:, sl] = nees(record.means - truth, cov)
        self.looks[:, sl], self.allocation[:, :, sl] = record.looks, executed
        k_idx, i_idx, j_idx = np.nonzero(np.moveaxis(executed, -1, 0))
        self._looks.append((k_idx + self.done, i_idx, j_idx, c_projected[i_idx, j_idx, k_idx],
                            c_measurement[i_idx, j_idx, k_idx]))
        self.planner.append(record.planner)
        self.done += span

    def result(self, final_information: np.ndarray, timings: dict[str, float], interrupted: bool,
               visibility: VisibilityRecord | None) -> LoopResult:
        """The :class:`LoopResult` over every kept window."""
        done = self.done
        parts = list(zip(*self._looks)) if self._looks else [[np.zeros(0, dtype=np.int64)]] * 3 + [[np.zeros(0)]] * 2
        step, observer, target, info, info_meas = (np.concatenate(p) for p in parts)
        shape = (self.m, self.n, done)
        return LoopResult(
            steps_done=done,
            means=self.means[:, :done],
            position_covariances=self.position_covariances[:, :done],
            velocity_variance=self.velocity_variance[:, :done],
            nees=self.nees[:, :done],
            looks=self.looks[:, :done],
            allocation=self.allocation[:, :, :done],
            look_information=LookValues(shape, step, observer, target, info),
            look_information_measurement=LookValues(shape, step, observer, target, info_meas),
            planner=tuple(self.planner),
            final_information=final_information,
            timings=timings,
            interrupted=interrupted,
            visibility=visibility,
        )
