"""Turning an optimiser's incumbent and bound into a :class:`~policies.base.Schedule`."""

from __future__ import annotations

import time

import numpy as np

from policies.base import PlanningContext, Schedule, deficits
from policies.myopic import myopic_allocation
from policies.objectives import Objective


_ROUNDING = 1e-9
"""Relative gap that floating-point sums and solver tolerances alone can produce."""


def relative_gap(objective: float, bound: float) -> float:
    """Certified relative gap ``(bound - objective) / |bound|`` (0 when both vanish)."""
    if not np.isfinite(bound):
        return float("inf")
    if bound == 0.0:
        return 0.0 if objective >= 0.0 else float("inf")
    return max(bound - objective, 0.0) / abs(bound)


def finish(
    ctx: PlanningContext,
    allocation: np.ndarray | None,
    *,
    objective: Objective,
    bound: float,
    mip_rel_gap: float,
    timed_out: bool,
    backend: str,
    t_start: float,
    timings: dict[str, float],
    prices: np.ndarray | None = None,
    look_prices: np.ndarray | None = None,
) -> Schedule:
    """Schedule from an incumbent (or the myopic fallback when there is none).

    ``bound`` is a certified upper bound of ``objective`` (original units) among schedules with the
    fewest missing looks; ``prices`` and ``look_prices`` (N,) go to :attr:`Schedule.prices` and :attr:`Schedule.look_prices`. Status: ``optimal`` when the gap is within ``mip_rel_gap``, else
    ``time_limit`` if ``timed_out``, else ``feasible``.
    """
    if allocation is None:
        alloc = myopic_allocation(ctx)
        value = objective.value(alloc, ctx)
        return Schedule(
            alloc, "fallback-myopic", value, bound=bound if np.isfinite(bound) else None,
            gap=relative_gap(value, bound) if np.isfinite(bound) else None, relaxed=deficits(alloc, ctx),
            wall_time_s=time.perf_counter() - t_start, backend=backend, timings=timings, prices=prices, look_prices=look_prices,
        )
    value = objective.value(allocation, ctx)
    gap = relative_gap(value, bound)
    bound = max(bound, value)
    if gap <= mip_rel_gap + _ROUNDING:
        status = "optimal"
    else:
        status = "time_limit" if timed_out else "feasible"
    return Schedule(
        allocation, status, value, bound=bound, gap=gap, relaxed=deficits(allocation, ctx),
        wall_time_s=time.perf_counter() - t_start, backend=backend, timings=timings, prices=prices, look_prices=look_prices,
    )
