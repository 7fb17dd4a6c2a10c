"""The max-min large-neighbourhood search: exact when every target is freed, monotone and feasible always."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from policies.base import PlanningContext, counted_looks
from policies.budget import Clock
from policies import maxmin
from policies.maxmin import PredictiveMaxMinPolicy, local_search
from policies.maxmin_lns import neighbourhood_search, subset_mip
from policies.objectives import MAX_MIN
from policies.slots import assign_with_minimum_looks, slot_data, target_values, to_allocation


def _ctx(seed: int, m: int, n: int, l_steps: int, n_min: int, executed: int | None = None) -> PlanningContext:
    rng = np.random.default_rng(seed)
    return PlanningContext(
        times=np.arange(l_steps, dtype=float), c_projected=10.0 ** rng.uniform(8, 11, (m, n, l_steps)),
        allowed=rng.random((m, n, l_steps)) < 0.8, prior_trace=10.0 ** rng.uniform(9, 11, n), n_min=n_min,
        executed_steps=executed,
    )


def _schedules_with_minimum_looks(ctx: PlanningContext) -> list[tuple[float, np.ndarray]]:
    """(minimum value (scaled), slot assignment) of every schedule that has all its minimum looks."""
    data = slot_data(ctx)
    out = []
    for choice in itertools.product(range(-1, ctx.shape[1]), repeat=data.c.shape[0]):
        a = np.array(choice)
        busy = a >= 0
        if not data.allowed[np.nonzero(busy)[0], a[busy]].all():
            continue
        if (counted_looks(to_allocation(a, ctx.shape), ctx) < ctx.n_min).any():
            continue
        out.append((float(target_values(data, a).min()), a))
    return out


def _random_start(ctx: PlanningContext, seed: int) -> np.ndarray:
    """A random slot assignment of allowed looks that has every minimum look."""
    data = slot_data(ctx)
    weights = np.random.default_rng(seed).random(data.c.shape)
    start = assign_with_minimum_looks(weights, data.allowed, data.counted, ctx.n_min)
    assert (counted_looks(to_allocation(start, ctx.shape), ctx) >= ctx.n_min).all()
    return start


@pytest.mark.parametrize("seed", range(6))
def test_freeing_every_target_reaches_the_exhaustive_optimum(seed: int) -> None:
    """With every target freed, one round is the whole MILP: from the worst schedule that has its minimum
    looks it reaches the best one found by enumerating every schedule."""
    ctx = _ctx(300 + seed, 2, 3, 3, n_min=1)
    data = slot_data(ctx)
    schedules = _schedules_with_minimum_looks(ctx)
    assert schedules, "the instance must admit the minimum looks"
    worst = min(schedules, key=lambda s: s[0])
    best = max(s[0] for s in schedules)
    assert best > worst[0] * (1 + 1e-6), "the test needs room to improve"
    out, kept = neighbourhood_search(data, worst[1], 3, Clock(None), np.inf, lambda a: a, poorest=3, donors=0)
    assert kept == 1
    assert target_values(data, out).min() == pytest.approx(best, rel=1e-9)


@pytest.mark.parametrize("seed", range(6))
def test_rounds_raise_the_sorted_values_and_keep_a_feasible_schedule(seed: int) -> None:
    """Every kept round raises the freed targets' minimum, so the sorted target values rise
    lexicographically; the schedule keeps one look per slot, allowed looks only and the minimum looks."""
    ctx = _ctx(400 + seed, 3, 12, 10, n_min=2, executed=4)
    data = slot_data(ctx)
    start = _random_start(ctx, seed)
    history = [np.sort(target_values(data, start))]

    def record(a: np.ndarray) -> np.ndarray:
        history.append(np.sort(target_values(data, a)))
        return a

    out, kept = neighbourhood_search(data, start, 12, Clock(None), np.inf, record, poorest=3, donors=2, nodes=5)
    assert kept == len(history) - 1 >= 1
    for before, after in zip(history, history[1:]):
        diff = np.nonzero(~np.isclose(after, before, rtol=1e-12, atol=0.0))[0]
        assert diff.size and after[diff[0]] > before[diff[0]]
    alloc = to_allocation(out, ctx.shape)
    assert not (alloc & ~ctx.allowed).any()
    assert (counted_looks(alloc, ctx) >= ctx.n_min).all()


def test_subset_mip_keeps_the_other_targets_looks() -> None:
    """Slots of targets outside the freed subset keep their look; the freed targets keep n_min looks."""
    ctx = _ctx(7, 3, 10, 8, n_min=2, executed=4)
    data = slot_data(ctx)
    start = local_search(data, _random_start(ctx, 7), None, Clock(None))
    subset = np.array([0, 3, 5])
    out = subset_mip(data, start, subset, 20, Clock(None))
    assert out is not None
    untouched = (start >= 0) & ~np.isin(start, subset)
    assert np.array_equal(out[untouched], start[untouched])
    assert np.isin(out[~untouched & (out >= 0)], subset).all()
    assert target_values(data, out)[subset].min() >= target_values(data, start)[subset].min() * (1 - 1e-12)


def test_policy_option_improves_a_window_short_of_the_gap_deterministically() -> None:
    """Without a MIP (node_limit 0) the heuristics leave a gap; lns_rounds closes some of it and gives
    the same schedule twice."""
    ctx = _ctx(11, 4, 16, 12, n_min=2, executed=4)
    plain = PredictiveMaxMinPolicy(mip_rel_gap=1e-6, node_limit=0).plan(ctx)
    assert plain.gap > 1e-3
    runs = [PredictiveMaxMinPolicy(mip_rel_gap=1e-6, node_limit=0, lns_rounds=3).plan(ctx) for _ in range(2)]
    assert np.array_equal(runs[0].allocation, runs[1].allocation)
    assert MAX_MIN.value(runs[0].allocation, ctx) > MAX_MIN.value(plain.allocation, ctx) * (1 + 1e-9)
    assert runs[0].timings["lns_kept"] >= 1
    assert (counted_looks(runs[0].allocation, ctx) >= ctx.n_min).all()


def test_default_searches_where_the_mip_runs_and_not_above(monkeypatch: pytest.MonkeyPatch) -> None:
    """``lns_rounds`` None: AUTO_LNS_ROUNDS rounds (3 here, for time) after a MIP that ends short of the
    gap; none on a window above ``mip_max_vars`` (no MIP there)."""
    monkeypatch.setattr(maxmin, "AUTO_LNS_ROUNDS", 3)
    ctx = _ctx(21, 4, 16, 12, n_min=2, executed=4)
    opts = {"mip_rel_gap": 1e-6, "node_limit": 1, "backend": "direct"}
    auto, three, none = (PredictiveMaxMinPolicy(**opts, lns_rounds=k).plan(ctx) for k in (None, 3, 0))
    assert none.gap > 1e-3 and "lns_s" not in none.timings
    assert np.array_equal(auto.allocation, three.allocation) and auto.timings["lns_kept"] == three.timings["lns_kept"] >= 1
    assert MAX_MIN.value(auto.allocation, ctx) > MAX_MIN.value(none.allocation, ctx) * (1 + 1e-9)
    large = {**opts, "mip_max_vars": 0}
    auto, none = (PredictiveMaxMinPolicy(**large, lns_rounds=k).plan(ctx) for k in (None, 0))
    assert auto.gap > 1e-3 and "lns_s" not in auto.timings
    assert np.array_equal(auto.allocation, none.allocation)


@pytest.mark.parametrize("bad", [-1, True, 1.5])
def test_lns_rounds_is_checked_by_name(bad: object) -> None:
    with pytest.raises(ValueError, match="lns_rounds"):
        PredictiveMaxMinPolicy(lns_rounds=bad)  # type: ignore[arg-type]
