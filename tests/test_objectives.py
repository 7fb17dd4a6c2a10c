"""The objective interface: max-trace and max-min as implementations, and a new linear objective
solved by the unchanged back ends (sparse HiGHS program and Pyomo model) to the exhaustive optimum."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
import pytest

from policies.base import PlanningContext, counted_looks, slew_violations, target_information
from policies.highs_direct import allocation_from, build_program, solve_program
from policies.objectives import MAX_MIN, MAX_TRACE, LinearForm, Objective
from policies.slots import SlotData, slot_data


def tiny_context(seed: int, m: int = 2, n: int = 3, l_steps: int = 3, **kw) -> PlanningContext:
    rng = np.random.default_rng(seed)
    c = 10.0 ** rng.uniform(6, 13, (m, n, l_steps))
    return PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, **kw)


def schedules(ctx: PlanningContext):
    """Every admissible schedule ``(M, N, L)`` bool of a tiny window (mask and slew honoured)."""
    m, n, l_steps = ctx.shape
    for choice in itertools.product(range(-1, n), repeat=m * l_steps):
        a = np.array(choice).reshape(m, l_steps)
        ii, kk = np.nonzero(a >= 0)
        jj = a[ii, kk]
        if not ctx.allowed[ii, jj, kk].all():
            continue
        alloc = np.zeros(ctx.shape, bool)
        alloc[ii, jj, kk] = True
        if not slew_violations(alloc, ctx):
            yield alloc


def exhaustive(ctx: PlanningContext, objective: Objective) -> tuple[int, float]:
    """(fewest missing looks, best objective among those) over every schedule."""
    best = None
    for alloc in schedules(ctx):
        miss = int(np.maximum(ctx.n_min - counted_looks(alloc, ctx), 0).sum())
        val = objective.value(alloc, ctx)
        if best is None or (-miss, val) > (-best[0], best[1]):
            best = (miss, val)
    return best


@dataclass(frozen=True)
class Blend:
    """A third linear objective: a tenth of the total trace plus the poorest target's information."""

    name: str = "blend"

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        return 0.1 * float(ctx.c_projected[allocation].sum()) + float(target_information(allocation, ctx).min())

    def linear_form(self, data: SlotData) -> LinearForm:
        return LinearForm(0.1 * data.c, data.c, data.prior)


def test_paper_objectives_are_objectives() -> None:
    ctx = tiny_context(0, prior_trace=np.array([1e12, 2e12, 3e12]))
    alloc = np.zeros(ctx.shape, bool)
    alloc[0, 1, 0] = alloc[1, 2, 2] = True
    for obj in (MAX_TRACE, MAX_MIN, Blend()):
        assert isinstance(obj, Objective)
    assert MAX_TRACE.value(alloc, ctx) == ctx.c_projected[0, 1, 0] + ctx.c_projected[1, 2, 2]
    assert MAX_MIN.value(alloc, ctx) == 1e12
    data = slot_data(ctx)
    assert not MAX_TRACE.linear_form(data).epigraph and MAX_MIN.linear_form(data).epigraph
    with pytest.raises(ValueError, match="needs weights"):
        LinearForm(None)


@pytest.mark.parametrize("case", ["plain", "prior", "mask", "slew", "n_min3"])
def test_new_linear_objective_solved_by_both_back_ends(case: str) -> None:
    pytest.importorskip("pyomo")
    from policies.pyomo_model import build_model, solve

    for seed in range(2):
        rng = np.random.default_rng(seed + 7)
        kw = {
            "prior": {"prior_trace": 10.0 ** rng.uniform(11, 13, 3)},
            "mask": {"allowed": rng.random((2, 3, 3)) < 0.6},
            "slew": {"slew_conflicts": rng.random((2, 3, 3)) < 0.4},
            "n_min3": {"n_min": 3},
        }.get(case, {})
        ctx = tiny_context(seed, **kw)
        miss, best = exhaustive(ctx, Blend())
        data = slot_data(ctx)
        form = Blend().linear_form(data)
        program = build_program(ctx, form)
        res = solve_program(program, time_limit_s=10, mip_rel_gap=0.0, threads=1)
        alloc = allocation_from(program, res.x, ctx.shape)
        assert int(np.maximum(ctx.n_min - counted_looks(alloc, ctx), 0).sum()) == miss
        assert Blend().value(alloc, ctx) == pytest.approx(best, rel=1e-9)
        model = build_model(ctx, data, form)
        out = solve(model, ctx.shape, time_limit_s=10, mip_rel_gap=0.0, threads=1)
        assert Blend().value(out.allocation, ctx) == pytest.approx(best, rel=1e-9)
