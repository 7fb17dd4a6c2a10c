"""Closed-loop scaling: M observers x N targets for 1 day with predictive-max and predictive-maxmin (and the
realistic scenario at 3x7), then the 28-day paper run's loop against its aims.

Each case runs in a fresh process (so its peak memory is its own) and prints one row: wall time of the
run (world built + loop), the loop's timings breakdown, peak resident memory, and the windows short of
the requested gap (planner.mip_rel_gap; a window without a certified gap counts as short). 3x7 is the
paper's scenario (configs/paper.yaml); larger sizes take catalog orbits in turn, each at a random
phase of its period (seeded, so every run of the script sees the same scenario). Planning settings
are the config's (W = 60, E = 20).

The paper-run part runs configs/paper.yaml for 28 days and times the loop alone (the world is built
first; imports, files, recording and figures are outside), against the aims: loop < 10 s on an idle
machine, filtering within 2x a bare numpy per-update EKF (one filterpy-free predict + Joseph update per
look on single vectors) timed in the same process on the run's own number of updates.

    .venv/bin/python benchmarks/bench_scaling.py                      # everything (minutes)
    .venv/bin/python benchmarks/bench_scaling.py --sizes 3x7,6x30 --days 1 --no-paper
    .venv/bin/python benchmarks/bench_scaling.py --sizes 10x100 --policies predictive-maxmin --lns-rounds 0,40 \
        --no-realistic --no-paper                                     # max-min with and without the LNS
    .venv/bin/python benchmarks/bench_scaling.py --only-paper --paper-days 28
    nice -n 5 .venv/bin/python benchmarks/bench_scaling.py --sizes 20x200 --days 28 --policies predictive-max \
        --no-realistic --no-paper                                     # the 28-day scale aim (< 10 min, < 1 GB)

The machine's load is printed (``uptime``) beside every row: compare rows of one invocation only.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
SIZES = ("3x7", "6x30", "10x100", "20x200")
POLICIES = ("predictive-max", "predictive-maxmin")
PHASE_SEED = 20261216


def load_average() -> str:
    """The 1-minute load average and the core count, e.g. '2.31 on 2 cores'."""
    return f"{os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


def sized_scenario(m: int, n: int) -> dict[str, Any]:
    """The scenario section of an M x N run: catalog orbits in turn, each at a seeded random phase."""
    from sim.orbits.catalog import load_catalog
    from sim.orbits.sampling import scenario_section

    return scenario_section(load_catalog(), m, n, PHASE_SEED)


def config_for(size: str, policy: str, days: float, realistic: bool, lns_rounds: int | None = None, backend: str = "") -> Any:
    """The run config of one case: the shipped config with its planner options kept (its HiGHS backend
    among them) unless ``backend`` names another; ``lns_rounds`` (None: the policy's default) is added to
    them for predictive-maxmin."""
    from sim.api import load_config

    path = ROOT / "configs" / ("paper-realistic.yaml" if realistic else "paper.yaml")
    overrides: dict[str, Any] = {"run.duration_days": days, "planner.policy": policy,
                                 "run.recording": False, "run.figures": False}
    # set inside planner.options: setting the mapping itself would drop the config's other options
    if lns_rounds is not None and policy == "predictive-maxmin":
        overrides["planner.options.lns_rounds"] = lns_rounds
    if backend:
        overrides["planner.options.backend"] = backend
    if size != "3x7":
        m, n = (int(v) for v in size.split("x"))
        overrides["scenario"] = sized_scenario(m, n)
    return load_config(path, overrides=overrides)


def short_windows(planner: tuple, requested_gap: float) -> tuple[int, float | None, float | None]:
    """Windows whose certified gap exceeds ``requested_gap`` (or have none), their median gap and the
    largest gap of all windows (None when no window has one)."""
    gaps = [rec.gap for rec in planner]
    short = [g for g in gaps if g is None or g > requested_gap * (1.0 + 1e-9)]
    finite = [g for g in short if g is not None]
    known = [g for g in gaps if g is not None]
    return len(short), (float(np.median(finite)) if finite else None), (max(known) if known else None)


def run_case(size: str, policy: str, days: float, realistic: bool, lns_rounds: int | None = None, backend: str = "") -> dict[str, Any]:
    """One closed-loop run in this process; the numbers of one table row."""
    from sim.api import build_scenario, run

    config = config_for(size, policy, days, realistic, lns_rounds, backend)
    tic = time.perf_counter()
    result = run(build_scenario(config))
    wall = time.perf_counter() - tic
    short, median_gap, max_gap = short_windows(result.loop.planner, config.planner.mip_rel_gap)
    return {
        "case": f"{size}{' realistic' if realistic else ''}{f' lns {lns_rounds}' if lns_rounds is not None else ''}{f' {backend}' if backend else ''}",
        "policy": policy, "days": days,
        "wall_s": wall, "timings": result.timings, "windows": len(result.loop.planner),
        "short": short, "median_short_gap": median_gap, "max_gap": max_gap, "requested_gap": config.planner.mip_rel_gap,
        "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        "worst_km": result.summary["overall"]["worst_pos_sigma_km"], "load": load_average(),
        "backends": sorted({rec.backend for rec in result.loop.planner}),
    }


def bare_numpy_ekf_update_s(updates: int, seed: int = 0) -> float:
    """Seconds per look of a bare numpy EKF: Phi P Phi^T, then H, h(x), S, K, the Joseph update on
    single vectors (the kernels' own measure and jacobian), over ``updates`` looks of realistic size."""
    from sim.kernels.measurement import jacobian, measure, noise_covariance
    from sim.orbits.catalog import load_catalog

    cat = load_catalog()
    obs = cat.get("observer", 1).start_state()
    x = cat.get("target", 2).start_state()
    rng = np.random.default_rng(seed)
    phi = np.eye(6) + 1e-3 * rng.standard_normal((6, 6))
    p = np.diag([1e-9] * 3 + [1e-7] * 3)
    r = noise_covariance(1e-5, 1e-3)
    eye = np.eye(6)
    z = measure(obs, x) + 1e-6
    tic = time.perf_counter()
    for _ in range(updates):
        p_prior = phi @ p @ phi.T
        h = jacobian(obs, x)
        s = h @ p_prior @ h.T + r
        k = p_prior @ h.T @ np.linalg.inv(s)
        x_post = x + k @ (z - measure(obs, x))
        i_kh = eye - k @ h
        p = i_kh @ p_prior @ i_kh.T + k @ r @ k.T
        p = 0.5 * (p + p.T) + np.diag([1e-12] * 3 + [1e-10] * 3)  # keep the numbers from shrinking to 0
    _ = x_post
    return (time.perf_counter() - tic) / updates


def run_paper(days: float, kind: str) -> dict[str, Any]:
    """The paper run's loop alone (world built first) with filters of ``kind``, and the bare EKF beside it."""
    from sim.api import build_scenario, load_config
    from sim.loop.closed_loop import ClosedLoop, Planner
    from sim.loop.filter_bank import FilterBank

    config = load_config(ROOT / "configs" / "paper.yaml",
                         overrides={"run.duration_days": days, "run.recording": False, "run.figures": False,
                                    "estimator.kind": kind})
    scenario = build_scenario(config)
    tic = time.perf_counter()
    loop = ClosedLoop(scenario.world, FilterBank(scenario.filters(), scenario.process_noise),
                      Planner(scenario.policy(), scenario.settings.n_min), scenario.settings,
                      scenario.feasibility).run()
    loop_s = time.perf_counter() - tic
    updates = int(loop.allocation.sum())
    bare = bare_numpy_ekf_update_s(updates)
    return {"days": days, "kind": kind, "loop_s": loop_s, "world_s": scenario.build_s, "timings": loop.timings,
            "updates": updates, "bare_update_us": 1e6 * bare, "bare_total_s": bare * updates,
            "short": short_windows(loop.planner, config.planner.mip_rel_gap)[0], "windows": len(loop.planner),
            "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "load": load_average()}


def in_child(args: list[str]) -> dict[str, Any]:
    """Run this script with ``args`` in a fresh process; its last stdout line is the JSON result."""
    proc = subprocess.run([sys.executable, __file__, *args], capture_output=True, text=True, cwd=ROOT)
    if proc.returncode != 0:
        raise RuntimeError(f"case {args} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def print_row(row: dict[str, Any]) -> None:
    t = row["timings"]
    gap = "" if row["median_short_gap"] is None else f" (median {100 * row['median_short_gap']:.2g}%)"
    if row.get("max_gap") is not None:
        gap += f" max gap {100 * row['max_gap']:.2g}%"
    vis = f" vis {t['visibility_s']:.1f}" if "visibility_s" in t else ""
    print(f"{row['case']:<14} {row['policy']:<18} {row['wall_s']:>7.1f} | world {t.get('world_s', 0):5.1f} "
          f"integr {t['integration_s'] - t.get('world_s', 0):5.1f} coeff {t['coefficients_s']:5.1f} "
          f"plan {t['planning_s']:6.1f} filter {t['filtering_s']:5.1f}{vis} | {row['peak_mb']:6.0f} MB | "
          f"short {row['short']}/{row['windows']}{gap} | worst {row['worst_km']:.3g} km | load {row['load']} | "
          f"backends {','.join(row['backends'])}",
          flush=True)


def print_paper(row: dict[str, Any]) -> None:
    t = row["timings"]
    ratio = t["filtering_s"] / row["bare_total_s"]
    print(f"\npaper run, {row['days']:g} days, estimator {row['kind']} (load {row['load']}): loop {row['loop_s']:.1f} s (aim < 10 s idle), "
          f"world built before it in {row['world_s']:.1f} s, peak {row['peak_mb']:.0f} MB")
    print(f"  integration {t['integration_s']:.2f} s, coefficients {t['coefficients_s']:.2f} s, "
          f"planning {t['planning_s']:.2f} s, filtering {t['filtering_s']:.2f} s, "
          f"other {t['total_s'] - t['integration_s'] - t['coefficients_s'] - t['planning_s'] - t['filtering_s']:.2f} s; "
          f"windows short of the gap {row['short']}/{row['windows']}")
    print(f"  filtering {1e6 * t['filtering_s'] / row['updates']:.0f} us per look over {row['updates']} looks; "
          f"bare numpy per-update EKF {row['bare_update_us']:.0f} us -> {row['bare_total_s']:.2f} s; "
          f"ratio {ratio:.2f} (aim <= 2)", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join(SIZES), help="comma-separated MxN")
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--days", type=float, default=1.0, help="mission days of the scaling cases")
    parser.add_argument("--no-realistic", action="store_true", help="skip the realistic 3x7 case")
    parser.add_argument("--no-paper", action="store_true", help="skip the 28-day paper run")
    parser.add_argument("--only-paper", action="store_true", help="only the paper run")
    parser.add_argument("--paper-days", type=float, default=28.0)
    parser.add_argument("--paper-kinds", default="ekf,ekf-filterpy",
                        help="estimator kinds of the paper run (the batched default and its filterpy reference)")
    parser.add_argument("--lns-rounds", default="auto",
                        help="comma-separated lns_rounds of predictive-maxmin, each a case (auto: the policy's default, "
                             "40 rounds where the MIP runs; 0: none)")
    parser.add_argument("--backend", default="", choices=("", "auto", "pyomo", "direct"),
                        help="HiGHS backend of the predictive policies (default: the config's, direct)")
    parser.add_argument("--case", help=argparse.SUPPRESS)  # internal: size:policy:days:realistic:lns_rounds:backend
    parser.add_argument("--paper", help=argparse.SUPPRESS)  # internal: DAYS:KIND
    args = parser.parse_args()
    if args.case:
        size, policy, days, realistic, lns, backend = args.case.split(":")
        print(json.dumps(run_case(size, policy, float(days), realistic == "1", None if lns == "auto" else int(lns), backend)))
        return
    if args.paper is not None:
        days, kind = args.paper.split(":")
        print(json.dumps(run_paper(float(days), kind)))
        return
    if not args.only_paper:
        print(f"closed loop, {args.days:g} day(s), configs/paper.yaml settings; seconds (wall) unless noted")
        print(f"{'case':<14} {'policy':<18} {'wall s':>7} | breakdown, s | peak | windows short of the gap | "
              "worst 1-sigma | load")
        lns_options = args.lns_rounds.split(",")
        cases = [(size, policy, "0", lns) for size in args.sizes.split(",") for policy in args.policies.split(",")
                 for lns in (lns_options if policy == "predictive-maxmin" else ["auto"])]
        if not args.no_realistic:
            cases += [("3x7", policy, "1", "auto") for policy in args.policies.split(",")]
        for size, policy, realistic, lns in cases:
            print_row(in_child(["--case", f"{size}:{policy}:{args.days}:{realistic}:{lns}:{args.backend}"]))
    if not args.no_paper:
        for kind in args.paper_kinds.split(","):
            print_paper(in_child(["--paper", f"{args.paper_days}:{kind}"]))


if __name__ == "__main__":
    main()
