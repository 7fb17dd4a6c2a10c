"""Max-min without slew conflicts: the compact LP, its certified dual bounds, and its rounding.

For target prices ``lam`` on the simplex, ``g(lam) = lam . prior + sum_s max_j lam_j c_sj`` bounds the
max-min value of every schedule (each slot's look is worth at most its best priced target, and the
minimum over targets is at most any weighted mean), so any prices certify an upper bound in O(S N)
vectorised flops; with prices ``mu`` on the minimum looks too, :func:`dual_bound` is the compact LP's
dual objective, equal to the LP optimum at the LP duals.

The compact LP ``max t : t <= prior_j + sum_s c_sj x_sj, sum_j x_sj <= 1, counted looks >= n_min``
(:class:`RestrictedLP`) is solved over every allowed look: by dual simplex on small windows (a vertex,
few fractional slots), by interior point without crossover on large ones (20 x 200 x 60: ~25 s against
~65 s by simplex; a restricted LP grown by pricing needs ~40% of the 240,000 looks before its duals
certify anything near the LP bound). Its solution is rounded slot by slot to the largest fraction
(:func:`round_fractions`), then repaired and improved by :mod:`policies.maxmin`.
"""

from __future__ import annotations

import highspy
import numpy as np
import scipy.sparse as sp

from policies.budget import Clock
from policies.highs_direct import quiet_stdout, run_highs
from policies.objectives import MAX_MIN
from policies.slots import SlotData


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


def _compact_program(
    data: SlotData, ss: np.ndarray, jj: np.ndarray, rows_of: np.ndarray, n_slot_rows: int, base: np.ndarray,
    need: np.ndarray, penalty: float,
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
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = a.indptr.astype(np.int32)
    lp.a_matrix_.index_ = a.indices.astype(np.int32)
    lp.a_matrix_.value_ = a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = n_col, n_row
    return lp


class RestrictedLP:
    """The compact max-min LP over a set of looks ``cols`` ``(S, N)`` bool.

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
        run_highs(h)
        clock.note(h.getModelStatus() == highspy.HighsModelStatus.kTimeLimit)
        if h.getInfo().primal_solution_status != 2 or h.getInfo().dual_solution_status != 2:
            return None
        sol = h.getSolution()
        rd = np.array(sol.row_dual)
        x = np.zeros((s_count, n))
        x[ss, jj] = np.clip(np.array(sol.col_value)[: ss.size], 0.0, 1.0)
        return x, np.maximum(-rd[s_count + n :], 0.0), np.maximum(-rd[:s_count], 0.0), np.maximum(rd[s_count : s_count + n], 0.0)

def round_fractions(data: SlotData, x: np.ndarray, lam: np.ndarray) -> np.ndarray:
    """Each slot to its largest fraction (ties and empty slots: its best priced target), ``(S,)``."""
    score = np.where(data.allowed, x + 1e-9 * data.c * lam[None, :] / max(float(lam.max()), 1e-300), -np.inf)
    out = score.argmax(axis=1)
    return np.where(data.allowed.any(axis=1), out, -1)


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


def _part_costs(c: np.ndarray, sigma: np.ndarray, n_min: int, delta: float, levels: int) -> np.ndarray:
    """``F (levels + 1,)``: ``F[q]`` <= the least ``sum sigma_s`` over sets of looks (values ``c (K,)`` >= 0,
    prices ``sigma (K,)`` >= 0) with at least ``n_min`` looks and a value of at least ``q * delta``; exact
    for the values rounded up to multiples of ``delta`` (so a lower bound for the true values), by a 0/1
    knapsack over the ``levels`` value levels (a value beyond the last level counts as the last)."""
    q = np.minimum(np.ceil(c / delta * (1 + 1e-12)), levels).astype(np.int64)
    # f[k, l]: least price reaching level >= l with k looks (k = n_min: at least; a set with more takes
    # its first looks at k = 0). Each look updates f from a copy of the old rows (0/1 knapsack)
    f = np.full((n_min + 1, levels + 1), np.inf)
    f[0, 0] = 0.0
    for qs, cost in zip(q, sigma):
        moved = f[:, : levels + 1 - qs] + cost
        below = f[:, :1] + cost  # reaching any level under qs: the old level-0 prices plus this look
        if n_min > 0:
            np.minimum(f[1:, qs:], moved[:-1], out=f[1:, qs:])
            np.minimum(f[1:, :qs], below[:-1], out=f[1:, :qs])
        np.minimum(f[0, qs:], moved[0], out=f[0, qs:])
        np.minimum(f[0, :qs], below[0], out=f[0, :qs])
    return f[n_min]


def _cover_tables(
    c: np.ndarray, counted: np.ndarray, sigma: np.ndarray, n_min: int, delta: float, levels: int
) -> tuple[np.ndarray, np.ndarray]:
    """The least prices of one target's covers (values ``c (K,)``, ``counted (K,)`` bool, prices
    ``sigma (K,)``), split into its counted and its other looks, each ``(levels + 1,)`` by
    :func:`_part_costs`: the counted part with at least ``n_min`` looks, the other part with any.

    A cover of level ``q`` is a counted part of some level ``l`` and another part of level ``q - l``, so
    its least price is ``min_l counted[l] + other[max(q - l, 0)]`` (:func:`_combined_costs`). The split
    keeps the look-count dimension off the other looks, most of a window's."""
    return (_part_costs(c[counted], sigma[counted], n_min, delta, levels),
            _part_costs(c[~counted], sigma[~counted], 0, delta, levels))


def _combined_costs(counted: np.ndarray, other: np.ndarray, need: np.ndarray) -> np.ndarray:
    """``(N,)`` least prices of covers of level ``need (N,)`` from the tables ``counted``, ``other``
    ``(N, levels + 1)`` of :func:`_cover_tables` (both nondecreasing in the level)."""
    l_idx = np.arange(counted.shape[1])
    rest = np.maximum(need[:, None] - l_idx[None, :], 0)
    return (counted + np.take_along_axis(other, rest, axis=1)).min(axis=1)


def knapsack_bound(data: SlotData, sigma: np.ndarray, lower: float, upper: float, levels: int) -> float:
    """An upper bound (scaled) of the minimum of every schedule with n_min counted looks per target,
    from slot prices ``sigma (S,)`` >= 0, given that it is at most ``upper`` and an incumbent reaches ``lower``.

    A schedule whose targets all reach ``v`` gives each target n a set of looks reaching ``v - prior_n``
    with n_min counted looks, and uses each slot at most once: so ``sum_n K_n(v) <= sum_s sigma_s``,
    where ``K_n(v)`` is the least price of such a set (a covering knapsack, solved exactly here, on
    ``levels`` value levels per target with the looks' values rounded up: a lower bound of ``K_n``).
    The bound is the least ``v`` in ``[lower, upper]`` where the inequality fails (bisection; ``K_n`` is
    nondecreasing in ``v``), ``upper`` where it holds throughout. With the compact LP's slot duals and
    fractional sets in place of whole looks it is the LP bound; whole looks make it tighter.
    """
    n = data.c.shape[1]
    span = np.maximum(upper - data.prior, 0.0)
    delta = np.where(span > 0, span / levels, 1.0)
    counted_costs, other_costs = np.empty((n, levels + 1)), np.empty((n, levels + 1))
    for j in range(n):
        on = np.nonzero(data.allowed[:, j])[0]
        counted_costs[j], other_costs[j] = _cover_tables(data.c[on, j], data.counted[on], sigma[on], data.n_min, float(delta[j]), levels)
    budget = float(sigma.sum()) * (1 + 1e-12)

    def holds(v: float) -> bool:
        need = np.ceil(np.maximum(v - data.prior, 0.0) / delta * (1 - 1e-12))
        return float(_combined_costs(counted_costs, other_costs, np.minimum(need, levels).astype(np.int64)).sum()) <= budget

    if holds(upper) or not holds(lower):
        return upper
    lo, hi = lower, upper
    for _ in range(40):  # (upper - lower) / 2^40: far below any gap asked for
        mid = 0.5 * (lo + hi)
        if holds(mid):
            lo = mid
        else:
            hi = mid
    return hi
