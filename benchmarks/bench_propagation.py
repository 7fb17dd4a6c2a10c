"""Wall time: propagate the 10 catalog orbits with STMs over one period each.

Compares the project's propagator (``sim.kernels.propagate.propagate``, heyoka Taylor integrator
with variational equations) with plain ``scipy.integrate.solve_ivp`` (DOP853, a pure-Python
right-hand side of the 42-state variational system, rtol = atol = 1e-12), and prints the
ratio. The one-off heyoka warm-up (compile or load from its disk cache) is timed apart.

Run: ``.venv/bin/python benchmarks/bench_propagation.py``
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from sim.kernels.constants import MU
from sim.orbits.catalog import load_catalog
from sim.kernels.propagate import propagate

TOL = 1e-12
REPEATS = 3


def plain_rhs(t: float, y: np.ndarray) -> np.ndarray:
    """CR3BP state + STM derivative, written out in plain Python (numpy only for A @ Phi)."""
    x, yy, z, vx, vy, vz = y[:6]
    dx1, dx2 = x + MU, x - 1.0 + MU
    r1 = math.sqrt(dx1 * dx1 + yy * yy + z * z)
    r2 = math.sqrt(dx2 * dx2 + yy * yy + z * z)
    k1, k2 = (1.0 - MU) / r1**3, MU / r2**3
    q1, q2 = 3.0 * (1.0 - MU) / r1**5, 3.0 * MU / r2**5
    uxx = 1.0 - k1 - k2 + q1 * dx1 * dx1 + q2 * dx2 * dx2
    uyy = 1.0 - k1 - k2 + (q1 + q2) * yy * yy
    uzz = -k1 - k2 + (q1 + q2) * z * z
    uxy = q1 * dx1 * yy + q2 * dx2 * yy
    uxz = q1 * dx1 * z + q2 * dx2 * z
    uyz = (q1 + q2) * yy * z
    a = np.array(
        [
            [0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 1],
            [uxx, uxy, uxz, 0, 2, 0],
            [uxy, uyy, uyz, -2, 0, 0],
            [uxz, uyz, uzz, 0, 0, 0],
        ],
        dtype=float,
    )
    out = np.empty(42)
    out[0:3] = vx, vy, vz
    out[3] = 2.0 * vy + x - k1 * dx1 - k2 * dx2
    out[4] = -2.0 * vx + yy - k1 * yy - k2 * yy
    out[5] = -k1 * z - k2 * z
    out[6:] = (a @ y[6:].reshape(6, 6)).ravel()
    return out


def run_project(records) -> tuple[float, list[np.ndarray]]:
    start = time.perf_counter()
    stms = [propagate(r.state0, np.array([r.period_tu]), stm=True).stms[0] for r in records]
    return time.perf_counter() - start, stms


def run_plain(records) -> tuple[float, list[np.ndarray]]:
    start = time.perf_counter()
    stms = []
    for r in records:
        y0 = np.concatenate([r.state0, np.eye(6).ravel()])
        sol = solve_ivp(plain_rhs, (0.0, r.period_tu), y0, method="DOP853", rtol=TOL, atol=TOL)
        stms.append(sol.y[6:, -1].reshape(6, 6))
    return time.perf_counter() - start, stms


def main() -> None:
    records = load_catalog().records
    t0 = time.perf_counter()
    propagate(records[0].state0, np.array([0.1]), stm=True)
    warmup = time.perf_counter() - t0
    project = min(run_project(records)[0] for _ in range(REPEATS))
    plain_times, plain_stms = [], None
    for _ in range(REPEATS):
        dt, plain_stms = run_plain(records)
        plain_times.append(dt)
    plain = min(plain_times)
    _, project_stms = run_project(records)
    agree = max(
        float(np.max(np.abs(a - b))) / max(1.0, float(np.max(np.abs(b))))
        for a, b in zip(project_stms, plain_stms)
    )
    print(f"10 catalog orbits, one period each, with 6x6 STMs, tolerance {TOL:g} (best of {REPEATS})")
    print(f"{'path':<48} {'wall s':>9} {'per orbit ms':>13}")
    print(f"{'project: sim.kernels.propagate (heyoka Taylor + var. eqs)':<48} {project:>9.4f} {1e3 * project / 10:>13.2f}")
    print(f"{'plain: solve_ivp DOP853, pure-Python RHS':<48} {plain:>9.4f} {1e3 * plain / 10:>13.2f}")
    print(f"ratio plain / project: {plain / project:.1f}x")
    print(f"heyoka warm-up (compile or disk-cache load, once per process): {warmup:.3f} s")
    print(f"max STM difference between the two, relative to max(1, max|Phi|): {agree:.2e}")


if __name__ == "__main__":
    main()
