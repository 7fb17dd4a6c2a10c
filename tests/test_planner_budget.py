"""Planning is decided by work budgets, not by the wall clock: the same window gives the same
schedule on a machine a thousand times slower, and the optional time cap is recorded when it fires."""

from __future__ import annotations

import time

import numpy as np
import pytest

from policies.base import PlanningContext, make_policy


def _ctx(seed: int, m: int, n: int, l_steps: int, slew: bool = False, executed: int | None = None) -> PlanningContext:
    rng = np.random.default_rng(seed)
    c = 10.0 ** rng.uniform(6, 13, (m, n, l_steps))
    conf = rng.random((m, n, n)) < 0.4 if slew else None
    return PlanningContext(
        times=np.arange(l_steps, dtype=float), c_projected=c, prior_trace=10.0 ** rng.uniform(11, 12, n),
        allowed=rng.random((m, n, l_steps)) < 0.8, slew_conflicts=conf, executed_steps=executed,
    )


class _SlowClock:
    """``time.perf_counter`` of a machine where every call takes ``step`` seconds."""

    def __init__(self, step: float) -> None:
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


CASES = {
    "maxmin-small-lp": ("predictive-maxmin", dict(m=3, n=7, l_steps=30, executed=10)),
    "maxmin-column-generation": ("predictive-maxmin", dict(m=2, n=12, l_steps=6)),
    "maxmin-large": ("predictive-maxmin", dict(m=6, n=60, l_steps=300, executed=30)),
    "maxmin-slew": ("predictive-maxmin", dict(m=3, n=7, l_steps=20, slew=True, executed=10)),
    "max-slew": ("predictive-max", dict(m=3, n=7, l_steps=20, slew=True, executed=10)),
}


@pytest.mark.parametrize("case", list(CASES))
def test_schedule_does_not_depend_on_machine_speed(case: str, monkeypatch: pytest.MonkeyPatch) -> None:
    policy_id, kw = CASES[case]
    ctx = _ctx(3, **kw)
    policy = make_policy(policy_id, backend="direct", mip_rel_gap=1e-3, node_limit=50, rounds=30)
    fast = policy.plan(ctx)
    monkeypatch.setattr(time, "perf_counter", _SlowClock(1000.0))
    slow = policy.plan(ctx)
    assert np.array_equal(fast.allocation, slow.allocation)
    assert (fast.status, fast.objective, fast.bound) == (slow.status, slow.objective, slow.bound)
    assert fast.status != "time_limit"


def test_time_cap_fires_as_a_safety_net_and_is_recorded(monkeypatch: pytest.MonkeyPatch) -> None:
    ctx = _ctx(4, m=6, n=60, l_steps=300, executed=30)
    monkeypatch.setattr(time, "perf_counter", _SlowClock(1.0))
    s = make_policy("predictive-maxmin", backend="direct", mip_rel_gap=0.0, time_limit_s=5.0).plan(ctx)
    assert s.status == "time_limit"
    assert s.bound >= s.objective and np.all(s.looks(30) >= 2)


def test_budget_options_are_checked() -> None:
    from sim.errors import UserError

    for bad in ({"rounds": 0}, {"node_limit": -1}, {"time_limit_s": 0.0}):
        with pytest.raises(UserError, match=next(iter(bad))):
            make_policy("predictive-maxmin", **bad)
