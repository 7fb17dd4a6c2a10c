"""Max-min without slew conflicts: large-neighbourhood search by exact sub-MILPs over a few targets.

Each round frees every look of a few targets J (the ``poorest`` lowest-valued ones and ``donors``
others drawn by a generator seeded per plan, so the rounds are the same on any machine) together with
the idle slots, and HiGHS solves ``max t : t <= prior_j + sum_s c_sj x_sj (j in J), one look per freed
slot, counted looks of j >= n_min`` over those slots and targets within ``nodes`` branch-and-bound
nodes, started from the current schedule. The other targets keep their looks and values, so when the
freed targets' minimum rises the sorted vector of all target values rises lexicographically: a round
is kept only then, and the schedule is polished (the caller's local search) before the next one.

HiGHS's own sub-MIP heuristics (RINS, RENS) inside these small MILPs are what finds the better
schedules, so they stay on. The search stops after ``rounds`` rounds, once the poorest target reaches
``stop_value``, or when the wall-clock safety net fires.
"""

from __future__ import annotations

from collections.abc import Callable

import highspy
import numpy as np
import scipy.sparse as sp

from policies.budget import Clock
from policies.highs_direct import quiet_stdout, run_highs
from policies.slots import SlotData, target_values

POOREST = 8
"""Targets of lowest value freed in each round."""

DONORS = 4
"""Other targets freed in each round, drawn at random (their looks are what the poorest can gain)."""

NODES = 50
"""Branch-and-bound nodes of each round's sub-MILP."""


def subset_mip(data: SlotData, assign: np.ndarray, subset: np.ndarray, nodes: int, clock: Clock, threads: int = 1) -> np.ndarray | None:
    """The best schedule HiGHS finds within ``nodes`` nodes that reassigns the looks of the targets
    ``subset (K,)`` and the idle slots among those targets, maximising their minimum value with their
    counted looks >= n_min; the other slots keep their looks. None when HiGHS returns no schedule."""
    n = data.c.shape[1]
    k = subset.size
    freed = np.zeros(n, bool)
    freed[subset] = True
    free = np.nonzero((assign < 0) | freed[np.maximum(assign, 0)])[0]
    fs, fj = np.nonzero(data.allowed[np.ix_(free, subset)])
    slot, target = free[fs], subset[fj]
    n_x = slot.size
    counted = data.counted[slot]
    # columns: the looks x, then t; rows: one per freed slot, the K minimum-look rows, the K floor rows of t
    rows = np.concatenate([fs, free.size + fj[counted], free.size + k + fj, free.size + k + np.arange(k)])
    cols = np.concatenate([np.arange(n_x), np.nonzero(counted)[0], np.arange(n_x), np.full(k, n_x)])
    vals = np.concatenate([np.ones(n_x), np.ones(int(counted.sum())), -data.c[slot, target], np.ones(k)])
    a = sp.csc_matrix((vals, (rows, cols)), shape=(free.size + 2 * k, n_x + 1))
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = n_x + 1, a.shape[0]
    lp.col_cost_ = np.append(np.zeros(n_x), -1.0)
    lp.col_lower_ = np.zeros(n_x + 1)
    lp.col_upper_ = np.append(np.ones(n_x), np.inf)
    lp.row_lower_ = np.concatenate([np.full(free.size, -np.inf), np.full(k, float(data.n_min)), np.full(k, -np.inf)])
    lp.row_upper_ = np.concatenate([np.ones(free.size), np.full(k, np.inf), data.prior[subset]])
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.integrality_ = [highspy.HighsVarType.kInteger] * n_x + [highspy.HighsVarType.kContinuous]
    with quiet_stdout():
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("log_to_console", False)
    h.setOptionValue("threads", int(threads))
    h.setOptionValue("mip_max_nodes", int(nodes))
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("time_limit", clock.left())
    h.passModel(lp)
    start = highspy.HighsSolution()
    x0 = (assign[slot] == target).astype(np.float64)
    start.col_value = list(np.append(x0, float(target_values(data, assign)[subset].min())))
    start.value_valid = True
    h.setSolution(start)
    run_highs(h)
    clock.note(h.getModelStatus() == highspy.HighsModelStatus.kTimeLimit)
    x = np.asarray(h.getSolution().col_value)
    if x.size != n_x + 1 or not h.getInfo().primal_solution_status:
        return None
    out = assign.copy()
    out[free] = -1
    on = x[:n_x] > 0.5
    out[slot[on]] = target[on]
    return out


def neighbourhood_search(
    data: SlotData, assign: np.ndarray, rounds: int, clock: Clock, stop_value: float,
    polish: Callable[[np.ndarray], np.ndarray], nodes: int = NODES, poorest: int = POOREST, donors: int = DONORS,
    threads: int = 1, seed: int = 0,
) -> tuple[np.ndarray, int]:
    """(improved slot assignment ``(S,)``, rounds kept) after at most ``rounds`` rounds from ``assign``
    (which has its minimum looks); see the module docstring. ``polish`` improves a kept schedule."""
    rng = np.random.default_rng(seed)
    kept = 0
    for _ in range(rounds):
        v = target_values(data, assign)
        if v.min() >= stop_value or clock.expired():
            break
        order = np.argsort(v, kind="stable")
        rest = order[poorest:]
        subset = np.concatenate([order[:poorest], rng.choice(rest, min(donors, rest.size), replace=False)])
        found = subset_mip(data, assign, subset, nodes, clock, threads)
        if found is not None and target_values(data, found)[subset].min() > v[subset].min() * (1 + 1e-12):
            assign, kept = polish(found), kept + 1
        elif rest.size <= donors:  # every target was freed: the next rounds would solve the same MILP
            break
    return assign, kept
