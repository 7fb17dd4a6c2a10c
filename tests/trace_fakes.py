"""A synthetic :class:`RunTrace` for the recording and figure tests (no closed loop needed).

Observers and targets fly their catalog orbits (propagated with the project's integrator); the
estimate is the truth plus an offset that shrinks with time; covariances are random SPD matrices
scaled down over the run; each observer looks at a seeded random target at every sample; windows
every ``execute`` samples.
"""

from __future__ import annotations

import numpy as np

from sim.kernels.constants import LU_KM, TU_S
from sim.orbits.catalog import load_catalog
from sim.kernels.propagate import propagate
from sim.records.runtrace import RunTrace, orbit_paths


def synthetic_trace(
    steps: int = 40,
    step_s: float = 360.0,
    execute: int = 10,
    observer_ids: tuple[int, ...] = (1, 2, 3),
    target_ids: tuple[int, ...] = (1, 2, 3, 4, 5, 6, 7),
    seed: int = 0,
    policy: str = "predictive-maxmin",
    orbit_samples: int = 200,
) -> RunTrace:
    """A paper-shaped trace with ``steps`` samples (M observers, N targets)."""
    rng = np.random.default_rng(seed)
    cat = load_catalog()
    observers = [cat.get("observer", i) for i in observer_ids]
    targets = [cat.get("target", j) for j in target_ids]
    dt = step_s / TU_S
    times = (np.arange(steps) + 0.5) * dt
    obs_states = np.stack([propagate(r.start_state(), times, 0.0, stm=False).states for r in observers])
    truth = np.stack([propagate(r.start_state(), times, 0.0, stm=False).states for r in targets])
    n, m = len(targets), len(observers)
    decay = np.exp(-3.0 * np.arange(steps) / steps)
    a = rng.normal(size=(n, steps, 6, 6))
    spd = a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(6)
    scale = (10.0 / LU_KM) ** 2 * decay[None, :, None, None]
    covariance = spd * scale
    estimate = truth + rng.normal(size=truth.shape) * (5.0 / LU_KM) * decay[None, :, None]
    info_trace = np.trace(np.linalg.inv(covariance), axis1=-2, axis2=-1)
    look_step = np.repeat(np.arange(steps), m)
    look_observer = np.tile(np.asarray(observer_ids), steps)
    look_target = rng.choice(np.asarray(target_ids), size=look_step.size)
    look_info = 10.0 ** rng.uniform(2.0, 8.0, size=look_step.size)
    starts = np.arange(0, steps, execute)
    w = starts.size
    return RunTrace(
        policy=policy,
        t0=0.0,
        times=times,
        observer_ids=tuple(observer_ids),
        target_ids=tuple(target_ids),
        observer_states=obs_states,
        truth=truth,
        estimate=estimate,
        position_covariance=covariance[..., :3, :3],
        info_trace=info_trace,
        look_step=look_step,
        look_observer=look_observer,
        look_target=look_target,
        look_info=look_info,
        window_times=starts * dt,
        window_status=tuple("optimal" if k % 3 else "time_limit" for k in range(w)),
        window_gap=rng.uniform(0.0, 1e-3, size=w),
        window_wall_s=rng.uniform(0.05, 1.0, size=w),
        orbits=orbit_paths(tuple(observers) + tuple(targets), samples=orbit_samples),
    )
