"""Slot view of a planning window and the exact combinatorial "max weight with minimum looks" solver.

A slot is one (observer i, step k) pair, flattened as ``s = i * L + k``; ``S = M * L``. A schedule
is then an assignment ``a (S,)`` of each slot to a target, or -1 (idle).

:func:`assign_with_minimum_looks` solves, exactly, "maximise the total weight of the looks subject to
at most one look per slot and at least ``n_min`` counted looks per target (penalised slack when that
cannot hold)". It starts from each slot's best target (optimal without the minimum looks) and adds
the missing looks one by one along shortest paths of a min-cost flow whose nodes are the targets
(moving a slot from target a to target b costs the weight it loses), so each step is a Dijkstra on
N + 3 nodes whatever the number of slots: milliseconds to a fraction of a second at 20 x 200 x 1000.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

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

    Method: a min-cost flow solved by successive shortest paths (see :func:`_min_looks_flow`).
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
    assign[idx] = _min_looks_flow(value, base[idx], have, n_min)
    return assign


def _min_looks_flow(value: np.ndarray, start: np.ndarray, have: np.ndarray, n_min: int) -> np.ndarray:
    """Successive shortest paths for "at least ``n_min`` slots per target, maximum total value".

    The counted slots ``(S_c,)`` start at ``start`` (a target, or -1 = idle), where each slot has its
    largest ``value`` ``(S_c, N)`` (-inf = not allowed; idle slots count as value 0 where they are):
    the min-cost flow of zero demand. Nodes: the N targets, an ``idle`` node, a source joined to
    every target with more than ``n_min`` slots (and to ``idle``), a sink joined from every target
    with fewer. Moving slot s from target a to target b is an edge a -> b of cost
    ``value[s, a] - value[s, b]``; only the cheapest slot of each (a, b) pair matters, so the graph
    has N + 3 nodes whatever S is. Each augmentation (Dijkstra on reduced costs, Johnson potentials)
    gives one missing look at the least loss; the loop stops when every target has ``n_min`` or no
    path is left (the remaining looks are missing). Returns the new slot -> target ``(S_c,)``.
    """
    s_c, n = value.shape
    idle, src, sink = n, n + 1, n + 2
    cur = np.where(start >= 0, start, idle)
    home = np.where(start >= 0, value[np.arange(s_c), np.maximum(start, 0)], 0.0)
    count = np.append(have.astype(np.int64), s_c)  # idle: unlimited supply (its own slots only)
    cheap = np.full((n + 1, n), np.inf)
    arg = np.zeros((n + 1, n), np.int64)

    def refresh(a: int, cols: np.ndarray | slice) -> None:
        mine = np.nonzero(cur == a)[0]
        if mine.size == 0:
            cheap[a, cols] = np.inf
            return
        cost = home[mine, None] - value[mine][:, cols]
        best = cost.argmin(axis=0)
        cheap[a, cols] = cost[best, np.arange(cost.shape[1])]
        arg[a, cols] = mine[best]
        if a < n:
            cheap[a, a] = np.inf

    for a in range(n + 1):
        refresh(a, slice(None))
    pi = np.zeros(n + 3)
    graph = np.full((n + 3, n + 3), np.inf)
    while True:
        deficit = count[:n] < n_min
        if not deficit.any():
            break
        surplus = np.append(count[:n] > n_min, bool((cur == idle).any()))
        graph[:] = np.inf
        graph[: n + 1, :n] = np.maximum(cheap + pi[: n + 1, None] - pi[None, :n], 0.0)
        lab = -pi[: n + 1]
        lab = np.where(surplus, lab - lab[surplus].min(initial=0.0), np.inf)
        graph[src, : n + 1] = lab
        graph[np.nonzero(deficit)[0], sink] = np.maximum(pi[:n][deficit] - pi[sink], 0.0)
        rows, cols = np.nonzero(np.isfinite(graph))
        edges = sp.csr_matrix((graph[rows, cols] + 1e-300, (rows, cols)), shape=graph.shape)  # keep 0-cost edges
        dist, pred = dijkstra(edges, indices=src, return_predecessors=True)
        if not np.isfinite(dist[sink]):
            break
        pi += np.minimum(dist, dist[sink])
        path = [int(pred[sink])]
        while pred[path[-1]] != src:
            path.append(int(pred[path[-1]]))
        path.reverse()  # surplus node ... deficit target
        moves = [(a, b, int(arg[a, b])) for a, b in zip(path[:-1], path[1:])]
        for a, b, s in moves:
            cur[s] = b
            home[s] = value[s, b]
        count[path[0]] -= 1
        count[path[-1]] += 1
        for a, b, s in moves:
            lost = np.nonzero(arg[a] == s)[0]
            if lost.size:
                refresh(a, lost)
            cost = home[s] - value[s]
            better = cost < cheap[b]
            better[b] = False
            cheap[b, better] = cost[better]
            arg[b, better] = s
    return np.where(cur == idle, -1, cur)


def slew_ok(assign2d: np.ndarray, obs: np.ndarray, step: np.ndarray, target: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """Whether putting ``target`` in slots (obs, step) conflicts with neither neighbour, ``(n,)`` bool."""
    l_steps = assign2d.shape[1]
    ok = np.ones(obs.shape, bool)
    has_prev = step > 0
    prev = np.where(has_prev, assign2d[obs, np.maximum(step - 1, 0)], -1)
    chk = has_prev & (prev >= 0)
    ok[chk] &= ~conf[obs[chk], step[chk] - 1, prev[chk], target[chk]]
    has_next = step + 1 < l_steps
    nxt = np.where(has_next, assign2d[obs, np.minimum(step + 1, l_steps - 1)], -1)
    chk = has_next & (nxt >= 0)
    ok[chk] &= ~conf[obs[chk], step[chk], target[chk], nxt[chk]]
    return ok
