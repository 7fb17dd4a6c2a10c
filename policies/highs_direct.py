"""The predictive programs as sparse matrices handed to HiGHS (highspy) directly, without Pyomo.

The objective comes as a :class:`~policies.objectives.LinearForm` (weights ``w``, and for an
epigraph form the floor coefficients ``f`` and offsets ``b``). Columns: ``u`` for every allowed
(i, j, k) (binary), then the slacks ``s_j`` of the minimum-look rows (integer, ``0 <= s_j <= n_min``),
then, for an epigraph form, the variable ``t``. Rows, in order: one look per slot
(``sum_j u_ijk <= 1``), minimum counted looks (``sum u + s_j >= n_min``), aggregated slew rows
(``u_ijk + sum_{j2 in conflict(i,k,j)} u_ij2(k+1) <= 1``), and, for an epigraph form,
``t - sum_{i,k} f_ijk u_ijk <= b_j``. Coefficients are in the scaled units of :mod:`policies.slots`.
HiGHS minimises ``-(w . u + t) + penalty * sum_j s_j``; ``penalty`` exceeds any attainable change of
the objective, so the fewest missing looks come first.
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import highspy
import numpy as np
import scipy.sparse as sp

from policies.base import PlanningContext
from policies.objectives import LinearForm
from policies.slots import SlotData


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send the C-level stdout (fd 1) to /dev/null: HiGHS prints some lines even with output off."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


@dataclass(frozen=True)
class SparseProgram:
    """A program in HiGHS form (minimise ``cost @ x``); see the module docstring for the layout.

    Attributes:
        cost, lower, upper, integrality: per column ``(n_col,)``.
        a: constraint matrix ``(n_row, n_col)`` CSC.
        row_lower, row_upper: ``(n_row,)``.
        u_index: (i, j, k) of each ``u`` column, ``(3, n_u)`` int.
        n_u: number of ``u`` columns; slacks are columns ``n_u .. n_u + N - 1``; ``t`` (epigraph) last.
        penalty: slack cost (scaled units).
        form: the objective's linear form the program states.
    """

    cost: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    integrality: np.ndarray
    a: sp.csc_matrix
    row_lower: np.ndarray
    row_upper: np.ndarray
    u_index: np.ndarray
    n_u: int
    penalty: float
    form: LinearForm


def build_program(ctx: PlanningContext, form: LinearForm) -> SparseProgram:
    """Assemble the sparse program of ``ctx`` maximising ``form`` (scaled as the slot data of ``ctx``)."""
    m, n, l_steps = ctx.shape
    ii, jj, kk = np.nonzero(ctx.allowed)
    n_u = ii.size
    slot = ii * l_steps + kk
    penalty = form.penalty(ctx.shape)
    n_col = n_u + n + (1 if form.epigraph else 0)
    rows, cols, vals, lo, hi = [], [], [], [], []
    r0 = 0
    # one look per slot
    used_slots, slot_row = np.unique(slot, return_inverse=True)
    rows.append(slot_row)
    cols.append(np.arange(n_u))
    vals.append(np.ones(n_u))
    lo.append(np.full(used_slots.size, -np.inf))
    hi.append(np.ones(used_slots.size))
    r0 += used_slots.size
    # minimum counted looks
    if ctx.n_min > 0:
        cnt = kk < ctx.counted_steps()
        rows += [r0 + jj[cnt], r0 + np.arange(n)]
        cols += [np.nonzero(cnt)[0], n_u + np.arange(n)]
        vals += [np.ones(int(cnt.sum())), np.ones(n)]
        lo.append(np.full(n, float(ctx.n_min)))
        hi.append(np.full(n, np.inf))
        r0 += n
    # aggregated slew rows
    conf = ctx.conflicts()
    if conf is not None:
        col_of = -np.ones((m, n, l_steps), np.int64)
        col_of[ii, jj, kk] = np.arange(n_u)
        ci, ck, cj, cj2 = np.nonzero(conf)
        first = col_of[ci, cj, ck]
        second = col_of[ci, cj2, ck + 1]
        ok = (first >= 0) & (second >= 0)
        first, second, ci, ck, cj = first[ok], second[ok], ci[ok], ck[ok], cj[ok]
        heads = np.unique(first)
        head_row = np.searchsorted(heads, first)
        rows += [r0 + np.arange(heads.size), r0 + head_row]
        cols += [heads, second]
        vals += [np.ones(heads.size), np.ones(second.size)]
        lo.append(np.full(heads.size, -np.inf))
        hi.append(np.ones(heads.size))
        r0 += heads.size
    # epigraph: t below every target's floor
    if form.epigraph:
        rows += [r0 + jj, r0 + np.arange(n)]
        cols += [np.arange(n_u), np.full(n, n_col - 1)]
        vals += [-form.floor[slot, jj], np.ones(n)]
        lo.append(np.full(n, -np.inf))
        hi.append(np.array(form.floor_offset, dtype=np.float64))
        r0 += n
    a = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(r0, n_col)
    )
    cost = np.concatenate([np.zeros(n_u) if form.weights is None else -form.weights[slot, jj], np.full(n, penalty)])
    lower = np.zeros(n_col)
    upper = np.concatenate([np.ones(n_u), np.full(n, float(ctx.n_min))])
    integrality = np.ones(n_col, np.int32)
    if form.epigraph:
        cost = np.append(cost, -1.0)
        lower[-1] = -highspy.kHighsInf
        upper = np.append(upper, highspy.kHighsInf)
        integrality[-1] = 0
    return SparseProgram(
        cost, lower, upper, integrality, a, np.concatenate(lo), np.concatenate(hi),
        np.stack([ii, jj, kk]), n_u, penalty, form,
    )


def start_vector(program: SparseProgram, allocation: np.ndarray, data: SlotData) -> np.ndarray:
    """The column values of a schedule ``(M, N, L)`` bool (slacks and ``t`` filled in)."""
    ii, jj, kk = program.u_index
    u = allocation[ii, jj, kk].astype(np.float64)
    m, n, l_steps = data.shape
    counted = kk < l_steps if data.counted.all() else data.counted[ii * l_steps + kk]
    looks = np.bincount(jj[counted], weights=u[counted], minlength=n)
    slack = np.maximum(data.n_min - looks, 0.0)
    x = np.concatenate([u, slack])
    if program.form.epigraph:
        x = np.append(x, program.form.floor_value(u, ii * l_steps + kk, jj))
    return x


@dataclass(frozen=True)
class HighsResult:
    """Outcome of one HiGHS run, in HiGHS's (minimise, scaled) units.

    Attributes:
        x: column values or None when HiGHS has no solution.
        objective: incumbent cost or None.
        bound: certified lower bound of the cost (the MIP dual bound; the optimum for an LP).
        status: HiGHS model status string.
        time_limit_hit: True when HiGHS stopped on its time limit.
        solve_s: wall time of the run, s.
        row_dual: an LP's row duals (HiGHS's sign: <= 0 on an active upper row) or None (MIP, no solution).
    """

    x: np.ndarray | None
    objective: float | None
    bound: float
    status: str
    time_limit_hit: bool
    solve_s: float
    row_dual: np.ndarray | None = None


SUB_MIP_HEURISTICS = ("mip_heuristic_run_rins", "mip_heuristic_run_rens")
"""HiGHS options of the sub-MIP heuristics ``solve_program(sub_mip_heuristics=False)`` turns off."""

DETECT_SYMMETRY = "mip_detect_symmetry"
"""HiGHS option ``solve_program(detect_symmetry=False)`` turns off."""


def solve_program(
    program: SparseProgram,
    *,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    relax: bool = False,
    start: np.ndarray | None = None,
    node_limit: int | None = None,
    mip_abs_gap: float = 0.0,
    objective_target: float | None = None,
    sub_mip_heuristics: bool = True,
    check_limit: int | None = None,
    detect_symmetry: bool = True,
) -> HighsResult:
    """Run HiGHS on ``program`` (as an LP with simplex when ``relax``), quietly.

    ``mip_abs_gap``: stop once the objective is within this of the bound (0: only ``mip_rel_gap``);
    for an objective dominated by the penalty of unavoidable missing looks, the relative gap of the
    penalised objective says little about the gap of the objective itself.

    ``start`` is handed over with ``setSolution`` as the MIP's first incumbent; ``node_limit`` caps
    the branch-and-bound nodes (the deterministic budget; ``time_limit_s`` is the safety net).
    ``objective_target``: stop as soon as an incumbent's cost is at most this (a bound known from
    elsewhere already certifies such a solution).
    ``sub_mip_heuristics``: False turns off RINS and RENS (HiGHS's sub-MIP heuristics), which on a MIP
    already started from a good schedule can take most of the root's work without improving it.
    ``check_limit``: stop (status "Interrupted by user", best schedule kept) once HiGHS has checked its
    limits this many times. HiGHS checks them at fixed points of its work (nodes, rounds of its
    heuristics, inside sub-MIPs too), so this caps the root's work, which ``node_limit`` cannot, and
    decides the same on any machine and under any load.
    ``detect_symmetry``: False skips HiGHS's search for symmetric columns, root work wasted where the
    looks' distinct values leave none (the same search path either way there).
    """
    t0 = time.perf_counter()
    with quiet_stdout():
        h = highspy.Highs()
        h.setOptionValue("output_flag", False)
        h.setOptionValue("log_to_console", False)
    h.setOptionValue("time_limit", max(float(time_limit_s), 1e-3))
    h.setOptionValue("mip_rel_gap", float(mip_rel_gap))
    h.setOptionValue("mip_abs_gap", float(mip_abs_gap))  # the default 1e-6 is loose next to the scaled objective
    h.setOptionValue("threads", int(threads))
    if node_limit is not None:
        h.setOptionValue("mip_max_nodes", int(node_limit))
    if objective_target is not None:
        h.setOptionValue("objective_target", float(objective_target))
    if not detect_symmetry:
        h.setOptionValue(DETECT_SYMMETRY, False)
    if not sub_mip_heuristics:
        for name in SUB_MIP_HEURISTICS:
            h.setOptionValue(name, False)
    if relax:
        h.setOptionValue("solver", "simplex")
    lp = highspy.HighsLp()
    n_row, n_col = program.a.shape
    lp.num_col_ = n_col
    lp.num_row_ = n_row
    lp.col_cost_ = program.cost
    lp.col_lower_ = program.lower
    lp.col_upper_ = program.upper
    lp.row_lower_ = np.where(np.isinf(program.row_lower), -highspy.kHighsInf, program.row_lower)
    lp.row_upper_ = np.where(np.isinf(program.row_upper), highspy.kHighsInf, program.row_upper)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = program.a.indptr.astype(np.int32)
    lp.a_matrix_.index_ = program.a.indices.astype(np.int32)
    lp.a_matrix_.value_ = program.a.data
    lp.a_matrix_.num_col_ = n_col
    lp.a_matrix_.num_row_ = n_row
    if not relax:
        lp.integrality_ = [highspy.HighsVarType(int(v)) for v in program.integrality]
    with quiet_stdout():
        h.passModel(lp)
        if start is not None and not relax:
            sol = highspy.HighsSolution()
            sol.col_value = list(start)
            sol.value_valid = True
            h.setSolution(sol)
        if check_limit is not None:
            h.cbMipInterrupt.subscribe(_interrupt_after(int(check_limit)))
    ran = run_highs(h) != highspy.HighsStatus.kError
    status = h.modelStatusToString(h.getModelStatus())
    info = h.getInfo()
    settled = ran and status in (
        "Optimal", "Time limit reached", "Interrupted by user", "Iteration limit reached", "Solution limit reached",
        "Target for objective reached",
    )
    has_x = settled and info.primal_solution_status == 2
    solution = h.getSolution()
    x = np.array(solution.col_value) if has_x else None
    objective = float(info.objective_function_value) if has_x else None
    row_dual = None
    if relax:
        bound = objective if status == "Optimal" and objective is not None else -np.inf
        if status == "Optimal" and solution.dual_valid:
            row_dual = np.array(solution.row_dual)
    else:
        bound = float(info.mip_dual_bound) if settled else -np.inf
        if not np.isfinite(bound):
            bound = -np.inf
    return HighsResult(x, objective, bound, status, status == "Time limit reached", time.perf_counter() - t0, row_dual)


def run_highs(h: highspy.Highs) -> highspy.HighsStatus:
    """``h.run()``, setting HiGHS's global thread pool up again only when it must: HiGHS refuses to run
    (status kError) when another instance set the pool up with another size. Setting it up before every
    run instead costs more than a small LP under load (threads are started anew)."""
    with quiet_stdout():
        status = h.run()
        if status == highspy.HighsStatus.kError:
            h.resetGlobalScheduler(True)
            status = h.run()
    return status


def _interrupt_after(checks: int) -> Callable[[Any], None]:
    """A MIP-interrupt callback that interrupts from the ``checks + 1``-th limit check on."""
    seen = [0]

    def check(event: Any) -> None:
        seen[0] += 1
        if seen[0] > checks:
            event.interrupt()

    return check


def allocation_from(program: SparseProgram, x: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """Schedule ``(M, N, L)`` bool from column values (``u > 0.5``)."""
    alloc = np.zeros(shape, bool)
    ii, jj, kk = program.u_index
    on = x[: program.n_u] > 0.5
    alloc[ii[on], jj[on], kk[on]] = True
    return alloc
