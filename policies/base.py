"""Tasking-policy protocol: the planning context, the schedule, and the registry of policies.

Every policy sees one planning window through a :class:`PlanningContext` (coefficients the
information kernel already computed; policies never integrate) and returns a :class:`Schedule`.

Notation: ``M`` observers, ``N`` targets, ``L`` decision steps; ``u[i, j, k] = True`` tasks
observer ``i`` to target ``j`` in step ``k``. A *slot* is one (observer, step) pair; each slot
holds at most one look. Two observers may look at the same target in the same step (the paper's
constraints are per observer).

Minimum-look semantics (``n_min``, ``executed_steps``). The looks that count towards "each target
observed at least ``n_min`` times" are those in the first :meth:`PlanningContext.counted_steps`
steps: ``E = executed_steps`` when ``E < L`` and the executed part has enough slots
(``M * E >= n_min * N``), else the whole window ``L``. So in a receding horizon that executes only
the first ``E`` steps of each plan, the required looks land where they are actually taken and a
target cannot be starved by pushing its looks into the never-executed tail. When the executed part
is too short for everybody (``M * E < n_min * N``) the requirement falls back to the whole window
(the paper's constraint). When a target cannot get ``n_min`` counted looks at all (too few slots or
a mask), the programs relax its requirement with a penalised slack: lexicographically, they first
minimise the total number of missing looks and then optimise their objective; the schedule's
``relaxed`` field names the targets and the missing counts.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np

from sim.errors import UserError

STATUSES: tuple[str, ...] = ("optimal", "time_limit", "feasible", "fallback-myopic", "heuristic")
"""Schedule statuses: ``optimal`` = certified within the requested relative gap; ``time_limit`` =
stopped by the time limit with an incumbent (its gap reported); ``feasible`` = an incumbent whose gap
is above the requested one, stopped for another reason (e.g. the exact solver skipped as too large);
``fallback-myopic`` = no incumbent, the myopic schedule returned instead; ``heuristic`` = a policy
that does not optimise (myopic, baselines)."""


def _frozen_array(value: Any, name: str, dtype: Any, shape: tuple[int, ...] | None) -> np.ndarray:
    arr = np.array(value, dtype=dtype, copy=True)
    if shape is not None and arr.shape != shape:
        raise UserError(f"PlanningContext.{name}: expected shape {shape}, got {arr.shape}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise UserError(f"PlanningContext.{name}: must be finite (found NaN or inf)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class LookInformation:
    """Each look's information projected to the evaluation time, in a compact form, and each target's
    current information there (what the covariance-aware objectives need).

    Attributes:
        factors: ``F[i, j, k] (6, r)`` with ``I_ij(t_eval, t_k') = F F^T`` (r = 4 for angles-only
            looks, whose information has rank 4), ``(M, N, L, 6, r)``: r/6 of the memory of the
            matrices themselves.
        prior: each target's current information at the evaluation time ``(N, 6, 6)``, positive
            definite (the filter's covariance propagated there, process noise included, inverted).
        backward_stms: Phi_j(t_k', t_eval) ``(N, L, 6, 6)`` (maps deviations at t_eval to t_k'), for
            covariances at the measurement times; None when not needed.
    """

    factors: np.ndarray
    prior: np.ndarray
    backward_stms: np.ndarray | None = None

    def __post_init__(self) -> None:
        f = _frozen_array(self.factors, "look_information.factors", np.float64, None)
        if f.ndim != 5 or f.shape[3] != 6:
            raise UserError(f"PlanningContext.look_information.factors: expected (M, N, L, 6, r), got shape {f.shape}")
        m, n, l_steps = f.shape[:3]
        object.__setattr__(self, "factors", f)
        object.__setattr__(self, "prior", _frozen_array(self.prior, "look_information.prior", np.float64, (n, 6, 6)))
        if self.backward_stms is not None:
            stms = _frozen_array(self.backward_stms, "look_information.backward_stms", np.float64, (n, l_steps, 6, 6))
            object.__setattr__(self, "backward_stms", stms)


@dataclass(frozen=True)
class PlanningContext:
    """What a policy needs to plan one window (nondimensional units throughout).

    Attributes:
        times: decision-grid times t_k, ``(L,)`` TU.
        c_projected: tr(I_ij(t_eval, t_k')) of a look of observer i at target j in step k, projected
            to the evaluation time, ``(M, N, L)``, >= 0 (the predictive programs' coefficients).
        c_measurement: tr of the information gain at the measurement time t_k' (not projected),
            ``(M, N, L)``, >= 0, used by myopic; None means "same as ``c_projected``".
        prior_trace: each target's current information trace projected to the evaluation time,
            ``(N,)``, >= 0; None means zeros (the open-loop paper setting).
        allowed: feasible looks ``(M, N, L)`` bool; None means all allowed.
        n_min: minimum counted looks per target (paper: 2); see the module docstring.
        slew_conflicts: ``conflict[i, j, j2]`` ``(M, N, N)`` bool (the same for every step) or
            ``conflict[i, k, j, j2]`` ``(M, L-1, N, N)`` bool: observer i looking at target j in step
            k cannot look at target j2 in step k+1. None means no conflicts.
        executed_steps: E, the number of leading steps that will actually be executed
            (1 <= E <= L), or None (all of them); see the module docstring.
        warm_start: a previous window's schedule shifted onto this grid, ``(M, N, L)`` bool, used
            as a starting point by the optimisers; None for a cold start.
        warm_prices: the previous window's target prices ``(N,)`` >= 0 (:attr:`Schedule.prices`), a
            starting point of the optimisers' price searches; None for a cold start. Any values give
            the same certified bounds' validity: prices only steer the search.
        warm_look_prices: the previous window's minimum-look prices ``(N,)`` >= 0 (:attr:`Schedule.look_prices`,
            objective units per look), priced beside ``warm_prices``; None for a cold start. Like those,
            they only steer the search.
        look_information: the looks' projected information and the targets' current information
            at the evaluation time (:class:`LookInformation`), for the covariance-aware policies;
            None when the caller has only the traces.
    """

    times: np.ndarray
    c_projected: np.ndarray
    c_measurement: np.ndarray | None = None
    prior_trace: np.ndarray | None = None
    allowed: np.ndarray | None = None
    n_min: int = 2
    slew_conflicts: np.ndarray | None = None
    executed_steps: int | None = None
    warm_start: np.ndarray | None = None
    look_information: LookInformation | None = None
    warm_prices: np.ndarray | None = None
    warm_look_prices: np.ndarray | None = None

    def __post_init__(self) -> None:
        c = _frozen_array(self.c_projected, "c_projected", np.float64, None)
        if c.ndim != 3 or min(c.shape) < 1:
            raise UserError(f"PlanningContext.c_projected: expected a non-empty (M, N, L) array, got shape {c.shape}")
        m, n, l_steps = c.shape
        set_ = object.__setattr__
        set_(self, "c_projected", c)
        set_(self, "times", _frozen_array(self.times, "times", np.float64, (l_steps,)))
        if self.c_measurement is None:
            set_(self, "c_measurement", c)
        else:
            set_(self, "c_measurement", _frozen_array(self.c_measurement, "c_measurement", np.float64, c.shape))
        for name in ("c_projected", "c_measurement"):
            if np.any(getattr(self, name) < 0):
                raise UserError(f"PlanningContext.{name}: information traces must be >= 0")
        prior = np.zeros(n) if self.prior_trace is None else self.prior_trace
        set_(self, "prior_trace", _frozen_array(prior, "prior_trace", np.float64, (n,)))
        if np.any(self.prior_trace < 0):
            raise UserError("PlanningContext.prior_trace: information traces must be >= 0")
        allowed = np.ones(c.shape, bool) if self.allowed is None else self.allowed
        set_(self, "allowed", _frozen_array(allowed, "allowed", bool, c.shape))
        if isinstance(self.n_min, bool) or not isinstance(self.n_min, (int, np.integer)) or self.n_min < 0:
            raise UserError(f"PlanningContext.n_min: expected an integer >= 0, got {self.n_min!r}")
        set_(self, "n_min", int(self.n_min))
        if self.slew_conflicts is not None:
            conf = np.asarray(self.slew_conflicts)
            if conf.shape not in ((m, n, n), (m, l_steps - 1, n, n)):
                raise UserError(
                    f"PlanningContext.slew_conflicts: expected shape {(m, n, n)} or {(m, l_steps - 1, n, n)}, got {conf.shape}"
                )
            set_(self, "slew_conflicts", _frozen_array(conf, "slew_conflicts", bool, conf.shape))
        if self.executed_steps is not None:
            e = self.executed_steps
            if isinstance(e, bool) or not isinstance(e, (int, np.integer)) or not 1 <= e <= l_steps:
                raise UserError(f"PlanningContext.executed_steps: expected an integer in 1..{l_steps} or None, got {e!r}")
            set_(self, "executed_steps", int(e))
        if self.warm_start is not None:
            set_(self, "warm_start", _frozen_array(self.warm_start, "warm_start", bool, c.shape))
        for name in ("warm_prices", "warm_look_prices"):
            if getattr(self, name) is not None:
                set_(self, name, _frozen_array(getattr(self, name), name, np.float64, (n,)))
                if np.any(getattr(self, name) < 0):
                    raise UserError(f"PlanningContext.{name}: prices must be >= 0")
        if self.look_information is not None and self.look_information.factors.shape[:3] != c.shape:
            raise UserError(
                f"PlanningContext.look_information: factors of shape {self.look_information.factors.shape[:3]} "
                f"do not match c_projected {c.shape}"
            )

    @property
    def shape(self) -> tuple[int, int, int]:
        """(M, N, L)."""
        return self.c_projected.shape  # type: ignore[return-value]

    def counted_steps(self) -> int:
        """Number of leading steps whose looks count towards ``n_min`` (see the module docstring)."""
        m, n, l_steps = self.shape
        e = self.executed_steps
        if e is not None and e < l_steps and m * e >= self.n_min * n:
            return e
        return l_steps

    def conflicts(self) -> np.ndarray | None:
        """Slew conflicts broadcast to ``(M, L-1, N, N)`` bool, or None when there are none."""
        if self.slew_conflicts is None or not self.slew_conflicts.any():
            return None
        m, n, l_steps = self.shape
        conf = self.slew_conflicts
        if conf.ndim == 3:
            conf = np.broadcast_to(conf[:, None], (m, l_steps - 1, n, n))
        return conf


def counted_looks(allocation: np.ndarray, ctx: PlanningContext) -> np.ndarray:
    """Looks per target within the counted steps, ``(N,)`` int."""
    return allocation[:, :, : ctx.counted_steps()].sum(axis=(0, 2))


def missing_looks(allocation: np.ndarray, ctx: PlanningContext) -> int:
    """Total missing counted looks of a schedule."""
    return int(np.maximum(ctx.n_min - counted_looks(allocation, ctx), 0).sum())


def deficits(allocation: np.ndarray, ctx: PlanningContext) -> dict[int, int]:
    """Targets whose counted looks fall short of ``n_min``, mapped to the number of missing looks."""
    short = ctx.n_min - counted_looks(allocation, ctx)
    return {int(j): int(d) for j, d in enumerate(short) if d > 0}


def target_information(allocation: np.ndarray, ctx: PlanningContext) -> np.ndarray:
    """Each target's projected information trace, prior included, ``(N,)`` (original units)."""
    return ctx.prior_trace + np.einsum("ijk,ijk->j", allocation, ctx.c_projected)


def slew_violations(allocation: np.ndarray, ctx: PlanningContext) -> int:
    """Number of (observer, step) transitions that break a slew conflict."""
    conf = ctx.conflicts()
    if conf is None:
        return 0
    a = allocation.astype(np.int64)
    # pairs[i, k, j, j2] = u[i, j, k] * u[i, j2, k+1]
    pairs = np.einsum("ijk,ilk->ikjl", a[:, :, :-1], a[:, :, 1:])
    return int((pairs * conf).sum())


@dataclass(frozen=True)
class Schedule:
    """A policy's answer for one window.

    Attributes:
        allocation: ``(M, N, L)`` bool, at most one True per (observer, step).
        status: one of :data:`STATUSES`.
        objective: the policy's objective in original units (max-trace: total projected trace of
            the looks; max-min: min over targets of prior + projected trace; heuristics: total
            projected trace of the looks).
        bound: a certified upper bound on the objective (original units), or None.
        gap: certified relative gap ``(bound - objective) / |bound|``, or None.
        relaxed: targets whose ``n_min`` is not met within the counted steps -> missing looks.
        wall_time_s: wall-clock time of ``plan``, s.
        backend: which path produced it (e.g. "pyomo", "direct-assignment", "direct-highs", "greedy").
        timings: named wall-clock parts of the plan, s (e.g. "build_s", "solve_s").
        prices: target prices ``(N,)`` on the simplex behind the certified bound (max-min), handed
            to the next window as :attr:`PlanningContext.warm_prices`; None when the policy has none.
        look_prices: minimum-look prices ``(N,)`` beside ``prices`` (max-min with slew conflicts), in the
            objective's units per counted look, handed on as :attr:`PlanningContext.warm_look_prices`;
            None when the policy has none.
    """

    allocation: np.ndarray
    status: str
    objective: float
    bound: float | None = None
    gap: float | None = None
    relaxed: Mapping[int, int] = field(default_factory=dict)
    wall_time_s: float = 0.0
    backend: str = ""
    timings: Mapping[str, float] = field(default_factory=dict)
    prices: np.ndarray | None = None
    look_prices: np.ndarray | None = None

    def __post_init__(self) -> None:
        alloc = np.array(self.allocation, dtype=bool, copy=True)
        if alloc.ndim != 3:
            raise ValueError(f"Schedule.allocation: expected (M, N, L), got shape {alloc.shape}")
        if alloc.sum(axis=1).max(initial=0) > 1:
            raise ValueError("Schedule.allocation: an observer has more than one target in a step")
        if self.status not in STATUSES:
            raise ValueError(f"Schedule.status: {self.status!r} is not one of {STATUSES}")
        alloc.setflags(write=False)
        object.__setattr__(self, "allocation", alloc)
        object.__setattr__(self, "relaxed", MappingProxyType(dict(self.relaxed)))
        object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))
        for name in ("prices", "look_prices"):
            if getattr(self, name) is not None:
                prices = np.array(getattr(self, name), dtype=np.float64, copy=True)
                if prices.shape != (alloc.shape[1],) or not np.all(np.isfinite(prices)) or np.any(prices < 0):
                    raise ValueError(f"Schedule.{name}: expected finite values >= 0 of shape ({alloc.shape[1]},)")
                prices.setflags(write=False)
                object.__setattr__(self, name, prices)

    def looks(self, steps: int | None = None) -> np.ndarray:
        """Looks per target, ``(N,)`` int, over the first ``steps`` steps (default all)."""
        return self.allocation[:, :, :steps].sum(axis=(0, 2))

    def targets(self) -> np.ndarray:
        """Chosen target per (observer, step), ``(M, L)`` int, -1 where idle."""
        return np.where(self.allocation.any(axis=1), self.allocation.argmax(axis=1), -1)


@runtime_checkable
class Policy(Protocol):
    """A tasking policy: options are fixed at construction, ``plan`` is called once per window.

    A policy class that sets ``needs_look_information = True`` gets
    :attr:`PlanningContext.look_information` from the loop (computed only for such policies).
    """

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Allocate the looks of one window."""
        ...


_REGISTRY: dict[str, tuple[str, str]] = {
    "myopic": ("policies.myopic", "MyopicPolicy"),
    "predictive-max": ("policies.maxtrace", "PredictiveMaxPolicy"),
    "predictive-maxmin": ("policies.maxmin", "PredictiveMaxMinPolicy"),
    "random": ("policies.baselines", "RandomPolicy"),
    "round-robin": ("policies.baselines", "RoundRobinPolicy"),
    "predictive-logdet": ("policies.predictive_covariance", "PredictiveLogdetPolicy"),
    "predictive-maxmin-logdet": ("policies.predictive_covariance", "PredictiveMaxMinLogdetPolicy"),
    "predictive-position": ("policies.predictive_covariance", "PredictivePositionPolicy"),
    "predictive-minmax-position": ("policies.predictive_covariance", "PredictiveMinMaxPositionPolicy"),
    "greedy-covariance": ("policies.predictive_covariance", "GreedyCovariancePolicy"),
}


def policy_ids() -> tuple[str, ...]:
    """The registered policy ids."""
    return tuple(_REGISTRY)


def policy_class(policy_id: str) -> type:
    """The class registered under ``policy_id`` (imported on demand, so pyomo loads only if used)."""
    if policy_id not in _REGISTRY:
        raise UserError(f"policy id {policy_id!r} is unknown; valid ids: {', '.join(_REGISTRY)}")
    module, name = _REGISTRY[policy_id]
    return getattr(importlib.import_module(module), name)


def policy_options(policy_id: str) -> dict[str, Any]:
    """Option names of a policy with their defaults."""
    cls = policy_class(policy_id)
    return {f.name: f.default for f in dataclasses.fields(cls) if f.init}


def make_policy(policy_id: str, **options: Any) -> Policy:
    """Construct the policy registered under ``policy_id`` with keyword ``options``.

    Raises UserError naming the valid ids for an unknown id, and the valid options (with their
    defaults) for an unknown option.
    """
    cls = policy_class(policy_id)
    valid = policy_options(policy_id)
    unknown = sorted(set(options) - set(valid))
    if unknown:
        listing = ", ".join(f"{k}={v!r}" for k, v in valid.items()) or "(none)"
        raise UserError(f"policy {policy_id!r}: unknown option(s) {', '.join(unknown)}; valid options: {listing}")
    try:
        return cls(**options)
    except (ValueError, TypeError) as exc:
        raise UserError(f"policy {policy_id!r}: bad option {exc}") from exc
