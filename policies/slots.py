"""Slot view of a planning window and the exact combinatorial "max weight with minimum looks" solver.

A slot is one (observer i, step k) pair, flattened as ``s = i * L + k``; ``S = M * L``. A schedule
is then an assignment ``a (S,)`` of each slot to a target, or -1 (idle).

:func:`assign_with_minimum_looks` solves, exactly, "maximise the total weight of the looks subject to
at most one look per slot and at least ``n_min`` counted looks per target (penalised slack when that
cannot hold)". Any optimal schedule takes each slot's best target except for ``n_min`` slots per
target that are *designated* to that target; choosing the designated slots is a rectangular
assignment problem (``N * n_min`` demand copies x counted slots, cost = loss against the slot's best
target) solved by the Jonker-Volgenant algorithm in :func:`scipy.optimize.linear_sum_assignment`.
Dummy columns of cost ``penalty`` absorb demands that cannot be met (missing looks).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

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
    """
    s_count, n = weights.shape
    if base is None:
        base = best_targets(weights, allowed)
    assign = base.copy()
    if n_min == 0 or n == 0:
        return assign
    base_val = assignment_value(weights, base)
    have = np.bincount(base[(base >= 0) & counted], minlength=n)
    if np.all(have >= n_min):
        return assign
    # Only targets that can end below n_min need demand rows: every change of the optimal schedule
    # is a designation for such a target, so a target with >= n_min + n_min * |at_risk| looks is safe.
    at_risk = have < n_min
    while True:
        grown = have < n_min * (1 + int(at_risk.sum()))
        if np.array_equal(grown, at_risk):
            break
        at_risk = grown
    risky = np.nonzero(at_risk)[0]
    rows = n_min * risky.size
    usable = np.nonzero(counted & allowed.any(axis=1))[0]
    loss = base_val[usable, None] - weights[usable][:, risky]
    keep = base[usable, None] == risky[None, :]
    loss = np.where(keep, 0.0, np.maximum(loss, 0.0) + change_cost)
    loss = np.where(allowed[usable][:, risky], loss, np.inf)
    # a target's designated slots lie among its `rows` cheapest ones (exchange argument)
    if usable.size > rows:
        top = np.argpartition(loss, rows - 1, axis=0)[:rows]
        pick = np.unique(top)
        usable, loss = usable[pick], loss[pick]
    finite = loss[np.isfinite(loss)]
    penalty = float(rows) * (float(finite.max(initial=0.0)) + 1.0) + 1.0
    cost = np.empty((rows, usable.size + rows))
    cost[:, : usable.size] = np.repeat(loss.T, n_min, axis=0)
    cost[:, usable.size :] = penalty
    row_ind, col_ind = linear_sum_assignment(cost)
    target = risky[row_ind // n_min]
    real = col_ind < usable.size
    assign[usable[col_ind[real]]] = target[real]
    return assign
