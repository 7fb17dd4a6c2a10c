"""Wall time: what the rerun recording (and the figures) add to a closed-loop run of the paper scenario.

Runs ``configs/paper.yaml`` (3 observers, 7 targets) closed loop once, then writes its
``recording.rrd`` and its figures from the finished result, timing each. The recording is written
after the loop from the result arrays (bulk ``send_columns``, one call per entity), so the run with
recording takes exactly run + recording: the ratio printed is recording / run. Also timed: the
recording of a synthetic trace of the same shape (no loop), a floor independent of the planner.

Run: ``.venv/bin/python benchmarks/bench_recording.py [--days 10] [--policy predictive-maxmin]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from trace_fakes import synthetic_trace  # noqa: E402

from sim.api import load_config, run  # noqa: E402
from sim.records.figures import write_figures  # noqa: E402
from sim.records.recording import write_recording  # noqa: E402
from sim.records.visuals import run_trace  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--days", type=float, default=10.0, help="mission duration, days (paper.yaml: 10)")
    parser.add_argument("--policy", default="predictive-maxmin")
    args = parser.parse_args()
    config = load_config("configs/paper.yaml", overrides={"run.duration_days": args.days, "planner.policy": args.policy})

    tic = time.perf_counter()
    result = run(config)
    run_s = time.perf_counter() - tic
    world, loop = result.scenario.world, result.loop
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        tic = time.perf_counter()
        trace = run_trace(world, loop, args.policy)
        trace_s = time.perf_counter() - tic
        tic = time.perf_counter()
        write_recording(out / "recording.rrd", trace)
        rrd_s = time.perf_counter() - tic
        size_mb = (out / "recording.rrd").stat().st_size / 1e6
        tic = time.perf_counter()
        write_figures(out, trace)
        fig_s = time.perf_counter() - tic
        synthetic = synthetic_trace(steps=loop.steps_done, execute=config.planner.execute_steps)
        tic = time.perf_counter()
        write_recording(out / "synthetic.rrd", synthetic)
        synth_s = time.perf_counter() - tic

    m, n, k = len(world.observers), len(world.targets), loop.steps_done
    rec_s = trace_s + rrd_s
    print(f"paper scenario, policy {args.policy}: M={m} N={n} steps={k} windows={len(loop.planner)} "
          f"looks={int(loop.allocation.sum())}")
    print(f"{'part':<34} {'wall s':>9} {'/ run':>8}")
    rows = [
        ("closed-loop run (no recording)", run_s),
        ("trace from result (incl. info)", trace_s),
        ("recording.rrd write", rrd_s),
        ("recording total", rec_s),
        ("figures (3 PNG)", fig_s),
        ("recording of synthetic trace", synth_s),
    ]
    for name, value in rows:
        print(f"{name:<34} {value:>9.3f} {value / run_s:>8.2%}")
    print(f"recording.rrd size: {size_mb:.1f} MB")
    print(f"run with recording / without: {(run_s + rec_s) / run_s:.4f} (target < 1.10)")
    print(f"run with recording and figures / without: {(run_s + rec_s + fig_s) / run_s:.4f}")


if __name__ == "__main__":
    main()
