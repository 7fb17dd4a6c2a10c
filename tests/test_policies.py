"""Policies: exhaustive optima on tiny instances, backend agreement, LP integrality, conformance."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from policies.base import (
    LookInformation,
    PlanningContext,
    Schedule,
    counted_looks,
    make_policy,
    missing_looks,
    policy_ids,
    slew_violations,
    target_information,
)
from policies.highs_direct import allocation_from, build_program, solve_program
from policies.myopic import myopic_allocation, repair_min_looks
from policies.objectives import MAX_MIN, MAX_TRACE
from policies.slots import slot_data, to_allocation
from sim.errors import UserError


def _ctx(rng: np.random.Generator, m: int = 2, n: int = 3, l_steps: int = 3, **kw) -> PlanningContext:
    c = 10.0 ** rng.uniform(6, 13, (m, n, l_steps))
    return PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, **kw)


def exhaustive(ctx: PlanningContext, maxmin: bool) -> tuple[int, float]:
    """(fewest missing looks, best objective among those) over every schedule."""
    m, n, l_steps = ctx.shape
    best = None
    for choice in itertools.product(range(-1, n), repeat=m * l_steps):
        a = np.array(choice).reshape(m, l_steps)
        ii, kk = np.nonzero(a >= 0)
        jj = a[ii, kk]
        if not ctx.allowed[ii, jj, kk].all():
            continue
        alloc = np.zeros(ctx.shape, bool)
        alloc[ii, jj, kk] = True
        if slew_violations(alloc, ctx):
            continue
        miss = int(np.maximum(ctx.n_min - counted_looks(alloc, ctx), 0).sum())
        val = float(target_information(alloc, ctx).min()) if maxmin else float(ctx.c_projected[alloc].sum())
        if best is None or (-miss, val) > (-best[0], best[1]):
            best = (miss, val)
    return best


CASES = {
    "plain": {},
    "mask": {"allowed": "mask"},
    "prior": {"prior_trace": "prior"},
    "n_min3": {"n_min": 3},
    "executed": {"executed_steps": 1},
    "slew": {"slew_conflicts": "slew"},
    "infeasible_n_min": {"n_min": 3, "allowed": "mask"},
}


def _case(name: str, seed: int) -> PlanningContext:
    rng = np.random.default_rng(seed)
    kw = {}
    for key, val in CASES[name].items():
        if val == "mask":
            kw[key] = rng.random((2, 3, 3)) < 0.6
        elif val == "prior":
            kw[key] = 10.0 ** rng.uniform(11, 13, 3)
        elif val == "slew":
            kw[key] = rng.random((2, 3, 3)) < 0.4
        else:
            kw[key] = val
    return _ctx(rng, **kw)


@pytest.mark.parametrize("policy_id", ["predictive-max", "predictive-maxmin"])
@pytest.mark.parametrize("backend", ["direct", "pyomo"])
@pytest.mark.parametrize("case", list(CASES))
def test_predictive_equals_exhaustive(policy_id: str, backend: str, case: str) -> None:
    maxmin = policy_id == "predictive-maxmin"
    for seed in range(3):
        ctx = _case(case, seed)
        miss, best = exhaustive(ctx, maxmin)
        s = make_policy(policy_id, backend=backend, mip_rel_gap=0.0).plan(ctx)
        assert sum(s.relaxed.values()) == miss
        assert s.objective == pytest.approx(best, rel=1e-9, abs=1e-9 * max(abs(best), 1.0))
        if maxmin and miss:
            # the MIP's bound is on the penalised objective (penalty * missing looks - t), certified to HiGHS's
            # precision on that sum, ~1e-8 of it: on t alone, up to ~1e-5 here
            assert s.gap <= 1e-5
        else:
            assert s.status == "optimal"
        assert slew_violations(s.allocation, ctx) == 0
        assert np.all(ctx.allowed[s.allocation])


def test_infeasible_n_min_is_relaxed_and_reported() -> None:
    rng = np.random.default_rng(3)
    allowed = np.ones((2, 4, 3), bool)
    allowed[:, 3, :] = False  # target 3 can never be seen
    ctx = _ctx(rng, 2, 4, 3, allowed=allowed, n_min=1)
    for pid in ("predictive-max", "predictive-maxmin"):
        s = make_policy(pid).plan(ctx)
        assert dict(s.relaxed) == {3: 1}
        assert np.all(s.looks()[:3] >= 1)
    # too few slots: M * L < n_min * N
    ctx = _ctx(rng, 1, 4, 3, n_min=1)
    s = make_policy("predictive-max").plan(ctx)
    assert sum(s.relaxed.values()) == 1 and len(s.relaxed) == 1


def test_max_trace_lp_relaxation_is_integral() -> None:
    for seed in range(8):
        rng = np.random.default_rng(100 + seed)
        m, n, l_steps = rng.integers(2, 5), rng.integers(3, 9), rng.integers(4, 30)
        kw = {"n_min": int(rng.integers(1, 4)), "allowed": rng.random((m, n, l_steps)) < 0.8}
        if seed % 2:
            kw["executed_steps"] = int(rng.integers(1, l_steps))
        ctx = _ctx(rng, m, n, l_steps, **kw)
        data = slot_data(ctx)
        program = build_program(ctx, MAX_TRACE.linear_form(data))
        lp = solve_program(program, time_limit_s=10, mip_rel_gap=0.0, threads=1, relax=True)
        u = lp.x[: program.n_u]
        assert np.max(np.minimum(u, 1 - u)) < 1e-9
        exact = make_policy("predictive-max", backend="direct").plan(ctx)
        assert -lp.objective * data.scale == pytest.approx(
            exact.objective - program.penalty * sum(exact.relaxed.values()) * data.scale, rel=1e-9
        )


@pytest.mark.parametrize("policy_id", ["predictive-max", "predictive-maxmin"])
def test_pyomo_and_direct_agree(policy_id: str) -> None:
    for seed in range(3):
        rng = np.random.default_rng(200 + seed)
        ctx = _ctx(rng, 3, 5, 12, allowed=rng.random((3, 5, 12)) < 0.85, executed_steps=6,
                   prior_trace=10.0 ** rng.uniform(9, 12, 5))
        a = make_policy(policy_id, backend="direct", mip_rel_gap=0.0).plan(ctx)
        b = make_policy(policy_id, backend="pyomo", mip_rel_gap=0.0).plan(ctx)
        assert a.objective == pytest.approx(b.objective, rel=1e-9)
        assert dict(a.relaxed) == dict(b.relaxed)


def test_executed_steps_bind_n_min() -> None:
    rng = np.random.default_rng(7)
    ctx = _ctx(rng, 2, 4, 10, executed_steps=4, n_min=2)
    assert ctx.counted_steps() == 4
    for pid in ("predictive-max", "predictive-maxmin"):
        s = make_policy(pid).plan(ctx)
        assert np.all(s.looks(4) >= 2)
    short = _ctx(rng, 2, 4, 10, executed_steps=3, n_min=2)  # M*E = 6 < 8: whole window counts
    assert short.counted_steps() == 10


def _look_information(rng: np.random.Generator, m: int, n: int, l_steps: int) -> LookInformation:
    """Rank-4 look factors and positive definite priors for the covariance-aware policies."""
    a = rng.normal(size=(n, 6, 6))
    stms = np.eye(6) + 0.2 * rng.normal(size=(n, l_steps, 6, 6))
    return LookInformation(rng.normal(size=(m, n, l_steps, 6, 4)), a @ np.swapaxes(a, -1, -2) + np.eye(6), stms)


def _conformance_ctx(seed: int) -> PlanningContext:
    rng = np.random.default_rng(seed)
    m, n, l_steps = 3, 6, 15
    return _ctx(
        rng, m, n, l_steps, allowed=rng.random((m, n, l_steps)) < 0.7,
        slew_conflicts=rng.random((m, l_steps - 1, n, n)) < 0.3, n_min=2,
        look_information=_look_information(rng, m, n, l_steps),
    )


@pytest.mark.parametrize("policy_id", policy_ids())
def test_registry_conformance(policy_id: str) -> None:
    for seed in range(3):
        ctx = _conformance_ctx(seed)
        s = make_policy(policy_id).plan(ctx)
        assert isinstance(s, Schedule) and s.allocation.shape == ctx.shape
        assert s.allocation.sum(axis=1).max() <= 1
        assert np.all(ctx.allowed[s.allocation])
        assert slew_violations(s.allocation, ctx) == 0
        again = make_policy(policy_id).plan(ctx)
        assert np.array_equal(s.allocation, again.allocation)
        if policy_id != "myopic":
            assert not s.relaxed, "n_min is feasible here"
    plain = _ctx(np.random.default_rng(9), 3, 6, 15, n_min=2, look_information=_look_information(np.random.default_rng(9), 3, 6, 15))
    s = make_policy(policy_id).plan(plain)
    if policy_id != "myopic":
        assert np.all(s.looks() >= 2)


def test_myopic_takes_best_measurement_per_observer() -> None:
    rng = np.random.default_rng(11)
    c_meas = rng.random((3, 4, 6))
    ctx = PlanningContext(times=np.arange(6.0), c_projected=rng.random((3, 4, 6)), c_measurement=c_meas)
    alloc = myopic_allocation(ctx)
    assert np.array_equal(alloc.argmax(axis=1), c_meas.argmax(axis=1))
    assert np.all(alloc.sum(axis=1) == 1)


def test_repair_is_least_loss_and_identity_when_feasible() -> None:
    for seed in range(4):
        ctx = _ctx(np.random.default_rng(300 + seed), 2, 5, 6, n_min=2)
        alloc = myopic_allocation(ctx)
        repaired = repair_min_looks(alloc, ctx)
        assert np.all(counted_looks(repaired, ctx) >= 2)
        changed = int((repaired != alloc).any(axis=1).sum())
        assert changed <= int(np.maximum(2 - counted_looks(alloc, ctx), 0).sum()) * 2
        # least loss: no schedule meeting n_min that keeps myopic elsewhere does better than max-trace,
        # and the repair is never better than the max-trace optimum
        best = make_policy("predictive-max").plan(ctx)
        assert ctx.c_projected[repaired].sum() <= best.objective * (1 + 1e-12)
        assert np.array_equal(repair_min_looks(repaired, ctx), repaired)


def test_time_limit_returns_incumbent_with_gap() -> None:
    rng = np.random.default_rng(5)
    ctx = _ctx(rng, 3, 20, 60)
    s = make_policy("predictive-maxmin", backend="direct", time_limit_s=0.05, mip_rel_gap=0.0).plan(ctx)
    assert s.status in ("time_limit", "optimal", "feasible")
    assert s.gap is not None and s.bound >= s.objective
    assert s.wall_time_s < 10.0  # the cap held (generous: the machine may be shared)
    assert np.all(s.looks() >= 2)


def test_bad_ids_and_options_are_user_errors() -> None:
    with pytest.raises(UserError, match="valid ids"):
        make_policy("greedy")
    with pytest.raises(UserError, match="valid options"):
        make_policy("predictive-max", time_limit=3)
    with pytest.raises(UserError, match="backend"):
        make_policy("predictive-maxmin", backend="gurobi")
    with pytest.raises(UserError, match="c_projected"):
        PlanningContext(times=np.arange(3.0), c_projected=-np.ones((1, 2, 3)))


def test_direct_sparse_program_matches_assignment_with_slew_free_mip() -> None:
    rng = np.random.default_rng(13)
    ctx = _ctx(rng, 2, 5, 10, n_min=2, executed_steps=5)
    data = slot_data(ctx)
    program = build_program(ctx, MAX_TRACE.linear_form(data))
    res = solve_program(program, time_limit_s=10, mip_rel_gap=0.0, threads=1)
    alloc = allocation_from(program, res.x, ctx.shape)
    exact = make_policy("predictive-max", backend="direct").plan(ctx)
    assert ctx.c_projected[alloc].sum() == pytest.approx(exact.objective, rel=1e-9)


def test_solvers_print_nothing_on_stdout() -> None:
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from policies.base import PlanningContext, make_policy\n"
        "rng = np.random.default_rng(1)\n"
        "ctx = PlanningContext(times=np.arange(20.0), c_projected=10 ** rng.uniform(6, 13, (3, 7, 20)))\n"
        "for b in ('direct', 'pyomo'):\n"
        "    for p in ('predictive-max', 'predictive-maxmin'):\n"
        "        make_policy(p, backend=b, mip_rel_gap=0.0).plan(ctx)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == ""


def _min_looks_score(a, w, counted, n_min, base, change_cost):
    """(missing looks, cost) of a slot assignment; cost = -weight, or the repair loss against ``base``."""
    s_count, n = w.shape
    busy = a >= 0
    looks = np.bincount(a[busy & counted], minlength=n)
    miss = int(np.maximum(n_min - looks, 0).sum())
    val = np.where(busy, w[np.arange(s_count), np.maximum(a, 0)], 0.0)
    if base is None:
        return miss, float(-val.sum())
    bval = np.where(base >= 0, w[np.arange(s_count), np.maximum(base, 0)], 0.0)
    ch = a != base
    return miss, float((np.maximum(bval - val, 0.0) * ch).sum() + change_cost * ch.sum())


def _exhaustive_min_looks(w, allowed, counted, n_min, base, change_cost):
    """The best (missing looks, cost) over every assignment."""
    s_count, n = w.shape
    scores = []
    for choice in itertools.product(range(-1, n), repeat=s_count):
        a = np.array(choice)
        busy = a >= 0
        if allowed[np.nonzero(busy)[0], a[busy]].all():
            scores.append(_min_looks_score(a, w, counted, n_min, base, change_cost))
    return min(scores)


@pytest.mark.parametrize("repair", [False, True])
def test_min_looks_flow_equals_exhaustive(repair: bool) -> None:
    from policies.slots import assign_with_minimum_looks

    rng = np.random.default_rng(17 if repair else 19)
    for _ in range(40):
        s_count, n = int(rng.integers(2, 7)), int(rng.integers(2, 4))
        w = rng.random((s_count, n)) ** 3
        allowed = rng.random((s_count, n)) < 0.75
        counted = rng.random(s_count) < 0.8
        n_min = int(rng.integers(1, 3))
        base, cc = None, 0.0
        if repair:
            base = rng.integers(-1, n, s_count)
            base = np.where((base >= 0) & allowed[np.arange(s_count), np.maximum(base, 0)], base, -1)
            cc = 1e-3
        a = assign_with_minimum_looks(w, allowed, counted, n_min, base=base, change_cost=cc)
        busy = a >= 0
        assert allowed[np.nonzero(busy)[0], a[busy]].all()
        miss, cost = _exhaustive_min_looks(w, allowed, counted, n_min, base, cc)
        got = _min_looks_score(a, w, counted, n_min, base, cc)
        assert got[0] == miss and got[1] == pytest.approx(cost, abs=1e-12)


def _min_looks_milp(w, allowed, counted, n_min):
    """(missing looks, cost) of the same problem by scipy's MILP (HiGHS), lexicographic by a penalty."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    s_count, n = w.shape
    ss, jj = np.nonzero(allowed)
    penalty = float(s_count) + 1.0
    cost = np.concatenate([-w[ss, jj], np.full(n, penalty)])
    one = np.zeros((s_count, ss.size + n))
    one[ss, np.arange(ss.size)] = 1.0
    need = np.zeros((n, ss.size + n))
    need[jj[counted[ss]], np.nonzero(counted[ss])[0]] = 1.0
    need[np.arange(n), ss.size + np.arange(n)] = 1.0
    res = milp(cost, constraints=[LinearConstraint(one, -np.inf, 1.0), LinearConstraint(need, n_min, np.inf)],
               integrality=np.ones(cost.size), bounds=Bounds(0.0, np.append(np.ones(ss.size), np.full(n, n_min))))
    miss = int(round(res.x[ss.size:].sum()))
    return miss, float(res.fun - penalty * miss)


def test_min_looks_assignment_equals_milp_where_candidates_are_pruned() -> None:
    """Instances with many more counted slots than required looks, so only each target's cheapest
    slots enter the assignment graph; the result must still be the optimum."""
    from policies.slots import assign_with_minimum_looks

    rng = np.random.default_rng(23)
    for _ in range(12):
        s_count, n, n_min = int(rng.integers(20, 80)), int(rng.integers(2, 9)), int(rng.integers(1, 4))
        w = rng.random((s_count, n)) ** 4
        w[:, 0] += 1.0  # one popular target, so the others must take slots from it
        allowed = rng.random((s_count, n)) < 0.7
        counted = rng.random(s_count) < 0.5
        a = assign_with_minimum_looks(w, allowed, counted, n_min)
        got = _min_looks_score(a, w, counted, n_min, None, 0.0)
        miss, cost = _min_looks_milp(w, allowed, counted, n_min)
        assert got[0] == miss and got[1] == pytest.approx(cost, rel=1e-9, abs=1e-9)


def test_large_window_maxmin_bounds_are_certified(monkeypatch: pytest.MonkeyPatch) -> None:
    """The interior-point LP path (used from ~1e5 looks) on tiny instances: objective <= optimum <= bound."""
    import policies.maxmin as maxmin
    from policies.maxmin_lp import lagrangian_bound

    monkeypatch.setattr(maxmin, "_LP_MIN_SIZE", 0)
    rng = np.random.default_rng(23)
    for case in ("plain", "prior", "mask", "executed", "n_min3"):
        ctx = _case(case, int(rng.integers(100)))
        miss, best = exhaustive(ctx, maxmin=True)
        s = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=0.0, mip_max_vars=0).plan(ctx)
        assert s.backend == "direct-cg"
        assert sum(s.relaxed.values()) == miss
        assert s.objective <= best * (1 + 1e-12) and s.bound >= best * (1 - 1e-12)
        assert s.gap == pytest.approx((s.bound - s.objective) / s.bound, abs=1e-12)
        data = slot_data(ctx)  # g(lam) bounds every schedule, those with the fewest missing looks included
        for lam in rng.dirichlet(np.ones(ctx.shape[1]), 20):
            assert lagrangian_bound(data, lam) * data.scale >= best * (1 - 1e-12)


def test_small_window_lp_path_bounds_are_certified() -> None:
    """The compact-LP path of small windows (no MIP): objective <= optimum <= bound; LP dual bounds valid."""
    from policies.maxmin_lp import dual_bound

    rng = np.random.default_rng(29)
    for case in ("plain", "prior", "mask", "executed", "infeasible_n_min"):
        for seed in range(2):
            ctx = _case(case, int(rng.integers(1000)))
            miss, best = exhaustive(ctx, maxmin=True)
            s = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=0.0, mip_max_vars=0).plan(ctx)
            assert sum(s.relaxed.values()) == miss
            assert s.objective <= best * (1 + 1e-12) and s.bound >= best * (1 - 1e-12)
            data = slot_data(ctx)
            penalty = MAX_MIN.linear_form(data).penalty(data.shape)
            n = ctx.shape[1]
            for lam in rng.dirichlet(np.ones(n), 10):  # any prices: h + penalty * missing bounds the minimum
                mu = rng.exponential(1.0, n) * rng.choice([0.0, 1e-3, 1.0, 2 * penalty])
                assert (dual_bound(data, lam, mu, penalty) + penalty * miss) * data.scale >= best * (1 - 1e-12)


def test_cover_costs_bound_every_cover_and_are_exact_on_the_grid() -> None:
    """The cover tables, combined, against every subset: a lower bound of the least price of a cover of
    each level (value >= q * delta, >= n_min counted), and exact for the values rounded up to the grid."""
    from policies.maxmin_lp import _combined_costs, _cover_tables

    rng = np.random.default_rng(41)
    for trial in range(40):
        k, n_min, levels = int(rng.integers(1, 8)), int(rng.integers(0, 3)), int(rng.integers(1, 30))
        delta = float(rng.uniform(0.1, 2.0))
        c = delta * rng.integers(0, 6, k) if trial % 2 else rng.uniform(0.0, 6 * delta, k)
        counted = rng.random(k) < 0.6
        sigma = rng.exponential(1.0, k)
        tables = _cover_tables(c, counted, sigma, n_min, delta, levels)
        f = np.array([_combined_costs(tables[0][None], tables[1][None], np.array([q]))[0] for q in range(levels + 1)])
        steps = np.ceil(c / delta * (1 + 1e-12))  # each value rounded up to the grid, as the knapsack does
        true, rounded = np.full(levels + 1, np.inf), np.full(levels + 1, np.inf)
        for pick in itertools.product([False, True], repeat=k):
            y = np.array(pick, bool)
            if counted[y].sum() < n_min:
                continue
            for q in range(levels + 1):
                if c[y].sum() >= q * delta:
                    true[q] = min(true[q], sigma[y].sum())
                if steps[y].sum() >= q:
                    rounded[q] = min(rounded[q], sigma[y].sum())
        assert np.all(f <= true * (1 + 1e-12) + 1e-12)
        assert np.array_equal(np.isinf(f), np.isinf(rounded))
        assert np.allclose(f[np.isfinite(f)], rounded[np.isfinite(rounded)], rtol=1e-12, atol=1e-12)


def test_knapsack_bound_is_certified_and_can_beat_the_lp() -> None:
    """knapsack_bound from the compact LP's slot duals (and from arbitrary prices) >= the exhaustive
    optimum on tiny instances, at coarse and fine levels; below the LP bound on some of them."""
    from policies.budget import Clock
    from policies.maxmin_lp import RestrictedLP, knapsack_bound, lp_duals_bound

    rng = np.random.default_rng(43)
    tighter = 0
    for case in ("plain", "prior", "mask", "executed", "n_min3"):
        for seed in range(4):
            ctx = _case(case, int(rng.integers(1000)))
            miss, best = exhaustive(ctx, maxmin=True)
            if miss:
                continue
            data = slot_data(ctx)
            lp = RestrictedLP(data, solver="simplex")
            lp.cols = data.allowed.copy()
            _, lam, sigma, mu = lp.solve(Clock(None))
            upper, _ = lp_duals_bound(data, lam, mu, lp.penalty, 0)
            opt = best / data.scale
            assert upper >= opt * (1 - 1e-12)
            for levels in (1, 7, 2000):
                got = knapsack_bound(data, sigma, opt, upper, levels)
                assert opt * (1 - 1e-12) <= got <= upper
                other = knapsack_bound(data, rng.exponential(1.0, sigma.size), opt, upper, levels)
                assert opt * (1 - 1e-12) <= other <= upper
            tighter += got < upper * (1 - 1e-6)
    assert tighter > 0


def test_pyomo_maxmin_skipped_when_heuristics_certify_and_built_otherwise() -> None:
    ctx = _ctx(np.random.default_rng(31), 3, 5, 12)
    loose = make_policy("predictive-maxmin", backend="pyomo", mip_rel_gap=0.5).plan(ctx)
    assert loose.backend == "pyomo-skipped" and loose.status == "optimal" and loose.gap <= 0.5
    assert "build_s" not in loose.timings
    exact = make_policy("predictive-maxmin", backend="pyomo", mip_rel_gap=0.0).plan(ctx)
    assert exact.backend == "pyomo" and exact.status == "optimal" and exact.timings["build_s"] > 0
    assert exact.objective >= loose.objective * (1 - 1e-12)


def test_an_interrupt_inside_a_pyomo_solve_stays_an_interrupt() -> None:
    """Pyomo's output capture turns a KeyboardInterrupt during the solve into a RuntimeError; the
    back end gives the loop its interrupt back (so Ctrl-C and SIGTERM end a run cleanly), other errors pass."""
    from policies.pyomo_model import _interruptible

    def interrupted(model):
        raise RuntimeError("KeyboardInterrupt: SIGTERM (4: <TeeStream>)")

    def broken(model):
        raise RuntimeError("solver exploded")

    with pytest.raises(KeyboardInterrupt):
        _interruptible(interrupted, None)
    with pytest.raises(RuntimeError, match="exploded"):
        _interruptible(broken, None)


@pytest.mark.parametrize("seed", range(6))
def test_maxmin_slew_priced_bound_is_certified_with_any_warm_prices(seed: int) -> None:
    """The column-generation bound with minimum-look prices (slew conflicts) and warm prices never
    falls below the exhaustive optimum among the schedules with the fewest missing looks."""
    from policies.budget import Clock
    from policies.maxmin import _heuristic_solve

    rng = np.random.default_rng(300 + seed)
    kw = {"slew_conflicts": rng.random((2, 3, 3)) < 0.5, "n_min": int(rng.integers(1, 4))}
    if seed % 2:
        kw["allowed"] = rng.random((2, 3, 3)) < 0.6
    if seed % 3 == 0:
        kw["executed_steps"] = 2
    ctx = _ctx(rng, **kw)
    miss, best = exhaustive(ctx, maxmin=True)
    scale = slot_data(ctx).scale
    warm_look = (None, None, None, rng.random(3) * scale, np.zeros(3))
    for warm, look in zip((None, rng.random(3), np.array([1.0, 0.0, 0.0]), rng.random(3), np.array([0.0, 1.0, 1.0])), warm_look):
        wctx = dataclasses.replace(ctx, warm_prices=warm, warm_look_prices=look, warm_start=None if look is None else
                                   make_policy("myopic").plan(ctx).allocation)
        data = slot_data(wctx)
        search = _heuristic_solve(wctx, data, 0.0, 50, 0, Clock(None))
        assert search.missing == miss
        assert search.certified() * data.scale >= best * (1 - 1e-9)
        assert search.value * data.scale <= best * (1 + 1e-9)
        s = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=0.0).plan(wctx)
        assert s.objective == pytest.approx(best, rel=1e-9)
        assert s.prices is not None and s.prices.shape == (3,)
        assert s.look_prices is not None and s.look_prices.shape == (3,)


@pytest.mark.parametrize("seed", [1, 4, 5, 8])
def test_maxmin_slew_warm_look_prices_certify_without_the_relaxation(seed: int) -> None:
    """A window planned again from its own schedule, target prices and minimum-look prices is certified
    by them at once: the MILP's LP relaxation (and every later step) is skipped, and the certified
    bound still holds (it is at least the schedule's minimum, and the gap asked for is met)."""
    from policies.budget import Clock
    from policies.maxmin import _heuristic_solve

    rng = np.random.default_rng(700 + seed)
    ctx = _ctx(rng, m=3, n=4, l_steps=8, slew_conflicts=rng.random((3, 4, 4)) < 0.3, n_min=2)
    first = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=0.05).plan(ctx)
    # windows the column-generation prices certified with room (those a MIP certified are not)
    assert first.backend == "direct-cg" and first.gap <= 0.025 and first.look_prices is not None
    cold = _heuristic_solve(ctx, slot_data(ctx), 0.05, 50, 0, Clock(None))
    warm = dataclasses.replace(ctx, warm_start=first.allocation, warm_prices=first.prices, warm_look_prices=first.look_prices)
    data = slot_data(warm)
    search = _heuristic_solve(warm, data, 0.05, 50, 0, Clock(None))
    assert cold.relaxation is not None  # cold, the first prices do not certify the window
    assert search.relaxation is None and search.iterations == 0
    assert search.gap() <= 0.05
    assert search.certified() * data.scale >= first.objective * (1 - 0.05)



def _tiny_slew_maxmin(seed: int, masked: bool) -> tuple[PlanningContext, int, float]:
    """A 2 x 3 x 3 max-min window with random slew conflicts and n_min (and a random mask when
    ``masked``), with its exhaustive fewest missing looks and best minimum."""
    rng = np.random.default_rng(seed)
    kw = {"slew_conflicts": rng.random((2, 3, 3)) < 0.5, "n_min": int(rng.integers(0, 3))}
    if masked:
        kw["allowed"] = rng.random((2, 3, 3)) < 0.7
    ctx = _ctx(rng, 2, 3, 3, prior_trace=10.0 ** rng.uniform(11, 12.5, 3), **kw)
    miss, best = exhaustive(ctx, maxmin=True)
    return ctx, miss, best


@pytest.mark.parametrize("seed", range(8))
def test_maxmin_slew_relaxation_prices_bound_between_the_optimum_and_the_lp(seed: int) -> None:
    """With slew conflicts, the longest paths at the LP relaxation's row duals certify a bound of the
    schedules with the fewest missing looks that is at least their exhaustive optimum and at most the
    LP optimum (the paths relax less than the aggregated slew rows; duals of the wrong sign would
    break the second)."""
    from policies.budget import Clock
    from policies.maxmin import _relaxation_step, _Search

    ctx, miss, best = _tiny_slew_maxmin(900 + seed, masked=bool(seed % 2))
    data = slot_data(ctx)
    search = _Search(data, ctx.conflicts(), Clock(None))
    search.need = np.minimum(data.n_min, (data.allowed & data.counted[:, None]).sum(axis=0))
    search.penalty = MAX_MIN.linear_form(data).penalty(data.shape)
    offered = []
    _relaxation_step(ctx, data, search, lambda start, lam, final=False: offered.append(start), 1)
    program, lp = search.relaxation
    assert lp.row_dual is not None and len(offered) == 1 and np.isfinite(search.priced_bound)
    search.missing = miss
    lp_value = -lp.objective + program.penalty * miss
    assert search.certified() * data.scale >= best * (1 - 1e-9)
    assert search.certified() <= lp_value + 1e-9 * max(1.0, program.penalty * (miss + 1))


@pytest.mark.parametrize("seed", range(6))
def test_maxmin_price_pair_equals_two_prices(seed: int) -> None:
    """Column generation's two prices of a round in one longest-path run give the columns, bounds and
    bound prices of two :meth:`_Search.price` calls, first then second (ties included: integer weights)."""
    from policies.budget import Clock
    from policies.maxmin import _Search

    rng = np.random.default_rng(1300 + seed)
    ctx = _ctx(rng, 3, 4, 6, slew_conflicts=rng.random((3, 5, 4, 4)) < 0.4, n_min=1,
               prior_trace=10.0 ** rng.uniform(11, 12.5, 4))
    data = slot_data(ctx)
    if seed % 2:  # ties between paths
        data = dataclasses.replace(data, c=np.round(4 * data.c / data.c.max()))
    searches = [_Search(data, ctx.conflicts(), Clock(None)) for _ in range(2)]
    for search in searches:
        search.need = np.minimum(data.n_min, (data.allowed & data.counted[:, None]).sum(axis=0))
        search.penalty = MAX_MIN.linear_form(data).penalty(data.shape)
    for _ in range(4):
        pairs = [(rng.dirichlet(np.ones(4)), rng.random(4) * (rng.random(4) < 0.5)) for _ in range(2)]
        if rng.random() < 0.3:
            pairs[1] = (pairs[1][0], np.zeros(4))  # no look prices: the plain bound too
        one = [searches[0].price(lam, mu)[0] for lam, mu in pairs]
        two = searches[1].price_pair(*pairs)
        assert all(np.array_equal(a, b) for a, b in zip(one, two))
        a, b = searches
        assert (a.bound, a.priced_bound) == (b.bound, b.priced_bound)
        assert a.priced_at[0] is not None and np.array_equal(a.priced_at[0], b.priced_at[0])
        assert np.array_equal(a.priced_at[1], b.priced_at[1])


def _idling_case(n_min: int) -> PlanningContext:
    """One observer, targets A and B, 3 steps: A looks at steps 0 and 2, B only may look at step 1, which
    is in slew conflict with A on both sides; A's prior is far above B's."""
    c = np.array([[[1.0, 0.0, 1.0], [0.0, 5.0, 0.0]]])
    allowed = np.array([[[True, False, True], [False, True, False]]])
    conf = np.array([[[False, True], [True, False]]])
    return PlanningContext(times=np.arange(3.0), c_projected=c, allowed=allowed, slew_conflicts=conf,
                           prior_trace=np.array([10.0, 1.0]), n_min=n_min)


@pytest.mark.parametrize("n_min", [0, 2])
def test_maxmin_slew_local_search_idles_the_neighbours_in_conflict(n_min: int) -> None:
    """With slew conflicts, where no plain move is feasible the local search gives the poorest target
    a slot by idling the neighbouring looks in conflict with it, unless that takes a target below n_min."""
    from policies.budget import Clock
    from policies.maxmin import local_search

    ctx = _idling_case(n_min)
    data = slot_data(ctx)
    start = np.array([0, -1, 0])
    out = local_search(data, start, ctx.conflicts(), Clock(None))
    expected = start if n_min == 2 else np.array([-1, 1, -1])
    assert np.array_equal(out, expected)


@pytest.mark.parametrize("seed", range(10))
def test_maxmin_slew_local_search_stays_slew_feasible_and_keeps_the_minimum_looks(seed: int) -> None:
    """From a random slew-feasible schedule, the local search (moves, and moves idling conflicting
    neighbours) ends slew-feasible, inside the allowed looks, with every target keeping min(n_min, its
    looks) counted looks and a minimum no lower than the start's."""
    from policies.budget import Clock
    from policies.maxmin import local_search
    from policies.slots import target_values

    rng = np.random.default_rng(1400 + seed)
    m, n, l_steps = 2, 4, 8
    ctx = _ctx(rng, m, n, l_steps, slew_conflicts=rng.random((m, l_steps - 1, n, n)) < 0.6, n_min=2,
               allowed=rng.random((m, n, l_steps)) < 0.8, prior_trace=10.0 ** rng.uniform(11, 12.5, n),
               executed_steps=5)
    data, conf = slot_data(ctx), ctx.conflicts()
    grid = rng.integers(-1, n, (m, l_steps))
    for i in range(m):
        for k in range(l_steps):
            j = grid[i, k]
            if j >= 0 and (not ctx.allowed[i, j, k] or (k > 0 and grid[i, k - 1] >= 0 and conf[i, k - 1, grid[i, k - 1], j])):
                grid[i, k] = -1
    start = grid.ravel()
    out = local_search(data, start, conf, Clock(None))
    alloc = to_allocation(out, ctx.shape)
    assert not slew_violations(alloc, ctx)
    assert not (alloc & ~ctx.allowed).any()
    kept = np.minimum(counted_looks(to_allocation(start, ctx.shape), ctx), ctx.n_min)
    assert (counted_looks(alloc, ctx) >= kept).all()
    assert target_values(data, out).min() >= target_values(data, start).min()


@pytest.mark.parametrize("seed", range(8))
def test_maxmin_slew_count_probing_bound_holds(seed: int) -> None:
    """Count probing (slew conflicts): the pieces of schedules set aside by their LP and the MILP on the
    rest bound the exhaustive optimum among the schedules with the fewest missing looks, whatever the
    incumbent value and gap that set the threshold; the rest's schedule is admissible."""
    from policies.budget import Clock
    from policies.maxmin import _count_probing

    ctx, miss, best = _tiny_slew_maxmin(1100 + seed, masked=bool(seed % 2))
    data = slot_data(ctx)
    program = build_program(ctx, MAX_MIN.linear_form(data))
    lp = solve_program(program, time_limit_s=10.0, mip_rel_gap=0.0, threads=1, relax=True)
    start = np.concatenate([np.zeros(program.n_u), np.full(ctx.shape[1], float(ctx.n_min)), [0.0]])
    options = {"mip_rel_gap": 0.0, "threads": 1, "node_limit": 50, "objective_target": None, "mip_abs_gap": 0.0}
    for value, gap in ((best / data.scale, 0.3), (best / data.scale, 0.01), (0.5 * best / data.scale, 0.5)):
        found, probed = _count_probing(program, data, lp, start, value / (1 - gap), miss, Clock(None), options)
        if found is None:
            continue
        found, floor = found
        rest = floor if found.status == "Infeasible" else -found.bound + program.penalty * miss
        assert max(probed, rest) * data.scale >= best * (1 - 1e-9)
        if found.x is not None:
            alloc = allocation_from(program, found.x, ctx.shape)
            assert slew_violations(alloc, ctx) == 0 and np.all(ctx.allowed[alloc]) and (alloc.sum(axis=1) <= 1).all()
            assert MAX_MIN.value(alloc, ctx) <= best * (1 + 1e-9)


@pytest.mark.parametrize("seed", range(10))
def test_maxmin_slew_rest_mip_decides_whether_a_schedule_reaches_the_threshold(seed: int) -> None:
    """The rest MILP (slew conflicts), when no look need be missing: just above the exhaustive optimum it
    proves that no schedule reaches the threshold (the floor then bounds them all); just below it
    returns an admissible schedule at or above it. Otherwise it is the MILP itself (no floor)."""
    from policies.budget import Clock
    from policies.maxmin import _rest_mip

    ctx, miss, best = _tiny_slew_maxmin(1300 + seed, masked=bool(seed % 2))
    data = slot_data(ctx)
    program = build_program(ctx, MAX_MIN.linear_form(data))
    start = np.concatenate([np.zeros(program.n_u), np.full(ctx.shape[1], float(ctx.n_min)), [0.0]])
    options = {"mip_rel_gap": 0.0, "threads": 1, "node_limit": 50, "objective_target": None, "mip_abs_gap": 0.0}
    for factor in (1 + 1e-6, 1 - 1e-6):
        threshold = factor * best / data.scale
        res, floor = _rest_mip(program, data, start, threshold, miss, Clock(None), options)
        if miss:
            assert floor == -np.inf
            continue
        assert floor == threshold
        if factor > 1:
            assert res.status == "Infeasible" and res.x is None
        else:
            alloc = allocation_from(program, res.x, ctx.shape)
            assert slew_violations(alloc, ctx) == 0 and np.all(ctx.allowed[alloc]) and (alloc.sum(axis=1) <= 1).all()
            assert missing_looks(alloc, ctx) == miss
            assert MAX_MIN.value(alloc, ctx) >= threshold * data.scale * (1 - 1e-9)


@pytest.mark.parametrize("gap", [0.0, 0.05, 0.3])
def test_maxmin_slew_mip_stopped_at_the_certifying_cost_keeps_the_gap(gap: float) -> None:
    """With slew conflicts, the MILP on its LP relaxation's support and the MILP stopped at the cost the
    heuristics' bound certifies return admissible schedules whose bound holds (>= the exhaustive
    optimum) and whose certified gap is within the one asked for (weak bounds after one round, and
    the default rounds)."""
    for seed in range(5):
        ctx, miss, best = _tiny_slew_maxmin(500 + seed, masked=bool(seed % 2))
        for rounds in (1, None):
            opts = {} if rounds is None else {"rounds": rounds}
            s = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=gap, **opts).plan(ctx)
            assert sum(s.relaxed.values()) == miss
            assert slew_violations(s.allocation, ctx) == 0 and np.all(ctx.allowed[s.allocation])
            assert (s.allocation.sum(axis=1) <= 1).all()
            assert s.bound >= best * (1 - 1e-9)
            assert s.objective <= best * (1 + 1e-9)
            assert s.gap <= gap + 1e-9 and s.status == "optimal"


def test_mip_without_sub_mip_heuristics_or_symmetry_detection_still_reaches_the_exhaustive_optimum() -> None:
    """HiGHS knows the options ``sub_mip_heuristics=False`` and ``detect_symmetry=False`` set (an unknown
    name would be ignored with a log line, not an error), and the MILP without them still reaches the
    exhaustive optimum."""
    import highspy

    from policies.highs_direct import DETECT_SYMMETRY, SUB_MIP_HEURISTICS

    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    for name in (*SUB_MIP_HEURISTICS, DETECT_SYMMETRY):
        assert h.setOptionValue(name, False) == highspy.HighsStatus.kOk, name
    for seed in range(4):
        ctx, miss, best = _tiny_slew_maxmin(1300 + seed, masked=bool(seed % 2))
        data = slot_data(ctx)
        program = build_program(ctx, MAX_MIN.linear_form(data))
        res = solve_program(program, time_limit_s=10.0, mip_rel_gap=0.0, threads=1, sub_mip_heuristics=False, detect_symmetry=False)
        alloc = allocation_from(program, res.x, ctx.shape)
        assert res.status == "Optimal" and missing_looks(alloc, ctx) == miss
        assert MAX_MIN.value(alloc, ctx) == pytest.approx(best, rel=1e-9)


def test_mip_check_limit_stops_the_same_way_every_time_with_an_admissible_schedule() -> None:
    """``check_limit`` (HiGHS's own count of limit checks, a work budget) interrupts a MILP that would run
    to optimality without it, keeps an admissible schedule, and stops at the same point on every run."""
    rng = np.random.default_rng(7)
    ctx = _ctx(rng, 3, 7, 12, slew_conflicts=rng.random((3, 7, 7)) < 0.5, n_min=2, prior_trace=10.0 ** rng.uniform(11, 12.5, 7))
    data = slot_data(ctx)
    program = build_program(ctx, MAX_MIN.linear_form(data))
    whole = solve_program(program, time_limit_s=60.0, mip_rel_gap=0.0, threads=1)
    capped = [solve_program(program, time_limit_s=60.0, mip_rel_gap=0.0, threads=1, check_limit=5) for _ in range(2)]
    assert whole.status == "Optimal"
    for res in capped:
        assert res.status == "Interrupted by user" and res.x is not None
        alloc = allocation_from(program, res.x, ctx.shape)
        assert slew_violations(alloc, ctx) == 0 and (alloc.sum(axis=1) <= 1).all()
        assert res.objective >= whole.objective - 1e-9 and res.bound <= whole.objective + 1e-9
    assert np.array_equal(capped[0].x, capped[1].x) and capped[0].bound == capped[1].bound


def test_support_schedule_is_admissible_inside_the_lp_vertex_support_and_never_beats_the_optimum() -> None:
    """Without slew conflicts: the MILP restricted to the compact LP vertex's looks gives a schedule of
    allowed looks, one per slot, all in the LP's support, no better than the exhaustive optimum."""
    from policies.budget import Clock
    from policies.maxmin import _SUPPORT_EPS, _SUPPORT_NODES, _neighbourhood_mip
    from policies.maxmin_lp import RestrictedLP

    rng = np.random.default_rng(47)
    for case in ("plain", "prior", "mask", "executed", "n_min3"):
        for _ in range(2):
            ctx = _case(case, int(rng.integers(1000)))
            miss, best = exhaustive(ctx, maxmin=True)
            data = slot_data(ctx)
            lp = RestrictedLP(data, solver="simplex")
            lp.cols = data.allowed.copy()
            x = lp.solve(Clock(None))[0]
            assign = _neighbourhood_mip(ctx, x, None, _SUPPORT_NODES, Clock(None), 0.0, eps=_SUPPORT_EPS)
            assert assign is not None
            busy = assign >= 0
            assert np.all(data.allowed[np.nonzero(busy)[0], assign[busy]])
            assert np.all(x[np.nonzero(busy)[0], assign[busy]] > 1e-7)
            alloc = to_allocation(assign, ctx.shape)
            if missing_looks(alloc, ctx) == miss:
                assert MAX_MIN.value(alloc, ctx) <= best * (1 + 1e-9)


def test_whole_look_bound_after_a_mip_is_certified_and_can_tighten() -> None:
    """_whole_look_bound on what a MIP left (the compact LP bound and a weaker schedule with every minimum
    look): between the exhaustive optimum and the bound it was given, strictly below it on some instance."""
    from policies.budget import Clock
    from policies.maxmin import _heuristic_solve, _whole_look_bound
    from policies.maxmin_lp import RestrictedLP, lp_duals_bound

    rng = np.random.default_rng(53)
    tighter = 0
    for case in ("plain", "prior", "mask", "executed", "n_min3"):
        for _ in range(4):
            ctx = _case(case, int(rng.integers(1000)))
            miss, best = exhaustive(ctx, maxmin=True)
            if miss:
                continue
            data = slot_data(ctx)
            search = _heuristic_solve(ctx, data, 0.0, 10, 0, Clock(None))
            assert search.slot_prices is not None
            lp = RestrictedLP(data, solver="simplex")
            lp.cols = data.allowed.copy()
            _, lam, _, mu = lp.solve(Clock(None))
            upper = lp_duals_bound(data, lam, mu, lp.penalty, 0)[0] * data.scale
            alloc = repair_min_looks(myopic_allocation(ctx), ctx)
            if missing_looks(alloc, ctx):
                continue
            got = _whole_look_bound(search, ctx, alloc, upper, 0.0)
            assert best * (1 - 1e-12) <= got <= upper
            tighter += got < upper * (1 - 1e-6)
    assert tighter > 0


@pytest.mark.parametrize("seed", range(6))
def test_lp_support_mip_schedules_are_admissible_and_inside_the_support(seed: int) -> None:
    """The MILP restricted to the LP relaxation's support: an admissible schedule (mask, slew, one look
    per slot) using only looks the LP uses, no better than the exhaustive optimum, whether it runs
    to its node budget or stops at a cost target."""
    from policies.budget import Clock
    from policies.maxmin import _lp_support_mip

    ctx, miss, best = _tiny_slew_maxmin(700 + seed, masked=bool(seed % 2))
    data = slot_data(ctx)
    program = build_program(ctx, MAX_MIN.linear_form(data))
    lp = solve_program(program, time_limit_s=10.0, mip_rel_gap=0.0, threads=1, relax=True)
    support = np.zeros(ctx.shape, bool)
    ii, jj, kk = program.u_index
    on = lp.x[: program.n_u] >= 1e-7
    support[ii[on], jj[on], kk[on]] = True
    for target in (-np.inf, -0.5 * best / data.scale + program.penalty * miss):
        alloc = _lp_support_mip(program, None, data, target, 1, Clock(None))
        assert alloc is not None
        assert slew_violations(alloc, ctx) == 0 and np.all(ctx.allowed[alloc]) and (alloc.sum(axis=1) <= 1).all()
        assert np.all(support[alloc])
        assert MAX_MIN.value(alloc, ctx) <= best * (1 + 1e-9)


@pytest.mark.parametrize("name", ["warm_prices", "warm_look_prices"])
def test_warm_prices_are_checked_by_name(name: str) -> None:
    """Warm prices of the wrong shape or sign are refused with the field's name; a schedule's prices alike."""
    rng = np.random.default_rng(5)
    ctx = _ctx(rng)
    with pytest.raises(UserError, match=f"PlanningContext.{name}"):
        dataclasses.replace(ctx, **{name: np.array([1.0, -1.0, 0.0])})
    with pytest.raises(UserError, match=f"PlanningContext.{name}"):
        dataclasses.replace(ctx, **{name: np.ones(4)})
    schedule = make_policy("myopic").plan(ctx)
    field = {"warm_prices": "prices", "warm_look_prices": "look_prices"}[name]
    with pytest.raises(ValueError, match=f"Schedule.{field}"):
        dataclasses.replace(schedule, **{field: np.array([0.0, np.nan, 1.0])})
