"""Planning objectives: what a schedule is worth, as objects handed to the solvers.

As Stone Soup's sensor managers take a ``reward_function``, the predictive policies and the solver
back ends (:mod:`policies.highs_direct`, :mod:`policies.pyomo_model`, :mod:`policies.result`) take an
:class:`Objective`. An objective scores a schedule in original units (:meth:`Objective.value`) and,
when it is linear in the looks, states itself as a :class:`LinearForm` that the back ends turn into
program columns and rows. An objective that is not linear (e.g. on covariances) is solved by methods
whose inner step is a linear form with gradient weights, so it plugs into the same back ends.

Implementations: :data:`MAX_TRACE` (paper, max total information) and :data:`MAX_MIN` (paper, the
poorest target's information).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from policies.base import PlanningContext, target_information
from policies.slots import SlotData


@dataclass(frozen=True)
class LinearForm:
    """An objective linear in the looks ``u (S, N)`` (slot form, scaled units):

        maximise  sum_sj weights[s, j] u[s, j]  +  t
        with      t <= floor_offset[j] + sum_s floor[s, j] u[s, j]  for every target j   (epigraph)

    Attributes:
        weights: ``(S, N)`` per-look weights, or None (no linear term).
        floor: ``(S, N)`` per-look coefficients of the epigraph rows, or None (no epigraph, no ``t``).
        floor_offset: ``(N,)`` constant of each epigraph row (with ``floor``).
    """

    weights: np.ndarray | None
    floor: np.ndarray | None = None
    floor_offset: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.weights is None and self.floor is None:
            raise ValueError("LinearForm: needs weights, a floor, or both")
        if (self.floor is None) != (self.floor_offset is None):
            raise ValueError("LinearForm: floor and floor_offset go together")

    @property
    def epigraph(self) -> bool:
        """Whether the form has the epigraph variable ``t``."""
        return self.floor is not None

    def penalty(self, shape: tuple[int, int, int]) -> float:
        """Cost of one missing look: more than any change of the objective the looks can buy.

        Each of the ``S = M * L`` slots changes the linear term and ``t`` by at most its largest
        coefficient (at least 1, the scaled data's largest), and ``t`` also spans the offsets' spread.
        """
        m, n, l_steps = shape
        top = max(float(np.abs(a).max(initial=0.0)) for a in (self.weights, self.floor) if a is not None)
        spread = 0.0
        if self.floor_offset is not None:
            spread = float(self.floor_offset.max(initial=0.0) - self.floor_offset.min(initial=0.0))
        return float(m * l_steps) * max(top, 1.0) + spread + 1.0

    def floor_value(self, looks: np.ndarray, slot: np.ndarray, target: np.ndarray) -> float:
        """The epigraph's ``t`` of the looks ``(slot, target)`` taken ``looks`` times each (0/1 floats)."""
        n = self.floor_offset.shape[0]
        return float((self.floor_offset + np.bincount(target, weights=looks * self.floor[slot, target], minlength=n)).min())


@runtime_checkable
class Objective(Protocol):
    """What the predictive policies maximise.

    Attributes:
        name: short identifier (used in model names and records).
    """

    name: str

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        """The objective of a schedule ``(M, N, L)`` bool, original units."""
        ...

    def linear_form(self, data: SlotData) -> LinearForm:
        """The objective as a linear form over the looks of ``data`` (scaled units)."""
        ...


@dataclass(frozen=True)
class MaxTrace:
    """Max total information: sum_ijk u_ijk tr(I_ij(t_eval, t_k')) (the prior is a constant, left out)."""

    name: str = "max-trace"

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        """Total projected trace of the looks."""
        return float(np.sum(ctx.c_projected[allocation]))

    def linear_form(self, data: SlotData) -> LinearForm:
        """Weights ``c``, no epigraph."""
        return LinearForm(data.c)


@dataclass(frozen=True)
class MaxMin:
    """The poorest target's information: min_j (prior_j + sum_ik u_ijk tr(I_ij(t_eval, t_k')))."""

    name: str = "max-min"

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        """Minimum over targets of prior + projected trace."""
        return float(target_information(allocation, ctx).min())

    def linear_form(self, data: SlotData) -> LinearForm:
        """No linear term; the epigraph ``t <= prior_j + sum c u``."""
        return LinearForm(None, data.c, data.prior)


MAX_TRACE = MaxTrace()
MAX_MIN = MaxMin()
