"""Slot view of a planning window and the exact combinatorial "max weight with minimum looks" solver.

A slot is one (observer i, step k) pair, flattened as ``s = i * L + k``; ``S = M * L``. A schedule
is then an assignment ``a (S,)`` of each slot to a target, or -1 (idle).

:func:`assign_with_minimum_looks` solves, exactly, "maximise the total weight of the looks subject to
at most one look per slot and at least ``n_min`` counted looks per target (penalised slack when that
cannot hold)". Starting from each slot's best target (optimal without the minimum looks), it fills
``n_min`` required looks per target with distinct slots at the least total loss: one sparse
rectangular assignment (Jonker-Volgenant), exact, on at most ``N * n_min`` x ``N * n_min``
candidate edges per target whatever the number of slots.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import min_weight_full_bipartite_matching

from policies.base import PlanningContext


@dataclass(frozen=True)
class SlotData:
    """Coefficients of one window in slot form, scaled so the largest allowed one is 1.

    Attributes:
        c: scaled projected coefficients ``(S, N)``; 0 where not allowed.
        allowed: feasible looks ``(S, N)`` bool.
        counted: slot lies in the counted steps ``(S,)`` bool.
        prior: scaled prior traces ``(N,)``.
        scale: original units per scaled unit (the largest allowed coefficient, or 1 if all are 0).
        n_min: minimum counted looks per target.
        shape: (M, N, L).
    """

    c: np.ndarray
    allowed: np.ndarray
    counted: np.ndarray
    prior: np.ndarray
    scale: float
    n_min: int
    shape: tuple[int, int, int]


def slot_data(ctx: PlanningContext, coefficients: np.ndarray | None = None) -> SlotData:
    """Slot form of ``ctx`` for ``coefficients`` ``(M, N, L)`` (default ``ctx.c_projected``)."""
    m, n, l_steps = ctx.shape
    coef = ctx.c_projected if coefficients is None else np.asarray(coefficients, dtype=np.float64)
    allowed = ctx.allowed.transpose(0, 2, 1).reshape(m * l_steps, n)
    c = np.where(allowed, coef.transpose(0, 2, 1).reshape(m * l_steps, n), 0.0)
    top = float(c.max(initial=0.0))
    scale = top if top > 0 else 1.0
    counted = np.zeros((m, l_steps), bool)
    counted[:, : ctx.counted_steps()] = True
    return SlotData(c / scale, allowed, counted.reshape(-1), ctx.prior_trace / scale, scale, ctx.n_min, (m, n, l_steps))


def to_allocation(assign: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Slot assignment ``(S,)`` (-1 idle) -> allocation ``(M, N, L)`` bool."""
    m, n, l_steps = shape
    alloc = np.zeros((m * l_steps, n), bool)
    busy = assign >= 0
    alloc[np.nonzero(busy)[0], assign[busy]] = True
    return alloc.reshape(m, l_steps, n).transpose(0, 2, 1)


def to_assignment(allocation: np.ndarray) -> np.ndarray:
    """Allocation ``(M, N, L)`` bool -> slot assignment ``(S,)`` int (-1 idle)."""
    m, n, l_steps = allocation.shape
    flat = allocation.transpose(0, 2, 1).reshape(m * l_steps, n)
    return np.where(flat.any(axis=1), flat.argmax(axis=1), -1)


def target_values(data: SlotData, assign: np.ndarray) -> np.ndarray:
    """Scaled per-target information of the slot assignment ``assign (S,)``, prior included, ``(N,)``."""
    busy = assign >= 0
    return data.prior + np.bincount(assign[busy], weights=assignment_value(data.c, assign)[busy], minlength=data.c.shape[1])


def best_targets(weights: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Each slot's best allowed target ``(S,)`` (-1 when none is allowed)."""
    masked = np.where(allowed, weights, -np.inf)
    best = masked.argmax(axis=1)
    return np.where(allowed.any(axis=1), best, -1)


def assignment_value(weights: np.ndarray, assign: np.ndarray) -> np.ndarray:
    """Weight of each slot's look ``(S,)`` (0 where idle)."""
    busy = assign >= 0
    out = np.zeros(assign.shape[0])
    out[busy] = weights[np.nonzero(busy)[0], assign[busy]]
    return out


def assign_with_minimum_looks(
    weights: np.ndarray,
    allowed: np.ndarray,
    counted: np.ndarray,
    n_min: int,
    base: np.ndarray | None = None,
    change_cost: float = 0.0,
) -> np.ndarray:
    """Exact max-weight assignment with at least ``n_min`` counted looks per target.

    Args:
        weights: ``(S, N)`` >= 0, scaled to at most ~1.
        allowed: ``(S, N)`` bool.
        counted: ``(S,)`` bool, slots whose looks count towards ``n_min``.
        n_min: minimum counted looks per target.
        base: the assignment to keep outside designated slots ``(S,)`` (-1 idle); default each slot's
            best target, which makes the result a maximum-weight schedule. With another base (repair
            of a given schedule), a designated slot costs ``max(0, w_base - w_new) + change_cost`` when
            it changes target, 0 when it keeps its target.
        change_cost: cost of changing a slot in repair mode (tie-break towards fewer changes).

    Returns:
        The assignment ``(S,)`` int: lexicographically fewest missing looks, then least loss.

    Method: one sparse assignment of required looks to slots (see :func:`_min_looks_matching`).
    """
    s_count, n = weights.shape
    repair = base is not None
    base = best_targets(weights, allowed) if base is None else np.asarray(base)
    assign = base.copy()
    if n_min == 0 or n == 0:
        return assign
    have = np.bincount(base[(base >= 0) & counted], minlength=n)
    if np.all(have >= n_min):
        return assign
    idx = np.nonzero(counted & allowed.any(axis=1))[0]
    if repair:
        b = base[idx]
        held = b >= 0
        w_base = np.where(held, weights[idx, np.maximum(b, 0)], 0.0)
        value = -(np.maximum(w_base[:, None] - weights[idx], 0.0) + change_cost)
        value[np.nonzero(held)[0], b[held]] = 0.0
    else:
        value = weights[idx].astype(np.float64, copy=True)
    value = np.where(allowed[idx], value, -np.inf)
    assign[idx] = _min_looks_matching(value, base[idx], n_min)
    return assign


def _min_looks_matching(value: np.ndarray, start: np.ndarray, n_min: int) -> np.ndarray:
    """Exact "at least ``n_min`` slots per target, maximum total value" as one sparse assignment.

    The counted slots ``(S_c,)`` start at ``start`` (a target, or -1 = idle), where each slot is worth
    ``home`` (its value there, 0 when idle); ``value`` ``(S_c, N)`` is -inf where not allowed. Moving
    slot s to target j loses ``home_s - value_sj >= 0``. Every target gets ``n_min`` *required copies*;
    a slot filling a copy of j moves to j (or stays, when j is its start) and every other slot keeps
    its start, so the problem is: fill the ``N * n_min`` copies with distinct slots at the least total
    loss. Slots beyond the copies never need to move (a required look elsewhere is all a move buys),
    so this is the original problem. One dummy column per copy (cost above every real matching)
    makes the fewest missing looks come first. Only each target's ``N * n_min - n_min + 1`` cheapest
    slots can be needed (the other copies use at most ``N * n_min - 1`` slots, so one of them is
    free), which bounds the graph by ``N * n_min * min(S_c, N * n_min)`` edges; the sparse
    Jonker-Volgenant solver (:func:`scipy.sparse.csgraph.min_weight_full_bipartite_matching`) solves
    it exactly. Returns the new slot -> target ``(S_c,)`` (-1 idle).
    """
    s_c, n = value.shape
    rows = np.arange(s_c)
    held = start >= 0
    home = np.where(held, value[rows, np.maximum(start, 0)], 0.0)
    loss = np.maximum(home[:, None] - value, 0.0)  # inf where not allowed
    loss[rows[held], start[held]] = 0.0
    keep = min(s_c, n * n_min - n_min + 1)
    if keep < s_c:
        cand = np.argpartition(loss, keep - 1, axis=0)[:keep]  # (keep, N) slot ids per target
    else:
        cand = np.broadcast_to(rows[:, None], (s_c, n))
    cand_loss = loss[cand, np.arange(n)[None, :]]
    finite = np.isfinite(cand_loss)
    top = float(cand_loss[finite].max(initial=0.0))
    copies = n * n_min
    dummy = 2.0 + copies * (1.0 + top)  # one missing look costs more than any real matching
    kk, jj = np.nonzero(finite)
    slot = cand[kk, jj]
    weight = 1.0 + cand_loss[kk, jj]  # > 0: the sparse solver needs nonzero weights
    copy_rows = (jj[:, None] * n_min + np.arange(n_min)[None, :]).reshape(-1)
    r = np.concatenate([copy_rows, np.arange(copies)])
    c = np.concatenate([np.repeat(slot, n_min), s_c + np.arange(copies)])
    w = np.concatenate([np.repeat(weight, n_min), np.full(copies, dummy)])
    graph = sp.csr_matrix((w, (r, c)), shape=(copies, s_c + copies))
    row_ind, col_ind = min_weight_full_bipartite_matching(graph)
    real = col_ind < s_c
    out = start.copy()
    out[col_ind[real]] = row_ind[real] // n_min
    return out


def neighbour_clashes(
    assign2d: np.ndarray, obs: np.ndarray, step: np.ndarray, target: np.ndarray, conf: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The neighbours of slots (obs, step) in ``assign2d (M, L)`` and whether ``target`` there would be in
    slew conflict with each: (previous target, next target, clash with the previous, clash with the next),
    each ``(n,)``; a neighbour's target is only meaningful where it clashes."""
    l_steps = assign2d.shape[1]
    if l_steps < 2:
        none = np.full(obs.shape, -1)
        return none, none, np.zeros(obs.shape, bool), np.zeros(obs.shape, bool)
    before = np.maximum(step - 1, 0)
    prev = assign2d[obs, before]
    nxt = assign2d[obs, np.minimum(step + 1, l_steps - 1)]
    # a neighbour's index -1 (idle) reads some entry of conf; the masks drop it
    clash_prev = (step > 0) & (prev >= 0) & conf[obs, before, prev, target]
    clash_next = (step + 1 < l_steps) & (nxt >= 0) & conf[obs, np.minimum(step, l_steps - 2), target, nxt]
    return prev, nxt, clash_prev, clash_next


def slew_ok(assign2d: np.ndarray, obs: np.ndarray, step: np.ndarray, target: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Whether putting ``target`` in slots (obs, step) conflicts with neither neighbour, ``(n,)`` bool."""
    _, _, clash_prev, clash_next = neighbour_clashes(assign2d, obs, step, target, conf)
    return ~(clash_prev | clash_next)


def open_targets(ctx: PlanningContext, conf: np.ndarray | None, previous: int, i: int, k: int) -> np.ndarray:
    """Targets observer ``i`` may look at in step ``k`` after looking at ``previous`` in step k - 1
    (-1: none), i.e. allowed and not in slew conflict; indices ``(n,)``, empty when there is none."""
    cand = ctx.allowed[i, :, k].copy()
    if conf is not None and k > 0 and previous >= 0:
        cand &= ~conf[i, k - 1, previous]
    return np.flatnonzero(cand)
