"""Piece moves with slew conflicts (policies.slew_search) against exhaustive search on tiny windows."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import policies.slew_search as slew_search
from policies.base import PlanningContext, counted_looks, slew_violations
from policies.slew_search import piece_families, piece_search, target_values
from policies.slots import slot_data, to_allocation


def _window(rng: np.random.Generator, m: int, n: int, l_steps: int, n_min: int) -> PlanningContext:
    c = 10.0 ** rng.uniform(9, 12, (m, n, l_steps))
    return PlanningContext(
        times=np.arange(l_steps, dtype=float), c_projected=c, prior_trace=10.0 ** rng.uniform(10, 12, n), n_min=n_min,
        allowed=rng.random((m, n, l_steps)) < 0.8, slew_conflicts=rng.random((m, n, n)) < 0.5,
    )


def _schedules(ctx: PlanningContext):
    """Every admissible slot assignment ``(S,)`` (mask and slew conflicts)."""
    m, n, l_steps = ctx.shape
    for choice in itertools.product(range(-1, n), repeat=m * l_steps):
        a = np.array(choice)
        alloc = to_allocation(a, ctx.shape)
        if np.all(ctx.allowed[alloc]) and slew_violations(alloc, ctx) == 0:
            yield a


def _need(ctx: PlanningContext) -> np.ndarray:
    return np.minimum(ctx.n_min, ctx.allowed[:, :, : ctx.counted_steps()].sum(axis=(0, 2)))


@pytest.mark.parametrize("seed", range(6))
def test_a_run_over_the_whole_window_reaches_the_exhaustive_optimum(seed: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """One observer, runs as long as the window: from any admissible start meeting the needs, the
    lexicographic rule ends at the best minimum of every schedule meeting them."""
    monkeypatch.setattr(slew_search, "RUN_CANDIDATES", 3**4)
    rng = np.random.default_rng(seed)
    ctx = _window(rng, 1, 2, 4, 1)
    data, conf, need = slot_data(ctx), ctx.conflicts(), _need(ctx)
    families = piece_families(data, conf)
    assert families[0].slots.shape == (1, 4)
    feasible = [a for a in _schedules(ctx) if np.all(counted_looks(to_allocation(a, ctx.shape), ctx) >= need)]
    best = max(float(target_values(data, a).min()) for a in feasible)
    for start in feasible[:: max(len(feasible) // 5, 1)]:
        got = piece_search(data, start, conf, need, families)
        assert float(target_values(data, got).min()) == pytest.approx(best, rel=1e-12)


@pytest.mark.parametrize("seed", range(8))
def test_piece_moves_stay_admissible_and_only_improve(seed: int) -> None:
    """Two observers: every result is allowed and slew-feasible, keeps each target's counted looks at
    or above min(need, its start's), and never lowers the minimum; the lexicographic rule never lowers
    the sorted values lexicographically."""
    rng = np.random.default_rng(100 + seed)
    ctx = _window(rng, 2, 2, 4, 1)
    data, conf, need = slot_data(ctx), ctx.conflicts(), _need(ctx)
    families = piece_families(data, conf)
    assert len(families) == 2  # runs and one step of both observers
    starts = list(_schedules(ctx))
    for start in [starts[i] for i in rng.choice(len(starts), 10, replace=False)]:
        before = target_values(data, start)
        looks0 = counted_looks(to_allocation(start, ctx.shape), ctx)
        for tau in (None, float(before.min()) * 1.5):
            got = piece_search(data, start, conf, need, families, tau=tau)
            alloc = to_allocation(got, ctx.shape)
            assert np.all(ctx.allowed[alloc]) and slew_violations(alloc, ctx) == 0
            assert np.all(counted_looks(alloc, ctx) >= np.minimum(need, looks0))
            after = target_values(data, got)
            assert after.min() >= before.min() * (1 - 1e-12)
            if tau is None:
                assert tuple(np.sort(after)) >= tuple(np.sort(before) * (1 - 1e-12))


def test_a_move_budget_and_a_stop_value_end_the_search() -> None:
    """No move at all within a budget of 0; a stop value at the start's minimum ends it at once."""
    rng = np.random.default_rng(7)
    ctx = _window(rng, 2, 2, 4, 1)
    data, conf, need = slot_data(ctx), ctx.conflicts(), _need(ctx)
    families = piece_families(data, conf)
    start = next(iter(_schedules(ctx)))
    assert np.array_equal(piece_search(data, start, conf, need, families, moves=0), start)
    low = float(target_values(data, start).min())
    assert np.array_equal(piece_search(data, start, conf, need, families, stop_value=low), start)
    assert not np.array_equal(piece_search(data, start, conf, need, families), start)
