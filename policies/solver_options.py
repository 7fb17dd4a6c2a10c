"""Options shared by the optimising policies: their validation and the choice of back end."""

from __future__ import annotations

from policies.base import PlanningContext

BACKENDS = ("auto", "pyomo", "direct")


def check_options(backend: str, time_limit_s: float, mip_rel_gap: float, threads: int, pyomo_max_vars: int) -> None:
    """Validate the common options of the predictive policies (ValueError naming the option)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: {backend!r} is not one of {BACKENDS}")
    if not time_limit_s > 0:
        raise ValueError(f"time_limit_s: must be > 0, got {time_limit_s!r}")
    if not 0 <= mip_rel_gap < 1:
        raise ValueError(f"mip_rel_gap: must be in [0, 1), got {mip_rel_gap!r}")
    if int(threads) < 1:
        raise ValueError(f"threads: must be >= 1, got {threads!r}")
    if int(pyomo_max_vars) < 0:
        raise ValueError(f"pyomo_max_vars: must be >= 0, got {pyomo_max_vars!r}")


def use_pyomo(backend: str, ctx: PlanningContext, pyomo_max_vars: int) -> bool:
    """Pyomo path when asked, or on ``auto`` when the number of look variables is at most ``pyomo_max_vars``."""
    if backend == "auto":
        return int(ctx.allowed.sum()) <= pyomo_max_vars
    return backend == "pyomo"
