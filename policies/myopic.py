"""Myopic tasking, and the repair of any schedule to meet the minimum looks with the least loss.

Myopic (the paper's baseline): in each step each observer independently takes the allowed target
with the largest information-gain trace at the measurement time (``c_measurement``, not projected);
two observers may pick the same target. With slew conflicts, a target that conflicts with the
observer's previous look is filtered out; an observer with no admissible target idles.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from policies.base import PlanningContext, Schedule, counted_looks, deficits
from policies.slew_dp import transition_costs
from policies.slots import assign_with_minimum_looks, slew_ok, slot_data, to_allocation, to_assignment

_CHANGE_COST = 1e-12
"""Scaled cost of changing a slot in an exact repair: prefers fewer changes among equal losses."""


def greedy_allocation(ctx: PlanningContext, scores: np.ndarray, admissible: np.ndarray | None = None) -> np.ndarray:
    """Per step and observer, the admissible target with the largest score; ``(M, N, L)`` bool.

    Args:
        scores: ``(M, N, L)``, larger is preferred.
        admissible: ``(M, N, L)`` bool, default ``ctx.allowed``. Slew conflicts with the observer's
            previous look are filtered out step by step.
    """
    m, n, l_steps = ctx.shape
    ok = ctx.allowed if admissible is None else admissible & ctx.allowed
    conf = ctx.conflicts()
    # masked[i, k, j]: the score of an admissible look, -inf otherwise; column n: idle
    masked = np.full((m, l_steps, n + 1), -np.inf)
    masked[:, :, :n] = np.where(ok, scores, -np.inf).transpose(0, 2, 1)
    after = None if conf is None else transition_costs(conf, ctx.shape)
    obs = np.arange(m)
    choice = np.empty((m, l_steps), np.int64)
    prev = np.full(m, n)
    for k in range(l_steps):
        row = masked[:, k] if after is None or k == 0 else masked[:, k] + after[obs, k - 1, prev]
        best = row.argmax(axis=1)
        prev = np.where(row[obs, best] > -np.inf, best, n)
        choice[:, k] = prev
    alloc = np.zeros((m, n, l_steps), bool)
    ii, kk = np.nonzero(choice < n)
    alloc[ii, choice[ii, kk], kk] = True
    return alloc


def _greedy_repair(allocation: np.ndarray, ctx: PlanningContext, weights: np.ndarray) -> np.ndarray:
    """Repair honouring slew conflicts: one look at a time, the admissible change of least loss.

    Every change (target short of n_min, observer, counted step) is scored at once; ties go to the
    first in that order (short targets ascending, then observers, then steps)."""
    m, _, l_steps = ctx.shape
    conf = ctx.conflicts()
    assign = to_assignment(allocation).reshape(m, l_steps)
    e = ctx.counted_steps()
    looks = counted_looks(allocation, ctx).astype(np.int64)
    ii = np.repeat(np.arange(m), e)  # the counted slots, observer-major
    kk = np.tile(np.arange(e), m)
    while True:
        short = np.nonzero(looks < ctx.n_min)[0]
        if short.size == 0:
            break
        cur = assign[ii, kk]
        spare = (cur < 0) | (looks[np.maximum(cur, 0)] > ctx.n_min)
        cur_w = np.where(cur >= 0, weights[ii, np.maximum(cur, 0), kk], 0.0)
        jj = np.repeat(short, ii.size)
        si, sk, scur = np.tile(ii, short.size), np.tile(kk, short.size), np.tile(cur, short.size)
        ok = (scur != jj) & ctx.allowed[si, jj, sk] & np.tile(spare, short.size)
        if conf is not None:
            ok &= slew_ok(assign, si, sk, jj, conf)
        if not ok.any():
            break
        loss = np.where(ok, np.tile(cur_w, short.size) - weights[si, jj, sk], np.inf)
        b = int(loss.argmin())
        i, k, j = int(si[b]), int(sk[b]), int(jj[b])
        if assign[i, k] >= 0:
            looks[assign[i, k]] -= 1
        assign[i, k] = j
        looks[j] += 1
    return to_allocation(assign.reshape(-1), ctx.shape)


def repair_min_looks(allocation: np.ndarray, ctx: PlanningContext, coefficients: np.ndarray | None = None) -> np.ndarray:
    """Change as little value as possible of ``allocation`` so every target gets ``n_min`` counted looks.

    Exact without slew conflicts: maximises the total ``coefficients`` (default ``c_projected``) of
    the repaired schedule among those that keep every slot not re-assigned to meet a target's minimum
    (:func:`policies.slots.assign_with_minimum_looks` in repair mode); an already feasible schedule
    is returned unchanged. With slew conflicts, a greedy repair that never creates a conflict. Where
    the minimum cannot be met (too few feasible looks) as many looks as possible are added.

    Returns the repaired allocation ``(M, N, L)`` bool.
    """
    coef = ctx.c_projected if coefficients is None else np.asarray(coefficients, dtype=np.float64)
    if not deficits(allocation, ctx):
        return np.array(allocation, dtype=bool)
    if ctx.conflicts() is not None:
        return _greedy_repair(np.asarray(allocation, bool), ctx, coef)
    data = slot_data(ctx, coef)
    assign = assign_with_minimum_looks(
        data.c, data.allowed, data.counted, ctx.n_min, base=to_assignment(np.asarray(allocation, bool)), change_cost=_CHANGE_COST
    )
    return to_allocation(assign, ctx.shape)


def myopic_allocation(ctx: PlanningContext) -> np.ndarray:
    """The myopic schedule ``(M, N, L)`` bool."""
    return greedy_allocation(ctx, ctx.c_measurement)


@dataclass(frozen=True)
class MyopicPolicy:
    """Myopic tasking (paper baseline); ``repair`` meets ``n_min`` afterwards with the least loss."""

    repair: bool = False

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Greedy per step on ``c_measurement``."""
        t0 = time.perf_counter()
        alloc = myopic_allocation(ctx)
        if self.repair:
            alloc = repair_min_looks(alloc, ctx)
        objective = float(np.sum(ctx.c_projected[alloc]))
        return Schedule(
            alloc, "heuristic", objective, relaxed=deficits(alloc, ctx), wall_time_s=time.perf_counter() - t0,
            backend="greedy",
        )
