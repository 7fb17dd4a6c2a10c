"""Deterministic planning budgets, and the optional wall-clock safety net.

Results are decided by work, never by seconds: rounds of column generation and the Lagrangian on
the minimum looks (``rounds``), moves of the local search, value levels of the knapsack bound, and
branch-and-bound nodes of every HiGHS MIP (``node_limit``). So a config and seed give the same
schedule on any executor and under any load. The wall-clock cap ``time_limit_s`` (None: off) is a
safety net only: when it fires the plan returns its incumbent, the schedule's status says
``time_limit``, and the result may then depend on the machine.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

DEFAULT_ROUNDS = 200
"""Default rounds of the iterative heuristics per window."""

DEFAULT_NODE_LIMIT = 2000
"""Default branch-and-bound nodes per HiGHS MIP solve."""


def check_budget(rounds: int, node_limit: int, time_limit_s: float | None) -> None:
    """Validate the budget options (ValueError naming the option)."""
    if isinstance(rounds, bool) or int(rounds) < 1:
        raise ValueError(f"rounds: must be an integer >= 1, got {rounds!r}")
    if isinstance(node_limit, bool) or int(node_limit) < 0:
        raise ValueError(f"node_limit: must be an integer >= 0, got {node_limit!r}")
    if time_limit_s is not None and not time_limit_s > 0:
        raise ValueError(f"time_limit_s: must be > 0 or null (no wall-clock cap), got {time_limit_s!r}")


@dataclass
class Clock:
    """The wall-clock safety net of one plan: ``fired`` records whether it stopped anything."""

    time_limit_s: float | None
    start: float = field(default_factory=time.perf_counter)
    fired: bool = False

    def expired(self) -> bool:
        """True (and recorded) once the cap has passed; always False without a cap."""
        if self.time_limit_s is not None and time.perf_counter() - self.start >= self.time_limit_s:
            self.fired = True
        return self.fired

    def left(self) -> float:
        """Seconds left for a solver's own time limit (a large number without a cap)."""
        if self.time_limit_s is None:
            return 1e9
        return max(self.time_limit_s - (time.perf_counter() - self.start), 1e-3)

    def note(self, hit: bool) -> None:
        """Record that a solver stopped on the time limit it was given."""
        self.fired = self.fired or bool(hit)
