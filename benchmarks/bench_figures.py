"""Figure time of a run: each static figure built and saved, for a 1-day and a 28-day paper-shaped run.

The trace is synthetic (tests/trace_fakes.py: the paper's 3 observers and 7 targets on their catalog
orbits, 6-min steps, one look per observer per step), so the timing is of the figures alone. Each
figure is built and saved ``--repeat`` times; the best CPU time of the process is printed (wall time
swings with the load of a shared machine; the figures are single-threaded, so CPU time is their cost)
and the best wall time beside it. ``--tree DIR`` imports the
figure code from another checkout (e.g. ``git archive <commit> | tar -x -C DIR``) to compare before
and after in one sitting on the same machine:

    .venv/bin/python benchmarks/bench_figures.py [--days 1 28] [--repeat 3] [--tree DIR]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--days", type=float, nargs="+", default=[1.0, 28.0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout whose sim.records.figures is timed")
    args = parser.parse_args()
    sys.path[:0] = [str(args.tree), str(ROOT / "tests")]
    from sim.records import figures
    from sim.records.runfolder import save_figure_atomic
    from trace_fakes import synthetic_trace

    print(f"figures from {Path(figures.__file__).resolve().parent}  (load {os.getloadavg()[0]:.2f})")
    with tempfile.TemporaryDirectory() as tmp:
        for days in args.days:
            steps = int(round(days * 240))
            trace = synthetic_trace(steps=steps, step_s=360.0, execute=20, orbit_samples=400)
            fields = {f.name for f in dataclasses.fields(trace)}
            if "custody_threshold_km" in fields:
                trace = dataclasses.replace(trace, custody_threshold_km=100.0, initial_pos_sigma_km=17.32)
            total = total_wall = 0.0
            row = []
            for name in ("orbits", "allocation", "uncertainty"):
                build = {"orbits": lambda: figures.plot_orbits(trace.orbits),
                         "allocation": lambda: figures.plot_allocation(trace),
                         "uncertainty": lambda: figures.plot_uncertainty(trace)}[name]
                best = best_wall = float("inf")
                for _ in range(args.repeat):
                    tic, tic_wall = time.process_time(), time.perf_counter()
                    save_figure_atomic(build(), Path(tmp) / f"{name}.png", dpi=figures.DPI)
                    best = min(best, time.process_time() - tic)
                    best_wall = min(best_wall, time.perf_counter() - tic_wall)
                total += best
                total_wall += best_wall
                row.append(f"{name} {best:.2f}")
            print(f"{days:g} d ({steps} steps): CPU {total:.2f} s = " + " + ".join(row) + f"  (wall {total_wall:.2f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
