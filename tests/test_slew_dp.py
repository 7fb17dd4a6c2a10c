"""Slew-aware dynamic programs against exhaustive search on tiny instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from policies.base import PlanningContext, counted_looks, make_policy, slew_violations
from policies.slew_dp import best_paths, max_trace_lagrangian, paths_allocation


def _path_ok(path, allowed_i, conf_i) -> bool:
    for k, j in enumerate(path):
        if j >= 0 and not allowed_i[j, k]:
            return False
        if k > 0 and j >= 0 and path[k - 1] >= 0 and conf_i[k - 1, path[k - 1], j]:
            return False
    return True


@pytest.mark.parametrize("seed", range(30))
def test_best_paths_equal_exhaustive(seed: int) -> None:
    rng = np.random.default_rng(seed)
    m, n, l_steps = 2, int(rng.integers(1, 4)), int(rng.integers(1, 5))
    w = rng.random((m, n, l_steps)) * (rng.random((m, n, l_steps)) < 0.9)
    allowed = rng.random((m, n, l_steps)) < 0.8
    conf = rng.random((m, max(l_steps - 1, 0), n, n)) < 0.5
    paths, values = best_paths(w, allowed, conf)
    for i in range(m):
        assert _path_ok(paths[i], allowed[i], conf[i])
        got = sum(w[i, j, k] for k, j in enumerate(paths[i]) if j >= 0)
        assert got == pytest.approx(values[i], abs=1e-12)
        best = max(
            sum(w[i, j, k] for k, j in enumerate(p) if j >= 0)
            for p in itertools.product(range(-1, n), repeat=l_steps)
            if _path_ok(p, allowed[i], conf[i])
        )
        assert values[i] == pytest.approx(best, abs=1e-12)


def _exhaustive_max_trace(c, allowed, conf, counted_steps, n_min):
    """(fewest missing looks, best total among those) over every slew-feasible schedule."""
    m, n, l_steps = c.shape
    per_obs = [
        [p for p in itertools.product(range(-1, n), repeat=l_steps) if _path_ok(p, allowed[i], conf[i])] for i in range(m)
    ]
    best = None
    for combo in itertools.product(*per_obs):
        alloc = paths_allocation(np.array(combo), n)
        miss = int(np.maximum(n_min - alloc[:, :, :counted_steps].sum(axis=(0, 2)), 0).sum())
        val = float(c[alloc].sum())
        if best is None or (-miss, val) > (-best[0], best[1]):
            best = (miss, val)
    return best


@pytest.mark.parametrize("seed", range(12))
def test_lagrangian_bound_is_certified_and_tight_on_tiny_instances(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    m, n, l_steps = 2, 3, 3
    c = rng.random((m, n, l_steps)) ** 2
    allowed = rng.random((m, n, l_steps)) < 0.8
    conf = rng.random((m, l_steps - 1, n, n)) < 0.4
    counted, n_min = int(rng.integers(1, l_steps + 1)), int(rng.integers(1, 3))
    ctx = PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, allowed=allowed, slew_conflicts=conf,
                          n_min=n_min, executed_steps=counted)
    penalty = float(m * l_steps) + 1.0
    res = max_trace_lagrangian(c, allowed, conf, ctx.counted_steps(), n_min, penalty, rounds=200, rel_gap=0.0)
    assert slew_violations(res.allocation, ctx) == 0
    miss, best = _exhaustive_max_trace(c, allowed, conf, ctx.counted_steps(), n_min)
    assert res.missing >= miss
    if res.missing == miss:  # weak duality: no schedule with the fewest missing looks beats the bound
        assert best <= res.bound + 1e-9
        assert res.value <= best + 1e-9
        assert res.gap == pytest.approx(max(res.bound - res.value, 0.0) / res.bound)


@pytest.mark.parametrize("seed", range(12))
def test_repair_with_idling_meets_needs_without_conflicts(seed: int) -> None:
    from policies.slew_dp import repair_with_idling

    rng = np.random.default_rng(300 + seed)
    m, n, l_steps = 2, 4, 6
    c = rng.random((m, n, l_steps))
    allowed = rng.random((m, n, l_steps)) < 0.8
    conf = rng.random((m, l_steps - 1, n, n)) < 0.5
    paths, _ = best_paths(c, allowed, conf)
    alloc = paths_allocation(paths, n)
    need = np.minimum(1, allowed[:, :, :4].sum(axis=(0, 2)))
    out = repair_with_idling(alloc, c, allowed, conf, 4, need)
    ctx = PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, allowed=allowed, slew_conflicts=conf)
    assert slew_violations(out, ctx) == 0 and not (out & ~allowed).any()
    assert out.sum(axis=1).max() <= 1
    looks = out[:, :, :4].sum(axis=(0, 2))
    before = alloc[:, :, :4].sum(axis=(0, 2))
    assert np.maximum(need - looks, 0).sum() <= np.maximum(need - before, 0).sum()


@pytest.mark.parametrize("seed", range(8))
def test_slew_max_trace_policy_equals_exhaustive(seed: int) -> None:
    rng = np.random.default_rng(200 + seed)
    m, n, l_steps = 2, 3, 3
    c = 10.0 ** rng.uniform(6, 13, (m, n, l_steps))
    conf = rng.random((m, n, n)) < 0.5
    ctx = PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c, slew_conflicts=conf, n_min=2)
    s = make_policy("predictive-max", backend="direct", mip_rel_gap=0.0).plan(ctx)
    assert slew_violations(s.allocation, ctx) == 0
    miss, best = _exhaustive_max_trace(c, ctx.allowed, ctx.conflicts(), ctx.counted_steps(), 2)
    assert int(np.maximum(2 - counted_looks(s.allocation, ctx), 0).sum()) == miss
    assert s.objective == pytest.approx(best, rel=1e-9)


def _reference_repair_with_idling(alloc, c, allowed, conflicts, counted_steps, need):
    """repair_with_idling one candidate at a time (the plain loops): the first least-loss change wins."""
    _, n, l_steps = c.shape
    path = np.where(alloc.any(axis=1), alloc.argmax(axis=1), -1)
    looks = np.bincount(path[:, :counted_steps][path[:, :counted_steps] >= 0], minlength=n)
    while (looks < need).any():
        best = None
        for j in np.nonzero(looks < need)[0]:
            for i, k in zip(*np.nonzero(allowed[:, j, :counted_steps])):
                drop = [k]
                if k > 0 and path[i, k - 1] >= 0 and conflicts[i, k - 1, path[i, k - 1], j]:
                    drop.append(k - 1)
                if k + 1 < l_steps and path[i, k + 1] >= 0 and conflicts[i, k, j, path[i, k + 1]]:
                    drop.append(k + 1)
                lost = [path[i, q] for q in drop if path[i, q] >= 0 and q < counted_steps]
                if path[i, k] == j or any(lost.count(t) > looks[t] - need[t] for t in set(lost)):
                    continue
                loss = sum(c[i, path[i, q], q] for q in drop if path[i, q] >= 0) - c[i, j, k]
                if best is None or loss < best[0]:
                    best = (loss, i, k, j, drop)
        if best is None:
            break
        _, i, k, j, drop = best
        for q in drop:
            if path[i, q] >= 0 and q < counted_steps:
                looks[path[i, q]] -= 1
            path[i, q] = -1
        path[i, k] = j
        looks[j] += 1
    return paths_allocation(path, n)


def _reference_greedy_repair(alloc, ctx, weights):
    """The slew-aware greedy minimum-look repair one candidate at a time (the plain loops)."""
    m, n, l_steps = ctx.shape
    conf = ctx.conflicts()
    assign = np.where(alloc.any(axis=1), alloc.argmax(axis=1), -1)
    e = ctx.counted_steps()
    looks = counted_looks(alloc, ctx).astype(np.int64)
    while (looks < ctx.n_min).any():
        best = None
        for j in np.nonzero(looks < ctx.n_min)[0]:
            for i in range(m):
                for k in range(e):
                    cur = assign[i, k]
                    if cur == j or not ctx.allowed[i, j, k] or (cur >= 0 and looks[cur] <= ctx.n_min):
                        continue
                    if conf is not None and (
                        (k > 0 and assign[i, k - 1] >= 0 and conf[i, k - 1, assign[i, k - 1], j])
                        or (k + 1 < l_steps and assign[i, k + 1] >= 0 and conf[i, k, j, assign[i, k + 1]])
                    ):
                        continue
                    loss = (weights[i, cur, k] if cur >= 0 else 0.0) - weights[i, j, k]
                    if best is None or loss < best[0]:
                        best = (loss, i, k, j)
        if best is None:
            break
        _, i, k, j = best
        if assign[i, k] >= 0:
            looks[assign[i, k]] -= 1
        assign[i, k] = j
        looks[j] += 1
    return paths_allocation(assign, n)


@pytest.mark.parametrize("seed", range(40))
def test_vectorised_repairs_equal_the_plain_loops(seed: int) -> None:
    """Both slew-aware repairs score every change at once: same choices and ties as one at a time
    (integer weights on odd seeds, so ties are common)."""
    from policies.myopic import greedy_allocation, repair_min_looks
    from policies.slew_dp import repair_with_idling

    rng = np.random.default_rng(900 + seed)
    m, n, l_steps = int(rng.integers(1, 4)), int(rng.integers(1, 6)), int(rng.integers(1, 9))
    counted_steps = int(rng.integers(1, l_steps + 1))
    c = rng.integers(0, 4, (m, n, l_steps)).astype(float) if seed % 2 else rng.random((m, n, l_steps))
    allowed = rng.random((m, n, l_steps)) < 0.7
    conf = rng.random((m, max(l_steps - 1, 0), n, n)) < 0.5
    paths = best_paths(c, allowed, conf)[0] if seed % 3 else np.where(rng.random((m, l_steps)) < 0.3, -1, rng.integers(0, n, (m, l_steps)))
    alloc = paths_allocation(paths, n) & allowed
    need = np.minimum(int(rng.integers(1, 3)), allowed[:, :, :counted_steps].sum(axis=(0, 2)))
    assert np.array_equal(
        repair_with_idling(alloc, c, allowed, conf, counted_steps, need),
        _reference_repair_with_idling(alloc, c, allowed, conf, counted_steps, need),
    )
    ctx = PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c + 1.0, allowed=allowed, n_min=int(need.max(initial=1)),
                          slew_conflicts=conf if l_steps > 1 else None, executed_steps=counted_steps)
    if ctx.conflicts() is None:  # one step or no conflict drawn: the exact repair, not the greedy one
        return
    start = greedy_allocation(ctx, c)
    assert np.array_equal(repair_min_looks(start, ctx, coefficients=c), _reference_greedy_repair(start, ctx, c))
