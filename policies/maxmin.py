"""Predictive max-min tasking: maximise min_j (prior_j + sum_{i,k} u_ijk tr(I_ij(t_eval, t_k'))).

Same constraints as max-trace. HiGHS alone is slow on this MILP beyond small sizes, so the solve is:

1. A certified upper bound by column generation on the Lagrangian dual (Dantzig-Wolfe over whole
   schedules): for target weights ``lam`` on the simplex, ``lam . prior + max_u sum_j lam_j info_j(u)``
   bounds the max-min value; the inner maximisation is the max-trace problem with weights
   ``lam_j c_sj``, solved exactly by :func:`policies.slots.assign_with_minimum_looks`. The master LP
   (highspy) mixes the schedules found and gives the next ``lam``; Wentges smoothing towards the best
   bound's ``lam`` stabilises it. The best bound converges to the LP-relaxation bound.
2. An incumbent: the master's mixture rounded slot by slot to its largest fraction, repaired to the
   minimum looks, then local search (moves of one slot to the poorest target, and swaps of a slot of
   the poorest target for a slot of another target) until no move raises the poorest target. The
   previous window's schedule (``ctx.warm_start``) is a starting column and incumbent, and its
   prices (``ctx.warm_prices``, from :attr:`Schedule.prices`) a starting point of the price search.
   With slew conflicts the previous window's minimum-look prices (``ctx.warm_look_prices``) come
   along: priced together with its target prices, they bound within the gap of the shifted schedule
   improved in most windows of a closed loop, and then the window is done (no LP, no more rounds).
3. When the certified gap is still above ``mip_rel_gap``: the MILP by HiGHS (direct sparse path, or
   the Pyomo model) with the incumbent handed over by ``setSolution``, within ``node_limit`` nodes; the
   direct path runs it without RINS/RENS (from a good start their sub-MIPs can take minutes, and the
   neighbourhood search below finds such schedules for less). The final bound is the smaller of the
   column-generation and MIP bounds. With slew conflicts (direct path), first the MILP restricted to the looks its LP relaxation
   uses (``_SUPPORT_NODES`` nodes, ``_SUPPORT_CHECKS`` of HiGHS's limit checks): there the bound is mostly
   tight and only a schedule is missing. The whole MILP then also runs without symmetry detection
   (nothing to use there). Both MILPs stop at the cost the
   column-generation bound already certifies (:func:`_certifying_cost`). With slew conflicts the whole MILP first
   runs within ``_FIRST_NODES`` nodes; when that ends short of the gap, count probing
   (:func:`_count_probing`) sets aside the pieces ``looks of j <= q`` / ``>= q + 1`` whose LP cannot beat
   the incumbent by the gap, and on the rest (the whole MILP when no piece could be set aside) a MILP
   within ``node_limit`` nodes decides whether a schedule beats the incumbent by the gap
   (:func:`_rest_mip`: with no missing look, the minimum's floor ``t >= value / (1 - gap)``, which HiGHS
   proves empty far faster than it lowers the whole bound). The Pyomo path builds and
   solves the Pyomo model only then (backend "pyomo-skipped" when the heuristics certified the gap).

A window still short of ``mip_rel_gap`` with every minimum look and no slew conflicts then gets
``lns_rounds`` rounds of large-neighbourhood search (:mod:`policies.maxmin_lns`: MILPs over the poorest
targets and a few others, each kept only when it raises their minimum; by default ``AUTO_LNS_ROUNDS``
where the MIP runs, none on larger windows); the bound is not changed.

Budgets are work (:mod:`policies.budget`): ``rounds`` column-generation rounds, local
searches until no move improves (intermediate ones at most ``_POLISH_MOVES_PER_SLOT`` moves per
slot), ``node_limit`` nodes per MIP, ``lns_rounds`` neighbourhood MILPs of ``policies.maxmin_lns.NODES`` nodes;
``time_limit_s`` is only a safety net.

Windows without slew conflicts replace steps 1-2 by one solve of the compact LP over every look
(:mod:`policies.maxmin_lp`; dual simplex, ~5 ms at 3 x 7 x 60; interior point from S * N >=
``_LP_MIN_SIZE``): its duals give a certified bound (:func:`policies.maxmin_lp.dual_bound`, the LP
optimum), its solution is rounded to each slot's largest fraction, repaired and improved, then the
warm start. When the gap is still open, n_min holds and no MIP follows: on dual-simplex windows the
MILP restricted to the LP vertex's support (``_SUPPORT_NODES`` nodes) gives another start of the local
search, and the LP's slot prices certify a tighter bound with whole looks per target
(:func:`policies.maxmin_lp.knapsack_bound`, one covering knapsack per target). Where a MIP follows and
ends short of the gap, the same bound tightens its certificate (:func:`_whole_look_bound`). On small windows column generation runs only when n_min cannot hold. When that certifies
``mip_rel_gap`` no MIP runs (closed loop, paper scenario: ~9 ms per window).

Without slew conflicts the inner problem is exact; with them it is one longest path per observer
(:func:`policies.slew_dp.best_paths`, slew-feasible columns) and the master also carries the minimum
looks (``need_j`` = n_min capped by target j's allowed counted slots, with penalised slacks): their
duals ``mu`` price the counted looks in the paths, and ``lam . prior + sum_i path_i(lam c + mu) -
need . mu`` bounds the minimum of every schedule missing none of the needed looks (:meth:`_Search.certified`;
the mu-free bound holds for all). When the warm start leaves the gap open, the MILP's LP relaxation is solved once
(:func:`_relaxation_step`): its row duals as ``(lam, mu)`` certify nearly the column-generation limit with one
longest path per observer, its solution is rounded and improved, and a MIP that follows reuses it. Each priced column is repaired to the needed looks by idling
conflicting neighbours (:func:`policies.slew_dp.repair_with_idling`) and improved; the local search
keeps every move slew-feasible: where no plain move is, a move may idle the neighbouring looks in conflict
with it (:func:`_idling_move`; swaps are then skipped). A MIP that follows stops on the absolute gap
of the minimum when missing looks make the penalised objective's relative gap meaningless.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import ClassVar

import highspy
import numpy as np
import scipy.sparse as sp

from policies.base import PlanningContext, Schedule, counted_looks, missing_looks
from policies.budget import DEFAULT_NODE_LIMIT, DEFAULT_ROUNDS, Clock
from policies.highs_direct import (
    HighsResult, SparseProgram, allocation_from, build_program, quiet_stdout, run_highs, solve_program, start_vector,
)
from policies.maxmin_lns import neighbourhood_search
from policies.maxmin_lp import RestrictedLP, knapsack_bound, lagrangian_bound, lp_duals_bound, round_fractions
from policies.myopic import greedy_allocation, repair_min_looks
from policies.objectives import MAX_MIN, LinearObjective
from policies.result import finish
from policies.slew_dp import best_paths, repair_with_idling
from policies.slots import (
    SlotData, assign_with_minimum_looks, assignment_value, neighbour_clashes, slew_ok, slot_data, target_values,
    to_allocation, to_assignment,
)
from policies.solver_options import check_options, use_pyomo


def _counted_looks(data: SlotData, assign: np.ndarray) -> np.ndarray:
    sel = (assign >= 0) & data.counted
    return np.bincount(assign[sel], minlength=data.c.shape[1])


class _Master:
    """The column-generation master LP: max z - penalty sum_j m_j s.t. z <= sum_q w_q V_jq,
    sum_q w_q = 1, and (with ``need``) sum_q w_q looks_jq + m_j >= need_j, 0 <= m_j <= need_j, w >= 0."""

    def __init__(self, n: int, need: np.ndarray | None = None, penalty: float = 0.0) -> None:
        self.n = n
        self.counts = need is not None
        with quiet_stdout():
            self.h = highspy.Highs()
            self.h.setOptionValue("output_flag", False)
            self.h.setOptionValue("log_to_console", False)
            self.h.setOptionValue("threads", 1)  # the size the other solves set HiGHS's thread pool up with
        inf = highspy.kHighsInf
        none_i, none_f = np.array([], np.int32), np.array([])
        self.h.addRows(n, np.full(n, -inf), np.zeros(n), 0, none_i, none_i, none_f)
        self.h.addRows(1, np.array([1.0]), np.array([1.0]), 0, none_i, none_i, none_f)
        self.h.addCol(-1.0, -inf, inf, n, np.arange(n, dtype=np.int32), np.ones(n))
        if self.counts:
            need = np.asarray(need, np.float64)
            self.h.addRows(n, need, np.full(n, inf), 0, none_i, none_i, none_f)
            for j in range(n):
                self.h.addCol(float(penalty), 0.0, float(need[j]), 1, np.array([n + 1 + j], np.int32), np.array([1.0]))
        self.first = 1 + (n if self.counts else 0)
        self.columns: list[np.ndarray] = []

    def add(self, values: np.ndarray, assign: np.ndarray, looks: np.ndarray) -> None:
        if self.counts:
            idx = np.arange(2 * self.n + 1, dtype=np.int32)
            vals = np.concatenate([-values, [1.0], looks.astype(np.float64)])
        else:
            idx = np.arange(self.n + 1, dtype=np.int32)
            vals = np.append(-values, 1.0)
        self.h.addCol(0.0, 0.0, highspy.kHighsInf, idx.size, idx, vals)
        self.columns.append(assign)

    def solve(self) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(master value z - penalty sum m, target duals lam on the simplex (N,), minimum-look duals
        mu (N,) >= 0 scaled alike (zeros without ``need``), column weights (Q,))."""
        run_highs(self.h)
        sol = self.h.getSolution()
        z = -self.h.getInfo().objective_function_value
        duals = np.array(sol.row_dual)
        lam = np.maximum(-duals[: self.n], 0.0)
        mu = np.maximum(duals[self.n + 1 : 2 * self.n + 1], 0.0) if self.counts else np.zeros(self.n)
        total = lam.sum()
        if total > 0:
            lam, mu = lam / total, mu / total
        else:
            lam, mu = np.full(self.n, 1.0 / self.n), np.zeros(self.n)
        return z, lam, mu, np.maximum(np.array(sol.col_value[self.first :]), 0.0)


@dataclass
class _Search:
    """State of the heuristic solve (scaled units).

    ``bound`` holds for every schedule; ``priced_bound`` (prices on the minimum looks too, slew
    conflicts only) bounds ``min - penalty * m`` of every schedule missing ``m`` of the needed
    looks ``need`` (n_min capped by each target's allowed counted slots), so with the incumbent's
    missing looks it certifies among the schedules with the fewest (:meth:`certified`)."""

    data: SlotData
    conf: np.ndarray | None
    clock: Clock
    bound: float = np.inf
    best_lam: np.ndarray | None = None
    incumbent: np.ndarray | None = None
    value: float = -np.inf
    missing: int | None = None
    iterations: int = 0
    need: np.ndarray | None = None
    penalty: float = 0.0
    priced_bound: float = np.inf
    priced_at: tuple[np.ndarray, np.ndarray] | None = None
    relaxation: tuple[SparseProgram, HighsResult] | None = None
    slot_prices: np.ndarray | None = None
    _tiled: dict[int, tuple[np.ndarray, np.ndarray]] = dataclasses.field(default_factory=dict)

    def price(self, lam: np.ndarray, mu: np.ndarray | None = None) -> tuple[np.ndarray, float]:
        """Best schedule for target prices ``lam`` (and minimum-look prices ``mu``, slew conflicts
        only) and the Lagrangian bound it certifies."""
        d = self.data
        weights = d.c * lam[None, :]
        if self.conf is not None:
            # slew conflicts: one longest path per observer, the minimum looks priced by mu (or
            # dropped: a relaxation either way, so the bound stays valid) and every column slew-feasible
            priced = weights if mu is None else weights + mu[None, :] * d.counted[:, None]
            assign = self._paths([priced])[0]
            if mu is not None and self.need is not None:
                return assign, self._priced(lam, mu, priced, assign)
        else:
            # on large windows (where the exact inner assignment costs seconds) the inner problem
            # drops the minimum looks: still a relaxation, so the bound stays valid
            n_min = d.n_min if d.c.size <= _EXACT_PRICING_MAX else 0
            assign = assign_with_minimum_looks(weights, d.allowed, d.counted, n_min)
        value = float(lam @ d.prior + assignment_value(weights, assign).sum())
        if value < self.bound:
            self.bound, self.best_lam = value, lam
        return assign, value

    def price_pair(self, first: tuple[np.ndarray, np.ndarray], second: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`price` at two pairs of target and minimum-look prices (slew conflicts, looks
        priced), both observers' paths in one longest-path run; the bounds are updated in order."""
        d = self.data
        priced = [d.c * lam[None, :] + mu[None, :] * d.counted[:, None] for lam, mu in (first, second)]
        assigns = self._paths(priced)
        for (lam, mu), p, assign in zip((first, second), priced, assigns):
            self._priced(lam, mu, p, assign)
        return assigns[0], assigns[1]

    def _paths(self, priced: list[np.ndarray]) -> list[np.ndarray]:
        """Each observer's longest path for each slot-weight table ``(S, N)`` of ``priced`` in one run
        (the rows of :func:`policies.slew_dp.best_paths` are independent); slot assignments ``(S,)``."""
        d = self.data
        m, n, l_steps = d.shape
        count = len(priced)
        weights = np.stack(priced).reshape(count * m, l_steps, n).transpose(0, 2, 1)
        if count not in self._tiled:  # allowed and conflicts once per batch size
            allowed = d.allowed.reshape(m, l_steps, n).transpose(0, 2, 1)
            self._tiled[count] = (np.concatenate([allowed] * count), np.concatenate([self.conf] * count))
        paths, _ = best_paths(weights, *self._tiled[count])
        return list(paths.reshape(count, m * l_steps))

    def _priced(self, lam: np.ndarray, mu: np.ndarray, priced: np.ndarray, assign: np.ndarray) -> float:
        """The priced bound of the column ``assign`` at ``(lam, mu)`` (weights ``priced``), kept if best."""
        d = self.data
        h = float(lam @ d.prior + assignment_value(priced, assign).sum() - self.need @ mu
                  + self.need @ np.maximum(mu - self.penalty, 0.0))
        if h < self.priced_bound:
            self.priced_bound, self.priced_at = h, (lam, mu)
        if not mu.any() and h < self.bound:  # without minimum-look prices: the plain bound
            self.bound, self.best_lam = h, lam
        return h

    def certified(self) -> float:
        """The certified bound of the schedules with the incumbent's missing looks (scaled)."""
        if self.need is None or self.missing is None or not np.isfinite(self.priced_bound):
            return self.bound
        extra = self.missing - int((self.data.n_min - self.need).sum())
        return min(self.bound, self.priced_bound + self.penalty * max(extra, 0))

    def prices(self) -> np.ndarray | None:
        """The target prices of the best bound (priced bound first), for the next window."""
        return self.priced_at[0] if self.priced_at is not None else self.best_lam

    def look_prices(self) -> np.ndarray | None:
        """The minimum-look prices beside :meth:`prices` in the objective's units per look ``(N,)``
        (the next window's scale differs), or None without a priced bound."""
        return None if self.priced_at is None else self.priced_at[1] * self.data.scale

    def offer(self, assign: np.ndarray) -> None:
        """Keep ``assign`` if it has the fewest missing looks and a larger minimum."""
        miss = int(np.maximum(self.data.n_min - _counted_looks(self.data, assign), 0).sum())
        value = float(target_values(self.data, assign).min())
        if self.missing is None or miss < self.missing or (miss == self.missing and value > self.value):
            self.incumbent, self.value, self.missing = assign.copy(), value, miss

    def gap(self) -> float:
        bound = self.certified()
        if not np.isfinite(bound) or self.incumbent is None:
            return np.inf
        return max(bound - self.value, 0.0) / max(abs(bound), 1e-300)


_EXACT_PRICING_MAX = 1_000_000
"""Largest S * N for which the column-generation pricing keeps the minimum looks."""

_POLISH_MOVES_PER_SLOT = 4
"""Most moves of an intermediate local search, per slot (the final one runs until no move improves)."""

_LP_MIN_SIZE = 100_000
"""Smallest S * N whose compact LP is solved by interior point instead of dual simplex (no slew)."""

_KNAPSACK_LEVELS = 12_000
"""Value levels per target of :func:`policies.maxmin_lp.knapsack_bound` (each look's value is rounded up
by at most 1/levels of the target's range, so finer levels bound tighter; work grows linearly)."""

_WARM_UNIFORM = 0.05
"""Share of the uniform prices in the warm-started prices."""

_SWAP_POOL = 64
"""Swaps considered per step: the poorest target's weakest slots x the slots where it is strongest."""


def local_search(
    data: SlotData, assign: np.ndarray, conf: np.ndarray | None, clock: Clock, moves: int | None = None, stop_value: float = np.inf
) -> np.ndarray:
    """Raise the poorest target by moves and swaps that keep the counted looks >= n_min where they are.

    With slew conflicts (``conf``) every move keeps the schedule slew-feasible: when no plain move raises
    the poorest target, a move that also idles the conflicting neighbours may (:func:`_idling_move`);
    there are no swaps. Every accepted move or swap strictly improves the sorted vector of target values
    lexicographically, so the search terminates. Stops early after ``moves`` moves (None: no limit),
    once the poorest target reaches ``stop_value`` (scaled), or when the clock's safety net fires.
    """
    c, allowed, counted, n_min = data.c, data.allowed, data.counted, data.n_min
    m, n, l_steps = data.shape
    assign = assign.copy()
    v = target_values(data, assign)
    looks = _counted_looks(data, assign)
    slots = np.arange(assign.size)

    def reassign(slot: int, target: int) -> None:
        """Slot ``slot`` to ``target`` (-1: idle), its old target's value and looks updated."""
        old = int(assign[slot])
        if old >= 0:
            v[old] -= c[slot, old]
            looks[old] -= int(counted[slot])
        assign[slot] = target
        if target >= 0:
            v[target] += c[slot, target]
            looks[target] += int(counted[slot])

    done = 0
    while (moves is None or done < moves) and not clock.expired():
        done += 1
        j = int(v.argmin())
        if v[j] >= stop_value:
            break
        # moves: one slot to j
        cand = np.nonzero(allowed[:, j] & (assign != j))[0]
        cur = assign[cand]
        idle = cur < 0
        curc = np.where(idle, 0, cur)
        loss = np.where(idle, 0.0, c[cand, curc])
        keeps = idle | ~counted[cand] | (looks[curc] > n_min)
        if conf is not None:
            keeps &= slew_ok(assign.reshape(m, l_steps), cand // l_steps, cand % l_steps, np.full(cand.size, j), conf)
        score = np.minimum(v[j] + c[cand, j], np.where(idle, np.inf, v[curc] - loss))
        score = np.where(keeps, score, -np.inf)
        if cand.size and score.max() > v[j] * (1 + 1e-12):
            reassign(int(cand[int(score.argmax())]), j)
            continue
        if conf is not None:
            # no plain move is slew-feasible and improving: a move that idles the neighbours in conflict
            best = _idling_move(c, counted, n_min, assign, v, looks, j, cand, conf, l_steps)
            if best is None:
                break
            for slot, target in best:
                reassign(slot, target)
            continue
        # swaps: a slot s of another target j2 goes to j, a slot s2 of j goes to j2
        mine = slots[assign == j]
        other = cand[~idle]
        if mine.size == 0 or other.size == 0:
            break
        # the useful swaps give away j's weakest slots for the slots where j is strongest
        if mine.size > _SWAP_POOL:
            mine = mine[np.argpartition(c[mine, j], _SWAP_POOL - 1)[:_SWAP_POOL]]
        if other.size > _SWAP_POOL:
            other = other[np.argpartition(-c[other, j], _SWAP_POOL - 1)[:_SWAP_POOL]]
        j2 = assign[other]
        gain_j = c[other, j][:, None] - c[mine, j][None, :]
        new_j2 = (v[j2] - c[other, j2])[:, None] + c[mine[None, :], j2[:, None]]
        ok = allowed[mine[None, :], j2[:, None]]
        d_cnt = counted[other].astype(np.int64)[:, None] - counted[mine].astype(np.int64)[None, :]
        ok &= (d_cnt >= 0) | (looks[j] + d_cnt >= n_min)
        ok &= (d_cnt <= 0) | (looks[j2][:, None] - d_cnt >= n_min)
        score = np.where(ok, np.minimum(v[j] + gain_j, new_j2), -np.inf)
        if score.max() <= v[j] * (1 + 1e-12):
            break
        a, b = np.unravel_index(int(score.argmax()), score.shape)
        s, s2, k2 = int(other[a]), int(mine[b]), int(j2[a])
        v[j] += c[s, j] - c[s2, j]
        v[k2] += c[s2, k2] - c[s, k2]
        looks[j] += int(counted[s]) - int(counted[s2])
        looks[k2] += int(counted[s2]) - int(counted[s])
        assign[s], assign[s2] = j, k2
    return assign


def _idling_move(
    c: np.ndarray, counted: np.ndarray, n_min: int, assign: np.ndarray, v: np.ndarray, looks: np.ndarray, j: int,
    cand: np.ndarray, conf: np.ndarray, l_steps: int,
) -> list[tuple[int, int]] | None:
    """The best move of a slot among ``cand (n,)`` to the poorest target ``j`` that idles the neighbouring
    looks in slew conflict with it, as ``[(slot, new target or -1), ...]``, or None when none raises every
    target it touches above ``v[j]`` while keeping their counted looks >= n_min.

    A look of ``j`` at slot s loses the current look of s and each conflicting neighbour's look; the
    move's score is the smallest new value of the targets it touches (``j`` included)."""
    prev, nxt, hit_prev, hit_next = neighbour_clashes(
        assign.reshape(-1, l_steps), cand // l_steps, cand % l_steps, np.full(cand.size, j), conf
    )
    keep = hit_prev | hit_next
    if not keep.any():
        return None
    cand, prev, nxt, hit_prev, hit_next = cand[keep], prev[keep], nxt[keep], hit_prev[keep], hit_next[keep]
    # the touched targets (-1: none) and their changes of value and counted looks, (n, 4)
    cur = assign[cand]
    s_prev, s_next = np.where(hit_prev, cand - 1, cand), np.where(hit_next, cand + 1, cand)
    tgt = np.stack([np.full(cand.size, j), cur, np.where(hit_prev, prev, -1), np.where(hit_next, nxt, -1)], axis=1)
    slots = np.stack([cand, cand, s_prev, s_next], axis=1)
    sign = np.array([1.0, -1.0, -1.0, -1.0])
    on = tgt >= 0
    dval = np.where(on, sign * c[slots, np.maximum(tgt, 0)], 0.0)
    dcnt = np.where(on, sign.astype(np.int64) * counted[slots], 0)
    same = (tgt[:, :, None] == tgt[:, None, :]) & on[:, :, None]
    new_v = v[np.maximum(tgt, 0)] + (same * dval[:, None, :]).sum(axis=2)
    new_looks = looks[np.maximum(tgt, 0)] + (same * dcnt[:, None, :]).sum(axis=2)
    ok = (~on | (dcnt >= 0) | (new_looks >= n_min)).all(axis=1)
    score = np.where(on, new_v, np.inf).min(axis=1)
    score = np.where(ok, score, -np.inf)
    b = int(score.argmax())
    if not score[b] > v[j] * (1 + 1e-12):
        return None
    out = [(int(cand[b]), j)]
    if hit_prev[b]:
        out.append((int(s_prev[b]), -1))
    if hit_next[b]:
        out.append((int(s_next[b]), -1))
    return out


def _mixture(columns: list[np.ndarray], weights: np.ndarray, data: SlotData) -> np.ndarray:
    """Fraction of each (slot, target) in the master's mixture of schedules, ``(S, N)``."""
    s_count, n = data.c.shape
    frac = np.zeros((s_count, n))
    rows = np.arange(s_count)
    for w, assign in zip(weights, columns):
        if w > 1e-12:
            busy = assign >= 0
            frac[rows[busy], assign[busy]] += w
    return frac


def _neighbourhood_mip(
    ctx: PlanningContext, frac: np.ndarray, incumbent: np.ndarray | None, node_limit: int, clock: Clock, gap: float,
    eps: float = 1e-9,
) -> np.ndarray | None:
    """Relaxation-induced neighbourhood: the MILP restricted to the looks whose fraction ``frac (S, N)``
    exceeds ``eps`` or that the incumbent ``(S,)`` uses (started from it; None: the fractions' looks
    alone, no start), within ``node_limit`` nodes; its best slot assignment ``(S,)`` or None."""
    m, n, l_steps = ctx.shape
    used = frac.reshape(m, l_steps, n).transpose(0, 2, 1) > eps
    if incumbent is not None:
        used |= to_allocation(incumbent, ctx.shape)
    sub = dataclasses.replace(ctx, allowed=ctx.allowed & used, warm_start=None)
    sub_data = slot_data(sub)
    program = build_program(sub, MAX_MIN.linear_form(sub_data))
    start = None if incumbent is None else start_vector(program, to_allocation(incumbent, ctx.shape), sub_data)
    res = solve_program(program, time_limit_s=clock.left(), mip_rel_gap=gap, threads=1, start=start, node_limit=node_limit)
    clock.note(res.time_limit_hit)
    if res.x is None:
        return None
    return to_assignment(allocation_from(program, res.x, ctx.shape))


def _round(columns: list[np.ndarray], weights: np.ndarray, data: SlotData) -> np.ndarray:
    """Each slot to the target with the largest weight in the master's mixture (ties: larger c)."""
    return _round_majority(_mixture(columns, weights, data), data)


def _round_majority(frac: np.ndarray, data: SlotData) -> np.ndarray:
    """Each slot to the target with the largest fraction ``frac (S, N)`` when above 0.5 (ties: larger c), else idle."""
    frac = frac + 1e-9 * data.c
    out = np.where(data.allowed, frac, -np.inf).argmax(axis=1)
    return np.where(data.allowed.any(axis=1) & (frac.max(axis=1) > 0.5), out, -1)


def _relaxation_step(ctx: PlanningContext, data: SlotData, search: _Search, improve, threads: int) -> None:
    """Slew conflicts: the MILP's LP relaxation (kept in ``search.relaxation`` for a MIP that follows).

    Its row duals are target and minimum-look prices near the column-generation limit (the LP, with
    the slew conflicts as aggregated rows, is a little weaker than the path relaxation), so one
    longest path per observer at them certifies nearly that limit at once; its solution is rounded
    slot by slot and improved."""
    program = build_program(ctx, MAX_MIN.linear_form(data))
    lp = solve_program(program, time_limit_s=search.clock.left(), mip_rel_gap=0.0, threads=threads, relax=True)
    search.clock.note(lp.time_limit_hit)
    search.relaxation = (program, lp)
    if lp.x is None or lp.row_dual is None:
        return
    n, l_steps = data.c.shape[1], data.shape[2]
    ii, jj, kk = program.u_index
    slot_rows = np.unique(ii * l_steps + kk).size
    # rows: slots, minimum looks (n_min > 0), slew, information (the last N); HiGHS minimises
    lam = np.maximum(-lp.row_dual[-n:], 0.0)
    mu = np.maximum(lp.row_dual[slot_rows : slot_rows + n], 0.0) if data.n_min > 0 else np.zeros(n)
    total = lam.sum()
    if not total > 0:
        return
    lam, mu = lam / total, mu / total
    search.price(lam, mu)
    frac = np.zeros(data.c.shape)
    frac[ii * l_steps + kk, jj] = lp.x[: program.n_u]
    improve(_round_majority(frac, data), lam)


def _heuristic_solve(
    ctx: PlanningContext, data: SlotData, target_gap: float, rounds: int, node_limit: int, clock: Clock,
    last: bool = False, threads: int = 1,
) -> _Search:
    """Column generation bound + rounding, repair and local search (see the module docstring);
    ``last``: no MIP follows, so windows without slew conflicts also try the LP-support schedule and
    tighten the LP bound by :func:`policies.maxmin_lp.knapsack_bound`; ``threads``: HiGHS threads of the
    LP relaxation (slew conflicts)."""
    n = data.c.shape[1]
    conf = ctx.conflicts()
    search = _Search(data, conf, clock)
    seen: set[bytes] = set()

    def add(assign: np.ndarray) -> None:
        key = assign.tobytes()
        if key not in seen:
            seen.add(key)
            master.add(target_values(data, assign), assign, _counted_looks(data, assign))

    def improve(start: np.ndarray, lam: np.ndarray, final: bool = False) -> None:
        if conf is None:
            repaired = assign_with_minimum_looks(
                data.c * lam[None, :] + 1e-12, data.allowed, data.counted, data.n_min, base=start, change_cost=1e-12
            )
        else:
            # slew-feasible start: greedy in time, preferring the start's targets, then a greedy repair
            m, n_t, l_steps = data.shape
            pref = data.c * lam[None, :] + 2.0 * (start[:, None] == np.arange(n_t)[None, :])
            scores = pref.reshape(m, l_steps, n_t).transpose(0, 2, 1)
            alloc = repair_min_looks(greedy_allocation(ctx, scores), ctx, coefficients=scores)
            if search.need is not None and (counted_looks(alloc, ctx) < search.need).any():
                # the greedy repair gives up where a conflict blocks the look; idling a neighbour frees it
                weights = (data.c * lam[None, :]).reshape(m, l_steps, n_t).transpose(0, 2, 1)
                alloc = repair_with_idling(alloc, weights, ctx.allowed, conf, ctx.counted_steps(), search.need)
            repaired = to_assignment(alloc)
        moves = None if final else _POLISH_MOVES_PER_SLOT * repaired.size
        search.offer(local_search(data, repaired, conf, clock, moves, stop_value=search.certified() * (1 - target_gap / 2)))

    def improve_path(assign: np.ndarray, lam: np.ndarray) -> None:
        """A priced column (slew-feasible) repaired to the needed looks by idling, then improved."""
        m, n_t, l_steps = data.shape
        alloc = to_allocation(assign, ctx.shape)
        if (counted_looks(alloc, ctx) < search.need).any():
            weights = (data.c * lam[None, :]).reshape(m, l_steps, n_t).transpose(0, 2, 1)
            alloc = repair_with_idling(alloc, weights, ctx.allowed, conf, ctx.counted_steps(), search.need)
        search.offer(local_search(data, to_assignment(alloc), conf, clock, _POLISH_MOVES_PER_SLOT * assign.size,
                                  stop_value=search.certified() * (1 - target_gap / 2)))

    if conf is None and _compact_lp_solve(ctx, data, search, improve, target_gap, data.c.size >= _LP_MIN_SIZE, last):
        return search
    priced = conf is not None  # the minimum looks priced in the master and the longest paths
    if priced:
        search.need = np.minimum(data.n_min, (data.allowed & data.counted[:, None]).sum(axis=0))
        search.penalty = MAX_MIN.linear_form(data).penalty(data.shape)
        master = _Master(n, search.need, search.penalty)
    else:
        master = _Master(n)
    zero = np.zeros(n) if priced else None
    start = _warm_prices(ctx)
    warm = _warm_assignment(ctx, data)
    warm_mu = None if not priced or ctx.warm_look_prices is None else ctx.warm_look_prices / data.scale
    if start is not None and warm_mu is not None and warm is not None:
        # the previous window's target and look prices together (unmixed: the look prices belong to
        # those target prices): in most windows they bound within the gap of the shifted schedule
        # improved, and then nothing else runs
        warm_lam = ctx.warm_prices / ctx.warm_prices.sum()
        assign, _ = search.price(warm_lam, warm_mu)
        add(assign)
        # the schedule is rebuilt at the mixed prices: at the unmixed ones a target the bound does not
        # price weighs nothing, and its looks were chosen blind (the loop then planned a little worse)
        improve(warm, start)
        add(search.incumbent)
        if search.gap() <= target_gap:
            return search
        warm = None  # improved already
    lam = np.full(n, 1.0 / n)
    assign, _ = search.price(lam, zero)
    add(assign)
    if start is not None:  # the previous window's prices: usually near this window's, so a better first bound
        assign, _ = search.price(start, zero)
        add(assign)
        lam = search.best_lam
    if warm is not None:
        improve(warm, lam)
        add(search.incumbent)
    improve(assign, lam)
    if priced and search.gap() > target_gap and not clock.expired():
        _relaxation_step(ctx, data, search, improve, threads)
        if search.gap() <= target_gap:
            return search
    alpha = 0.7
    polished_at = np.inf
    converged = False
    w = np.zeros(0)
    for _ in range(rounds):
        if clock.expired():
            break
        z, lam_m, mu_m, w = master.solve()
        search.iterations += 1
        ref = search.priced_bound if priced else search.bound
        cg_gap = (ref - z) / max(abs(ref), 1e-300)
        converged = cg_gap <= max(1e-9, target_gap * 1e-2)
        if converged or cg_gap <= polished_at / 3:
            improve(_round(master.columns, w, data), lam_m, final=converged)
            polished_at = cg_gap
            if converged:
                if search.gap() > target_gap and conf is None and node_limit > 0 and not clock.expired():
                    found = _neighbourhood_mip(
                        ctx, _mixture(master.columns, w, data), search.incumbent, node_limit, clock, target_gap / 4
                    )
                    if found is not None:
                        search.offer(local_search(data, found, conf, clock, stop_value=search.certified() * (1 - target_gap / 2)))
                break
        if search.gap() <= target_gap:
            break
        if priced:
            # stabilised prices towards the best priced bound's, and the master's own: both columns
            best_lam, best_mu = search.priced_at
            stabilised, assign = search.price_pair((alpha * best_lam + (1 - alpha) * lam_m, alpha * best_mu + (1 - alpha) * mu_m),
                                                   (lam_m, mu_m))
            add(stabilised)
            add(assign)
            improve_path(assign, lam_m)
            continue
        lam = alpha * search.best_lam + (1 - alpha) * lam_m
        assign, _ = search.price(lam)
        if float(lam_m @ target_values(data, assign)) <= z * (1 + 1e-12):
            assign, _ = search.price(lam_m)
        add(assign)
    if not converged and search.gap() > target_gap and w.size:
        improve(_round(master.columns, w, data), lam_m, final=True)
    return search


def _warm_prices(ctx: PlanningContext) -> np.ndarray | None:
    """The previous window's target prices on the simplex, mixed with a little of the uniform prices
    (so no target is free at the start), or None."""
    if ctx.warm_prices is None or not ctx.warm_prices.sum() > 0:
        return None
    n = ctx.warm_prices.size
    return (1.0 - _WARM_UNIFORM) * ctx.warm_prices / ctx.warm_prices.sum() + _WARM_UNIFORM / n


def _warm_assignment(ctx: PlanningContext, data: SlotData) -> np.ndarray | None:
    """The previous window's schedule as a slot assignment, looks no longer allowed dropped, or None."""
    if ctx.warm_start is None:
        return None
    warm = to_assignment(ctx.warm_start)
    return np.where((warm >= 0) & data.allowed[np.arange(warm.size), np.maximum(warm, 0)], warm, -1)


def _compact_lp_solve(
    ctx: PlanningContext, data: SlotData, search: _Search, improve, target_gap: float, large: bool, last: bool
) -> bool:
    """Windows without slew conflicts: the compact LP over every look (one solve; dual simplex, or on
    ``large`` windows interior point), its duals' certified bound, the solution rounded to each slot's
    largest fraction and improved, then the warm start, then (``last``: no MIP follows) on small windows
    the schedule of the MIP restricted to the LP's support (:func:`_neighbourhood_mip`), improved, and the
    knapsack bound.
    Returns False (the caller goes on with column generation) when the LP gives no duals, or on small
    windows when n_min cannot hold (there the exact pricing of column generation bounds tighter than
    the LP; on large windows it is too slow)."""
    lp = RestrictedLP(data, solver="ipm" if large else "simplex")
    lp.cols = data.allowed.copy()
    out = lp.solve(search.clock)
    if out is None:
        return False
    x, lam, sigma, mu = out
    lam_n = lam / lam.sum() if lam.sum() > 0 else np.full(lam.size, 1.0 / lam.size)
    search.bound, search.best_lam = lagrangian_bound(data, lam_n), lam_n
    search.iterations += 1

    def tighten() -> None:  # the dual bound holds for schedules with as many missing looks as the incumbent
        bound, _ = lp_duals_bound(data, lam, mu, lp.penalty, int(search.missing))
        search.bound = min(search.bound, bound)

    improve(round_fractions(data, x, lam_n), lam_n, final=True)
    if search.missing and not large:
        return False
    tighten()
    warm = _warm_assignment(ctx, data)
    if search.gap() > target_gap and warm is not None:
        improve(warm, lam_n, final=True)
        tighten()
    if last and not large and search.gap() > target_gap and search.missing == 0 and not search.clock.expired():
        # the LP vertex's support (a few fractional slots) holds schedules the rounding misses; the local
        # search from the support MIP's schedule often climbs past the incumbent (interior points of
        # large windows have a support too wide for it)
        found = _neighbourhood_mip(ctx, x, None, _SUPPORT_NODES, search.clock, 0.0, eps=_SUPPORT_EPS)
        if found is not None:
            improve(found, lam_n, final=True)
    # the slot prices of the whole-look bound. When the counted slots just suffice for n_min, the duals
    # are unique only up to a common price on the counted slots and the minimum looks; interior point
    # picks a large one, which would swamp the knapsack's sums: it is shifted out (still dual feasible,
    # objective no worse)
    shift = min(float(sigma[data.counted].min(initial=np.inf)), float(mu.min(initial=np.inf)))
    search.slot_prices = sigma - (shift if np.isfinite(shift) else 0.0) * data.counted
    if last and search.gap() > target_gap and search.missing == 0 and not search.clock.expired():
        # whole looks per target at the LP's slot prices: tighter than the LP bound (its integrality gap)
        search.bound = min(search.bound, knapsack_bound(data, search.slot_prices, search.value, search.bound, _KNAPSACK_LEVELS))
    return True


def _whole_look_bound(search: _Search, ctx: PlanningContext, alloc: np.ndarray | None, bound: float, rel_gap: float) -> float:
    """``bound`` (original units) after a MIP, tightened by :func:`policies.maxmin_lp.knapsack_bound` at the
    compact LP's slot prices when the schedule ``alloc (M, N, L)`` has all its minimum looks and is still
    short of ``rel_gap`` (without slew conflicts; the schedule is not changed)."""
    data = search.data
    if search.slot_prices is None or alloc is None or missing_looks(alloc, ctx) or not np.isfinite(bound):
        return bound
    value, upper = MAX_MIN.value(alloc, ctx) / data.scale, bound / data.scale
    if upper - value <= rel_gap * abs(upper) or search.clock.expired():
        return bound
    return min(bound, knapsack_bound(data, search.slot_prices, value, upper, _KNAPSACK_LEVELS) * data.scale)


@dataclass(frozen=True)
class PredictiveMaxMinPolicy:
    """Max-min tasking.

    Options:
        backend: "auto" (Pyomo up to ``pyomo_max_vars`` look variables, direct above), "pyomo", "direct".
        time_limit_s: wall-clock safety net of the whole plan, s, or None (no cap; results decided by
            work only, see :mod:`policies.budget`).
        mip_rel_gap: certified relative gap at which the plan stops.
        threads: HiGHS threads.
        pyomo_max_vars: size threshold of ``auto``.
        mip_max_vars: the direct path runs the HiGHS MIP (when the heuristics leave a gap) only up to
            this many look variables; above it HiGHS's root work, which no node limit bounds, can
            run for minutes.
        rounds: rounds of column generation per window.
        node_limit: branch-and-bound nodes of each HiGHS MIP solve.
        lns_rounds: rounds of the large-neighbourhood search (:mod:`policies.maxmin_lns`) on a window
            left short of ``mip_rel_gap`` with every minimum look (without slew conflicts), after the
            heuristics or the MIP; 0 skips it. None (default): ``AUTO_LNS_ROUNDS`` on windows where the MIP
            runs (the Pyomo path, or at most ``mip_max_vars`` look variables, ``node_limit`` > 0), none on
            larger ones. Each round is a MILP over a dozen targets: ~1-3 CPU-s at 6 x 30 x 60, next to
            minutes of MIP; 2-5 CPU-s at 10 x 100 x 60, where the whole plan takes seconds.
    """

    backend: str = "auto"
    time_limit_s: float | None = None
    mip_rel_gap: float = 1e-4
    threads: int = 1
    pyomo_max_vars: int = 20_000
    mip_max_vars: int = 20_000
    rounds: int = DEFAULT_ROUNDS
    node_limit: int = DEFAULT_NODE_LIMIT
    lns_rounds: int | None = None
    objective: ClassVar[LinearObjective] = MAX_MIN

    def __post_init__(self) -> None:
        check_options(
            self.backend, self.time_limit_s, self.mip_rel_gap, self.threads, self.pyomo_max_vars, self.rounds, self.node_limit
        )
        if int(self.mip_max_vars) < 0:
            raise ValueError(f"mip_max_vars: must be >= 0, got {self.mip_max_vars!r}")
        lns = self.lns_rounds
        if lns is not None and (isinstance(lns, bool) or not isinstance(lns, (int, np.integer)) or lns < 0):
            raise ValueError(
                f"lns_rounds: must be an integer >= 0 (0: no neighbourhood search) or null (the default: "
                f"{AUTO_LNS_ROUNDS} where the MIP runs), got {lns!r}"
            )

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Solve the max-min program of ``ctx``."""
        t0 = time.perf_counter()
        clock = Clock(self.time_limit_s, t0)
        data = slot_data(ctx)
        pyomo = use_pyomo(self.backend, ctx, self.pyomo_max_vars)
        run_mip_at_all = (pyomo or int(ctx.allowed.sum()) <= self.mip_max_vars) and self.node_limit > 0
        lns_rounds = self.lns_rounds if self.lns_rounds is not None else (AUTO_LNS_ROUNDS if run_mip_at_all else 0)
        # the support schedule and the knapsack bound only where no MIP follows: where one does, it
        # decides (and certifies) as before
        search = _heuristic_solve(
            ctx, data, self.mip_rel_gap, self.rounds, self.node_limit, clock, last=not run_mip_at_all, threads=self.threads
        )
        t1 = time.perf_counter()
        timings = {"heuristic_s": t1 - t0, "cg_iterations": float(search.iterations)}
        alloc = None if search.incumbent is None else to_allocation(search.incumbent, ctx.shape)
        bound = search.certified() * data.scale
        need_mip = search.gap() > self.mip_rel_gap and not clock.expired()
        if pyomo and need_mip and run_mip_at_all:
            return self._plan_pyomo(ctx, data, alloc, bound, t0, clock, timings, search, lns_rounds)
        if pyomo and not need_mip:  # the heuristics certified the gap: the Pyomo model would only confirm it
            return finish(
                ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=clock.fired,
                backend="pyomo-skipped", t_start=t0, timings=timings, prices=search.prices(), look_prices=search.look_prices(),
            )
        if not (need_mip and run_mip_at_all):
            alloc = self._neighbourhood_search(ctx, data, alloc, bound, lns_rounds, clock, timings)
            return finish(
                ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=clock.fired,
                backend="direct-cg", t_start=t0, timings=timings, prices=search.prices(), look_prices=search.look_prices(),
            )
        program, relaxed = search.relaxation if search.relaxation is not None else (build_program(ctx, self.objective.linear_form(data)), None)
        t2 = time.perf_counter()
        target = _certifying_cost(search, program.penalty, self.mip_rel_gap)
        # the gap asked for is of the minimum, not of the penalised objective: with missing looks the
        # penalty dominates it, so HiGHS stops on the absolute gap the incumbent's minimum allows
        abs_gap = self.mip_rel_gap * search.value if search.missing and search.value > 0 else 0.0
        # the MIP starts from the heuristics' schedule (or the support MIP's): RINS and RENS, started from it,
        # take most of HiGHS's work in nested sub-MIPs (minutes on some windows), while its cuts close the gap
        # and, without slew conflicts, the neighbourhood search after it finds the schedules they would. With
        # slew conflicts its symmetry detection finds nothing to use either
        options = {"mip_rel_gap": 0.0 if abs_gap else self.mip_rel_gap, "threads": self.threads, "node_limit": self.node_limit,
                   "objective_target": target, "mip_abs_gap": abs_gap, "sub_mip_heuristics": False,
                   "detect_symmetry": relaxed is None}
        # with slew conflicts a first MIP within a few nodes: beyond them count probing closes the gap faster
        first = min(self.node_limit, _FIRST_NODES) if relaxed is not None else self.node_limit

        def done(backend: str) -> Schedule:
            timings.update(build_s=t2 - t1, solve_s=time.perf_counter() - t2)
            return finish(
                ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap, timed_out=clock.fired,
                backend=backend, t_start=t0, timings=timings, prices=search.prices(), look_prices=search.look_prices(),
            )

        if target is not None and ctx.conflicts() is not None:
            found = _lp_support_mip(program, alloc, data, target, self.threads, clock, relaxed)
            if found is not None and (alloc is None or _better(ctx, found, alloc)):
                alloc = found
            if alloc is not None and float(program.cost @ start_vector(program, alloc, data)) <= target:
                return done("direct-cg+support")
        start = None if alloc is None else start_vector(program, alloc, data)
        res = solve_program(program, time_limit_s=clock.left(), start=start, **{**options, "node_limit": first})
        clock.note(res.time_limit_hit)
        if res.x is not None:
            mip_alloc = allocation_from(program, res.x, ctx.shape)
            if alloc is None or _better(ctx, mip_alloc, alloc):
                alloc = mip_alloc
        if alloc is not None and np.isfinite(res.bound):
            bound = min(bound, (-res.bound + program.penalty * missing_looks(alloc, ctx)) * data.scale)
        if (relaxed is not None and alloc is not None and res.status == "Solution limit reached" and not clock.expired()
                and bound > MAX_MIN.value(alloc, ctx) / (1.0 - self.mip_rel_gap)):
            # the first MIP ran out of nodes short of the gap: count probing on its incumbent, then the MIP on
            # the rest within the whole node budget (the whole MILP again when no piece could be set aside),
            # both as the question whether a schedule beats the incumbent by the gap (:func:`_rest_mip`)
            miss = missing_looks(alloc, ctx)
            incumbent = start_vector(program, alloc, data)
            threshold = MAX_MIN.value(alloc, ctx) / data.scale / (1.0 - self.mip_rel_gap)
            found, probed = _count_probing(program, data, relaxed, incumbent, threshold, miss, clock, options)
            if found is None and first < self.node_limit and not clock.expired():
                found = _rest_mip(program, data, incumbent, threshold, miss, clock, options)
            if found is not None:
                found, floor = found
                if found.x is not None:
                    probe_alloc = allocation_from(program, found.x, ctx.shape)
                    if _better(ctx, probe_alloc, alloc):
                        alloc = probe_alloc
                        miss = missing_looks(alloc, ctx)
                # the rest's schedules have a minimum below the threshold, or within the rest MIP's bound
                rest = floor if found.status == "Infeasible" else -found.bound + program.penalty * miss
                if np.isfinite(max(probed, rest)):  # the pieces set aside and the rest hold every schedule
                    bound = min(bound, max(probed, rest) * data.scale)
        bound = _whole_look_bound(search, ctx, alloc, bound, self.mip_rel_gap)
        alloc = self._neighbourhood_search(ctx, data, alloc, bound, lns_rounds, clock, timings)
        return done("direct-cg+highs")

    def _neighbourhood_search(
        self, ctx: PlanningContext, data: SlotData, alloc: np.ndarray | None, bound: float, rounds: int, clock: Clock,
        timings: dict[str, float],
    ) -> np.ndarray | None:
        """``alloc (M, N, L)`` after ``rounds`` rounds of :func:`policies.maxmin_lns.neighbourhood_search`
        when it is short of the gap to ``bound`` (original units) with every minimum look and no slew
        conflicts; else ``alloc``. Records ``lns_s`` and ``lns_kept`` (rounds kept) in ``timings``."""
        if (rounds == 0 or alloc is None or ctx.conflicts() is not None or missing_looks(alloc, ctx)
                or not np.isfinite(bound) or clock.expired()):
            return alloc
        stop = bound / data.scale * (1.0 - self.mip_rel_gap)
        if MAX_MIN.value(alloc, ctx) / data.scale >= stop:
            return alloc
        tic = time.perf_counter()
        assign, kept = neighbourhood_search(
            data, to_assignment(alloc), rounds, clock, stop, lambda a: local_search(data, a, None, clock), threads=self.threads
        )
        timings.update(lns_s=time.perf_counter() - tic, lns_kept=float(kept))
        return to_allocation(assign, ctx.shape)

    def _plan_pyomo(self, ctx, data, start, bound, t0, clock: Clock, timings, search: _Search, lns_rounds: int) -> Schedule:
        from policies.pyomo_model import build_model, solve

        t1 = time.perf_counter()
        model = build_model(ctx, data, self.objective.linear_form(data), name="predictive-maxmin")
        t2 = time.perf_counter()
        res = solve(
            model, ctx.shape, time_limit_s=clock.left(), mip_rel_gap=self.mip_rel_gap, threads=self.threads, start=start,
            node_limit=self.node_limit,
        )
        clock.note(res.termination == "maxTimeLimit")
        timings.update(build_s=t2 - t1, solve_s=res.solve_s)
        alloc = res.allocation
        if alloc is None or (start is not None and _better(ctx, start, alloc)):
            alloc = start
        if alloc is not None and np.isfinite(res.bound):
            bound = min(bound, (res.bound + float(model.penalty.value) * missing_looks(alloc, ctx)) * data.scale)
        bound = _whole_look_bound(search, ctx, alloc, bound, self.mip_rel_gap)
        alloc = self._neighbourhood_search(ctx, data, alloc, bound, lns_rounds, clock, timings)
        return finish(
            ctx, alloc, objective=self.objective, bound=bound, mip_rel_gap=self.mip_rel_gap,
            timed_out=clock.fired, backend="pyomo", t_start=t0, timings=timings, prices=search.best_lam,
        )


AUTO_LNS_ROUNDS = 40
"""Neighbourhood-search rounds of the default (``lns_rounds`` None) on windows where the MIP runs. There
a round costs little next to the MIP, and 40 left no window of 6 x 30 closed loops short of 1%; on larger
windows (no MIP, a plan of seconds) they would multiply the planning ~14x (10 x 100), so they run only
when asked."""

_SUPPORT_NODES = 20
"""Branch-and-bound nodes of the MIP restricted to the LP relaxation's support."""

_SUPPORT_CHECKS = 60
"""Limit checks of HiGHS (its own measure of work, root included) within which the MILP on the LP
relaxation's support must reach the certifying cost. Those that reach it mostly do so within a few dozen
checks; those that miss would run hundreds, mostly at the root, before the whole MILP, which runs after
a miss in any case (the README's realistic planning section has the counts)."""

_FIRST_NODES = 200
"""Branch-and-bound nodes of the first whole MIP with slew conflicts (count probing and one more MIP
within ``node_limit`` nodes follow when it ends short of the gap)."""

_SUPPORT_EPS = 1e-7
"""LP values below this leave a look out of the support."""


def _certifying_cost(search: _Search, penalty: float, rel_gap: float) -> float | None:
    """HiGHS's cost (``-minimum + penalty * missing looks``, scaled) at or below which a schedule is
    within ``rel_gap`` of the heuristics' certified bound, or None when that bound cannot certify it.

    The bound holds among schedules with the incumbent's missing looks; when those are all
    unavoidable (targets with too few allowed counted slots) no schedule misses fewer, so every
    schedule of at most this cost misses exactly as many and has a minimum of at least
    ``(1 - rel_gap) * bound``. Slew conflicts only (where the needs are known)."""
    if search.incumbent is None or search.need is None:
        return None
    bound = search.certified()
    if search.missing != int((search.data.n_min - search.need).sum()) or not (np.isfinite(bound) and bound > 0):
        return None
    return -(1.0 - rel_gap) * bound + penalty * search.missing


def _lp_support_mip(
    program: SparseProgram, alloc: np.ndarray | None, data: SlotData, target: float, threads: int, clock: Clock,
    lp: HighsResult | None = None,
) -> np.ndarray | None:
    """The MILP restricted to the looks its LP relaxation uses (a relaxation-enforced neighbourhood),
    started from ``alloc`` when that lies inside, within ``_SUPPORT_NODES`` nodes and ``_SUPPORT_CHECKS``
    limit checks, stopping at cost ``target``; its best schedule ``(M, N, L)`` bool or None.

    With slew conflicts the LP optimum is nearly the column-generation bound, and a schedule close to
    it mostly uses looks the LP uses: about a third of the looks, so HiGHS's root heuristics find it
    where the whole MILP needs a search."""
    if lp is None:
        lp = solve_program(program, time_limit_s=clock.left(), mip_rel_gap=0.0, threads=threads, relax=True)
        clock.note(lp.time_limit_hit)
    if lp.x is None:
        return None
    off = lp.x[: program.n_u] < _SUPPORT_EPS
    upper = program.upper.copy()
    upper[: program.n_u][off] = 0.0
    start = None if alloc is None else start_vector(program, alloc, data)
    if start is not None and (start[: program.n_u][off] > 0.5).any():
        start = None
    res = solve_program(
        dataclasses.replace(program, upper=upper), time_limit_s=clock.left(), mip_rel_gap=0.0, threads=threads,
        start=start, node_limit=_SUPPORT_NODES, objective_target=target, check_limit=_SUPPORT_CHECKS, detect_symmetry=False,
    )
    clock.note(res.time_limit_hit)
    return None if res.x is None else allocation_from(program, res.x, data.shape)


def _count_probing(
    program: SparseProgram, data: SlotData, lp: HighsResult, start: np.ndarray, threshold: float, missing: int,
    clock: Clock, options: dict,
) -> tuple[tuple[HighsResult, float] | None, float]:
    """After a MIP ran out of nodes short of the gap with an incumbent ``start`` whose minimum is below
    ``threshold`` (scaled) by the gap, and ``missing`` missing looks: the schedules are split by target
    look counts, each piece whose LP cannot reach ``threshold`` set aside, and on what is left
    :func:`_rest_mip` decides whether a schedule reaches it.

    With slew conflicts much of the integrality gap comes from targets whose looks are few and large
    next to what the target needs (the LP takes e.g. 8.3 looks of about 1.0 for a need of 8.3); HiGHS
    branches on single looks and closes it slowly. For each target the LP ``lp`` takes a fractional
    number of looks of (most fractional first, weighted by the largest look over the need), the pieces
    ``looks of j <= floor`` and ``>= ceil`` are tried by their LP (the rows kept so far included); a piece
    whose LP bound is below the threshold is set aside and the other piece's row kept. Returns (the rest
    MILP's result and floor from :func:`_rest_mip`, or None when no piece was set aside; the largest bound
    of the pieces set aside, in scaled minimum units with the missing looks' penalty as
    :meth:`PredictiveMaxMinPolicy.plan` converts a MIP bound). The schedules are those pieces and the
    rest: the bound is the larger."""
    if lp.x is None:
        return None, -np.inf
    n, l_steps = data.c.shape[1], data.shape[2]
    ii, jj, kk = program.u_index
    x = np.clip(lp.x[: program.n_u], 0.0, 1.0)
    look_value = data.c[ii * l_steps + kk, jj]
    counts = np.bincount(jj, weights=x, minlength=n)
    need = np.bincount(jj, weights=x * look_value, minlength=n)
    top = np.zeros(n)
    np.maximum.at(top, jj, look_value)
    frac = counts - np.floor(counts)
    close = np.minimum(frac, 1.0 - frac)
    score = np.where((need > 0) & (close > 1e-6), close * top / np.maximum(need, 1e-300), 0.0)
    sub, probed = program, -np.inf
    for j in np.argsort(-score, kind="stable"):
        if not score[j] > 0 or clock.expired():
            break
        row = np.zeros(program.a.shape[1])
        row[: program.n_u] = jj == j
        q = float(np.floor(counts[j]))
        pieces = ((0.0, q), (q + 1.0, np.inf))
        for aside, kept in (pieces, pieces[::-1]):
            test = _with_row(sub, row, *aside)
            out = solve_program(test, time_limit_s=clock.left(), mip_rel_gap=0.0, threads=options["threads"], relax=True)
            clock.note(out.time_limit_hit)
            piece = -np.inf if out.status == "Infeasible" else (-out.bound + program.penalty * missing if np.isfinite(out.bound) else np.inf)
            if piece <= threshold:
                probed = max(probed, piece)
                sub = _with_row(sub, row, *kept)
                break
    if sub is program:
        return None, probed
    return _rest_mip(sub, data, start, threshold, missing, clock, options), probed


def _rest_mip(program: SparseProgram, data: SlotData, start: np.ndarray, threshold: float, missing: int, clock: Clock,
              options: dict) -> tuple[HighsResult, float]:
    """The MILP that decides whether ``program`` holds a schedule beating the incumbent ``start`` (minimum
    ``threshold * (1 - rel_gap)``, scaled, ``missing`` missing looks) by the gap; (its result, the floor:
    every schedule it leaves out has a smaller minimum, so with status "Infeasible" the floor bounds them all).

    When the incumbent misses no look, the MILP is restricted to minimums of at least ``threshold`` and
    no missing look, and ``threshold`` is the floor: proving that empty is what certifies the incumbent,
    and HiGHS does it far faster than it raises the whole MILP's bound by branching (the floor on ``t``
    propagates through the tree). The incumbent lies outside, so there is no start. Otherwise (with
    missing looks, where the MILP itself found a slightly better schedule that its bound certifies, and
    the restricted MILP could not prove itself empty) the MILP itself, started from ``start`` where it
    lies inside, with no floor (-inf)."""
    if missing == 0:
        lower, upper = program.lower.copy(), program.upper.copy()
        lower[-1] = threshold
        upper[program.n_u : program.n_u + data.c.shape[1]] = 0.0
        restricted, floor, begin = dataclasses.replace(program, lower=lower, upper=upper), threshold, None
    else:
        rows = program.a @ start
        inside = bool(np.all(rows >= program.row_lower - 1e-9) and np.all(rows <= program.row_upper + 1e-9))
        restricted, floor, begin = program, -np.inf, start if inside else None
    res = solve_program(restricted, time_limit_s=clock.left(), start=begin, **options)
    clock.note(res.time_limit_hit)
    return res, floor


def _with_row(program: SparseProgram, row: np.ndarray, lo: float, hi: float) -> SparseProgram:
    """``program`` with the row ``lo <= row . x <= hi`` appended."""
    return dataclasses.replace(
        program, a=sp.vstack([program.a, sp.csr_matrix(row[None, :])]).tocsc(),
        row_lower=np.append(program.row_lower, lo), row_upper=np.append(program.row_upper, hi),
    )


def _better(ctx: PlanningContext, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether schedule ``a`` beats ``b``: fewer missing looks, then a larger minimum."""
    ma, mb = missing_looks(a, ctx), missing_looks(b, ctx)
    return ma < mb or (ma == mb and MAX_MIN.value(a, ctx) > MAX_MIN.value(b, ctx))
