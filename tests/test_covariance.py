"""Covariance-aware objectives and their certified solves: values and gradients against finite
differences, and every bound >= the exhaustive optimum >= the schedule on tiny windows."""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
import pytest

from policies.base import LookInformation, PlanningContext, counted_looks, make_policy, slew_violations
from policies.covariance import LOGDET_MIN, LOGDET_SUM, POSITION_MAX, POSITION_SUM, criterion_values
from policies.frank_wolfe import linear_step
from test_objectives import exhaustive, schedules

OBJECTIVES = {
    "predictive-logdet": LOGDET_SUM,
    "predictive-maxmin-logdet": LOGDET_MIN,
    "predictive-position": POSITION_SUM,
    "predictive-minmax-position": POSITION_MAX,
}


def random_information(rng: np.random.Generator, m: int, n: int, l_steps: int, look_scale: float = 0.7) -> LookInformation:
    """Rank-4 look factors and positive definite priors of comparable size (looks matter)."""
    factors = rng.normal(size=(m, n, l_steps, 6, 4)) * look_scale
    a = rng.normal(size=(n, 6, 6))
    prior = a @ np.swapaxes(a, -1, -2) + 0.3 * np.eye(6) * rng.uniform(0.5, 3.0, (n, 1, 1))
    stms = np.eye(6) + 0.2 * rng.normal(size=(n, l_steps, 6, 6))
    return LookInformation(factors, prior, stms)


def covariance_context(seed: int, m: int = 2, n: int = 3, l_steps: int = 3, **kw) -> PlanningContext:
    rng = np.random.default_rng(seed)
    info = random_information(rng, m, n, l_steps)
    c = np.einsum("mjlar,mjlar->mjl", info.factors, info.factors)
    return PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, look_information=info, **kw)


@pytest.mark.parametrize("criterion", ["logdet", "position_trace"])
def test_criterion_gradient_matches_finite_differences(criterion: str) -> None:
    rng = np.random.default_rng(1)
    a = rng.normal(size=(6, 6))
    lam = a @ a.T + np.eye(6)
    d = rng.normal(size=(6, 6))
    d = d + d.T
    h, w = criterion_values(criterion, lam)
    eps = 1e-6
    hp, _ = criterion_values(criterion, lam + eps * d)
    hm, _ = criterion_values(criterion, lam - eps * d)
    assert (hp - hm) / (2 * eps) == pytest.approx(float(np.sum(w * d)), rel=1e-6)
    cov = np.linalg.inv(lam)
    want = np.linalg.slogdet(lam)[1] if criterion == "logdet" else -np.trace(cov[:3, :3])
    assert h == pytest.approx(want, rel=1e-12)


@pytest.mark.parametrize("objective", list(OBJECTIVES.values()), ids=list(OBJECTIVES))
def test_look_gradient_matches_finite_differences(objective) -> None:
    """d/dx_ijk of sum_u w_u h_u(x) over the evaluation units (the Frank-Wolfe weights)."""
    ctx = covariance_context(3, 2, 3, 4)
    ev = objective.bind(ctx.look_information)
    rng = np.random.default_rng(4)
    x = rng.random(ctx.shape)
    weights = rng.random((3, ev.units))
    h, grad = ev.values(ev.information(x))
    g = ev.gradient(weights, grad)
    eps = 1e-6
    for idx in [(0, 0, 0), (1, 2, 3), (0, 1, 2), (1, 0, 1)]:
        e = np.zeros(ctx.shape)
        e[idx] = eps
        hp, _ = ev.values(ev.information(x + e))
        hm, _ = ev.values(ev.information(x - e))
        assert float(np.sum(weights * (hp - hm))) / (2 * eps) == pytest.approx(g[idx], rel=1e-6)


def test_reported_values() -> None:
    ctx = covariance_context(5, 2, 3, 4)
    info = ctx.look_information
    alloc = np.zeros(ctx.shape, bool)
    alloc[0, 1, 0] = alloc[1, 1, 2] = alloc[0, 2, 3] = True
    post = info.prior.copy()
    for i, j, k in zip(*np.nonzero(alloc)):
        post[j] += info.factors[i, j, k] @ info.factors[i, j, k].T
    gains = np.linalg.slogdet(post)[1] - np.linalg.slogdet(info.prior)[1]
    assert LOGDET_SUM.value(alloc, ctx) == pytest.approx(gains.sum(), rel=1e-12)
    assert gains[0] == pytest.approx(0.0, abs=1e-12) and gains[1] > 0
    logdet = np.linalg.slogdet(post)[1]
    assert LOGDET_MIN.value(alloc, ctx) == pytest.approx(logdet.min() - np.linalg.slogdet(info.prior)[1].min(), rel=1e-12)
    # over the window: each step's position covariance from the looks up to it, Phi(t_k', t_eval) P Phi^T
    traces = np.zeros((4, 3))
    for k in range(4):
        lam = info.prior.copy()
        for i, j, kk in zip(*np.nonzero(alloc)):
            if kk <= k:
                lam[j] += info.factors[i, j, kk] @ info.factors[i, j, kk].T
        for j in range(3):
            phi = info.backward_stms[j, k]
            traces[k, j] = np.trace((phi @ np.linalg.inv(lam[j]) @ phi.T)[:3, :3])
    assert POSITION_SUM.value(alloc, ctx) == pytest.approx(-traces.sum(axis=1).mean(), rel=1e-12)
    assert POSITION_MAX.value(alloc, ctx) == pytest.approx(-traces.max(axis=1).mean(), rel=1e-12)


def test_linear_step_is_the_exact_max_trace_program() -> None:
    for seed in range(4):
        ctx = covariance_context(seed, n_min=2)
        g = np.random.default_rng(seed).random(ctx.shape)
        s = linear_step(ctx, g)
        miss = lambda a: int(np.maximum(ctx.n_min - counted_looks(a, ctx), 0).sum())  # noqa: E731
        best = max(((-miss(a), float(g[a].sum())) for a in schedules(ctx)))
        assert (-miss(s), float(g[s].sum())) == pytest.approx(best, rel=1e-12)


CASES = {
    "plain": {"n_min": 1},
    "n_min2": {"n_min": 2},
    "mask": {"n_min": 1, "allowed": "mask"},
    "slew": {"n_min": 1, "slew_conflicts": "slew"},
    "executed": {"n_min": 1, "executed_steps": 1},
    "infeasible_n_min": {"n_min": 3, "allowed": "mask"},
}


def _case(name: str, seed: int) -> PlanningContext:
    rng = np.random.default_rng(1000 + seed)
    kw = {}
    for key, val in CASES[name].items():
        if val == "mask":
            kw[key] = rng.random((2, 3, 3)) < 0.6
        elif val == "slew":
            kw[key] = rng.random((2, 3, 3)) < 0.4
        else:
            kw[key] = val
    return covariance_context(seed, **kw)


@functools.lru_cache(maxsize=None)
def _optima(case: str, seed: int) -> dict[str, tuple[int, float]]:
    """(fewest missing looks, best objective among those) of every objective, over every schedule."""
    ctx = _case(case, seed)
    info = ctx.look_information
    allocs = np.array(list(schedules(ctx)))
    looks = np.einsum("mjlar,mjlbr->mjlab", info.factors, info.factors)
    per_step = np.einsum("qmjl,mjlab->qjlab", allocs.astype(float), looks)
    miss = np.maximum(ctx.n_min - allocs[:, :, :, : ctx.counted_steps()].sum(axis=(1, 3)), 0).sum(axis=1)
    fewest = miss == miss.min()
    out = {}
    for pid, objective in OBJECTIVES.items():
        ev = objective.bind(info)
        steps = np.cumsum(per_step, axis=2) if ev.window else per_step.sum(axis=2, keepdims=True)
        h, _ = ev.values(info.prior[None, :, None] + steps[fewest])
        values = h.sum(axis=(1, 2)) if objective.aggregate == "sum" else h.min(axis=1).sum(axis=1)
        out[pid] = (int(miss.min()), float(values.max()) / ev.units + ev.offset)
    return out


def test_vectorised_exhaustive_matches_the_objective_values() -> None:
    ctx = _case("mask", 1)
    for pid, objective in OBJECTIVES.items():
        miss, best = exhaustive(ctx, objective)
        assert _optima("mask", 1)[pid] == (miss, pytest.approx(best, rel=1e-12))


@pytest.mark.parametrize("policy_id", list(OBJECTIVES))
@pytest.mark.parametrize("case", list(CASES))
def test_certified_bound_and_schedule_against_exhaustive(policy_id: str, case: str) -> None:
    """objective <= exhaustive optimum <= bound, the gap as reported, the fewest missing looks."""
    hits = 0
    for seed in range(4):
        ctx = _case(case, seed)
        miss, best = _optima(case, seed)[policy_id]
        s = make_policy(policy_id, rel_gap=1e-4, max_iterations=60).plan(ctx)
        assert sum(s.relaxed.values()) == miss
        assert slew_violations(s.allocation, ctx) == 0 and np.all(ctx.allowed[s.allocation])
        tol = 1e-9 * max(abs(best), 1.0)
        assert s.objective <= best + tol
        assert s.bound >= best - tol
        assert s.gap == pytest.approx((s.bound - s.objective) / abs(s.bound), abs=1e-12)
        assert (best - s.objective) / abs(s.bound) <= s.gap + 1e-12
        assert s.timings["iterations"] >= 1
        hits += s.objective >= best - tol
    # single-slot moves rarely escape a slew-constrained schedule: there one hit in four is the floor
    assert hits >= (1 if case == "slew" else 2), "rounding and local search should find most tiny optima"


@pytest.mark.parametrize("policy_id", list(OBJECTIVES))
def test_greedy_solver_option(policy_id: str) -> None:
    ctx = _case("plain", 0)
    s = make_policy(policy_id, solver="greedy").plan(ctx)
    assert s.status == "heuristic" and s.bound is None and not s.relaxed


def test_greedy_covariance_first_look_most_reduces_position_trace() -> None:
    ctx = covariance_context(8, 1, 3, 2, n_min=0)
    info = ctx.look_information
    s = make_policy("greedy-covariance").plan(ctx)
    phi = info.backward_stms[:, 0]
    red = []
    for j in range(3):
        f = info.factors[0, j, 0]
        before = phi[j] @ np.linalg.inv(info.prior[j]) @ phi[j].T
        after = phi[j] @ np.linalg.inv(info.prior[j] + f @ f.T) @ phi[j].T
        red.append(np.trace(before[:3, :3]) - np.trace(after[:3, :3]))
    assert s.allocation[0, :, 0].argmax() == int(np.argmax(red))


def test_missing_look_information_is_a_user_error() -> None:
    from sim.errors import UserError

    ctx = PlanningContext(times=np.arange(3.0), c_projected=np.ones((2, 3, 3)))
    for pid in list(OBJECTIVES) + ["greedy-covariance"]:
        with pytest.raises(UserError, match="look_information"):
            make_policy(pid).plan(ctx)


@pytest.mark.parametrize("objective", list(OBJECTIVES.values()), ids=list(OBJECTIVES))
@pytest.mark.parametrize("case", ["plain", "mask", "slew"])
def test_incremental_greedy_makes_the_plain_greedys_choices(objective, case: str) -> None:
    """The Woodbury-updated gains pick what the plain greedy (re-inverting every unit) picks."""
    from policies.frank_wolfe import greedy_slots, marginal_score
    from policies.incremental_greedy import incremental_greedy

    for seed in range(3):
        rng = np.random.default_rng(50 + seed)
        kw = {"allowed": rng.random((3, 4, 8)) < 0.7} if case == "mask" else {}
        if case == "slew":
            kw["slew_conflicts"] = rng.random((3, 4, 4)) < 0.4
        ctx = covariance_context(seed, 3, 4, 8, **kw)
        plain = greedy_slots(ctx, marginal_score(objective, ctx.look_information))
        np.testing.assert_array_equal(incremental_greedy(ctx, objective), plain)


def _random_schedule(rng: np.random.Generator, shape: tuple[int, int, int]) -> np.ndarray:
    """A schedule ``(M, N, L)`` bool with at most one look per slot (about a quarter of the slots idle)."""
    m, n, l_steps = shape
    pick = rng.integers(-1, n, size=(m, l_steps))
    pick[rng.random((m, l_steps)) < 0.1] = -1
    alloc = np.zeros(shape, bool)
    ii, kk = np.nonzero(pick >= 0)
    alloc[ii, pick[ii, kk], kk] = True
    return alloc


@pytest.mark.parametrize("objective", list(OBJECTIVES.values()), ids=list(OBJECTIVES))
@pytest.mark.parametrize("case", ["plain", "mask", "slew"])
def test_incremental_greedy_keeps_the_admissible_kept_looks(objective, case: str) -> None:
    """With a schedule to keep: the plain greedy (re-inverting every unit) that takes each admissible kept
    look and chooses the other slots by the exact marginal objective makes the same schedule."""
    from policies.frank_wolfe import greedy_slots, marginal_score
    from policies.incremental_greedy import incremental_greedy
    from policies.slots import to_assignment

    for seed in range(3):
        rng = np.random.default_rng(70 + seed)
        kw = {"allowed": rng.random((3, 4, 8)) < 0.7} if case == "mask" else {}
        if case == "slew":
            kw["slew_conflicts"] = rng.random((3, 4, 4)) < 0.4
        ctx = covariance_context(seed, 3, 4, 8, **kw)
        keep = _random_schedule(rng, ctx.shape)
        kept = to_assignment(keep).reshape(3, 8)
        exact = marginal_score(objective, ctx.look_information)

        def score(lam, i, k, js, exact=exact, kept=kept):
            if kept[i, k] >= 0 and np.any(js == kept[i, k]):
                return (js == kept[i, k]).astype(float)
            return exact(lam, i, k, js)

        got = incremental_greedy(ctx, objective, keep)
        np.testing.assert_array_equal(got, greedy_slots(ctx, score))
        assert np.any(got & keep)


@pytest.mark.parametrize("policy_id", list(OBJECTIVES))
@pytest.mark.parametrize("case", list(CASES))
def test_certified_bound_with_a_previous_schedule(policy_id: str, case: str) -> None:
    """With the previous window's schedule in the context (the warm greedy keeps its looks): still
    objective <= exhaustive optimum <= bound and the fewest missing looks."""
    for seed in range(4):
        ctx = dataclasses.replace(_case(case, seed), warm_start=_random_schedule(np.random.default_rng(90 + seed), (2, 3, 3)))
        miss, best = _optima(case, seed)[policy_id]
        s = make_policy(policy_id, warm_greedy=True).plan(ctx)
        assert sum(s.relaxed.values()) == miss
        assert slew_violations(s.allocation, ctx) == 0 and np.all(ctx.allowed[s.allocation])
        tol = 1e-9 * max(abs(best), 1.0)
        assert s.objective <= best + tol <= s.bound + 2 * tol


def test_stacked_position_traces_match_numpy_linalg() -> None:
    """One column-wise Cholesky of the whole stack gives numpy's values and gradients, also on
    ill-conditioned matrices (scales over 12 decades), and refuses a matrix that is not positive definite."""
    from policies.stacked_cholesky import position_traces

    rng = np.random.default_rng(4)
    g = rng.normal(size=(2, 50, 6, 9))
    lam = g @ np.swapaxes(g, -1, -2) * 10.0 ** rng.uniform(-6, 6, (2, 50, 1, 1))
    lam[0, 0] = np.diag(10.0 ** np.arange(-6.0, 6.0, 2.0))
    maps = rng.normal(size=(2, 50, 3, 6))
    for mp in (None, maps):
        cov = np.linalg.inv(lam)
        a = np.broadcast_to(np.eye(3, 6), maps.shape) if mp is None else mp
        ac = a @ cov
        h, grad = position_traces(lam, mp, gradient=True)
        np.testing.assert_allclose(h, -np.sum(ac * a, axis=(-2, -1)), rtol=1e-10)
        want = np.swapaxes(ac, -1, -2) @ ac
        scale = np.abs(want).max(axis=(-2, -1), keepdims=True)
        np.testing.assert_allclose(grad / scale, want / scale, atol=1e-10)
    bad = lam.copy()
    bad[1, 7] = -np.eye(6)
    with pytest.raises(np.linalg.LinAlgError):
        position_traces(bad, None, gradient=False)


@pytest.mark.parametrize("objective", list(OBJECTIVES.values()), ids=list(OBJECTIVES))
def test_kept_move_values_are_the_exact_values_after_each_move(objective) -> None:
    """The local search's kept values of a move equal the criterion of the information with the look
    added or removed, at the units it changes, before and after other targets' information changes."""
    from policies.frank_wolfe import _MoveValues

    ctx = covariance_context(6, 2, 3, 5)
    info = ctx.look_information
    ev = objective.bind(info)
    rng = np.random.default_rng(6)
    alloc = rng.random(ctx.shape) < 0.3
    lam = ev.information(alloc)
    moves = _MoveValues(ev, info.factors)
    adds = tuple(rng.integers(0, s, 12) for s in ctx.shape)
    held = tuple(np.nonzero(alloc))  # only a look the schedule holds can leave it
    for _ in range(2):
        for sign, (ii, jj, kk) in ((+1.0, adds), (-1.0, held)):
            h, _ = ev.values(lam)
            got = np.broadcast_to(h, (ii.size,) + h.shape).copy()
            moves.write(got, lam, ii, jj, kk, sign)
            for c in range(ii.size):
                i, j, k = ii[c], jj[c], kk[c]
                hit = ev.affected(np.array([k]))[0][:, None, None]
                moved = lam[j] + sign * np.where(hit, info.factors[i, j, k] @ info.factors[i, j, k].T, 0.0)
                want, _ = ev.values(moved[None], np.array([j]))
                np.testing.assert_allclose(got[c, j], want[0], rtol=1e-12)
                others = np.arange(h.shape[0]) != j
                np.testing.assert_array_equal(got[c, others], h[others])
        # target 0 gains looks: its kept values are dropped, the others stay valid
        lam[0] = lam[0] + 5.0 * np.eye(6)
        moves.forget((0,))


@pytest.mark.parametrize("policy_id", ["predictive-minmax-position", "predictive-maxmin-logdet", "predictive-position"])
def test_observable_targets_option(policy_id: str) -> None:
    """targets="observable" plans the window on the targets with an admissible look: the same as the
    policy on that sub-window (embedded), certified there against the exhaustive optimum; unchanged
    when every target is observable."""
    from policies.predictive_covariance import restrict_targets

    for seed in range(3):
        rng = np.random.default_rng(300 + seed)
        allowed = rng.random((2, 4, 3)) < 0.7
        allowed[:, 1] = False  # target 1 is not observable in this window
        conf = rng.random((2, 4, 4)) < 0.3
        ctx = covariance_context(seed, 2, 4, 3, n_min=1, allowed=allowed, slew_conflicts=conf)
        keep = allowed.any(axis=(0, 2))
        sub = restrict_targets(ctx, keep)
        s = make_policy(policy_id, targets="observable", rel_gap=1e-4, max_iterations=60).plan(ctx)
        ref = make_policy(policy_id, rel_gap=1e-4, max_iterations=60).plan(sub)
        np.testing.assert_array_equal(s.allocation[:, keep], ref.allocation)
        assert not s.allocation[:, ~keep].any()
        assert s.objective == ref.objective and s.bound == ref.bound
        assert slew_violations(s.allocation, ctx) == 0 and np.all(ctx.allowed[s.allocation])
        assert s.relaxed.get(1) == 1
        miss, best = exhaustive(sub, OBJECTIVES[policy_id])
        tol = 1e-9 * max(abs(best), 1.0)
        assert s.objective <= best + tol <= s.bound + 2 * tol
        full = covariance_context(seed, 2, 4, 3, n_min=1)
        a = make_policy(policy_id, targets="observable").plan(full)
        b = make_policy(policy_id).plan(full)
        np.testing.assert_array_equal(a.allocation, b.allocation)
    with pytest.raises(Exception, match="targets"):
        make_policy(policy_id, targets="visible")


def isolated_target_context(seed: int) -> PlanningContext:
    """One observer, 3 targets, 5 steps: target 0 is poorly known (a 30x wider prior), in slew conflict
    with both others in every step, and not admissible in step 0 (the previous window's last look)."""
    rng = np.random.default_rng(seed)
    info = random_information(rng, 1, 3, 5)
    prior = info.prior.copy()
    prior[0] = prior[0] / 900.0
    info = LookInformation(info.factors, prior, info.backward_stms)
    c = np.einsum("mjlar,mjlar->mjl", info.factors, info.factors)
    allowed = np.ones((1, 3, 5), bool)
    allowed[0, 0, 0] = False
    conf = np.zeros((1, 3, 3), bool)
    conf[0, 0, 1:] = conf[0, 1:, 0] = True
    return PlanningContext(times=np.arange(5, dtype=float), c_projected=c, look_information=info, n_min=0,
                           allowed=allowed, slew_conflicts=conf)


def test_block_starts_are_admissible_and_slew_feasible() -> None:
    """Every block start keeps the mask and the slew conflicts of a feasible schedule, changes one
    observer's slots only, and those to one target or idle."""
    from policies.frank_wolfe import block_starts, round_schedule

    for seed in range(4):
        rng = np.random.default_rng(400 + seed)
        allowed = rng.random((2, 4, 6)) < 0.8
        conf = rng.random((2, 5, 4, 4)) < 0.4
        ctx = covariance_context(seed, 2, 4, 6, n_min=0, allowed=allowed, slew_conflicts=conf)
        base = round_schedule(ctx, ctx.c_projected)
        assert slew_violations(base, ctx) == 0
        starts = block_starts(ctx, base, (1, 3, 6))
        assert starts
        for s in starts:
            assert slew_violations(s, ctx) == 0 and np.all(ctx.allowed[s]) and (s.sum(axis=1) <= 1).all()
            changed = np.flatnonzero((s != base).any(axis=(1, 2)))
            assert changed.size == 1
            i = int(changed[0])
            slots = np.flatnonzero((s[i] != base[i]).any(axis=0))
            assert slots.max() <= 6
            looks = s[i][:, slots]
            assert np.flatnonzero(looks.any(axis=1)).size == 1  # the changed slots hold one target, or idle
    with pytest.raises(Exception, match="block_lengths"):
        make_policy("predictive-position", block_lengths=(0,))


@pytest.mark.parametrize("policy_id", ["predictive-position", "predictive-minmax-position"])
def test_block_starts_reach_a_target_isolated_by_slew(policy_id: str) -> None:
    """Without block starts the plan never looks at the isolated, poorly known target (every single-slot
    move onto it conflicts with a neighbour); with them (the default) it does, its objective is higher
    and it stays within the exhaustive optimum, slew-feasible and admissible."""
    objective = OBJECTIVES[policy_id]
    for seed in range(3):
        ctx = isolated_target_context(500 + seed)
        plain = make_policy(policy_id, block_lengths=()).plan(ctx)
        blocks = make_policy(policy_id).plan(ctx)
        _, best = exhaustive(ctx, objective)
        assert not plain.allocation[:, 0].any()
        assert blocks.allocation[:, 0].any()
        assert blocks.objective > plain.objective
        assert blocks.objective <= best + 1e-9 * max(abs(best), 1.0)
        assert slew_violations(blocks.allocation, ctx) == 0 and np.all(ctx.allowed[blocks.allocation])


def test_block_starts_are_tried_only_where_slews_conflict(monkeypatch) -> None:
    """Without slew conflicts every single-slot move is open, so the plan tries no block start; with
    them it tries the default lengths."""
    import policies.predictive_covariance as pc

    calls: list[tuple[int, ...]] = []

    def spy(ctx, alloc, lengths):
        calls.append(tuple(lengths))
        return []

    monkeypatch.setattr(pc, "block_starts", spy)
    free = covariance_context(3, 2, 4, 6, n_min=0)
    make_policy("predictive-position").plan(free)
    assert calls == []
    make_policy("predictive-position").plan(isolated_target_context(3))
    assert calls == [(2, 5, 10, 20)]


@pytest.mark.parametrize("objective", list(OBJECTIVES.values()), ids=list(OBJECTIVES))
@pytest.mark.parametrize("outer", [True, False], ids=["outer", "factors"])
def test_candidate_values_are_the_objective_bit_for_bit(objective, outer: bool, monkeypatch) -> None:
    """Re-evaluating only the targets whose looks changed gives each schedule's objective exactly (==),
    with the looks' outer products kept and through the factors."""
    import policies.covariance as cov
    from policies.frank_wolfe import candidate_values

    if not outer:
        monkeypatch.setattr(cov, "_OUTER_ENTRIES", 0)
    for seed in range(3):
        rng = np.random.default_rng(600 + seed)
        ctx = covariance_context(seed, 3, 4, 6)
        first = _random_schedule(rng, ctx.shape)
        schedules = [first, first.copy()]
        for _ in range(6):  # one observer's slots moved, as a block start does; or a whole other schedule
            s = first.copy()
            i = int(rng.integers(3))
            s[i] = _random_schedule(rng, ctx.shape)[i]
            schedules.append(s)
        schedules.append(_random_schedule(rng, ctx.shape))
        got = candidate_values(ctx, objective, schedules)
        assert got == [objective.value(s, ctx) for s in schedules]
