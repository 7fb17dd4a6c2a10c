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
    w = np.where(allowed & (weights > 0), weights, -np.inf)
    obs = np.arange(m)
    # score[i, j]: best value of steps 0..k ending in target j (column n: idle)
    score = np.concatenate([w[:, :, 0], np.zeros((m, 1))], axis=1)
    back = np.zeros((m, l_steps, n + 1), np.int64)
    for k in range(1, l_steps):
        best_prev = score.max(axis=1)
        arg_prev = score.argmax(axis=1)
        if conflicts is None:
            into = np.broadcast_to(best_prev[:, None], (m, n)).copy()
            arg = np.broadcast_to(arg_prev[:, None], (m, n)).copy()
        else:
            # trans[i, j_prev, j] = score of j_prev where j_prev -> j is allowed
            trans = np.where(conflicts[:, k - 1], -np.inf, score[:, :n, None])
            trans = np.concatenate([trans, np.broadcast_to(score[:, n, None, None], (m, 1, n))], axis=1)
            arg = trans.argmax(axis=1)
            into = np.take_along_axis(trans, arg[:, None, :], axis=1)[:, 0, :]
        back[:, k, :n] = arg
        back[:, k, n] = arg_prev
        score = np.concatenate([into + w[:, :, k], best_prev[:, None]], axis=1)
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
        bound: certified upper bound of ``value - penalty * missing`` over all slew-feasible schedules.
        rounds: subgradient rounds run.
    """

    allocation: np.ndarray
    value: float
    missing: int
    bound: float
    rounds: int


def max_trace_lagrangian(
    c: np.ndarray,
    allowed: np.ndarray,
    conflicts: np.ndarray,
    counted_steps: int,
    n_min: int,
    penalty: float,
    repair,
    rounds: int,
    rel_gap: float,
) -> LagrangianResult:
    """Max-trace with slew conflicts and minimum looks by prices on the minimum looks.

    Args:
        c: scaled coefficients ``(M, N, L)`` >= 0.
        allowed: ``(M, N, L)`` bool; conflicts: ``(M, L-1, N, N)`` bool.
        counted_steps: leading steps whose looks count towards ``n_min``.
        penalty: cost of one missing look (more than any change of the objective a look can buy).
        repair: ``allocation -> allocation`` meeting the minimum looks where it can without conflicts.
        rounds: most subgradient rounds (the work budget).
        rel_gap: stop once ``(bound - (value - penalty * missing)) / bound`` is within it.
    """
    m, n, l_steps = c.shape
    counted = np.zeros(l_steps, bool)
    counted[:counted_steps] = True
    mu = np.zeros(n)
    best: tuple[float, np.ndarray, float, int] | None = None  # (score, allocation, value, missing)
    bound = np.inf
    step_scale = float(c.max(initial=0.0)) or 1.0
    done = 0
    for done in range(1, max(int(rounds), 1) + 1):
        paths, values = best_paths(c + mu[None, :, None] * counted[None, None, :], allowed, conflicts)
        dual = float(values.sum() - n_min * mu.sum() + n_min * np.maximum(mu - penalty, 0.0).sum())
        bound = min(bound, dual)
        alloc = paths_allocation(paths, n)
        looks = alloc[:, :, :counted_steps].sum(axis=(0, 2))
        for cand in (alloc, repair(alloc)) if (looks < n_min).any() else (alloc,):
            value = float(c[cand].sum())
            missing = int(np.maximum(n_min - cand[:, :, :counted_steps].sum(axis=(0, 2)), 0).sum())
            score = value - penalty * missing
            if best is None or score > best[0]:
                best = (score, cand, value, missing)
        if _gap(bound, best[0]) <= rel_gap:
            break
        sub = looks - n_min  # a subgradient of D at mu is -(looks - n_min), outside the penalty kink
        norm = float(sub @ sub)
        if norm == 0.0:
            break
        polyak = max(bound - best[0], 1e-9 * step_scale) / norm
        mu = np.clip(mu - polyak * sub, 0.0, penalty)
    assert best is not None
    return LagrangianResult(best[1], best[2], best[3], bound, done)


def _gap(bound: float, score: float) -> float:
    if not np.isfinite(bound):
        return np.inf
    return max(bound - score, 0.0) / max(abs(bound), 1e-300)
