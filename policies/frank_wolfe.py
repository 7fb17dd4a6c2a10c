"""Certified solves of the covariance-aware objectives: Frank-Wolfe, rounding, local search, greedy.

The objectives of :mod:`policies.covariance` are concave in the relaxed looks ``x`` (``(M, N, L)`` in
[0, 1]). Over the convex hull X of the schedules with the fewest missing looks:

1. Frank-Wolfe. The linear step ``s = argmax_{s in X} g . s`` for gradient weights ``g >= 0`` is the
   max-trace program with weights ``g``, solved exactly by :func:`policies.slots.assign_with_minimum_looks`
   (with slew conflicts it drops the slew rows and n_min: a superset of X, so the bound stays valid).
   Concavity gives, for every iterate, ``max_X f <= f(x) + g . (s - x)`` (the Frank-Wolfe gap); the
   best such value is the reported bound. Exact line search along ``s - x`` (the information is affine
   in ``x``, so only ``N`` 6 x 6 matrices are re-evaluated).
2. The non-smooth ``min`` aggregate: the direction comes from the soft-min ``-tau log sum exp(-h/tau)``
   (weights ``lam = softmax(-h/tau)``, tau halved when a step stalls), and the bound is the saddle-point
   one: for any ``lam`` on the simplex, ``max_X min_j h_j <= max_X sum_j lam_j h_j <= sum_j lam_j h_j(x)
   + g_lam . (s - x)`` with ``g_lam`` the gradient of ``sum_j lam_j h_j``. The reported bound is the
   smallest over the iterations; it bounds the true (not the smoothed) objective.
3. Integer schedule: the relaxed ``x`` and the best integer Frank-Wolfe vertices rounded slot by slot
   (in time order, slew-feasible), repaired to n_min, then a local search of single-slot moves
   (candidates ranked by first-order gain, accepted on the exact objective; never more missing looks,
   never a slew conflict).
4. Start and fallback: a greedy over slots in time order on the exact marginal objective
   (:func:`greedy_slots` with :func:`marginal_score` here, the reference; the policies run the same
   choices by rank-r updates, :mod:`policies.incremental_greedy`). Frank-Wolfe starts from it (the
   bound holds from any start), and it is a rounding candidate.

The integer optimum is <= the relaxed optimum <= the bound, so ``(bound - objective) / |bound|``
certifies the schedule.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from policies.base import LookInformation, PlanningContext, missing_looks
from policies.covariance import CovarianceObjective, Evaluator, criterion_values, look_information, soft_weights
from policies.myopic import greedy_allocation, repair_min_looks
from policies.slots import assign_with_minimum_looks, open_targets, slew_ok, slot_data, to_allocation, to_assignment
from policies.stacked_cholesky import stacked_position_traces

_GOLDEN = 0.5 * (np.sqrt(5.0) - 1.0)
_LINE_SEARCH_STEPS = 30
_MOVE_CANDIDATES = 64
"""Single-slot moves evaluated exactly per local-search round (the best by first-order gain)."""


@dataclass
class Solve:
    """Outcome of :func:`frank_wolfe` (original units of the objective, offset included).

    Attributes:
        x: relaxed looks ``(M, N, L)``; relaxed: objective at ``x``; bound: certified upper bound.
        vertices: the best integer schedule the linear steps found ``(M, N, L)`` bool (it may break slew
            conflicts, which the linear step drops).
        iterations: Frank-Wolfe iterations.
    """

    x: np.ndarray
    relaxed: float
    bound: float
    vertices: list[np.ndarray]
    iterations: int


def _line_search(phi: Callable[[float], float]) -> float:
    """Maximiser in [0, 1] of a concave function (golden section; the end points are candidates)."""
    a, b = 0.0, 1.0
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = phi(c), phi(d)
    for _ in range(_LINE_SEARCH_STEPS):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = phi(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = phi(d)
    best = 0.5 * (a + b)
    candidates = [(phi(0.0), 0.0), (phi(1.0), 1.0), (phi(best), best)]
    return max(candidates)[1]


def linear_step(ctx: PlanningContext, weights: np.ndarray) -> np.ndarray:
    """``argmax g . s`` over the schedules with the fewest missing looks ``(M, N, L)`` bool (over all
    schedules, slew and n_min dropped, when the window has slew conflicts)."""
    data = slot_data(ctx, np.maximum(weights, 0.0))
    n_min = ctx.n_min if ctx.conflicts() is None else 0
    return to_allocation(assign_with_minimum_looks(data.c, data.allowed, data.counted, n_min), ctx.shape)


def frank_wolfe(
    ctx: PlanningContext, objective: CovarianceObjective, *, rel_gap: float, max_iterations: int, deadline: float,
    start: np.ndarray | None = None,
) -> Solve:
    """Frank-Wolfe on the relaxation (module docstring, steps 1-2), from ``start`` ``(M, N, L)`` (a
    schedule, e.g. the greedy's; the first step then line-searches) or from no looks (the first step
    goes all the way to the first vertex)."""
    info = ctx.look_information
    assert info is not None
    ev = objective.bind(info)
    minimum = objective.aggregate == "min"
    n = ctx.shape[1]
    x = np.zeros(ctx.shape) if start is None else np.asarray(start, dtype=np.float64)
    lam_x = ev.information(x)
    h, grad = ev.values(lam_x)
    weights = ev.uniform_weights(n)
    if minimum and start is not None:
        weights = _dual_update(objective, weights, h, 1)
    bound = np.inf
    best: tuple[float, np.ndarray] | None = None
    it = 0
    for it in range(1, max_iterations + 1):
        g = ev.gradient(weights, grad)
        s = linear_step(ctx, g)
        bound = min(bound, float(np.sum(weights * h)) + float(np.sum(g * (s - x))) + ev.offset)
        lam_s = ev.information(s)
        value = ev.combine(ev.unit_values(lam_s)) + ev.offset
        if best is None or value > best[0]:
            best = (value, s)
        if it > 1 and (_gap(ev.combine(h) + ev.offset, bound) <= rel_gap or time.perf_counter() >= deadline):
            break
        step = 1.0 if it == 1 and start is None else _line_search(ev.segment(lam_x, lam_s, weights))
        x = (1.0 - step) * x + step * s
        lam_x = (1.0 - step) * lam_x + step * lam_s
        h, grad = ev.values(lam_x)
        if minimum:
            weights = _dual_update(objective, weights, h, it)
    return Solve(x, ev.combine(h) + ev.offset, bound, [] if best is None else [best[1]], it)


_DUAL_STEP = 1.0
"""Multiplicative-weights step of the target weights (times 1/sqrt(iteration), values scaled)."""


def _dual_update(objective: CovarianceObjective, weights: np.ndarray, h: np.ndarray, iteration: int) -> np.ndarray:
    """Target weights ``(N, T)`` moved towards each unit column's poorest targets:
    ``lam_j *= exp(-eta (h_j - min h) / scale)`` (scale 1 nat for log det, the mean |h| for traces);
    each column keeps its total."""
    scale = 1.0 if objective.criterion == "logdet" else np.maximum(np.abs(h).mean(axis=0, keepdims=True), 1e-300)
    z = weights * np.exp(-_DUAL_STEP / np.sqrt(iteration) * (h - h.min(axis=0, keepdims=True)) / scale)
    return z * (weights.sum(axis=0, keepdims=True) / z.sum(axis=0, keepdims=True))


def _gap(value: float, bound: float) -> float:
    if not np.isfinite(bound):
        return np.inf
    return max(bound - value, 0.0) / max(abs(bound), 1e-300)


def round_schedule(ctx: PlanningContext, scores: np.ndarray) -> np.ndarray:
    """Each slot to its highest-scoring admissible target in time order (slew-feasible), repaired to n_min."""
    alloc = greedy_allocation(ctx, scores)
    return repair_min_looks(alloc, ctx, coefficients=scores)


def _totals(ev: Evaluator, h_new: np.ndarray) -> np.ndarray:
    """The aggregate of each candidate's unit values ``(C, N, T)``."""
    if ev.objective.aggregate == "sum":
        return h_new.sum(axis=(1, 2)) / ev.units
    return h_new.min(axis=1).sum(axis=1) / ev.units


def local_search(ctx: PlanningContext, objective: CovarianceObjective, alloc: np.ndarray, deadline: float,
                 max_moves: int = 1_000_000) -> np.ndarray:
    """Single-slot moves that raise the exact objective (for ``min`` at t_eval: the sorted target values,
    lexicographically; over the window: the aggregate, then the sum of all unit values) and never add
    missing looks or slew conflicts."""
    info = ctx.look_information
    assert info is not None
    ev = objective.bind(info)
    m, n, l_steps = ctx.shape
    conf = ctx.conflicts()
    counted = np.zeros((m, l_steps), bool)
    counted[:, : ctx.counted_steps()] = True
    assign = to_assignment(alloc).reshape(m, l_steps)
    lam = ev.information(alloc)
    h, grad = ev.values(lam)
    f = info.factors
    moves = _MoveValues(ev, f)
    lexicographic = objective.aggregate == "min" and ev.units == 1
    for _ in range(max_moves):
        if time.perf_counter() >= deadline:
            break
        value = ev.combine(h)
        if objective.aggregate == "min":
            temperature = 1e-6 * np.maximum(np.abs(h).max(axis=0), 1e-300) + 1e-3 * np.ptp(h, axis=0)
            weights = soft_weights(h, temperature) / ev.units
        else:
            weights = ev.uniform_weights(n)
        g = ev.gradient(weights, grad)
        cur = assign
        loss = np.where(cur >= 0, np.take_along_axis(g, np.maximum(cur, 0)[:, None, :], axis=1)[:, 0, :], 0.0)
        score = g - loss[:, None, :]
        ok = ctx.allowed & (np.arange(n)[None, :, None] != cur[:, None, :])
        looks = np.bincount(cur[counted & (cur >= 0)], minlength=n)
        # a counted slot may leave its target only if the target keeps n_min
        leaving = (cur >= 0) & counted
        keeps = ~leaving | (looks[np.maximum(cur, 0)] > ctx.n_min)
        ok &= keeps[:, None, :]
        score = np.where(ok, score, -np.inf)
        order = np.argsort(score, axis=None)[::-1][:_MOVE_CANDIDATES]
        ii, jj, kk = np.unravel_index(order, score.shape)
        good = np.isfinite(score[ii, jj, kk])
        ii, jj, kk = ii[good], jj[good], kk[good]
        if conf is not None and ii.size:
            fine = slew_ok(assign, ii, kk, jj, conf)
            ii, jj, kk = ii[fine], jj[fine], kk[fine]
        if ii.size == 0:
            break
        old = assign[ii, kk]
        h_new = np.broadcast_to(h, (ii.size,) + h.shape).copy()
        moves.write(h_new, lam, ii, jj, kk, +1.0)
        busy = np.flatnonzero(old >= 0)
        if busy.size:  # the slot's current look leaves
            moves.write(h_new, lam, ii[busy], old[busy], kk[busy], -1.0, busy)
        tol = 1e-12 * max(abs(value), 1e-300)
        totals = _totals(ev, h_new)
        if lexicographic:  # the sorted target values: ties at the minimum still make progress
            ranked = np.sort(h_new[:, :, 0], axis=1)
            best = int(np.lexsort(ranked.T[::-1])[-1])
            diff = ranked[best] - np.sort(h[:, 0])
            first = np.flatnonzero(np.abs(diff) > tol)
            if first.size == 0 or diff[first[0]] < 0:
                break
        else:
            spread = h_new.sum(axis=(1, 2))
            key = np.where(totals > value + tol, 1, np.where(totals >= value - tol, 0, -1))
            cand = np.flatnonzero(key == key.max())
            best = int(cand[np.argmax(totals[cand] if key.max() == 1 else spread[cand])])
            if key[best] < 0 or (key[best] == 0 and not spread[best] > h.sum() + 1e-12 * max(abs(h.sum()), 1e-300)):
                break
        i, j, k, a = int(ii[best]), int(jj[best]), int(kk[best]), int(old[best])
        step_hit = ev.affected(np.array([k]))[0][:, None, None]
        lam[j] = lam[j] + np.where(step_hit, f[i, j, k] @ f[i, j, k].T, 0.0)
        if a >= 0:
            lam[a] = lam[a] - np.where(step_hit, f[i, a, k] @ f[i, a, k].T, 0.0)
        assign[i, k] = j
        moves.forget((j, a))
        changed = np.array([j] if a < 0 or a == j else [j, a])  # only their information moved
        h[changed], grad[changed] = ev.values(lam[changed], changed)
    return to_allocation(assign.reshape(-1), ctx.shape)


class _MoveValues:
    """Exact values of target j's units after adding (sign +1) or removing (-1) look (i, j, k), only
    the units the look changes (t_eval, or the steps from k on), each kept until target j's information
    changes: consecutive local-search rounds share most of their candidate moves."""

    def __init__(self, ev: Evaluator, f: np.ndarray) -> None:
        self.ev, self.f = ev, f
        self.known: dict[tuple[int, int, int, float], np.ndarray] = {}
        self.stacked = ev.objective.criterion == "position_trace"
        if self.stacked:  # entry-major copies, each entry's values contiguous, to gather stacks of candidates
            r = f.shape[-1]
            self.factors = np.ascontiguousarray(np.moveaxis(f, (3, 4), (0, 1))).reshape(6 * r, -1)
            self.maps_t = None if ev.maps is None else np.ascontiguousarray(np.moveaxis(ev.maps, (3, 2), (0, 1))).reshape(18, -1)

    def write(self, h_new: np.ndarray, lam: np.ndarray, ii: np.ndarray, jj: np.ndarray, kk: np.ndarray, sign: float,
              rows: np.ndarray | None = None) -> None:
        """Write into ``h_new`` ``(C, N, T)``, row ``rows[c]`` (default c), target ``jj[c]``'s values after
        look (ii, jj, kk)[c] is added or removed; ``lam`` ``(N, T, 6, 6)``: the current information."""
        keys = [(int(i), int(j), int(k), sign) for i, j, k in zip(ii, jj, kk, strict=True)]
        todo = list(dict.fromkeys(key for key in keys if key not in self.known))
        if todo:
            self._evaluate(lam, np.array(todo, dtype=np.int64)[:, :3].T, sign, todo)
        rows = range(len(keys)) if rows is None else rows
        for row, key in zip(rows, keys, strict=True):
            first = key[2] if self.ev.window else 0
            h_new[row, key[1], first:] = self.known[key]

    def forget(self, targets: tuple[int, ...]) -> None:
        """Drop the values of the targets whose information changed."""
        self.known = {key: v for key, v in self.known.items() if key[1] not in targets}

    def _evaluate(self, lam: np.ndarray, look: np.ndarray, sign: float, keys: list[tuple[int, int, int, float]]) -> None:
        ev, f = self.ev, self.f
        ii, jj, kk = look
        cc, tt = np.nonzero(ev.affected(kk))
        j = jj[cc]
        if self.stacked:  # gathered entry-major and factored together (policies.stacked_cholesky)
            n, l_steps, _, r = f.shape[1:]
            lam_t = np.ascontiguousarray(np.moveaxis(lam, (2, 3), (0, 1))).reshape(36, -1)
            unit = j * ev.units + tt
            fb = np.take(self.factors, (ii[cc] * n + j) * l_steps + kk[cc], axis=1).reshape(6, r, -1)
            mats = np.take(lam_t, unit, axis=1).reshape(6, 6, -1)
            mats += sign * np.einsum("arb,crb->acb", fb, fb)
            maps_t = None if self.maps_t is None else np.take(self.maps_t, unit, axis=1).reshape(6, 3, -1)
            values = stacked_position_traces(mats, maps_t)[0]
        else:
            fb = f[ii[cc], j, kk[cc]]
            mats = lam[j, tt] + sign * (fb @ np.swapaxes(fb, -1, -2))
            values = criterion_values(ev.objective.criterion, mats, None if ev.maps is None else ev.maps[j, tt], gradient=False)[0]
        ends = np.cumsum(np.bincount(cc, minlength=len(keys)))
        for key, part in zip(keys, np.split(values, ends[:-1]), strict=True):
            self.known[key] = part


def greedy_slots(
    ctx: PlanningContext, score: Callable[[np.ndarray, int, int, np.ndarray], np.ndarray]
) -> np.ndarray:
    """Slots in time order, observers in turn: each takes the admissible target of largest
    ``score(lam, i, k, candidates)`` given the looks already chosen (``lam``: information ``(N, 6, 6)``
    at t_eval); an observer with no admissible target idles. Returns ``(M, N, L)`` bool (n_min not repaired)."""
    info = ctx.look_information
    assert info is not None
    m, n, l_steps = ctx.shape
    conf = ctx.conflicts()
    alloc = np.zeros(ctx.shape, bool)
    lam = info.prior.copy()
    prev = -np.ones(m, np.int64)
    for k in range(l_steps):
        for i in range(m):
            js = open_targets(ctx, conf, int(prev[i]), i, k)
            if js.size == 0:
                prev[i] = -1
                continue
            j = int(js[int(np.argmax(score(lam, i, k, js)))])
            alloc[i, j, k] = True
            lam[j] = lam[j] + info.factors[i, j, k] @ info.factors[i, j, k].T
            prev[i] = j
    return alloc


def marginal_score(objective: CovarianceObjective, info: LookInformation) -> Callable[[np.ndarray, int, int, np.ndarray], np.ndarray]:
    """The exact objective after adding look (i, j, k), for each candidate target j (the greedy's score;
    looks go in time order, so every unit from step k on sees all looks chosen so far)."""
    ev = objective.bind(info)

    def score(lam: np.ndarray, i: int, k: int, js: np.ndarray) -> np.ndarray:
        units = ev.units - (k if ev.window else 0)
        maps = None if ev.maps is None else ev.maps[:, ev.units - units:]
        lam_u = np.broadcast_to(lam[:, None], (lam.shape[0], units, 6, 6))
        h = criterion_values(objective.criterion, lam_u, maps, gradient=False)[0]
        fb = info.factors[i, js, k]
        new = (lam[js] + fb @ np.swapaxes(fb, -1, -2))[:, None]
        hb = criterion_values(objective.criterion, np.broadcast_to(new, (js.size, units, 6, 6)),
                              None if maps is None else maps[js], gradient=False)[0]
        if objective.aggregate == "sum":
            return (hb - h[js]).sum(axis=1)
        others = np.broadcast_to(h, (js.size,) + h.shape).copy()
        others[np.arange(js.size), js] = hb
        return others.min(axis=1).sum(axis=1) + 1e-9 * (hb - h[js]).sum(axis=1)  # ties: the larger gain

    return score


def block_starts(ctx: PlanningContext, alloc: np.ndarray, lengths: tuple[int, ...]) -> list[np.ndarray]:
    """Schedules that put one observer on one target for a block of the window's first steps: for each
    observer i, target j and length b, ``alloc`` with i's slots 0..b-1 on j wherever j is allowed and
    the slew from i's previous slot permits it (idle elsewhere: the block is reserved for j), and i's
    slot b idled if it would conflict.

    Single-slot moves never reach a target whose direction is in slew conflict with every other
    target's: one look at it needs its neighbour slots idle or on it too. Only schedules with a new
    look at j are returned; all are admissible and slew-feasible when ``alloc`` is."""
    m, _, l_steps = ctx.shape
    conf = ctx.conflicts()
    base = to_assignment(alloc).reshape(m, l_steps)
    out: list[np.ndarray] = []

    def fits(i: int, k: int, prev: int, j: int) -> bool:
        return conf is None or k == 0 or prev < 0 or not conf[i, k - 1, prev, j]

    for b in sorted({min(int(b), l_steps) for b in lengths}):
        for i in range(m):
            for j in np.flatnonzero(ctx.allowed[i, :, :b].any(axis=1)):
                assign = base.copy()
                prev = -1
                for k in range(b):
                    assign[i, k] = j if ctx.allowed[i, j, k] and fits(i, k, prev, j) else -1
                    prev = int(assign[i, k])
                if b < l_steps and prev >= 0 and assign[i, b] >= 0 and not fits(i, b, prev, int(assign[i, b])):
                    assign[i, b] = -1
                if ((assign[i, :b] == j) & (base[i, :b] != j)).any():
                    out.append(to_allocation(assign.reshape(-1), ctx.shape))
    return out


def best_schedule(ctx: PlanningContext, objective: CovarianceObjective, candidates: list[np.ndarray]) -> np.ndarray:
    """The candidate with the fewest missing looks, then the largest objective (the first on ties)."""
    values = candidate_values(ctx, objective, candidates)
    keys = [(-missing_looks(a, ctx), v) for a, v in zip(candidates, values, strict=True)]
    return candidates[max(range(len(candidates)), key=lambda q: (keys[q], -q))]


def candidate_values(ctx: PlanningContext, objective: CovarianceObjective, candidates: list[np.ndarray]) -> list[float]:
    """:meth:`CovarianceObjective.value` of each schedule ``(M, N, L)``, bit for bit, re-evaluating after
    the first only the targets whose looks differ from the first's (each target's unit values depend on
    its own looks alone, and are computed as a whole evaluation computes them)."""
    ev = objective.bind(look_information(ctx))
    first = candidates[0]
    h_first = ev.unit_values(ev.information(first))
    values = []
    for a in candidates:
        h = h_first
        rows = np.flatnonzero((a != first).any(axis=(0, 2)))
        if rows.size:
            h = h_first.copy()
            h[rows] = ev.unit_values(ev.information(a[:, rows], rows), rows)
        values.append(ev.combine(h) + ev.offset)
    return values
