"""Predictive max-trace tasking: maximise sum_ijk u_ijk tr(I_ij(t_eval, t_k')) (paper, max total info).

Constraints: at most one target per observer and step, at least ``n_min`` counted looks per target
(penalised slack when impossible), mask, slew conflicts. Without slew conflicts the constraint
matrix is a bipartite transportation structure (totally unimodular): the direct path solves it
exactly as an assignment problem (:mod:`policies.slots`), and the Pyomo path as an LP with simplex
(integral; checked, with a MIP re-solve should a user's constraint make it fractional). With slew
conflicts the direct path prices the minimum looks and solves one longest-path dynamic program per
observer (:mod:`policies.slew_dp`), certifying a gap by the dual bound; only when that gap stays above
``mip_rel_gap`` after ``rounds`` rounds does the MIP run (within ``node_limit`` nodes, started from
the best schedule). The Pyomo path solves the MIP. Budgets: :mod:`policies.budget`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from policies.base import PlanningContext, Schedule, missing_looks
from policies.budget import DEFAULT_NODE_LIMIT, DEFAULT_ROUNDS, Clock
from policies.highs_direct import allocation_from, build_program, solve_program, start_vector
from policies.objectives import MAX_TRACE, LinearObjective
from policies.result import finish
from policies.slew_dp import max_trace_lagrangian
from policies.slots import assign_with_minimum_looks, slot_data, to_allocation
from policies.solver_options import check_options, use_pyomo


@dataclass(frozen=True)
class PredictiveMaxPolicy:
    """Max-trace tasking.

    Options:
        backend: "auto" (Pyomo up to ``pyomo_max_vars`` look variables, direct above), "pyomo", "direct".
        time_limit_s: wall-clock safety net, s, or None (no cap; results decided by work only).
        mip_rel_gap: relative gap at which a MIP or Lagrangian solve stops (LP/assignment paths are exact).
        threads: HiGHS threads.
        pyomo_max_vars: size threshold of ``auto``.
        rounds: Lagrangian rounds of the slew-aware direct path.
        node_limit: branch-and-bound nodes of a MIP solve.
    """

    backend: str = "auto"
    time_limit_s: float | None = None
    mip_rel_gap: float = 1e-6
    threads: int = 1
    pyomo_max_vars: int = 20_000
    rounds: int = DEFAULT_ROUNDS
    node_limit: int = DEFAULT_NODE_LIMIT
    objective: ClassVar[LinearObjective] = MAX_TRACE

    def __post_init__(self) -> None:
        check_options(
            self.backend, self.time_limit_s, self.mip_rel_gap, self.threads, self.pyomo_max_vars, self.rounds, self.node_limit
        )

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Solve the max-trace program of ``ctx``."""
        t0 = time.perf_counter()
        clock = Clock(self.time_limit_s, t0)
        data = slot_data(ctx)
        slew = ctx.conflicts() is not None
        if use_pyomo(self.backend, ctx, self.pyomo_max_vars):
            return self._plan_pyomo(ctx, data, slew, t0, clock)
        if not slew:
            assign = assign_with_minimum_looks(data.c, data.allowed, data.counted, ctx.n_min)
            alloc = to_allocation(assign, ctx.shape)
            solve_s = time.perf_counter() - t0
            return finish(
                ctx, alloc, objective=self.objective, bound=self.objective.value(alloc, ctx), mip_rel_gap=self.mip_rel_gap, timed_out=False,
                backend="direct-assignment", t_start=t0, timings={"build_s": 0.0, "solve_s": solve_s},
            )
        return self._plan_slew(ctx, data, t0, clock)

    def _plan_slew(self, ctx: PlanningContext, data, t0: float, clock: Clock) -> Schedule:
        """Slew conflicts, direct path: the Lagrangian dynamic program, then the MIP if the gap stays open."""
        m, n, l_steps = ctx.shape
        c = data.c.reshape(m, l_steps, n).transpose(0, 2, 1)
        form = self.objective.linear_form(data)
        lag = max_trace_lagrangian(
            c, ctx.allowed, ctx.conflicts(), ctx.counted_steps(), ctx.n_min, form.penalty(ctx.shape),
            rounds=self.rounds, rel_gap=self.mip_rel_gap,
        )
        alloc = lag.allocation
        bound = lag.bound * data.scale
        t1 = time.perf_counter()
        timings = {"heuristic_s": t1 - t0, "cg_iterations": float(lag.rounds)}
        if lag.gap <= self.mip_rel_gap or self.node_limit == 0 or clock.expired():
            return finish(
                ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=clock.fired,
                backend="direct-dp", t_start=t0, timings=timings,
            )
        program = build_program(ctx, form)
        t2 = time.perf_counter()
        res = solve_program(
            program, time_limit_s=clock.left(), mip_rel_gap=self.mip_rel_gap, threads=self.threads,
            start=start_vector(program, alloc, data), node_limit=self.node_limit,
        )
        clock.note(res.time_limit_hit)
        timings.update(build_s=t2 - t1, solve_s=res.solve_s)
        if res.x is not None:
            mip_alloc = allocation_from(program, res.x, ctx.shape)
            if (-missing_looks(mip_alloc, ctx), self.objective.value(mip_alloc, ctx)) > (
                -missing_looks(alloc, ctx), self.objective.value(alloc, ctx)
            ):
                alloc = mip_alloc
        if np.isfinite(res.bound):
            bound = min(bound, (-res.bound + program.penalty * missing_looks(alloc, ctx)) * data.scale)
        return finish(
            ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=clock.fired,
            backend="direct-dp+highs", t_start=t0, timings=timings,
        )

    def _plan_pyomo(self, ctx: PlanningContext, data, slew: bool, t0: float, clock: Clock) -> Schedule:
        from policies.pyomo_model import build_model, solve

        relax = not slew
        form = self.objective.linear_form(data)
        model = build_model(ctx, data, form, relax=relax, name="predictive-max")
        t1 = time.perf_counter()
        opts = {"mip_rel_gap": self.mip_rel_gap, "threads": self.threads, "node_limit": self.node_limit}
        res = solve(model, ctx.shape, time_limit_s=clock.left(), **opts)
        if relax and res.allocation is not None and res.fractional > 1e-6:
            relax = False
            model = build_model(ctx, data, form, relax=False, name="predictive-max")
            res = solve(model, ctx.shape, time_limit_s=clock.left(), **opts)
        clock.note(res.termination == "maxTimeLimit")
        bound = np.inf
        if res.allocation is not None and relax and res.fractional <= 1e-6 and res.termination == "convergenceCriteriaSatisfied":
            bound = self.objective.value(res.allocation, ctx)  # an LP solved to optimality
        elif res.allocation is not None and np.isfinite(res.bound):
            bound = (res.bound + float(model.penalty.value) * missing_looks(res.allocation, ctx)) * data.scale
        return finish(
            ctx, res.allocation, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap,
            timed_out=clock.fired, backend="pyomo", t_start=t0,
            timings={"build_s": t1 - t0, "solve_s": res.solve_s},
        )
