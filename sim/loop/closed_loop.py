"""The closed-loop receding horizon: plan W steps, execute E, update the filters, re-plan.

Per window starting at mission step s (L = min(W, K - s) steps, E' = min(E, L) executed):

1. Forecast each target's *estimate* (never the truth) from its filter's epoch over the window's
   measurement times t_k' and the evaluation time t_eval (window end t_{s+L}, or the mission end),
   one integration with STMs per target.
2. Coefficients along the forecasts: c_projected[i, j, k] = tr(I_ij(t_eval, t_k')) and the myopic
   c_measurement (:func:`sim.kernels.information.coefficient_tensor`); each target's current information
   projected to t_eval, tr(Phi(t_e, t_eval)^T Lambda Phi(t_e, t_eval)), is the max-min prior.
3. The policy plans on a :class:`~policies.base.PlanningContext` with ``executed_steps=E'`` (so n_min
   binds on the steps actually executed) and the previous schedule shifted as warm start.
4. The first E' steps are executed: each target looked at in step k is predicted to t_k' (reusing
   the forecast while the filter has not changed since it) and updated with every look of that
   step; after an update its forecast is redone from the posterior over the rest of the executed
   steps, so between updates rows come from one integration. Each executed step leaves one row per
   target (mean and covariance after that step's updates, or predicted).

Recorders (:class:`Recorder`) see the world once and every window (issue 7's recording plugs in
here). With a feasibility model (:class:`~sim.loop.feasibility.Realism`, issue 8) the policy plans on the
mask and slew conflicts evaluated along the forecasts (faint targets' coefficients use the scaled
noise), and the executed looks are those the model allows on the *truth* (see :mod:`sim.loop.feasibility`);
why looks were impossible is kept in :attr:`LoopResult.visibility`. Without one the kernel is never
called. Ctrl-C stops the loop at the end of the last completed
window: the result is returned with ``interrupted=True`` and holds every completed step.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np

from policies.base import PlanningContext, Policy, Schedule
from sim.estimation.base import Estimator
from sim.kernels.information import coefficient_tensor, symplectic_inverse
from sim.kernels.process_noise import ProcessNoise, process_covariance
from sim.kernels.propagate import propagate
from sim.kernels.visibility import REASONS
from sim.loop.feasibility import Previous, Realism, VisibilityRecord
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


class Recorder(Protocol):
    """Observer of a running loop (progress display, run recording)."""

    def start(self, world: World, settings: LoopSettings) -> None:
        """Called once before the first window."""
        ...

    def window(self, record: WindowRecord, world: World) -> None:
        """Called after each executed window."""
        ...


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


def window_count(total_steps: int, execute_steps: int) -> int:
    """Number of windows of a mission of ``total_steps`` executing ``execute_steps`` per window."""
    return -(-int(total_steps) // int(execute_steps))


def _shift(previous: Schedule | None, executed: int, steps: int) -> np.ndarray | None:
    """The previous schedule's unexecuted tail moved onto the new window ``(M, N, steps)``."""
    if previous is None:
        return None
    tail = previous.allocation[:, :, executed:]
    warm = np.zeros(tail.shape[:2] + (steps,), dtype=bool)
    n = min(steps, tail.shape[2])
    warm[:, :, :n] = tail[:, :, :n]
    return warm


class _Track:
    """A filter's forecast since its last change: states and STMs Phi(t, t_anchor) at some mission steps."""

    def __init__(self, est: Estimator, first_step: int, states: np.ndarray, stms: np.ndarray) -> None:
        self.time = est.time
        self.first = first_step
        self.states = states
        self.stms = stms
        self.covariance = est.covariance

    def at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        idx = step - self.first
        return self.states[idx], self.stms[idx]


def run_loop(
    world: World,
    estimators: Sequence[Estimator],
    policy: Policy,
    settings: LoopSettings,
    *,
    process_noise: ProcessNoise | None = None,
    recorders: Sequence[Recorder] = (),
    visibility: Realism | None = None,
) -> LoopResult:
    """Run the receding horizon over the whole mission grid of ``world``.

    Args:
        world: truth, observers and measurements; estimators: one per target, at ``world.grid.t0``.
        policy: any registered policy; settings: W, E, evaluation time, n_min.
        process_noise: the filters' process-noise model (used for predicted covariances between updates).
        recorders: notified once at the start and after every window.
        visibility: the feasibility model, or None (every look allowed, the kernel never called).
    """
    grid = world.grid
    m, n, k_total = len(world.observers), len(world.targets), grid.steps
    if len(estimators) != n:
        raise ValueError(f"need one estimator per target ({n}), got {len(estimators)}")
    t_meas_all = grid.measurement_times
    t_dec_all = grid.decision_times
    sigma = world.sigma_rad
    dt = world.exposure_tu
    means = np.zeros((n, k_total, 6))
    covs = np.zeros((n, k_total, 6, 6))
    looks = np.zeros((n, k_total), dtype=np.int64)
    alloc_all = np.zeros((m, n, k_total), dtype=bool)
    info_all = np.zeros((m, n, k_total))
    info_meas_all = np.zeros((m, n, k_total))
    records: list[PlannerRecord] = []
    timers = {"integration_s": 0.0, "coefficients_s": 0.0, "planning_s": 0.0, "filtering_s": 0.0}
    if visibility is not None:
        timers["visibility_s"] = 0.0
        n_reasons = len(REASONS)
        vis_reasons = np.zeros((n_reasons, m, n, k_total), dtype=bool)
        vis_planned = np.zeros((m, n, k_total), dtype=bool)
        vis_drop_mask = np.zeros((m, n, k_total), dtype=bool)
        vis_drop_slew = np.zeros((m, n, k_total), dtype=bool)
        vis_scale = None if visibility.model.noise_ref_magnitude is None else np.ones((m, n, k_total))
    start_wall = time.perf_counter()
    for rec in recorders:
        rec.start(world, settings)
    s, window, previous, prev_exec, interrupted = 0, 0, None, 0, False
    try:
        while s < k_total:
            length = min(settings.window_steps, k_total - s)
            executed = min(settings.execute_steps, length)
            steps = np.arange(s, s + length)
            t_meas = t_meas_all[steps]
            t_eval = float(grid.decision_time(s + length)) if settings.evaluation == "window_end" else grid.end_time

            tic = time.perf_counter()
            fc_states = np.empty((n, length, 6))
            fc_stms = np.empty((n, length, 6, 6))
            fc_eval = np.empty((n, 6, 6))
            tracks: list[_Track] = []
            for j, est in enumerate(estimators):
                traj = propagate(est.mean, np.append(t_meas, t_eval), est.time, stm=True)
                assert traj.stms is not None
                fc_states[j], fc_stms[j], fc_eval[j] = traj.states[:-1], traj.stms[:-1], traj.stms[-1]
                tracks.append(_Track(est, s, fc_states[j], fc_stms[j]))
            timers["integration_s"] += time.perf_counter() - tic

            obs = world.observer_states[:, steps]
            sig = sigma[:, None, None]
            view = None
            if visibility is not None:
                tic = time.perf_counter()
                prev_est = None if s == 0 else Previous(
                    float(t_meas_all[s - 1]), world.observer_states[:, s - 1], means[:, s - 1], alloc_all[:, :, s - 1]
                )
                view = visibility.plan_view(t_meas, obs, fc_states, prev_est)
                if view.sigma_scale is not None:
                    sig = sig * view.sigma_scale
                timers["visibility_s"] += time.perf_counter() - tic

            tic = time.perf_counter()
            c_proj = coefficient_tensor(obs, fc_states, fc_stms, fc_eval, sig, dt)
            c_meas = coefficient_tensor(obs, fc_states, None, None, sig, dt, at_measurement=True)
            back = symplectic_inverse(fc_eval)  # Phi(t_e, t_eval)
            info_now = np.stack([est.information for est in estimators])
            prior = np.trace(np.swapaxes(back, -1, -2) @ info_now @ back, axis1=-2, axis2=-1)
            timers["coefficients_s"] += time.perf_counter() - tic

            allowed = None if view is None else view.allowed
            ctx = PlanningContext(
                times=t_dec_all[steps],
                c_projected=c_proj,
                c_measurement=c_meas,
                prior_trace=np.maximum(prior, 0.0),
                allowed=allowed,
                n_min=settings.n_min,
                slew_conflicts=None if view is None else view.slew_conflicts,
                executed_steps=executed,
                warm_start=_shift(previous, prev_exec, length),
            )
            tic = time.perf_counter()
            schedule = policy.plan(ctx)
            timers["planning_s"] += time.perf_counter() - tic
            plan = schedule.allocation
            look_scale = None
            if visibility is not None:
                tic = time.perf_counter()
                ex_steps = steps[:executed]
                prev_true = None if s == 0 else Previous(
                    float(t_meas_all[s - 1]), world.observer_states[:, s - 1], world.truth_states[:, s - 1], alloc_all[:, :, s - 1]
                )
                assert allowed is not None
                planned = plan[:, :, :executed] & allowed[:, :, :executed]
                outcome = visibility.execute(
                    planned, t_meas_all[ex_steps], world.observer_states[:, ex_steps], world.truth_states[:, ex_steps], prev_true
                )
                plan = outcome.executed
                sl = slice(s, s + executed)
                vis_reasons[:, :, :, sl] = outcome.reasons
                vis_planned[:, :, sl] = allowed[:, :, :executed]
                vis_drop_mask[:, :, sl], vis_drop_slew[:, :, sl] = outcome.dropped_mask, outcome.dropped_slew
                look_scale = outcome.sigma_scale
                if vis_scale is not None and look_scale is not None:
                    vis_scale[:, :, sl] = look_scale
                timers["visibility_s"] += time.perf_counter() - tic

            tic = time.perf_counter()
            w_means = np.empty((n, executed, 6))
            w_covs = np.empty((n, executed, 6, 6))
            w_looks = plan[:, :, :executed].sum(axis=0)
            refresh = 0.0
            for k in range(executed):
                g = s + k
                for j, est in enumerate(estimators):
                    track = tracks[j]
                    who = np.flatnonzero(plan[:, j, k])
                    if who.size == 0:
                        state, stm = track.at(g)
                        q = process_covariance(process_noise, float(t_meas[k]) - track.time)
                        cov = stm @ track.covariance @ stm.T
                        w_means[j, k], w_covs[j, k] = state, cov if q is None else cov + q
                        continue
                    est.predict(float(t_meas[k]), track.at(g) if est.time == track.time else None)
                    for i in who:
                        if look_scale is None:
                            est.update(world.measurement(int(i), j, g), world.observer_states[i, g], float(sigma[i]), dt)
                        else:
                            scale = float(look_scale[i, j, k])
                            z = world.measurement(int(i), j, g, sigma_scale=scale)
                            est.update(z, world.observer_states[i, g], float(sigma[i]) * scale, dt)
                    w_means[j, k], w_covs[j, k] = est.mean, est.covariance
                    if k + 1 < executed:
                        t_ref = time.perf_counter()
                        rest = t_meas[k + 1 : executed]
                        traj = propagate(est.mean, rest, est.time, stm=True)
                        assert traj.stms is not None
                        tracks[j] = _Track(est, g + 1, traj.states, traj.stms)
                        refresh += time.perf_counter() - t_ref
            elapsed = time.perf_counter() - tic
            timers["filtering_s"] += elapsed - refresh
            timers["integration_s"] += refresh

            exec_plan = plan[:, :, :executed]
            sl = slice(s, s + executed)
            means[:, sl], covs[:, sl], looks[:, sl] = w_means, w_covs, w_looks
            alloc_all[:, :, sl] = exec_plan
            info_all[:, :, sl] = np.where(exec_plan, c_proj[:, :, :executed], 0.0)
            info_meas_all[:, :, sl] = np.where(exec_plan, c_meas[:, :, :executed], 0.0)
            record = PlannerRecord(
                window=window,
                start_step=s,
                steps=length,
                executed_steps=executed,
                t_start=float(t_dec_all[s]),
                t_eval=t_eval,
                status=schedule.status,
                objective=float(schedule.objective),
                bound=None if schedule.bound is None else float(schedule.bound),
                gap=None if schedule.gap is None else float(schedule.gap),
                wall_time_s=float(schedule.wall_time_s),
                backend=schedule.backend,
                relaxed=dict(schedule.relaxed),
            )
            records.append(record)
            window_record = WindowRecord(
                window, np.arange(s, s + executed), ctx, schedule, exec_plan, w_means, w_covs, w_looks, record
            )
            s += executed
            window += 1
            previous, prev_exec = schedule, executed
            world.noise.forget_before(s)
            for rec in recorders:
                rec.window(window_record, world)
    except KeyboardInterrupt:
        interrupted = True
    done = s
    timers["total_s"] = time.perf_counter() - start_wall
    vis_record = None
    if visibility is not None:
        vis_record = VisibilityRecord(
            vis_reasons[..., :done], vis_planned[..., :done], vis_drop_mask[..., :done], vis_drop_slew[..., :done],
            None if vis_scale is None else vis_scale[..., :done],
        )
    return LoopResult(
        steps_done=done,
        means=means[:, :done],
        covariances=covs[:, :done],
        looks=looks[:, :done],
        allocation=alloc_all[:, :, :done],
        look_information=info_all[:, :, :done],
        look_information_measurement=info_meas_all[:, :, :done],
        planner=tuple(records),
        final_information=np.stack([est.information for est in estimators]),
        timings=timers,
        interrupted=interrupted,
        visibility=vis_record,
    )

