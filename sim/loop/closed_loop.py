"""The closed-loop receding horizon: plan W steps, execute E, update the filters, re-plan.

The loop is composed from parts, each replaceable: a forecaster (:mod:`sim.loop.forecast`), a planner
(:class:`Planner`: coefficients along the forecasts, then the policy), a feasibility model
(:mod:`sim.loop.feasibility`; the default allows everything), a filter bank
(:mod:`sim.loop.filter_bank`) and recorders (progress displays; the loop's own :class:`History`).

Per window starting at mission step s (L = min(W, K - s) steps, E' = min(E, L) executed):

1. Forecast each target's *estimate* (never the truth) from its filter's epoch over the window's
   measurement times t_k' and the evaluation time t_eval (window end t_{s+L}, or the mission end),
   with STMs (the targets integrated together).
2. The feasibility model's view of the window along the forecasts (mask, slew conflicts, the noise
   multiplier of faint targets; nothing with the default model).
3. Coefficients along the forecasts: c_projected[i, j, k] = tr(I_ij(t_eval, t_k')) and the myopic
   c_measurement (:func:`sim.kernels.information.coefficient_tensor`); each target's current information
   projected to t_eval, tr(Phi(t_e, t_eval)^T Lambda Phi(t_e, t_eval)), is the max-min prior.
4. The policy plans on a :class:`~policies.base.PlanningContext` with ``executed_steps=E'`` (so n_min
   binds on the steps actually executed), the previous schedule shifted and its prices as warm start.
5. The first E' planned steps go to the feasibility model on the *truth*, and the looks it lets happen
   to the filter bank.

Ctrl-C stops the loop at the end of the last completed window: the result is returned with
``interrupted=True`` and holds every completed step.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from policies.base import LookInformation, PlanningContext, Policy, Schedule
from sim.kernels.information import backward_stm, coefficient_tensor, projected_factors, symplectic_inverse
from sim.kernels.process_noise import ProcessNoise, process_covariance
from sim.loop.feasibility import AllowEverything, Execution, FeasibilityModel, PlanView, Previous
from sim.loop.filter_bank import FilterBank
from sim.loop.forecast import Forecast, forecast
from sim.loop.result import History, LoopResult, PlannerRecord, WindowRecord
from sim.loop.world import World

Evaluation = Literal["window_end", "mission_end"]


@dataclass(frozen=True)
class LoopSettings:
    """Receding-horizon settings (steps of the mission grid)."""

    window_steps: int
    execute_steps: int
    evaluation: Evaluation = "window_end"
    n_min: int = 2

    def __post_init__(self) -> None:
        if not 1 <= self.execute_steps <= self.window_steps:
            raise ValueError(f"need 1 <= execute_steps <= window_steps, got {self.execute_steps}, {self.window_steps}")
        if self.evaluation not in ("window_end", "mission_end"):
            raise ValueError(f"evaluation must be 'window_end' or 'mission_end', got {self.evaluation!r}")


class Recorder(Protocol):
    """Observer of a running loop (e.g. a progress display)."""

    def start(self, world: World, settings: LoopSettings) -> None:
        """Called once before the first window."""
        ...

    def window(self, record: WindowRecord, world: World) -> None:
        """Called after each executed window."""
        ...


def window_count(total_steps: int, execute_steps: int) -> int:
    """Number of windows of a mission of ``total_steps`` executing ``execute_steps`` per window."""
    return -(-int(total_steps) // int(execute_steps))


def _iterations(schedule: Schedule) -> int | None:
    """The solver's iteration count from the schedule's timings (``iterations`` or ``cg_iterations``)."""
    count = schedule.timings.get("iterations", schedule.timings.get("cg_iterations"))
    return None if count is None else int(count)


def _shift(previous: Schedule | None, executed: int, steps: int) -> np.ndarray | None:
    """The previous schedule's unexecuted tail moved onto the new window ``(M, N, steps)``."""
    if previous is None:
        return None
    tail = previous.allocation[:, :, executed:]
    warm = np.zeros(tail.shape[:2] + (steps,), dtype=bool)
    n = min(steps, tail.shape[2])
    warm[:, :, :n] = tail[:, :, :n]
    return warm


@dataclass(frozen=True)
class Coefficients:
    """A window's tasking coefficients ``(M, N, L)`` (projected to t_eval, and at the measurement), each
    target's current information trace projected to t_eval ``(N,)``, and the looks' information for the
    policies that ask for it (``needs_look_information``), else None."""

    projected: np.ndarray
    measurement: np.ndarray
    prior_trace: np.ndarray
    look_information: LookInformation | None = None


@dataclass
class Planner:
    """Plans a window: coefficients along the forecasts, the planning context, the policy's schedule.

    ``process_noise``: the filters' Q model, added to each target's covariance propagated to t_eval in
    the look information."""

    policy: Policy
    n_min: int
    process_noise: ProcessNoise | None = None

    def coefficients(self, world: World, steps: np.ndarray, fc: Forecast, view: PlanView,
                     information: np.ndarray) -> Coefficients:
        """Coefficients of the window's ``steps`` from the forecasts; ``information`` ``(N, 6, 6)`` at the filters' epochs."""
        sig = world.sigma_rad[:, None, None]
        if view.sigma_scale is not None:
            sig = sig * view.sigma_scale
        obs = world.observer_states[:, steps]
        dt = world.exposure_tu
        c_proj = coefficient_tensor(obs, fc.states, fc.stms, fc.eval_stms, sig, dt)
        c_meas = coefficient_tensor(obs, fc.states, None, None, sig, dt, at_measurement=True)
        back = symplectic_inverse(fc.eval_stms)  # Phi(t_e, t_eval)
        prior = np.trace(np.swapaxes(back, -1, -2) @ information @ back, axis1=-2, axis2=-1)
        looks = None
        if getattr(self.policy, "needs_look_information", False):
            looks = self.look_information(obs, fc, sig, dt)
        return Coefficients(c_proj, c_meas, np.maximum(prior, 0.0), looks)

    def look_information(self, obs: np.ndarray, fc: Forecast, sig: np.ndarray, dt: float) -> LookInformation:
        """Rank-4 look factors projected to t_eval and each filter's covariance propagated there
        (process noise over the span included), inverted."""
        back = backward_stm(fc.stms, fc.eval_stms)  # Phi(t_k', t_eval)
        cov = np.empty((fc.epochs.size, 6, 6))
        for j, (epoch, covariance) in enumerate(zip(fc.epochs, fc.covariances, strict=True)):
            phi = fc.eval_stms[j]
            cov[j] = phi @ covariance @ phi.T
            q = process_covariance(self.process_noise, fc.t_eval - float(epoch))
            if q is not None:
                cov[j] += q
        prior = np.linalg.inv(0.5 * (cov + np.swapaxes(cov, -1, -2)))
        prior = 0.5 * (prior + np.swapaxes(prior, -1, -2))
        return LookInformation(projected_factors(obs, fc.states, back, sig, dt), prior, back)

    def context(self, times: np.ndarray, coef: Coefficients, view: PlanView, executed: int,
                warm_start: np.ndarray | None, warm_prices: np.ndarray | None = None,
                warm_look_prices: np.ndarray | None = None) -> PlanningContext:
        """The policy's view of the window: decision ``times`` ``(L,)`` and what the loop knows; the
        previous window's schedule shifted (``warm_start``) and its prices (``warm_prices``,
        ``warm_look_prices``) as warm start."""
        return PlanningContext(
            times=times,
            c_projected=coef.projected,
            c_measurement=coef.measurement,
            prior_trace=coef.prior_trace,
            allowed=view.allowed,
            n_min=self.n_min,
            slew_conflicts=view.slew_conflicts,
            executed_steps=executed,
            warm_start=warm_start,
            warm_prices=warm_prices,
            warm_look_prices=warm_look_prices,
            look_information=coef.look_information,
        )

    def plan(self, ctx: PlanningContext) -> Schedule:
        return self.policy.plan(ctx)


@dataclass
class ClosedLoop:
    """The receding horizon composed from its parts (see the module docstring).

    world: truth, observers, measurements; filters: every target's filter, at ``world.grid.t0``;
    planner: coefficients + policy; settings: W, E, evaluation time; feasibility: what can be observed;
    recorders: notified once at the start and after every window.
    """

    world: World
    filters: FilterBank
    planner: Planner
    settings: LoopSettings
    feasibility: FeasibilityModel = field(default_factory=AllowEverything)
    recorders: Sequence[Recorder] = ()

    def run(self) -> LoopResult:
        """Run the whole mission grid of the world; Ctrl-C returns the completed windows."""
        world, settings, grid = self.world, self.settings, self.world.grid
        m, n, k_total = len(world.observers), len(world.targets), grid.steps
        if len(self.filters) != n:
            raise ValueError(f"need one estimator per target ({n}), got {len(self.filters)}")
        timers = {"integration_s": 0.0, "coefficients_s": 0.0, "planning_s": 0.0, "filtering_s": 0.0, "visibility_s": 0.0}
        history = History(m, n, k_total)
        views: list[PlanView] = []
        executions: list[Execution] = []
        start_wall = time.perf_counter()
        for rec in self.recorders:
            rec.start(world, settings)
        s, window, previous, prev_exec, interrupted = 0, 0, None, 0, False
        last_estimate: Previous | None = None
        last_truth: Previous | None = None
        try:
            while s < k_total:
                length = min(settings.window_steps, k_total - s)
                executed = min(settings.execute_steps, length)
                steps = np.arange(s, s + length)
                t_meas = grid.measurement_times[steps]
                t_eval = float(grid.decision_time(s + length)) if settings.evaluation == "window_end" else grid.end_time

                tic = time.perf_counter()
                fc = forecast(self.filters.filters, t_meas, t_eval)
                timers["integration_s"] += time.perf_counter() - tic

                tic = time.perf_counter()
                view = self.feasibility.plan_view(t_meas, world.observer_states[:, steps], fc.states, last_estimate)
                timers["visibility_s"] += time.perf_counter() - tic

                tic = time.perf_counter()
                coef = self.planner.coefficients(world, steps, fc, view, self.filters.information())
                timers["coefficients_s"] += time.perf_counter() - tic

                ctx = self.planner.context(grid.decision_times[steps], coef, view, executed,
                                           _shift(previous, prev_exec, length),
                                           None if previous is None else previous.prices,
                                           None if previous is None else previous.look_prices)
                tic = time.perf_counter()
                schedule = self.planner.plan(ctx)
                timers["planning_s"] += time.perf_counter() - tic

                tic = time.perf_counter()
                ex_steps = steps[:executed]
                outcome = self.feasibility.realise(
                    schedule.allocation[:, :, :executed], view, t_meas[:executed], world.observer_states[:, ex_steps],
                    world.truth_states[:, ex_steps], last_truth,
                )
                timers["visibility_s"] += time.perf_counter() - tic

                tic = time.perf_counter()
                exec_plan = outcome.executed
                w_means, w_covs, refresh = self.filters.execute(exec_plan, s, t_meas, fc, world,
                                                                outcome.sigma_scale)
                timers["filtering_s"] += time.perf_counter() - tic - refresh
                timers["integration_s"] += refresh

                record = PlannerRecord(
                    window=window,
                    start_step=s,
                    steps=length,
                    executed_steps=executed,
                    t_start=float(grid.decision_times[s]),
                    t_eval=t_eval,
                    status=schedule.status,
                    objective=float(schedule.objective),
                    bound=None if schedule.bound is None else float(schedule.bound),
                    gap=None if schedule.gap is None else float(schedule.gap),
                    wall_time_s=float(schedule.wall_time_s),
                    backend=schedule.backend,
                    relaxed=dict(schedule.relaxed),
                    iterations=_iterations(schedule),
                )
                window_record = WindowRecord(window, ex_steps, ctx, schedule, exec_plan, w_means, w_covs,
                                             exec_plan.sum(axis=0), record)
                history.add(window_record, coef.projected, coef.measurement, world.truth_states[:, ex_steps])
                if self.feasibility.active:  # what a feasibility model records; nothing to keep without one
                    views.append(view)
                    executions.append(outcome)
                last = s + executed - 1
                t_last = float(grid.measurement_times[last])
                last_estimate = Previous(t_last, world.observer_states[:, last], w_means[:, -1], exec_plan[:, :, -1])
                last_truth = Previous(t_last, world.observer_states[:, last], world.truth_states[:, last],
                                      exec_plan[:, :, -1])
                s += executed
                window += 1
                previous, prev_exec = schedule, executed
                world.noise.forget_before(s)
                for rec in self.recorders:
                    rec.window(window_record, world)
        except KeyboardInterrupt:
            interrupted = True
        timers["total_s"] = time.perf_counter() - start_wall
        if not self.feasibility.active:
            del timers["visibility_s"]
        return history.result(self.filters.information(), timers, interrupted,
                              self.feasibility.record(views, executions))
