"""How much the paper's three policies' results change with observation realism on.

Runs the paper scenario closed loop (``configs/paper.yaml``, 3 observers, 7 targets) for a few days
with myopic, predictive-max and predictive-maxmin, once as in the paper (every look allowed) and once
with ``configs/paper-realistic.yaml`` (Sun/Earth/Moon constraints, limiting magnitude, brightness
noise, slewing), and prints per run: worst and mean final position 1-sigma, worst final position
error, minimum custody fraction, executed looks, windows whose n_min had to be relaxed, planned looks
dropped on the truth, wall time; then, for the realistic runs, the share of impossible looks by first
reason (the same for every policy: it is geometry on the truth) and the ratios realistic / paper.

Run: ``.venv/bin/python benchmarks/bench_realism.py [--days 3]``
"""

from __future__ import annotations

import argparse
import time

from sim.api import load_config, run
from sim.kernels.visibility import REASONS

POLICIES: tuple[str, ...] = ("myopic", "predictive-max", "predictive-maxmin")
CONFIGS: dict[str, str] = {"paper": "configs/paper.yaml", "realistic": "configs/paper-realistic.yaml"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=3.0, help="mission duration, days")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    rows = []
    for policy in POLICIES:
        for label, path in CONFIGS.items():
            config = load_config(
                path,
                overrides={"run.duration_days": args.days, "planner.policy": policy, "run.seed": args.seed},
            )
            tic = time.perf_counter()
            result = run(config)
            wall = time.perf_counter() - tic
            o = result.summary["overall"]
            vis = result.summary.get("visibility")
            rows.append({
                "policy": policy,
                "model": label,
                "worst_sigma": o["worst_pos_sigma_km"],
                "mean_sigma": o["mean_pos_sigma_km"],
                "worst_err": o["worst_pos_err_km"],
                "custody": o["min_custody_fraction"],
                "looks": int(result.loop.allocation.sum()),
                "relaxed": sum(bool(r.relaxed) for r in result.loop.planner),
                "windows": len(result.loop.planner),
                "dropped": "" if vis is None else sum(vis["planned_looks_dropped"].values()),
                "wall": wall,
                "vis": vis,
            })
            print(f"  done {policy:<18} {label:<9} {wall:6.1f} s", flush=True)

    print(f"\npaper scenario, {args.days:g} days, seed {args.seed}: 3 observers x 7 targets")
    head = (
        f"{'policy':<18} {'model':<9} {'worst 1s km':>11} {'mean 1s km':>10} {'worst err km':>12} "
        f"{'min custody':>11} {'looks':>6} {'relaxed':>9} {'dropped':>7} {'wall s':>7}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['policy']:<18} {r['model']:<9} {r['worst_sigma']:>11.4g} {r['mean_sigma']:>10.4g} {r['worst_err']:>12.4g} "
            f"{r['custody']:>11.1%} {r['looks']:>6d} {r['relaxed']:>4d}/{r['windows']:<4d} {r['dropped']!s:>7} {r['wall']:>7.1f}"
        )

    print("\nrealistic / paper")
    print(f"{'policy':<18} {'worst 1s':>9} {'mean 1s':>9} {'worst err':>9} {'looks':>7}")
    for policy in POLICIES:
        base, real = (next(r for r in rows if r["policy"] == policy and r["model"] == m) for m in CONFIGS)
        print(
            f"{policy:<18} {real['worst_sigma'] / base['worst_sigma']:>9.2f} {real['mean_sigma'] / base['mean_sigma']:>9.2f} "
            f"{real['worst_err'] / base['worst_err']:>9.2f} {real['looks'] / base['looks']:>7.2f}"
        )

    vis = next(r["vis"] for r in rows if r["vis"] is not None)
    print(f"\nrealistic model on the truth: {vis['allowed_fraction']:.1%} of (observer, target, step) looks allowed")
    print(f"{'reason':<16} {'refused (any)':>13} {'share of impossible (first reason)':>35}")
    for name in REASONS:
        print(f"{name:<16} {vis['refused_fraction_by_reason'][name]:>13.1%} {vis['first_reason_share'][name]:>35.1%}")
    print(
        "target visible to some observer: "
        + ", ".join(f"{tid}: {frac:.0%}" for tid, frac in vis["target_visible_fraction"].items())
    )


if __name__ == "__main__":
    main()
