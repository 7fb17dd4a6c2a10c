"""Closed-loop benchmark: the paper scenario (configs/paper.yaml, 3 observers x 7 targets) for a fixed
duration with each policy; wall time split into integration (world + forecasts), coefficient building,
planning and filtering, and the share of planning + coefficients in the run (aim: < 25%).

``loop s`` is the loop alone (the world built, imports, files, recording and figures outside; aim for
the 28-day run: < 10 s on an idle machine); ``filter/bare`` divides the loop's filtering time by a bare
numpy per-update EKF (``bench_scaling.bare_numpy_ekf_update_s``) timed right after it in this process
on the run's own number of looks (aim: <= 2). ``cpu s`` is the process's CPU time over the run (loop and
summary; the world built before it), the figure to read on a loaded machine.

    .venv/bin/python benchmarks/bench_loop.py [--days 2] [--policies myopic,predictive-max,...] [--backend auto]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from bench_scaling import bare_numpy_ekf_update_s
from sim.api import build_scenario, run
from sim.api import load_config

REPO = Path(__file__).resolve().parents[1]
POLICIES = ("myopic", "round-robin", "predictive-max", "predictive-maxmin")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=2.0, help="mission duration, days")
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--backend", default=None, help="backend option of the predictive policies (auto|pyomo|direct)")
    args = parser.parse_args()
    print(f"paper scenario, {args.days} days, configs/paper.yaml otherwise")
    head = (f"{'policy':<18} {'windows':>7} {'total s':>8} {'loop s':>7} {'cpu s':>6} {'integr s':>9} {'coeff s':>8} {'plan s':>8} "
            f"{'filter s':>9} {'other s':>8} {'plan+coef %':>11} {'filter/bare':>11} {'worst 1-sig km':>15}  load")
    print(head)
    print("-" * len(head))
    for policy in args.policies.split(","):
        overrides = {"run.duration_days": args.days, "planner.policy": policy}
        if args.backend and policy.startswith("predictive"):
            overrides["planner.options"] = {"backend": args.backend}
        cfg = load_config(REPO / "configs" / "paper.yaml", overrides=overrides)
        tic = time.perf_counter()
        scenario = build_scenario(cfg)
        cpu = time.process_time()
        result = run(scenario)
        cpu = time.process_time() - cpu
        wall = time.perf_counter() - tic
        t = result.timings
        parts = t["integration_s"] + t["coefficients_s"] + t["planning_s"] + t["filtering_s"]
        share = (t["planning_s"] + t["coefficients_s"]) / t["total_s"]
        looks = int(result.loop.allocation.sum())
        bare = bare_numpy_ekf_update_s(looks) * looks
        print(f"{policy:<18} {len(result.loop.planner):>7d} {wall:>8.2f} {t['total_s'] - t['world_s']:>7.2f} {cpu:>6.2f} {t['integration_s']:>9.2f} "
              f"{t['coefficients_s']:>8.2f} {t['planning_s']:>8.2f} {t['filtering_s']:>9.2f} {t['total_s'] - parts:>8.2f} "
              f"{100 * share:>10.1f}% {t['filtering_s'] / bare:>11.2f} {result.summary['overall']['worst_pos_sigma_km']:>15.4g}  "
              f"{os.getloadavg()[0]:.2f}", flush=True)


if __name__ == "__main__":
    main()
