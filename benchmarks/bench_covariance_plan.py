"""Per-window cost of the covariance-aware plan, part by part, on the real windows of a closed-loop run.

Runs the paper scenario (configs/paper.yaml, 3 x 7 x 60 windows) for ``--days`` with
``predictive-minmax-position``, keeps every window's planning context, then plans each window again
with each objective at the policies' defaults and prints the CPU time (``process_time``, the figure to
read on a loaded machine) and wall time per window of: the slot greedy (with the n_min repair),
Frank-Wolfe (10 iterations), the rounding candidates and the local search (at most 20 moves), and the
slots the local search changed.

    .venv/bin/python benchmarks/bench_covariance_plan.py [--days 1] [--config paper.yaml]
        [--objectives position-trace-max,position-trace-sum]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

import sim.loop.closed_loop as closed_loop
from policies.covariance import LOGDET_MIN, LOGDET_SUM, POSITION_MAX, POSITION_SUM
from policies.frank_wolfe import best_schedule, frank_wolfe, local_search, round_schedule
from policies.incremental_greedy import incremental_greedy
from policies.myopic import repair_min_looks
from policies.slots import to_assignment
from sim.api import build_scenario, load_config, run

REPO = Path(__file__).resolve().parents[1]
OBJECTIVES = {o.name: o for o in (POSITION_MAX, POSITION_SUM, LOGDET_SUM, LOGDET_MIN)}


def windows(config: str, days: float) -> list:
    """The planning contexts of a ``days``-long run of ``predictive-minmax-position``."""
    seen = []
    plan = closed_loop.Planner.plan

    def keep(self, ctx):
        seen.append(ctx)
        return plan(self, ctx)

    closed_loop.Planner.plan = keep
    try:
        cfg = load_config(REPO / "configs" / config, overrides={
            "run.duration_days": days, "planner.policy": "predictive-minmax-position", "run.recording": False,
            "run.figures": False})
        run(build_scenario(cfg))
    finally:
        closed_loop.Planner.plan = plan
    return seen


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=1.0)
    parser.add_argument("--config", default="paper.yaml")
    parser.add_argument("--objectives", default="position-trace-max,position-trace-sum")
    args = parser.parse_args()
    ctxs = windows(args.config, args.days)
    print(f"{args.config}, {args.days} days: {len(ctxs)} windows of {ctxs[0].shape}; ms a window, CPU (wall)")
    parts = ("greedy", "frank-wolfe", "rounding", "local search")
    print(f"{'objective':<20} " + " ".join(f"{p:>18}" for p in parts) + f" {'total':>18} {'slots':>6}  load")
    for name in args.objectives.split(","):
        obj = OBJECTIVES[name]
        cpu, wall = np.zeros(len(parts)), np.zeros(len(parts))
        moves = 0
        for ctx in ctxs:
            marks = [(time.process_time(), time.perf_counter())]
            greedy = repair_min_looks(incremental_greedy(ctx, obj), ctx)
            marks.append((time.process_time(), time.perf_counter()))
            fw = frank_wolfe(ctx, obj, rel_gap=1e-3, max_iterations=10, deadline=math.inf, start=greedy)
            marks.append((time.process_time(), time.perf_counter()))
            starts = [greedy, round_schedule(ctx, fw.x + 1e-12)] + [round_schedule(ctx, v + 1e-12 * fw.x) for v in fw.vertices]
            best = best_schedule(ctx, obj, starts)
            marks.append((time.process_time(), time.perf_counter()))
            final = local_search(ctx, obj, best, math.inf, 20)
            marks.append((time.process_time(), time.perf_counter()))
            moves += int(np.sum(to_assignment(final) != to_assignment(best)))
            for q in range(len(parts)):
                cpu[q] += marks[q + 1][0] - marks[q][0]
                wall[q] += marks[q + 1][1] - marks[q][1]
        cells = [f"{1e3 * c / len(ctxs):>8.1f} ({1e3 * w / len(ctxs):>7.1f})" for c, w in zip(cpu, wall, strict=True)]
        total = f"{1e3 * cpu.sum() / len(ctxs):>8.1f} ({1e3 * wall.sum() / len(ctxs):>7.1f})"
        print(f"{name:<20} " + " ".join(cells) + f" {total} {moves / len(ctxs):>6.1f}  {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
