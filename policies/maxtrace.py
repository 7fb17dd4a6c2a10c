"""Predictive max-trace tasking: maximise sum_ijk u_ijk tr(I_ij(t_eval, t_k')) (paper, max total info).

Constraints: at most one target per observer and step, at least ``n_min`` counted looks per target
(penalised slack when impossible), mask, slew conflicts. Without slew conflicts the constraint
matrix is a bipartite transportation structure (totally unimodular): the direct path solves it
exactly as an assignment problem (:mod:`policies.slots`), and the Pyomo path as an LP with simplex
(integral; checked, with a MIP re-solve should a user's constraint make it fractional). With slew
conflicts both paths solve the MIP.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from policies.base import PlanningContext, Schedule, missing_looks
from policies.highs_direct import allocation_from, build_program, solve_program
from policies.objectives import MAX_TRACE, Objective
from policies.result import finish
from policies.slots import assign_with_minimum_looks, slot_data, to_allocation
from policies.solver_options import check_options, use_pyomo


@dataclass(frozen=True)
class PredictiveMaxPolicy:
    """Max-trace tasking.

    Options:
        backend: "auto" (Pyomo up to ``pyomo_max_vars`` look variables, direct above), "pyomo", "direct".
        time_limit_s: solver time limit, s.
        mip_rel_gap: relative gap at which a MIP solve stops (LP/assignment paths are exact).
        threads: HiGHS threads.
        pyomo_max_vars: size threshold of ``auto``.
    """

    backend: str = "auto"
    time_limit_s: float = 60.0
    mip_rel_gap: float = 1e-6
    threads: int = 1
    pyomo_max_vars: int = 20_000
    objective: ClassVar[Objective] = MAX_TRACE

    def __post_init__(self) -> None:
        check_options(self.backend, self.time_limit_s, self.mip_rel_gap, self.threads, self.pyomo_max_vars)

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Solve the max-trace program of ``ctx``."""
        t0 = time.perf_counter()
        data = slot_data(ctx)
        slew = ctx.conflicts() is not None
        if use_pyomo(self.backend, ctx, self.pyomo_max_vars):
            return self._plan_pyomo(ctx, data, slew, t0)
        if not slew:
            assign = assign_with_minimum_looks(data.c, data.allowed, data.counted, ctx.n_min)
            alloc = to_allocation(assign, ctx.shape)
            solve_s = time.perf_counter() - t0
            return finish(
                ctx, alloc, objective=self.objective, bound=self.objective.value(alloc, ctx), mip_rel_gap=self.mip_rel_gap, timed_out=False,
                backend="direct-assignment", t_start=t0, timings={"build_s": 0.0, "solve_s": solve_s},
            )
        program = build_program(ctx, self.objective.linear_form(data))
        t1 = time.perf_counter()
        res = solve_program(program, time_limit_s=self.time_limit_s, mip_rel_gap=self.mip_rel_gap, threads=self.threads)
        alloc = None if res.x is None else allocation_from(program, res.x, ctx.shape)
        bound = np.inf
        if alloc is not None and np.isfinite(res.bound):
            bound = (-res.bound + program.penalty * missing_looks(alloc, ctx)) * data.scale
        return finish(
            ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=res.time_limit_hit,
            backend="direct-highs", t_start=t0, timings={"build_s": t1 - t0, "solve_s": res.solve_s},
        )

    def _plan_pyomo(self, ctx: PlanningContext, data, slew: bool, t0: float) -> Schedule:
        from policies.pyomo_model import build_model, solve

        relax = not slew
        form = self.objective.linear_form(data)
        model = build_model(ctx, data, form, relax=relax, name="predictive-max")
        t1 = time.perf_counter()
        res = solve(model, ctx.shape, time_limit_s=self.time_limit_s, mip_rel_gap=self.mip_rel_gap, threads=self.threads)
        if relax and res.allocation is not None and res.fractional > 1e-6:
            relax = False
            model = build_model(ctx, data, form, relax=False, name="predictive-max")
            left = max(self.time_limit_s - (time.perf_counter() - t0), 1e-3)
            res = solve(model, ctx.shape, time_limit_s=left, mip_rel_gap=self.mip_rel_gap, threads=self.threads)
        bound = np.inf
        if res.allocation is not None and relax and res.fractional <= 1e-6 and res.termination == "convergenceCriteriaSatisfied":
            bound = self.objective.value(res.allocation, ctx)  # an LP solved to optimality
        elif res.allocation is not None and np.isfinite(res.bound):
            bound = (res.bound + float(model.penalty.value) * missing_looks(res.allocation, ctx)) * data.scale
        return finish(
            ctx, res.allocation, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap,
            timed_out=res.termination == "maxTimeLimit", backend="pyomo", t_start=t0,
            timings={"build_s": t1 - t0, "solve_s": res.solve_s},
        )
