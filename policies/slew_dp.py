"""Slew-aware planning by dynamic programming instead of a general MIP.

With slew conflicts (observer i looking at target j in step k cannot look at j2 in step k+1), one
observer's schedule is a path through a (step x target-or-idle) graph: its best schedule for given
look weights is a longest path, found by a Viterbi recursion in ``O(L N^2)`` per observer
(:func:`best_paths`, vectorised over observers). Observers interact only through the minimum looks,
so max-trace decomposes once those are priced (:func:`max_trace_lagrangian`): for prices
``mu_j >= 0`` on "counted looks of j >= n_min",

    D(mu) = sum_i longest_path_i(c + mu [k counted]) - n_min sum_j mu_j + n_min sum_j max(0, mu_j - P)

bounds ``objective - P * missing`` of every slew-feasible schedule (weak duality; ``P`` = the
penalty of one missing look). Subgradient steps on ``mu`` lower the bound; every path set is
repaired to the minimum looks (without creating a conflict) and kept if best, so each round
certifies a gap. Idle is always allowed and breaks any conflict.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def transition_costs(conflicts: np.ndarray | None, shape: tuple[int, int, int]) -> np.ndarray:
    """``(M, L-1, N+1, N+1)``: 0 where a in step k may precede b in step k+1, -inf on a slew conflict
    (``conflicts`` ``(M, L-1, N, N)`` bool or None); index N is idle, which never conflicts."""
    m, n, l_steps = shape
    step = np.zeros((m, max(l_steps - 1, 0), n + 1, n + 1))
    if conflicts is not None:
        step[:, :, :n, :n][conflicts] = -np.inf
    return step


def best_paths(weights: np.ndarray, allowed: np.ndarray, conflicts: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Each observer's best slew-feasible schedule for look ``weights``.

    Args:
        weights: ``(M, N, L)`` value of a look (idle is worth 0; a look of weight <= 0 is never taken).
        allowed: ``(M, N, L)`` bool.
        conflicts: ``(M, L-1, N, N)`` bool (``[i, k, j, j2]``: j in step k excludes j2 in step k+1) or None.

    Returns:
        (targets ``(M, L)`` int, -1 idle; path values ``(M,)``). Ties go to the lowest target index
        (idle last), so the result is deterministic.
    """
    m, n, l_steps = weights.shape
    obs = np.arange(m)
    # w[i, k, j]: value of a look (-inf where it cannot be taken); column n: idle, worth 0
    w = np.zeros((m, l_steps, n + 1))
    w[:, :, :n] = np.where(allowed & (weights > 0), weights, -np.inf).transpose(0, 2, 1)
    step = transition_costs(conflicts, (m, n, l_steps))
    # score[i, j]: best value of steps 0..k ending in j; back[i, k, j]: its predecessor in step k - 1
    score = w[:, 0].copy()
    back = np.empty((m, l_steps, n + 1), np.int64)
    trans = np.empty((m, n + 1, n + 1))
    for k in range(1, l_steps):
        np.add(score[:, :, None], step[:, k - 1], out=trans)
        trans.argmax(axis=1, out=back[:, k])
        trans.max(axis=1, out=score)
        score += w[:, k]
    state = score.argmax(axis=1)
    value = score[obs, state]
    path = np.empty((m, l_steps), np.int64)
    for k in range(l_steps - 1, -1, -1):
        path[:, k] = state
        if k > 0:
            state = back[obs, k, state]
    return np.where(path == n, -1, path), value


def paths_allocation(paths: np.ndarray, n: int) -> np.ndarray:
    """Targets per (observer, step) ``(M, L)`` (-1 idle) -> allocation ``(M, N, L)`` bool."""
    m, l_steps = paths.shape
    alloc = np.zeros((m, n, l_steps), bool)
    ii, kk = np.nonzero(paths >= 0)
    alloc[ii, paths[ii, kk], kk] = True
    return alloc


@dataclass(frozen=True)
class LagrangianResult:
    """Outcome of :func:`max_trace_lagrangian` (scaled units).

    Attributes:
        allocation: best slew-feasible schedule found ``(M, N, L)`` bool.
        value: its total weight.
        missing: its missing counted looks.
        bound: certified upper bound of the total weight among schedules with the fewest missing looks.
        gap: certified relative gap of ``allocation``.
        rounds: subgradient rounds run.
    """

    allocation: np.ndarray
    value: float
    missing: int
    bound: float
    gap: float
    rounds: int


def repair_with_idling(alloc: np.ndarray, c: np.ndarray, allowed: np.ndarray, conflicts: np.ndarray,
                       counted_steps: int, need: np.ndarray) -> np.ndarray:
    """Meet the looks ``need`` ``(N,)`` one look at a time, at the least loss, never creating a conflict.

    A look of target j goes into a counted slot (i, k) where j is allowed; the slot's current look and
    any neighbouring look (k - 1, k + 1) that would conflict with j are given up (each must belong to
    a target with looks to spare, or be idle). Stops when every need is met or no such change is left.
    Every change is scored at once; ties go to the first (short targets ascending, then observers,
    then steps). Returns the repaired allocation ``(M, N, L)`` bool.
    """
    _, n, l_steps = c.shape
    path = np.where(alloc.any(axis=1), alloc.argmax(axis=1), -1)  # (M, L)
    looks = np.bincount(path[:, :counted_steps][path[:, :counted_steps] >= 0], minlength=n)
    # every possible change (target, observer, counted step) in that order, with what does not change
    j_all, i_all, k_all = np.nonzero(allowed[:, :, :counted_steps].transpose(1, 0, 2))
    gain_all = c[i_all, j_all, k_all]
    before_all = np.maximum(k_all - 1, 0)
    after_all = np.minimum(k_all + 1, l_steps - 1)
    pair_all = np.minimum(k_all, max(l_steps - 2, 0))  # the conflict table's step of (k, k + 1)
    has_before_all, has_after_all = k_all > 0, k_all + 1 < l_steps
    after_counted_all = k_all + 1 < counted_steps
    while True:
        sel = (looks < need)[j_all]
        if not sel.any():
            break
        jj, ii, kk = j_all[sel], i_all[sel], k_all[sel]
        here = path[ii, kk]
        if l_steps > 1:
            before, after = before_all[sel], after_all[sel]
            prev = np.where(has_before_all[sel], path[ii, before], -1)
            nxt = np.where(has_after_all[sel], path[ii, after], -1)
            drop_prev = (prev >= 0) & conflicts[ii, before, np.maximum(prev, 0), jj]
            drop_next = (nxt >= 0) & conflicts[ii, pair_all[sel], jj, np.maximum(nxt, 0)]
        else:
            before = after = kk
            prev = nxt = np.full(kk.size, -1)
            drop_prev = drop_next = np.zeros(kk.size, bool)
        # the counted looks given up: the slot's own, and the dropped neighbours' inside the counted
        # steps (k - 1 always is); each target must have looks to spare for all it gives up
        lost_prev = np.where(drop_prev, prev, -1)
        lost_next = np.where(drop_next & after_counted_all[sel], nxt, -1)
        spare = looks - need
        over = np.zeros(kk.size, bool)
        for lost, other_a, other_b in ((here, lost_prev, lost_next), (lost_prev, here, lost_next), (lost_next, here, lost_prev)):
            times = 1 + (lost == other_a).astype(np.int64) + (lost == other_b)
            over |= (lost >= 0) & (times > spare[np.maximum(lost, 0)])
        ok = (here != jj) & ~over
        if not ok.any():
            break
        # the same sum, in the same order, as the slot's, then k - 1's, then k + 1's lost value
        loss = np.where(here >= 0, c[ii, np.maximum(here, 0), kk], 0.0)
        loss = loss + np.where(drop_prev, c[ii, np.maximum(prev, 0), before], 0.0)
        loss = loss + np.where(drop_next, c[ii, np.maximum(nxt, 0), after], 0.0)
        loss = np.where(ok, loss - gain_all[sel], np.inf)
        b = int(loss.argmin())
        i, k, j = int(ii[b]), int(kk[b]), int(jj[b])
        for q, dropped in ((k, True), (k - 1, bool(drop_prev[b])), (k + 1, bool(drop_next[b]))):
            if not dropped:
                continue
            if path[i, q] >= 0 and q < counted_steps:
                looks[path[i, q]] -= 1
            path[i, q] = -1
        path[i, k] = j
        looks[j] += 1
    return paths_allocation(path, n)


_STALL_ROUNDS = 5
"""Subgradient rounds without a better bound before the step factor halves."""


def max_trace_lagrangian(
    c: np.ndarray,
    allowed: np.ndarray,
    conflicts: np.ndarray,
    counted_steps: int,
    n_min: int,
    penalty: float,
    rounds: int,
    rel_gap: float,
) -> LagrangianResult:
    """Max-trace with slew conflicts and minimum looks by prices on the minimum looks.

    Looks a target cannot get (fewer allowed counted slots than ``n_min``) are missing in every
    schedule, so the prices apply to ``need_j = min(n_min, allowed counted slots of j)``; the bound
    then certifies the total weight among schedules with the fewest missing looks exactly whenever
    the needs can be met. Step sizes: Polyak towards the best schedule (or 5% below the bound while
    that one misses needed looks), halved after ``_STALL_ROUNDS`` rounds without a better bound.

    Args:
        c: scaled coefficients ``(M, N, L)`` >= 0.
        allowed: ``(M, N, L)`` bool; conflicts: ``(M, L-1, N, N)`` bool.
        counted_steps: leading steps whose looks count towards ``n_min``.
        penalty: cost of one missing look (more than any change of the objective a look can buy).
        rounds: most subgradient rounds (the work budget).
        rel_gap: stop once the certified gap is within it.
    """
    m, n, l_steps = c.shape
    counted = np.zeros(l_steps, bool)
    counted[:counted_steps] = True
    need = np.minimum(n_min, allowed[:, :, :counted_steps].sum(axis=(0, 2)))
    unavoidable = int((n_min - need).sum())
    mu = np.zeros(n)
    best: tuple[float, np.ndarray, float, int] | None = None  # (score, allocation, value, missing needed looks)
    bound = np.inf
    theta, stall = 1.0, 0
    done = 0
    for done in range(1, max(int(rounds), 1) + 1):
        paths, values = best_paths(c + mu[None, :, None] * counted[None, None, :], allowed, conflicts)
        dual = float(values.sum() - need @ mu + need @ np.maximum(mu - penalty, 0.0))
        if dual < bound - 1e-12 * abs(dual):
            bound, stall = dual, 0
        else:
            stall += 1
            if stall >= _STALL_ROUNDS:
                theta, stall = theta / 2, 0
        alloc = paths_allocation(paths, n)
        looks = alloc[:, :, :counted_steps].sum(axis=(0, 2))
        cands = [alloc]
        if (looks < need).any() and stall == 0:  # repair (Python loops) only where the prices improved
            cands.append(repair_with_idling(alloc, c, allowed, conflicts, counted_steps, need))
        for cand in cands:
            value = float(c[cand].sum())
            missing = int(np.maximum(need - cand[:, :, :counted_steps].sum(axis=(0, 2)), 0).sum())
            score = value - penalty * missing
            if best is None or score > best[0]:
                best = (score, cand, value, missing)
        if _gap(bound, best[0]) <= rel_gap:
            break
        sub = looks - need  # a subgradient of D at mu is -(looks - need), outside the penalty kink
        norm = float(sub @ sub)
        if norm == 0.0:
            break
        target = best[0] if best[3] == 0 else bound - 0.05 * abs(bound)
        step = theta * max(bound - target, 1e-9 * max(abs(bound), 1e-300)) / norm
        mu = np.clip(mu - step * sub, 0.0, penalty)
    assert best is not None
    score, alloc, value, missing = best
    certified = bound + penalty * missing  # among schedules with the fewest missing looks
    return LagrangianResult(alloc, value, missing + unavoidable, certified, _gap(certified, value), done)


def _gap(bound: float, score: float) -> float:
    if not np.isfinite(bound):
        return np.inf
    return max(bound - score, 0.0) / max(abs(bound), 1e-300)
