"""Campaign throughput (runs per minute): local pool with 1 and 2 workers, Dask LocalCluster of 2.

A short version of the paper campaign (configs/campaign-paper.yaml): its three policies x 10 seeds,
each run a fraction of a day of the paper scenario. Each configuration runs the whole campaign in a
fresh folder; wall time includes starting the pool or cluster (workers import and load the compiled
integrators once each); 'mean run s' is the mean wall time of one run inside its worker (it grows
when the cores are shared). Prints a table and the ratios: speed-up 1 -> 2 workers (aim >= 1.8) and
the Dask overhead against the local pool of 2 (aim < 10%).

    .venv/bin/python benchmarks/bench_campaign.py [--seeds 10] [--duration-days 0.25]
    .venv/bin/python benchmarks/bench_campaign.py --spin-s 2   # CPU-bound fake runs instead

``--spin-s`` replaces the simulator by a fake run that burns that much CPU (for measuring the
executors alone).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path[:0] = [str(ROOT), str(HERE)]


def spin_run(config: dict, seed: int, policy: str, out_dir: Path) -> dict:
    """A CPU-bound stand-in for a run: ``bench.spin_s`` seconds of CPU, then a tiny summary."""
    end = time.process_time() + float(config["bench"]["spin_s"])
    x = np.ones(256)
    while time.process_time() < end:
        x = np.sqrt(x * x + 1e-9)
    summary = {"targets": {}, "overall": {"worst_pos_sigma_km": float(seed % 97), "policy": policy}}
    (out_dir / "summary.json").write_text(json.dumps(summary))
    return summary


def build(args: argparse.Namespace, out: Path):
    from sim.campaign.spec import Campaign, CampaignSpec, expand
    import yaml

    policies = ["myopic", "predictive-max", "predictive-maxmin"]
    if args.spin_s:
        spec = CampaignSpec.model_validate({
            "base": {"bench": {"spin_s": args.spin_s}}, "runner": "bench_campaign:spin_run",
            "sweep": {"policies": policies, "seeds": args.seeds}})
    else:
        base = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
        spec = CampaignSpec.model_validate({
            "base": base, "seed": 20240601, "sweep": {"policies": policies, "seeds": args.seeds},
            "overrides": {"run.duration_days": args.duration_days,
                          "planner.window_steps": args.window_steps,
                          "planner.execute_steps": args.execute_steps,
                          "run.recording": False, "run.figures": False}})
    runs = expand(spec, spec.base, where="bench")
    return Campaign(name=out.name, root=out, runner=spec.runner, seed=spec.seed, runs=runs, source={})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--duration-days", type=float, default=0.25)
    parser.add_argument("--window-steps", type=int, default=20)
    parser.add_argument("--execute-steps", type=int, default=10)
    parser.add_argument("--spin-s", type=float, default=0.0, help="CPU-bound fake runs of this length")
    args = parser.parse_args()
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT), str(HERE), os.environ.get("PYTHONPATH", "")])

    from sim.campaign.driver import run_campaign

    load_before = os.getloadavg()[0]
    configs = [("local", 1), ("local", 2), ("dask", 2)]
    results: dict[tuple[str, int], tuple[float, int, float]] = {}
    summaries: dict[tuple[str, int], dict[str, str]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-campaign-") as tmp:
        for executor, workers in configs:
            out = Path(tmp) / f"{executor}{workers}"
            campaign = build(args, out)
            start = time.perf_counter()
            result = run_campaign(campaign, executor=executor, workers=workers,
                                  stream=open(os.devnull, "w"))
            wall = time.perf_counter() - start
            run_wall = [json.loads(p.read_text())["wall_s"] for p in out.glob("*/run.json")]
            results[(executor, workers)] = (wall, result.done, float(np.mean(run_wall)))
            summaries[(executor, workers)] = {p.parent.name: p.read_text()
                                              for p in out.glob("*/summary.json")}
            if result.failed:
                print(f"{executor} x{workers}: {len(result.failed)} failed, e.g. "
                      f"{next(iter(result.failed.values()))}")
    what = f"spin {args.spin_s} s fake runs" if args.spin_s else (
        f"paper scenario, {args.duration_days} d, W={args.window_steps}, E={args.execute_steps}")
    n = len(campaign.runs)
    print(f"campaign: 3 policies x {args.seeds} seeds = {n} runs ({what}); cpus: {os.cpu_count()}; "
          f"load average before/after: {load_before:.2f}/{os.getloadavg()[0]:.2f} (other processes "
          "on the machine slow the parallel runs: compare 'mean run s')")
    print(f"{'executor':<10}{'workers':>8}{'wall s':>10}{'runs/min':>10}{'mean run s':>12}{'done':>6}")
    for (executor, workers), (wall, done, mean_run) in results.items():
        print(f"{executor:<10}{workers:>8}{wall:>10.1f}{60 * done / wall:>10.2f}{mean_run:>12.2f}{done:>6}")
    w1, w2, d2 = (results[c][0] for c in configs)
    print(f"speed-up local 1 -> 2 workers: {w1 / w2:.2f}x (aim >= 1.8)")
    print(f"dask overhead vs local x2: {100 * (d2 / w2 - 1):+.1f}% (aim < 10%)")
    same = summaries[("local", 1)] == summaries[("local", 2)] == summaries[("dask", 2)]
    print(f"identical summaries across executors: {same}")


if __name__ == "__main__":
    main()
