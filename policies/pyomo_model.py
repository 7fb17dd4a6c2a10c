"""The predictive programs as Pyomo models: readable, and the place where a user adds constraints.

``build_model(ctx, form)`` builds a ConcreteModel in ordered steps (sets, parameters,
variables, one function per constraint family, objective); ``solve(model, ...)`` runs HiGHS through
Pyomo's ``highs`` interface (highspy, no external binary) and returns a :class:`PyomoResult`. Users
may add their own constraints on ``model.u[i, j, k]`` between the two calls.

Model of an objective's :class:`~policies.objectives.LinearForm` (scaled units, see
:mod:`policies.slots`; max-trace: ``w = c``; max-min: ``f = c``, ``b = prior``):
    sets      I observers, J targets, K steps, A allowed (i, j, k), S_cnt counted steps
    vars      u[i, j, k] in {0, 1} over A (or [0, 1] for the LP relaxation), s[j] in [0, n_min]
              (missing looks), t free (epigraph forms only)
    rows      one_look[i, k]: sum_j u[i, j, k] <= 1
              min_looks[j]:   sum_{i, k in S_cnt} u[i, j, k] + s[j] >= n_min
              slew[i, k, j]:  u[i, j, k] + sum_{j2 in conflict(i, k, j)} u[i, j2, k+1] <= 1
              epigraph[j]:    t <= b[j] + sum_{i, k} f[i, j, k] u[i, j, k]      (epigraph forms)
    objective max  sum w u + t - penalty * sum s   (each term only when the form has it)
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pyomo.environ as pyo
from pyomo.contrib.solver.common.factory import SolverFactory

from policies.base import PlanningContext
from policies.objectives import LinearForm
from policies.slots import SlotData


def add_sets(model: pyo.ConcreteModel, ctx: PlanningContext) -> None:
    """Index sets: observers I, targets J, steps K, allowed looks A."""
    m, n, l_steps = ctx.shape
    model.I = pyo.RangeSet(0, m - 1)
    model.J = pyo.RangeSet(0, n - 1)
    model.K = pyo.RangeSet(0, l_steps - 1)
    model.A = pyo.Set(dimen=3, initialize=list(zip(*(idx.tolist() for idx in np.nonzero(ctx.allowed)))), ordered=True)


def add_parameters(model: pyo.ConcreteModel, ctx: PlanningContext, data: SlotData, form: LinearForm) -> None:
    """The form's weights w[i, j, k], floors f[i, j, k] and offsets b[j]; n_min, counted steps,
    slack penalty, scale."""
    m, n, l_steps = ctx.shape

    def per_look(values: np.ndarray) -> pyo.Param:
        c = values.reshape(m, l_steps, n).transpose(0, 2, 1)
        return pyo.Param(model.A, initialize={a: float(c[a]) for a in model.A})

    if form.weights is not None:
        model.w = per_look(form.weights)
    if form.epigraph:
        model.f = per_look(form.floor)
        model.b = pyo.Param(model.J, initialize={j: float(form.floor_offset[j]) for j in range(n)})
    model.n_min = pyo.Param(initialize=ctx.n_min)
    model.counted_steps = pyo.Param(initialize=ctx.counted_steps())
    model.penalty = pyo.Param(initialize=form.penalty(ctx.shape))
    model.scale = pyo.Param(initialize=data.scale)


def add_variables(model: pyo.ConcreteModel, ctx: PlanningContext, form: LinearForm, relax: bool) -> None:
    """Looks u, slacks s and (epigraph forms) the variable t."""
    model.u = pyo.Var(model.A, domain=pyo.UnitInterval if relax else pyo.Binary)
    model.s = pyo.Var(model.J, domain=pyo.NonNegativeReals if relax else pyo.NonNegativeIntegers, bounds=(0, ctx.n_min))
    if form.epigraph:
        model.t = pyo.Var(domain=pyo.Reals)


def _looks_by(model: pyo.ConcreteModel, key) -> dict:
    groups: dict = {}
    for a in model.A:
        groups.setdefault(key(a), []).append(a)
    return groups


def add_one_look_per_slot(model: pyo.ConcreteModel) -> None:
    """Each observer looks at most at one target per step."""
    groups = _looks_by(model, lambda a: (a[0], a[2]))
    model.one_look = pyo.Constraint(
        list(groups), rule=lambda mdl, i, k: sum(mdl.u[a] for a in groups[i, k]) <= 1
    )


def add_min_looks(model: pyo.ConcreteModel) -> None:
    """Each target gets at least n_min looks within the counted steps, or pays for the missing ones."""
    limit = pyo.value(model.counted_steps)
    groups = _looks_by(model, lambda a: a[1])

    def rule(mdl, j):
        return sum(mdl.u[a] for a in groups.get(j, []) if a[2] < limit) + mdl.s[j] >= mdl.n_min

    model.min_looks = pyo.Constraint(model.J, rule=rule)


def add_slew(model: pyo.ConcreteModel, ctx: PlanningContext) -> None:
    """Aggregated slew rows: a look and every conflicting look of the next step exclude each other."""
    conf = ctx.conflicts()
    model.slew = pyo.ConstraintList()
    if conf is None:
        return
    allowed = ctx.allowed
    for i, k, j in zip(*np.nonzero(conf.any(axis=3))):
        if not allowed[i, j, k]:
            continue
        nxt = [(int(i), int(j2), int(k) + 1) for j2 in np.nonzero(conf[i, k, j] & allowed[i, :, k + 1])[0]]
        if nxt:
            model.slew.add(model.u[int(i), int(j), int(k)] + sum(model.u[a] for a in nxt) <= 1)


def add_epigraph(model: pyo.ConcreteModel) -> None:
    """Epigraph forms: t is below every target's floor."""
    groups = _looks_by(model, lambda a: a[1])
    model.epigraph = pyo.Constraint(
        model.J, rule=lambda mdl, j: mdl.t <= mdl.b[j] + sum(mdl.f[a] * mdl.u[a] for a in groups.get(j, []))
    )


def add_objective(model: pyo.ConcreteModel) -> None:
    """Maximise the (scaled) objective minus the penalty of the missing looks."""
    missing = model.penalty * sum(model.s[j] for j in model.J)
    terms = []
    if hasattr(model, "w"):
        terms.append(sum(model.w[a] * model.u[a] for a in model.A))
    if hasattr(model, "t"):
        terms.append(model.t)
    expr = sum(terms[1:], terms[0]) - missing
    model.objective = pyo.Objective(expr=expr, sense=pyo.maximize)


def build_model(ctx: PlanningContext, data: SlotData, form: LinearForm, relax: bool = False, name: str = "predictive") -> pyo.ConcreteModel:
    """The ConcreteModel of ``ctx`` maximising ``form`` (scaled as ``data``)."""
    model = pyo.ConcreteModel(name=name)
    add_sets(model, ctx)
    add_parameters(model, ctx, data, form)
    add_variables(model, ctx, form, relax)
    add_one_look_per_slot(model)
    add_min_looks(model)
    add_slew(model, ctx)
    if form.epigraph:
        add_epigraph(model)
    add_objective(model)
    return model


_READ_BACK_SHARE = 0.2
"""Time reserved after HiGHS for Pyomo's model check and reading the values, relative to the hand-over."""


@dataclass(frozen=True)
class PyomoResult:
    """Outcome of :func:`solve` in the model's (maximise, scaled) units.

    Attributes:
        allocation: ``(M, N, L)`` bool or None when there is no incumbent.
        objective: incumbent objective (scaled, penalty included) or None.
        bound: certified upper bound (scaled, penalty included), inf when none.
        termination: Pyomo's termination condition name.
        fractional: max distance of a u value from {0, 1} (0 for a MIP).
        solve_s: wall time, s.
    """

    allocation: np.ndarray | None
    objective: float | None
    bound: float
    termination: str
    fractional: float
    solve_s: float


def solve(
    model: pyo.ConcreteModel,
    shape: tuple[int, int, int],
    *,
    time_limit_s: float,
    mip_rel_gap: float,
    threads: int,
    start: np.ndarray | None = None,
    node_limit: int | None = None,
) -> PyomoResult:
    """Solve ``model`` with HiGHS through Pyomo (solver output captured, never printed).

    ``time_limit_s`` covers the whole call: the translation to highspy, the hand-over of ``start``
    and a reserve for reading the solution back are subtracted from HiGHS's own limit (HiGHS may
    still overrun its limit a little inside a long root LP). ``start`` ``(M, N, L)`` bool is loaded as initial values of ``u`` and handed to HiGHS as the
    MIP's first incumbent (HiGHS checks its feasibility against the model, user rows included).
    ``node_limit`` caps the branch-and-bound nodes (the deterministic budget).
    """
    t0 = time.perf_counter()
    opt = SolverFactory("highs")
    opt.config.rel_gap = float(mip_rel_gap)
    opt.config.abs_gap = 0.0  # HiGHS's default 1e-6 is loose next to the scaled objective
    opt.config.threads = int(threads)
    opt.config.load_solutions = False
    opt.config.raise_exception_on_nonoptimal_result = False
    if node_limit is not None:
        opt.config.solver_options = {"mip_max_nodes": int(node_limit)}
    opt.set_instance(model)
    if start is not None:
        _hand_over_start(opt, model, start)
    hand_over_s = time.perf_counter() - t0
    # after HiGHS, Pyomo re-checks the model and the values are read back: ~1/8 of the hand-over (measured)
    opt.config.time_limit = max(float(time_limit_s) - hand_over_s * (1.0 + _READ_BACK_SHARE), 1e-3)
    highs = getattr(opt, "_solver_model", None)
    if highs is not None:
        highs.resetGlobalScheduler(True)
    res = _interruptible(opt.solve, model)
    termination = res.termination_condition.name
    objective = res.incumbent_objective
    bound = res.objective_bound
    bound = float(bound) if bound is not None and np.isfinite(bound) else np.inf
    alloc, frac = None, 0.0
    if objective is not None:
        res.solution_loader.load_vars()
        vals = np.array([pyo.value(model.u[a]) for a in model.A], dtype=np.float64)
        frac = float(np.max(np.minimum(vals, 1.0 - vals), initial=0.0))
        alloc = np.zeros(shape, bool)
        on = [a for a, v in zip(model.A, vals) if v > 0.5]
        if on:
            alloc[tuple(np.array(on).T)] = True
        objective = float(objective)
    return PyomoResult(alloc, objective, bound, termination, frac, time.perf_counter() - t0)


def _hand_over_start(opt, model: pyo.ConcreteModel, start: np.ndarray) -> None:
    """Give HiGHS a starting incumbent through the persistent interface's highspy handle."""
    import highspy

    highs = getattr(opt, "_solver_model", None)
    var_map = getattr(opt, "_pyomo_var_to_solver_var_map", None)
    if highs is None or var_map is None:
        return
    values = np.zeros(highs.getNumCol())
    for a in model.A:
        values[var_map[id(model.u[a])]] = float(start[a])
    looks = {j: 0 for j in model.J}
    limit = pyo.value(model.counted_steps)
    for a in model.A:
        if start[a] and a[2] < limit:
            looks[a[1]] += 1
    for j in model.J:
        values[var_map[id(model.s[j])]] = max(pyo.value(model.n_min) - looks[j], 0)
    if hasattr(model, "t"):
        info = {j: pyo.value(model.b[j]) for j in model.J}
        for a in model.A:
            if start[a]:
                info[a[1]] += pyo.value(model.f[a])
        values[var_map[id(model.t)]] = min(info.values())
    sol = highspy.HighsSolution()
    sol.col_value = list(values)
    sol.value_valid = True
    highs.setSolution(sol)


def _interruptible(solve, model):
    """``solve(model)``, with an interrupt (Ctrl-C, SIGTERM) during it raised as the KeyboardInterrupt it is:
    Pyomo's output capture reports one arriving inside the solve as a RuntimeError naming it."""
    try:
        return solve(model)
    except RuntimeError as exc:
        if str(exc).startswith("KeyboardInterrupt"):
            raise KeyboardInterrupt(str(exc)) from exc
        raise
