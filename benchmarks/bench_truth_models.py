"""Truth-model benchmark: the paper scenario under each truth model x filter with the tuned process noise
(``accel_psd_m2_s3: auto``): share of (run, target) pairs whose time-averaged NEES at the update times is in
the 95% chi-square(6) band, the worst such average, worst-target position 1-sigma and true error at the end,
wall time per run and of its filtering (the filters differ most there: the UKF integrates 13 sigma points
per prediction).

    .venv/bin/python benchmarks/bench_truth_models.py [--truth cr3bp,bcr4bp] [--kinds ekf,ukf] [--seeds 0,1,2]
        [--days 2] [--policy predictive-maxmin]

or the same table from a finished campaign over that grid (the 28-day study, configs/campaign-truth-models.yaml):

    .venv/bin/python benchmarks/bench_truth_models.py --campaign runs/campaign-truth-models [more folders]
        [--common-seeds] [--auto-psd bcr4bp=1e-5]

(one row per truth model x filter x PSD; ``--common-seeds`` keeps only the seed indices every cell has).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from consistency import HEADER, measure_cell, summarise_campaign  # noqa: E402

from sim.config.schema import TUNED_PROCESS_NOISE_M2_S3  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truth", default="cr3bp,bcr4bp")
    parser.add_argument("--kinds", default="ekf,ukf")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--days", type=float, default=2.0)
    parser.add_argument("--policy", default="predictive-maxmin")
    parser.add_argument("--campaign", type=Path, nargs="+",
                        help="summarise these finished campaign folders (pooled) instead of running")
    parser.add_argument("--common-seeds", action="store_true",
                        help="with --campaign: only the seed indices finished in every cell (paired cells)")
    parser.add_argument("--auto-psd", default="", metavar="TRUTH=PSD,...",
                        help="with --campaign: what accel_psd_m2_s3: auto meant when the runs were made (default: today's)")
    args = parser.parse_args()
    if args.campaign is not None:
        print(HEADER)
        auto = {k: float(v) for k, v in (item.split("=") for item in args.auto_psd.split(",") if item)}
        for cell in summarise_campaign(*args.campaign, common_seeds=args.common_seeds, auto_psd=auto):
            print(cell.row())
        return
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"paper scenario, {args.days} days, seeds {seeds}, {args.policy}; load {os.getloadavg()[0]:.1f}")
    print(HEADER, flush=True)
    for truth in args.truth.split(","):
        for kind in args.kinds.split(","):
            cell = measure_cell(truth, kind, TUNED_PROCESS_NOISE_M2_S3[truth], seeds, args.days, args.policy)
            print(cell.row(), f"load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
