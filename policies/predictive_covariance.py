"""Predictive covariance-aware tasking (:mod:`policies.covariance` objectives, :mod:`policies.frank_wolfe`
solves) and the Stone Soup-style ``greedy-covariance`` baseline.

Registered ids: ``predictive-logdet`` (sum of log det at t_eval), ``predictive-maxmin-logdet`` (worst
target's log det at t_eval), ``predictive-position`` (sum of position-covariance traces, averaged over
the window's steps), ``predictive-minmax-position`` (largest position-covariance trace, averaged over
the window's steps), ``greedy-covariance``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from policies.base import PlanningContext, Schedule, deficits
from policies.covariance import LOGDET_MIN, LOGDET_SUM, POSITION_MAX, POSITION_SUM, CovarianceObjective, look_information
from policies.frank_wolfe import best_schedule, block_starts, frank_wolfe, greedy_slots, local_search, round_schedule
from policies.incremental_greedy import incremental_greedy
from policies.myopic import repair_min_looks
from policies.result import finish

SOLVERS = ("frank-wolfe", "greedy")
TARGETS = ("all", "observable")


@dataclass(frozen=True)
class PredictiveCovariancePolicy:
    """Maximise a covariance-aware objective with a certified bound (see :mod:`policies.frank_wolfe`).

    The plan: the slot greedy (:func:`policies.incremental_greedy.incremental_greedy`), Frank-Wolfe
    from it (the certified bound), the best of the greedy, the rounded relaxation, the best linear-step
    vertex and the previous window's shifted schedule (when the context has one), then the local search.
    On the paper scenario the local search is what improves the schedule (the greedy with 20 moves
    matches 20 iterations with 20 moves); the iterations tighten the bound.

    Options:
        solver: "frank-wolfe" (certified: bound and gap reported) or "greedy" (the slot greedy alone,
            no bound).
        time_limit_s: optional wall-clock safety net of the plan, s (Frank-Wolfe takes at most 70% of it);
            None (the default): the iteration and move budgets alone decide, so results do not depend on load.
        rel_gap: relative Frank-Wolfe gap at which the relaxation stops.
        max_iterations: Frank-Wolfe iterations at most.
        max_moves: single-slot moves of the local search (0: none).
        warm_greedy: when the context has the previous window's shifted schedule, the greedy keeps its
            admissible looks and chooses only the other slots (the steps the previous plan covered cost
            one update per look instead of every candidate's gain, and the local search starts from a
            schedule it already improved). Off by default: on the paper scenario it plans faster but
            leaves the step-averaged worst position sigma slightly larger.
        targets: "all" (every target enters the objective) or "observable" (only the targets with at
            least one admissible look in the window: the others' posteriors do not depend on the
            schedule, and in a ``min`` aggregate one of them being the worst makes the objective flat
            in every look). With "observable" the window is planned on those targets alone, and the
            schedule's objective, bound and gap are those of their aggregate.
        block_lengths: lengths b (steps) of the block starts tried before the local search in a
            window with slew conflicts (:func:`policies.frank_wolfe.block_starts`: one observer on one
            target for the window's first b steps); () for none. They reach a target that slew
            conflicts isolate from every other target, which single-slot moves cannot; without slew
            conflicts every single-slot move is open, so they are not tried.
    """

    solver: str = "frank-wolfe"
    time_limit_s: float | None = None
    rel_gap: float = 1e-3
    max_iterations: int = 10
    max_moves: int = 20
    warm_greedy: bool = False
    targets: str = "all"
    block_lengths: tuple[int, ...] = (2, 5, 10, 20)
    objective: ClassVar[CovarianceObjective] = LOGDET_SUM
    needs_look_information: ClassVar[bool] = True

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise ValueError(f"solver: {self.solver!r} is not one of {SOLVERS}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise ValueError(f"time_limit_s: must be > 0, got {self.time_limit_s!r}")
        if not 0 <= self.rel_gap < 1:
            raise ValueError(f"rel_gap: must be in [0, 1), got {self.rel_gap!r}")
        if isinstance(self.max_iterations, bool) or int(self.max_iterations) < 1:
            raise ValueError(f"max_iterations: must be >= 1, got {self.max_iterations!r}")
        if isinstance(self.max_moves, bool) or int(self.max_moves) < 0:
            raise ValueError(f"max_moves: must be >= 0, got {self.max_moves!r}")
        if not isinstance(self.warm_greedy, bool):
            raise TypeError(f"warm_greedy: must be true or false, got {self.warm_greedy!r}")
        if self.targets not in TARGETS:
            raise ValueError(f"targets: {self.targets!r} is not one of {TARGETS}")
        lengths = tuple(self.block_lengths)
        if any(isinstance(b, bool) or not isinstance(b, int) or b < 1 for b in lengths):
            raise ValueError(f"block_lengths: must be integers >= 1, got {self.block_lengths!r}")
        object.__setattr__(self, "block_lengths", lengths)

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Greedy start, Frank-Wolfe bound from it, rounding, repair and local search (or the greedy alone),
        on the observable targets alone when ``targets`` says so and some target has no admissible look."""
        look_information(ctx)
        keep = ctx.allowed.any(axis=(0, 2))
        if self.targets == "all" or keep.all() or not keep.any():
            return self._plan(ctx)
        t0 = time.perf_counter()
        part = self._plan(restrict_targets(ctx, keep))
        alloc = np.zeros(ctx.shape, bool)
        alloc[:, keep] = part.allocation
        return dataclasses.replace(part, allocation=alloc, relaxed=deficits(alloc, ctx), wall_time_s=time.perf_counter() - t0)

    def _plan(self, ctx: PlanningContext) -> Schedule:
        t0 = time.perf_counter()
        obj = self.objective
        greedy = repair_min_looks(incremental_greedy(ctx, obj, ctx.warm_start if self.warm_greedy else None), ctx)
        if self.solver == "greedy":
            value = obj.value(greedy, ctx)
            return Schedule(
                greedy, "heuristic", value, relaxed=deficits(greedy, ctx), wall_time_s=time.perf_counter() - t0,
                backend="greedy", timings={"solve_s": time.perf_counter() - t0},
            )
        t1 = time.perf_counter()
        limit = math.inf if self.time_limit_s is None else float(self.time_limit_s)
        deadline = t0 + limit
        fw = frank_wolfe(ctx, obj, rel_gap=self.rel_gap, max_iterations=int(self.max_iterations),
                         deadline=t0 + 0.7 * limit, start=greedy)
        t2 = time.perf_counter()
        starts = [greedy, round_schedule(ctx, fw.x + 1e-12)] + [round_schedule(ctx, v + 1e-12 * fw.x) for v in fw.vertices]
        if ctx.warm_start is not None:
            starts.append(round_schedule(ctx, ctx.warm_start + 1e-12 * fw.x))
        best = best_schedule(ctx, obj, starts)
        if self.block_lengths and ctx.conflicts() is not None:
            best = best_schedule(ctx, obj, [best] + block_starts(ctx, best, self.block_lengths))
        if self.max_moves:
            best = local_search(ctx, obj, best, deadline, int(self.max_moves))
        t3 = time.perf_counter()
        timings = {"greedy_s": t1 - t0, "frank_wolfe_s": t2 - t1, "rounding_s": t3 - t2,
                   "iterations": float(fw.iterations), "relaxed": fw.relaxed}
        return finish(
            ctx, best, objective=obj, bound=fw.bound, mip_rel_gap=self.rel_gap, timed_out=time.perf_counter() >= deadline,
            backend="frank-wolfe", t_start=t0, timings=timings,
        )


@dataclass(frozen=True)
class PredictiveLogdetPolicy(PredictiveCovariancePolicy):
    """D-optimal: maximise sum_j log det Lambda_j(t_eval) (reported as the mutual information, nats)."""

    objective: ClassVar[CovarianceObjective] = LOGDET_SUM


@dataclass(frozen=True)
class PredictiveMaxMinLogdetPolicy(PredictiveCovariancePolicy):
    """Max-min D-optimal: maximise the worst target's log det Lambda_j(t_eval)."""

    objective: ClassVar[CovarianceObjective] = LOGDET_MIN


@dataclass(frozen=True)
class PredictivePositionPolicy(PredictiveCovariancePolicy):
    """A-optimal on position: minimise the window's step average of sum_j tr P_j[:3, :3](t_k')."""

    objective: ClassVar[CovarianceObjective] = POSITION_SUM


@dataclass(frozen=True)
class PredictiveMinMaxPositionPolicy(PredictiveCovariancePolicy):
    """Min-max A-optimal on position: minimise the window's step average of max_j tr P_j[:3, :3](t_k')."""

    objective: ClassVar[CovarianceObjective] = POSITION_MAX


def restrict_targets(ctx: PlanningContext, keep: np.ndarray) -> PlanningContext:
    """The window on the targets ``keep`` ``(N,)`` bool alone (every per-target array sliced; a previous
    schedule's looks at the others dropped)."""
    info = look_information(ctx)
    conf = ctx.slew_conflicts
    return dataclasses.replace(
        ctx,
        c_projected=ctx.c_projected[:, keep],
        c_measurement=None if ctx.c_measurement is None else ctx.c_measurement[:, keep],
        prior_trace=None if ctx.prior_trace is None else ctx.prior_trace[keep],
        allowed=ctx.allowed[:, keep],
        slew_conflicts=None if conf is None else conf[..., keep, :][..., keep],
        warm_start=None if ctx.warm_start is None else ctx.warm_start[:, keep],
        warm_prices=None if ctx.warm_prices is None else ctx.warm_prices[keep],
        warm_look_prices=None if ctx.warm_look_prices is None else ctx.warm_look_prices[keep],
        look_information=dataclasses.replace(
            info, factors=info.factors[:, keep], prior=info.prior[keep],
            backward_stms=None if info.backward_stms is None else info.backward_stms[keep],
        ),
    )


def _position_trace(cov: np.ndarray) -> np.ndarray:
    return np.trace(cov[..., :3, :3], axis1=-2, axis2=-1)


@dataclass(frozen=True)
class GreedyCovariancePolicy:
    """Stone Soup-style uncertainty-reward greedy: each step, each observer in turn takes the look that
    most reduces its target's position-covariance trace at the measurement time t_k', given the looks
    already chosen (covariances from the information at t_eval mapped back by Phi_j(t_k', t_eval));
    then n_min is repaired with the fewest changes. No options."""

    needs_look_information: ClassVar[bool] = True

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Greedy on the position-covariance reduction at the measurement times."""
        t0 = time.perf_counter()
        info = look_information(ctx)
        if info.backward_stms is None:
            raise ValueError("greedy-covariance needs PlanningContext.look_information.backward_stms")
        stms = info.backward_stms

        def score(lam: np.ndarray, i: int, k: int, js: np.ndarray) -> np.ndarray:
            phi = stms[js, k]
            fb = info.factors[i, js, k]
            before = phi @ np.linalg.inv(lam[js]) @ np.swapaxes(phi, -1, -2)
            after = phi @ np.linalg.inv(lam[js] + fb @ np.swapaxes(fb, -1, -2)) @ np.swapaxes(phi, -1, -2)
            return _position_trace(before) - _position_trace(after)

        alloc = repair_min_looks(greedy_slots(ctx, score), ctx)
        return Schedule(
            alloc, "heuristic", float(np.sum(ctx.c_projected[alloc])), relaxed=deficits(alloc, ctx),
            wall_time_s=time.perf_counter() - t0, backend="greedy-covariance",
        )
