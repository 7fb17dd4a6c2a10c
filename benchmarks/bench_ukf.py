"""UKF filtering time: the batched UKF (``estimator.kind: ukf``) against one filterpy UKF per target
(``ukf-filterpy``, its reference), interleaved run by run on the paper scenario, with how far their
estimates end apart (relative to the reference's 1-sigma) and whether the schedules are the same.

    nice -n 5 .venv/bin/python benchmarks/bench_ukf.py [--days 1] [--seeds 0,1] [--truth cr3bp,bcr4bp]
        [--policy predictive-max]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from sim.api import build_scenario, load_config, run

REPO = Path(__file__).resolve().parents[1]


def one_run(truth: str, kind: str, seed: int, days: float, policy: str):
    cfg = load_config(REPO / "configs" / "paper.yaml", overrides={
        "run.duration_days": days, "run.seed": seed, "truth.dynamics": truth, "estimator.kind": kind,
        "planner.policy": policy, "run.recording": False, "run.figures": False})
    scenario = build_scenario(cfg)
    tic = time.perf_counter()
    result = run(scenario)
    return result, time.perf_counter() - tic


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=1.0)
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--truth", default="cr3bp,bcr4bp")
    parser.add_argument("--policy", default="predictive-max")
    args = parser.parse_args()
    one_run("cr3bp", "ukf", 0, 0.25, args.policy)  # imports and heyoka's compiled integrators, outside the timings
    print(f"paper scenario, {args.days} days, {args.policy}; filtering s (whole run s), load = 1-min average")
    print("| truth | seed | ukf-filterpy | ukf | ratio | same schedule | max mean diff / sigma | load |")
    print("|---|---|---|---|---|---|---|---|")
    ratios = []
    for truth in args.truth.split(","):
        for seed in (int(s) for s in args.seeds.split(",")):
            ref, ref_wall = one_run(truth, "ukf-filterpy", seed, args.days, args.policy)
            new, new_wall = one_run(truth, "ukf", seed, args.days, args.policy)
            f_ref, f_new = ref.timings["filtering_s"], new.timings["filtering_s"]
            ratios.append(f_ref / f_new)
            sigma = np.sqrt(np.einsum("...ii->...i", ref.loop.position_covariances))
            diff = np.abs(new.loop.means[..., :3] - ref.loop.means[..., :3]) / sigma
            same = bool(np.array_equal(new.loop.allocation, ref.loop.allocation))
            print(f"| {truth} | {seed} | {f_ref:.1f} ({ref_wall:.0f}) | {f_new:.1f} ({new_wall:.0f}) | {f_ref / f_new:.2f} "
                  f"| {same} | {diff.max():.1e} | {os.getloadavg()[0]:.1f} |", flush=True)
    print(f"filtering time ratio ukf-filterpy / ukf: geometric mean {np.exp(np.mean(np.log(ratios))):.2f}")


if __name__ == "__main__":
    main()
