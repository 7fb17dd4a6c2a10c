"""Benchmark of the feasibility kernel: 10 observers x 200 targets x 1000 steps.

Synthetic cislunar geometry (not dynamically consistent, the kernel's cost does not depend on it):
observers and targets on circles of random plane, radius and phase around the Moon, L1, L2 and Earth.
Prints the kernel time (best of a few repeats) per configuration, the fraction of looks allowed and
why the rest were refused, and the time to walk every step's slew conflicts.

Run: .venv/bin/python benchmarks/bench_visibility.py
"""

from __future__ import annotations

import time

import numpy as np

from sim.kernels.constants import DAY_TU, MU, TU_S
from sim.config.schema import VisibilityConfig
from sim.kernels.visibility import REASONS, feasibility

M, N, L = 10, 200, 1000
REPEATS = 3
CENTRES = np.array([[1.0 - MU, 0.0, 0.0], [0.8369, 0.0, 0.0], [1.1557, 0.0, 0.0], [-MU, 0.0, 0.0]])


def circles(rng: np.random.Generator, count: int, times: np.ndarray) -> np.ndarray:
    """States (count, L, 6) on random circles; velocities are left zero (only positions are used)."""
    centre = CENTRES[rng.integers(0, len(CENTRES), size=count)]
    radius = rng.uniform(0.02, 0.25, size=count)
    e1 = rng.normal(size=(count, 3))
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(e1, rng.normal(size=(count, 3)))
    e2 /= np.linalg.norm(e2, axis=1, keepdims=True)
    phase = rng.uniform(0.0, 2 * np.pi, size=count)[:, None] + rng.uniform(0.5, 3.0, size=count)[:, None] * times
    pos = centre[:, None] + radius[:, None, None] * (
        np.cos(phase)[..., None] * e1[:, None] + np.sin(phase)[..., None] * e2[:, None]
    )
    return np.concatenate([pos, np.zeros_like(pos)], axis=-1)


def best_time(fn) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    rng = np.random.default_rng(20261213)
    times = np.arange(L) * (600.0 / TU_S)  # 10-minute steps, ~6.9 days
    observers, targets = circles(rng, M, times), circles(rng, N, times)
    buffer_tu = 60.0 / TU_S
    geometry = dict(
        sun_exclusion_deg=40.0, earth_limb_deg=10.0, moon_limb_deg=5.0, occlusion=True, eclipse=True,
        max_range_km=400000.0,
    )
    photometry = dict(geometry, limiting_magnitude=16.0, noise_ref_magnitude=13.0)
    models = {
        name: VisibilityConfig(**fields).model()
        for name, fields in {
            "all off": {},
            "geometry (sun, limbs, occlusion, eclipse, range)": geometry,
            "geometry + magnitude 16 + noise": photometry,
            "all on (+ slew 1 deg/s, settle 10 s)": dict(photometry, slew_rate_deg_s=1.0, settle_s=10.0),
        }.items()
    }
    print(f"feasibility kernel, M={M} observers x N={N} targets x L={L} steps ({M * N * L:.1e} looks), "
          f"{L * 600.0 / TU_S / DAY_TU:.1f} days, best of {REPEATS}")
    print(f"{'configuration':50s} {'time [s]':>9s} {'allowed':>8s}")
    results = {}
    for name, model in models.items():
        seconds, result = best_time(lambda m=model: feasibility(m, observers, targets, times, buffer_tu))
        results[name] = (seconds, result)
        print(f"{name:50s} {seconds:9.3f} {result.allowed.mean():8.3f}")
    base = results["all off"][0]
    full = results["all on (+ slew 1 deg/s, settle 10 s)"][0]
    print(f"ratio all-on / all-off kernel time: {full / base:.2f}")

    result = results["all on (+ slew 1 deg/s, settle 10 s)"][1]
    print("\nrefusal fraction per reason (all on):")
    for r, name in enumerate(REASONS):
        print(f"  {name:15s} {result.reasons[r].mean():.4f}")
    print(f"  magnitude: median {np.median(result.magnitude):.2f}, "
          f"5-95% {np.percentile(result.magnitude, 5):.2f}..{np.percentile(result.magnitude, 95):.2f}")

    conflicts = result.slew_conflicts
    t0 = time.perf_counter()
    count = 0
    for k in range(L - 1):
        count += int(np.count_nonzero(conflicts.step(k)))
    seconds = time.perf_counter() - t0
    pairs = M * (L - 1) * N * (N - 1)
    print(f"\nslew conflicts: walk all {L - 1} steps ({M}x{N}x{N} each) in {seconds:.3f} s; "
          f"{count / pairs:.3f} of retarget pairs conflict (max slew {np.degrees(conflicts.max_angle_rad):.1f} deg)")


if __name__ == "__main__":
    main()
