"""Max-min on large windows: a price (dual) search, the compact LP restricted to priced looks, rounding.

For target prices ``lam`` on the simplex, ``g(lam) = lam . prior + sum_s max_j lam_j c_sj`` bounds the
max-min value of every schedule (each slot's look is worth at most its best priced target, and the
minimum over targets is at most any weighted mean), so each evaluation certifies an upper bound in
O(S N) vectorised flops. Three phases (no slew conflicts):

1. Prices by tatonnement: each slot splits softly over its targets (softmax of ``lam_j c_sj`` at a
   temperature of a few percent of its best priced value), and each target's log price moves by the
   log ratio of its soft information to the geometric mean, so poor targets get dearer. The soft
   split is a feasible fractional schedule; the best ``g`` seen is the bound.
2. The compact LP ``max t : t <= prior_j + sum_s c_sj x_sj, sum_j x_sj <= 1, counted looks >= n_min``
   over the looks the soft split uses, each slot's ``_START_LOOKS`` best priced targets and each
   target's best slots, by HiGHS interior point; the LP duals are new prices, looks of positive
   reduced cost are added, and ``g`` at the duals is a certified bound at every round (exact once no
   look prices out: the LP bound). With the extra start looks one LP round usually suffices
   (20 x 200 x 1000: the first LP is within 0.05% of the LP optimum).
3. An incumbent from every LP solution: each slot to its largest fraction, then the repair to the
   minimum looks and the local search of :mod:`policies.maxmin`; from the last LP (no look prices
   out, or the rounds are spent), slots whose LP value is integral are fixed and a small MIP
   (:func:`fractional_mip`, a few thousand binaries, seconds) assigns the fractional ones. At 20 x 200 x 1000
   it lands within ~0.5% of the LP bound (largest-fraction rounding: ~1%).
"""

from __future__ import annotations

from collections.abc import Callable

import highspy
import numpy as np
import scipy.sparse as sp

from policies.budget import Clock
from policies.highs_direct import quiet_stdout
from policies.objectives import MAX_MIN
from policies.slots import SlotData

_TEMPERATURE = 0.01
"""Soft split temperature, relative to the mean of the slots' best priced values."""

_PRICE_ITERATIONS_PER_ROUND = 2
"""Tatonnement iterations (phase 1) per round of the budget."""

_ROUNDS_PER_LP = 20
"""Rounds of the budget one restricted-LP round costs (an interior-point solve over up to a few
looks per slot, ~1 s at 20 x 200 x 60 against ~10 ms of a price-search step)."""

_START_LOOKS = 3
"""Looks per slot (its best priced targets) in the first restricted LP, besides the soft split's."""

_INTEGRAL_TOL = 1e-6
"""LP values within this of 0 or 1 count as integral in :func:`fractional_mip`."""



def lagrangian_bound(data: SlotData, lam: np.ndarray) -> float:
    """``g(lam)`` (scaled units): a certified upper bound of the max-min value, ``lam`` on the simplex."""
    v = np.where(data.allowed, data.c * lam[None, :], 0.0)
    return float(lam @ data.prior + v.max(axis=1).sum())


def dual_bound(data: SlotData, lam: np.ndarray, mu: np.ndarray, penalty: float) -> float:
    """The compact LP's dual objective at target prices ``lam`` (simplex) and minimum-look prices ``mu >= 0``.

    ``h = lam . prior + sum_s max(0, max_j lam_j c_sj + mu_j [s counted]) - n_min sum_j mu_j
    + n_min sum_j max(0, mu_j - penalty)`` (scaled units) bounds ``t - penalty * missing`` of every
    schedule by weak duality, for any such prices: a schedule with ``m`` missing looks has a minimum
    of at most ``h + penalty * m``. With ``mu = 0`` it is :func:`lagrangian_bound`; at the LP duals,
    the LP optimum.
    """
    v = np.where(data.allowed, data.c * lam[None, :] + mu[None, :] * data.counted[:, None], 0.0)
    top = np.maximum(v.max(axis=1), 0.0)
    n_min = float(data.n_min)
    return float(lam @ data.prior + top.sum() - n_min * mu.sum() + n_min * np.maximum(mu - penalty, 0.0).sum())


def _soft_split(data: SlotData, masked: np.ndarray, c32: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Soft fractional schedule ``(S, N)`` float32 for prices ``lam`` > 0, the bound ``g(lam)`` and the
    targets' information under it ``(N,)``. ``masked``: ``c`` with -inf where not allowed ``(S, N)``;
    ``c32``: ``c`` as float32. The bound is computed in float64; the split in float32."""
    v = masked * lam[None, :]
    top = v.max(axis=1)
    busy = np.isfinite(top)
    top_b = np.where(busy, top, 0.0)
    g = float(lam @ data.prior + top_b.sum())
    tau = _TEMPERATURE * max(float(top_b[busy].mean()) if busy.any() else 0.0, 1e-300)
    v -= top_b[:, None]
    v *= 1.0 / tau
    x = v.astype(np.float32)
    np.exp(x, out=x)
    x *= (1.0 / np.maximum(x.sum(axis=1, dtype=np.float64), 1e-300)).astype(np.float32)[:, None]
    info = data.prior + (x * c32).sum(axis=0, dtype=np.float64)
    return x, g, info


def price_search(
    data: SlotData, iterations: int, clock: Clock, start: np.ndarray | None = None
) -> tuple[np.ndarray, float, np.ndarray]:
    """Phase 1, ``iterations`` steps from prices ``start`` ``(N,)`` (None: the inverse of each target's
    share of good looks): (best prices ``(N,)``, their bound, the last soft split ``(S, N)``)."""
    s_count, n = data.c.shape
    if start is None:
        per_target = max(s_count // max(n, 1), 1)
        kth = np.sort(np.where(data.allowed, data.c, 0.0), axis=0)[-per_target]
        theta = -np.log(np.maximum(kth, 1e-300))
    else:
        theta = np.log(np.maximum(start, 1e-300))
    masked = np.where(data.allowed, data.c, -np.inf)
    c32 = data.c.astype(np.float32)
    best, best_lam, x = np.inf, np.full(n, 1.0 / n), None
    for k in range(max(int(iterations), 1)):
        lam = np.exp(theta - theta.max())
        lam = np.maximum(lam / lam.sum(), 1e-300)  # > 0: -inf * 0 would be nan
        x, g, info = _soft_split(data, masked, c32, lam)
        if g < best:
            best, best_lam = g, lam
        if clock.expired():
            break
        log_info = np.log(np.maximum(info, 1e-300))
        theta -= (log_info - log_info.mean()) / np.sqrt(k + 1.0)
    return best_lam, best, x


def _compact_program(
    data: SlotData, ss: np.ndarray, jj: np.ndarray, rows_of: np.ndarray, n_slot_rows: int, base: np.ndarray,
    need: np.ndarray, penalty: float, integer: bool = False,
) -> highspy.HighsLp:
    """``max t - penalty * sum_j m_j : t <= base_j + sum c_sj x_sj, sum_j x_sj <= 1 per slot row,
    counted looks + m_j >= need_j, 0 <= m_j <= need_j`` over the looks ``(ss, jj)`` (slot ``ss`` in row
    ``rows_of``), as a HiGHS model (minimise). Columns: looks, missing-look slacks, ``t``; rows: the
    ``n_slot_rows`` slot rows, the N minimum-look rows, the N information rows."""
    n = data.c.shape[1]
    nu = ss.size
    cnt = data.counted[ss]
    inf = highspy.kHighsInf
    rows = np.concatenate([rows_of, n_slot_rows + jj[cnt], n_slot_rows + np.arange(n), n_slot_rows + n + jj, n_slot_rows + n + np.arange(n)])
    cols = np.concatenate([np.arange(nu), np.nonzero(cnt)[0], nu + np.arange(n), np.arange(nu), np.full(n, nu + n)])
    vals = np.concatenate([np.ones(nu), np.ones(int(cnt.sum())), np.ones(n), -data.c[ss, jj], np.ones(n)])
    n_col, n_row = nu + n + 1, n_slot_rows + 2 * n
    a = sp.csc_matrix((vals, (rows, cols)), shape=(n_row, n_col))
    need = need.astype(np.float64)
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n_col, n_row
    lp.col_cost_ = np.concatenate([np.zeros(nu), np.full(n, penalty), [-1.0]])
    lp.col_lower_ = np.append(np.zeros(nu + n), -inf)
    lp.col_upper_ = np.concatenate([np.ones(nu), need, [inf]])
    lp.row_lower_ = np.concatenate([np.full(n_slot_rows, -inf), need, np.full(n, -inf)])
    lp.row_upper_ = np.concatenate([np.ones(n_slot_rows), np.full(n, inf), base])
    if integer:
        lp.integrality_ = [highspy.HighsVarType.kInteger] * (nu + n) + [highspy.HighsVarType.kContinuous]
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr.astype(np.int32)
    lp.a_matrix_.index_ = a.indices.astype(np.int32)
    lp.a_matrix_.value_ = a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n_col, n_row
    return lp


class RestrictedLP:
    """The compact max-min LP over a set of looks ``cols`` ``(S, N)`` bool, re-solved as looks are added.

    ``solver``: "ipm" (interior point without crossover, for large windows) or "simplex" (dual
    simplex without presolve, a vertex: few fractional slots; fastest on small windows).
    """

    def __init__(self, data: SlotData, solver: str = "ipm") -> None:
        self.data = data
        s_count, n = data.c.shape
        self.cols = np.zeros((s_count, n), bool)
        self.penalty = MAX_MIN.linear_form(data).penalty(data.shape)
        self.solver = solver

    def solve(self, clock: Clock) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """(x over the looks ``(S, N)``, prices ``(N,)`` >= 0, slot duals ``(S,)``, n_min duals ``(N,)``)."""
        d = self.data
        s_count, n = d.c.shape
        ss, jj = np.nonzero(self.cols)
        lp = _compact_program(d, ss, jj, ss, s_count, d.prior, np.full(n, d.n_min), self.penalty)
        with quiet_stdout():
            h = highspy.Highs()
            h.setOptionValue("output_flag", False)
            h.setOptionValue("log_to_console", False)
            h.setOptionValue("solver", self.solver)
            if self.solver == "ipm":
                h.setOptionValue("run_crossover", "off")
            else:
                h.setOptionValue("presolve", "off")
            h.setOptionValue("threads", 1)
            h.setOptionValue("time_limit", clock.left())
            h.passModel(lp)
            h.resetGlobalScheduler(True)
            h.run()
        clock.note(h.getModelStatus() == highspy.HighsModelStatus.kTimeLimit)
        if h.getInfo().primal_solution_status != 2 or h.getInfo().dual_solution_status != 2:
            return None
        sol = h.getSolution()
        rd = np.array(sol.row_dual)
        x = np.zeros((s_count, n))
        x[ss, jj] = np.clip(np.array(sol.col_value)[: ss.size], 0.0, 1.0)
        return x, np.maximum(-rd[s_count + n :], 0.0), np.maximum(-rd[:s_count], 0.0), np.maximum(rd[s_count : s_count + n], 0.0)

    def price_out(self, lam: np.ndarray, sigma: np.ndarray, mu: np.ndarray, per_slot: int = 2) -> int:
        """Add up to ``per_slot`` looks of positive reduced cost per slot; returns how many were added."""
        d = self.data
        r = lam[None, :] * d.c + mu[None, :] * d.counted[:, None] - sigma[:, None]
        tol = 1e-9 * max(float(lam.max(initial=0.0)), 1e-300)
        viol = (r > tol) & d.allowed & ~self.cols
        if not viol.any():
            return 0
        score = np.where(viol, r, -np.inf)
        k = min(per_slot, score.shape[1])
        pick = np.argpartition(-score, k - 1, axis=1)[:, :k]
        add = np.zeros_like(viol)
        add[np.arange(viol.shape[0])[:, None], pick] = True
        add &= viol
        self.cols |= add
        return int(add.sum())


def _top_priced(data: SlotData, lam: np.ndarray, k: int) -> np.ndarray:
    """Each slot's ``k`` best targets by ``lam_j c_sj`` (allowed looks only), ``(S, N)`` bool."""
    s_count, n = data.c.shape
    k = min(k, n)
    pick = np.argpartition(-np.where(data.allowed, data.c * lam[None, :], -1.0), k - 1, axis=1)[:, :k]
    out = np.zeros((s_count, n), bool)
    out[np.arange(s_count)[:, None], pick] = True
    return out & data.allowed


def round_fractions(data: SlotData, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Each slot to its largest fraction (ties and empty slots: its best priced target), ``(S,)``."""
    score = np.where(data.allowed, x + 1e-9 * data.c * lam[None, :] / max(float(lam.max()), 1e-300), -np.inf)
    out = score.argmax(axis=1)
    return np.where(data.allowed.any(axis=1), out, -1)


def fractional_mip(data: SlotData, x: np.ndarray, lam: np.ndarray, node_limit: int, clock: Clock, rel_gap: float) -> np.ndarray:
    """Round an LP solution ``x`` ``(S, N)`` by a small MIP: slots whose LP value is (nearly) integral keep
    :func:`round_fractions`' target, the others choose among the targets of their LP support, maximising
    the minimum information (the fixed part's information and counted looks as constants) with the
    missing looks penalised as in the LP, within ``node_limit`` branch-and-bound nodes. Returns the
    assignment ``(S,)``; :func:`round_fractions` when the MIP finds no solution."""
    s_count, n = data.c.shape
    rounded = round_fractions(data, x, lam)
    free = (x.max(axis=1) < 1.0 - _INTEGRAL_TOL) & (x.sum(axis=1) > _INTEGRAL_TOL)
    cand = free[:, None] & (x > _INTEGRAL_TOL) & data.allowed
    if not cand.any() or node_limit == 0 or clock.expired():
        return rounded
    fixed = np.where(free, -1, rounded)
    busy = fixed >= 0
    base = data.prior + np.bincount(fixed[busy], weights=data.c[np.nonzero(busy)[0], fixed[busy]], minlength=n)
    need = np.maximum(data.n_min - np.bincount(fixed[busy & data.counted], minlength=n), 0)
    ss, jj = np.nonzero(cand)
    row_of = np.cumsum(free) - 1
    lp = _compact_program(data, ss, jj, row_of[ss], int(free.sum()), base, need, MAX_MIN.linear_form(data).penalty(data.shape), integer=True)
    with quiet_stdout():
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("log_to_console", False)
        h.setOptionValue("threads", 1)
        h.setOptionValue("mip_rel_gap", float(rel_gap))
        h.setOptionValue("mip_max_nodes", int(node_limit))
        h.setOptionValue("time_limit", clock.left())
        h.passModel(lp)
        h.resetGlobalScheduler(True)
        h.run()
    clock.note(h.getModelStatus() == highspy.HighsModelStatus.kTimeLimit)
    if h.getInfo().primal_solution_status != 2:
        return rounded
    on = np.array(h.getSolution().col_value)[: ss.size] > 0.5
    out = fixed.copy()
    out[ss[on]] = jj[on]
    return out


def lp_duals_bound(data: SlotData, lam: np.ndarray, mu: np.ndarray, penalty: float, missing: int) -> tuple[float, np.ndarray]:
    """(certified bound (scaled) on the minimum of the schedules with ``missing`` missing looks, target
    prices on the simplex) from LP duals ``lam``, ``mu`` ``(N,)`` >= 0: the smaller of
    :func:`lagrangian_bound` and :func:`dual_bound` + ``penalty * missing``; inf when ``lam`` vanishes."""
    total = float(lam.sum())
    if not total > 0:
        return np.inf, np.full(lam.size, 1.0 / lam.size)
    lam_n = lam / total
    h = dual_bound(data, lam_n, mu / total, penalty) + penalty * missing
    return min(lagrangian_bound(data, lam_n), h), lam_n


def lp_solve(
    data: SlotData,
    rounds: int,
    node_limit: int,
    clock: Clock,
    target_gap: float,
    offer: Callable[[np.ndarray, np.ndarray, float, bool], tuple[float, int]],
    start: np.ndarray | None = None,
) -> tuple[float, np.ndarray]:
    """Phases 1-3 until the certified gap is within ``target_gap``, ``rounds`` (phase 1:
    ``_PRICE_ITERATIONS_PER_ROUND * rounds`` steps; phases 2-3: ``rounds`` LP rounds) are spent, or
    the clock's safety net fires. ``node_limit``: nodes of each :func:`fractional_mip`; ``start``:
    the price search's starting prices (:func:`price_search`).

    ``offer(assign, lam, bound, final)`` improves a rounded schedule (repair + local search), keeps the best
    and returns the incumbent's (value (scaled), missing looks), the fewest possible. Returns (best bound, its prices).
    """
    lam, bound, x = price_search(data, _PRICE_ITERATIONS_PER_ROUND * rounds, clock, start)
    value, missing = offer(round_fractions(data, x, lam), lam, bound, False)
    if _gap(bound, value) <= target_gap:
        return bound, lam
    lp = RestrictedLP(data)
    s_count, n = data.c.shape
    lp.cols = ((x > 0.1) | _top_priced(data, lam, _START_LOOKS)) & data.allowed
    per = min(2 * max(data.n_min, 1), s_count)
    best_slots = np.argpartition(-np.where(data.allowed, data.c, -1.0), per - 1, axis=0)[:per]
    lp.cols[best_slots, np.arange(n)[None, :]] |= data.allowed[best_slots, np.arange(n)[None, :]]
    best_lam = lam
    rounds = max(int(rounds) // _ROUNDS_PER_LP, 1)
    for last in range(rounds):
        if clock.expired():
            break
        out = lp.solve(clock)
        if out is None:
            break
        x, lam_lp, sigma, mu = out
        g, lam_n = lp_duals_bound(data, lam_lp, mu, lp.penalty, missing)
        if g < bound:
            bound, best_lam = g, lam_n
        added = 0 if _gap(bound, value) <= target_gap else lp.price_out(lam_lp, sigma, mu)
        final = added == 0 or last == rounds - 1
        # the small MIP over the fractional slots costs seconds on large windows: only on the last LP
        # (no look prices out, or the rounds are spent); the rounds before it round to the largest fraction
        rounded = fractional_mip(data, x, best_lam, node_limit, clock, target_gap / 4) if final else round_fractions(data, x, best_lam)
        value, missing = offer(rounded, best_lam, bound, final)
        if final or _gap(bound, value) <= target_gap:
            break
    return bound, best_lam


def _gap(bound: float, value: float) -> float:
    if not np.isfinite(bound) or not np.isfinite(value):
        return np.inf
    return max(bound - value, 0.0) / max(abs(bound), 1e-300)
