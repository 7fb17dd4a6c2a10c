"""Planning CPU of the realistic run (configs/paper-realistic.yaml, predictive-maxmin), this code beside another.

Runs the realistic closed loop for ``--days`` in a child process per code (this checkout, and with
``--baseline DIR`` the checkout at DIR, e.g. /work/main, put first on PYTHONPATH) and prints per code:
planning CPU s (``time.process_time`` around every window's plan: the machine is shared, so CPU, not
wall), windows, windows that ran the whole HiGHS MIP and their CPU, windows certified by the MIP on the
LP relaxation's support (max-min with slew conflicts) and their CPU, windows short of the requested gap
(planner.mip_rel_gap; no certified gap counts as short), the run's worst 1-sigma (time mean) and
custody, the load before and after; then whether both codes planned the same schedules, and the
CPU ratio. ``--repeat N`` runs the codes N times, interleaved in alternating order (baseline then this,
this then baseline, ...), and prints each pair's ratio and their median, and per code the fastest and
the median planning CPU: the planning CPU of the same schedules varies by 10-45% from run to run on a
shared machine (HiGHS's work dominates), so one pair cannot show a gain of that size.

    nice -n 5 .venv/bin/python benchmarks/bench_realistic_planning.py --days 3 --baseline /work/main
    nice -n 5 .venv/bin/python benchmarks/bench_realistic_planning.py --days 28      # the 28-day realistic run
    nice -n 5 .venv/bin/python benchmarks/bench_realistic_planning.py --days 28 --baseline /work/main --repeat 3
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
CONFIG = ROOT / "configs" / "paper-realistic.yaml"


def load_average() -> str:
    """The 1-minute load average and the core count, e.g. '2.31 on 2 cores'."""
    return f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def run_case(days: float, out_dir: str) -> dict[str, Any]:
    """One realistic run in this process; per-window planning CPU, MIP use, gaps and the outcome."""
    import sim
    from sim.api import load_config, run
    from sim.loop import closed_loop

    windows: list[dict[str, Any]] = []
    digest = hashlib.sha256()
    plan = closed_loop.Planner.plan

    def timed(self, ctx):
        tic = time.process_time()
        schedule = plan(self, ctx)
        cpu = time.process_time() - tic
        windows.append({"cpu": cpu, "mip": schedule.backend.endswith("highs"), "support": schedule.backend.endswith("support"),
                        "gap": schedule.gap})
        digest.update(schedule.allocation.tobytes())
        return schedule

    closed_loop.Planner.plan = timed
    config = load_config(CONFIG, overrides={"run.duration_days": days, "run.output_dir": out_dir})
    gap = config.planner.mip_rel_gap
    o = run(config).summary["overall"]
    return {
        "code": str(Path(sim.__file__).resolve().parents[1]),
        "windows": len(windows),
        "cpu": sum(w["cpu"] for w in windows),
        "mip": sum(w["mip"] for w in windows),
        "mip_cpu": sum(w["cpu"] for w in windows if w["mip"]),
        "support": sum(w["support"] for w in windows),
        "support_cpu": sum(w["cpu"] for w in windows if w["support"]),
        "short": sum(w["gap"] is None or w["gap"] > gap + 1e-9 for w in windows),
        "max_gap": max((w["gap"] for w in windows if w["gap"] is not None), default=float("nan")),
        "sigma_mean": o["worst_pos_sigma_km_mean"],
        "custody": o["min_custody_fraction"],
        "schedules": digest.hexdigest()[:16],
    }


def in_child(code: Path, days: float, out_dir: str) -> dict[str, Any]:
    """Run :func:`run_case` in a fresh interpreter with ``code`` first on PYTHONPATH."""
    env = dict(os.environ, PYTHONPATH=str(code))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--case", f"{days}", "--out", out_dir]
    before = load_average()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True, cwd=code)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    row["load"] = f"{before} -> {load_average()}"
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=3.0, help="mission days")
    parser.add_argument("--baseline", type=Path, help="another checkout to run beside this one (e.g. /work/main)")
    parser.add_argument("--out", default="/tmp/bench_realistic_planning", help="runs' output directory")
    parser.add_argument("--repeat", type=int, default=1, help="runs of each code, interleaved")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # internal: DAYS
    args = parser.parse_args()
    if args.repeat < 1:
        parser.error(f"--repeat: must be >= 1, got {args.repeat}")
    if args.case:
        print(json.dumps(run_case(float(args.case), args.out)))
        return
    codes = ([args.baseline.resolve()] if args.baseline else []) + [ROOT]
    print(f"realistic run ({CONFIG.name}), {args.days:g} days, planning CPU (process time)")
    head = (f"{'code':<28} {'CPU s':>7} {'windows':>7} {'MIP':>4} {'MIP CPU s':>9} {'supp':>4} {'supp CPU s':>10} "
            f"{'short':>5} {'max gap':>8} "
            f"{'sigma mean km':>13} {'custody':>8} {'schedules':>16}  load")
    print(head)
    print("-" * len(head))
    rows: list[list[dict[str, Any]]] = [[] for _ in codes]
    for rep in range(args.repeat):
        # the order alternates (baseline first, then this code first, ...), so that neither code always
        # meets the machine in the same state
        for idx in range(len(codes)) if rep % 2 == 0 else reversed(range(len(codes))):
            r = in_child(codes[idx], args.days, args.out)
            rows[idx].append(r)
            print(f"{r['code']:<28} {r['cpu']:>7.2f} {r['windows']:>7d} {r['mip']:>4d} {r['mip_cpu']:>9.2f} "
                  f"{r['support']:>4d} {r['support_cpu']:>10.2f} {r['short']:>5d} "
                  f"{r['max_gap']:>8.2%} {r['sigma_mean']:>13.4f} {r['custody']:>8.1%} {r['schedules']:>16}  {r['load']}",
                  flush=True)
    for runs in rows:
        if len({r["schedules"] for r in runs}) > 1:
            print(f"warning: {runs[0]['code']} planned different schedules across repeats (it should not)")
        if len(runs) > 1:
            # the same schedules' CPU spans tens of percent on a shared machine; the fastest run is the
            # one the machine disturbed least, the median the typical one
            cpus = [r["cpu"] for r in runs]
            print(f"{runs[0]['code']}: planning CPU fastest {min(cpus):.2f} s, median {statistics.median(cpus):.2f} s"
                  f" of {len(cpus)} runs of the same schedules")
    if len(rows) == 2:
        same = rows[0][0]["schedules"] == rows[1][0]["schedules"]
        ratios = [b["cpu"] / a["cpu"] for a, b in zip(*rows)]
        print(f"same schedules: {same}; planning CPU this / baseline per pair {', '.join(f'{q:.2f}' for q in ratios)}"
              f" (median {statistics.median(ratios):.2f})")
    print("aim: planning < 30 CPU-s on the 28-day run, no window short of the gap")


if __name__ == "__main__":
    main()
