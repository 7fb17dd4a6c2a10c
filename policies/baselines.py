"""Baseline policies: random and round-robin tasking (both honour the mask, slew conflicts and, where
possible, the minimum looks by :func:`policies.myopic.repair_min_looks`)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from policies.base import PlanningContext, Schedule, deficits
from policies.myopic import greedy_allocation, repair_min_looks


def _schedule(ctx: PlanningContext, alloc: np.ndarray, t0: float, backend: str) -> Schedule:
    return Schedule(
        alloc, "heuristic", float(np.sum(ctx.c_projected[alloc])), relaxed=deficits(alloc, ctx),
        wall_time_s=time.perf_counter() - t0, backend=backend,
    )


@dataclass(frozen=True)
class RandomPolicy:
    """Each observer takes a uniformly random admissible target per step; then ``n_min`` is repaired
    at random slots. Options: ``seed`` of the policy's own ``np.random.Generator`` (successive plans
    continue its stream, so a run is reproducible from the seed)."""

    seed: int = 0
    rng: np.random.Generator = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "rng", np.random.default_rng(np.random.SeedSequence(int(self.seed))))

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Random schedule."""
        t0 = time.perf_counter()
        alloc = greedy_allocation(ctx, self.rng.random(ctx.shape))
        alloc = repair_min_looks(alloc, ctx, coefficients=self.rng.random(ctx.shape))
        return _schedule(ctx, alloc, t0, "random")


@dataclass(frozen=True)
class RoundRobinPolicy:
    """Slot (i, k) takes target ``(k * M + i) mod N``, or the next admissible one in cyclic order;
    then ``n_min`` is repaired with the fewest changes. No options."""

    def plan(self, ctx: PlanningContext) -> Schedule:
        """Round-robin schedule."""
        t0 = time.perf_counter()
        m, n, l_steps = ctx.shape
        turn = (np.arange(l_steps)[None, :] * m + np.arange(m)[:, None]) % n
        scores = -((np.arange(n)[None, :, None] - turn[:, None, :]) % n).astype(np.float64)
        alloc = greedy_allocation(ctx, scores)
        alloc = repair_min_looks(alloc, ctx, coefficients=np.ones(ctx.shape))
        return _schedule(ctx, alloc, t0, "round-robin")
