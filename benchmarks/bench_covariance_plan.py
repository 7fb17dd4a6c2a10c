"""Per-window cost of the covariance-aware plan, part by part, and its share of a closed-loop run.

Runs the paper scenario (configs/paper.yaml, 3 x 7 x 60 windows) for ``--days`` with each covariance
policy and prints the CPU time (``process_time``, the figure to read on a loaded machine) per window of
the plan's parts: the slot greedy (with the n_min repair), Frank-Wolfe, the local search, the rest
(rounding candidates, target restriction, the result), and the whole plan; then the planning share of
the loop (planning CPU / loop CPU, the world built outside) and the run's worst_pos_sigma_km_mean.

With ``--baseline REV`` the same runs go first on the code of git revision ``REV`` (exported to a
temporary folder), side by side with the working tree, each in its own process; ``after/before`` is
the ratio of the plan's CPU per window.

    .venv/bin/python benchmarks/bench_covariance_plan.py [--days 28] [--baseline main]
        [--policies predictive-minmax-position,predictive-position]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
POLICIES = ("predictive-minmax-position", "predictive-position")
PARTS = ("greedy", "frank-wolfe", "local search", "rest", "plan")


def measure(policy: str, days: float) -> dict[str, float]:
    """CPU seconds of the plan's parts summed over the windows of one run, the loop's CPU, the outcome."""
    import sim  # noqa: F401  (first: it pins the BLAS kernels before numpy loads them)
    import policies.myopic as myopic
    import policies.predictive_covariance as pc
    import sim.loop.closed_loop as closed_loop
    from sim.api import build_scenario, load_config, run

    cpu = dict.fromkeys(("greedy", "frank-wolfe", "local search", "plan"), 0.0)

    def timed(part: str, fn):
        def wrapper(*args, **kwargs):
            t0 = time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                cpu[part] += time.process_time() - t0
        return wrapper

    # the greedy's n_min repair is the first repair_min_looks call of a plan; the rounding's are elsewhere
    pc.incremental_greedy = timed("greedy", pc.incremental_greedy)
    pc.repair_min_looks = timed("greedy", myopic.repair_min_looks)
    pc.frank_wolfe = timed("frank-wolfe", pc.frank_wolfe)
    pc.local_search = timed("local search", pc.local_search)
    closed_loop.Planner.plan = timed("plan", closed_loop.Planner.plan)
    cfg = load_config(REPO / "configs" / "paper.yaml", overrides={
        "run.duration_days": days, "planner.policy": policy, "run.recording": False, "run.figures": False})
    scenario = build_scenario(cfg)
    t0 = time.process_time()
    result = run(scenario)
    cpu["loop"] = time.process_time() - t0
    cpu["rest"] = cpu["plan"] - cpu["greedy"] - cpu["frank-wolfe"] - cpu["local search"]
    cpu["windows"] = float(len(result.loop.planner))
    cpu["worst_pos_sigma_km_mean"] = float(result.summary["overall"]["worst_pos_sigma_km_mean"])
    return cpu


def in_process(root: Path, policy: str, days: float) -> dict[str, float]:
    """:func:`measure` in a fresh niced process on the code under ``root``."""
    env = dict(os.environ, PYTHONPATH=str(root))
    cmd = ["nice", "-n", "5", sys.executable, str(Path(__file__).resolve()), "--worker", policy, "--days", str(days)]
    out = subprocess.run(cmd, cwd=root, env=env, capture_output=True, text=True, check=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def export(rev: str, into: Path) -> Path:
    """The tree of git revision ``rev`` written under ``into``."""
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(REPO), "archive", "-o", str(archive), rev], check=True)
    with tarfile.open(archive) as tar:
        tar.extractall(into / "tree", filter="data")
    return into / "tree"


def row(label: str, m: dict[str, float]) -> str:
    n = m["windows"]
    cells = " ".join(f"{1e3 * m[p] / n:>12.1f}" for p in PARTS)
    return (f"  {label:<8} {cells} {100 * m['plan'] / m['loop']:>9.1f}% {1e3 * (m['loop'] - m['plan']) / n:>9.1f} "
            f"{m['worst_pos_sigma_km_mean']:>12.6f}  {os.getloadavg()[0]:.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=28.0)
    parser.add_argument("--policies", default=",".join(POLICIES))
    parser.add_argument("--baseline", default=None, help="git revision to compare with (e.g. main)")
    parser.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        print(json.dumps(measure(args.worker, args.days)))
        return
    print(f"paper.yaml, {args.days} days; CPU ms a window (process_time), plan share = planning CPU / loop CPU")
    print(f"  {'code':<8} " + " ".join(f"{p:>12}" for p in PARTS) + f" {'plan share':>10} {'rest of loop':>9} "
          f"{'worst sig km':>12}  load")
    with tempfile.TemporaryDirectory() as tmp:
        base = export(args.baseline, Path(tmp)) if args.baseline else None
        for policy in args.policies.split(","):
            print(policy, flush=True)
            before = None
            if base is not None:
                before = in_process(base, policy, args.days)
                print(row(args.baseline[:8], before), flush=True)
            after = in_process(REPO, policy, args.days)
            print(row("current", after), flush=True)
            if before is not None:
                ratio = (after["plan"] / after["windows"]) / (before["plan"] / before["windows"])
                print(f"  after/before plan CPU a window: {ratio:.2f}", flush=True)


if __name__ == "__main__":
    main()
