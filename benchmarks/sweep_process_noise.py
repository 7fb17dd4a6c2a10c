"""Process-noise sweep: consistency and accuracy of the paper scenario's filters against the PSD of
their white-acceleration noise, for each truth model (the filters always predict with the CR3BP).

    .venv/bin/python benchmarks/sweep_process_noise.py [--truth cr3bp,bcr4bp] [--psd 0,1e-12,...]
        [--seeds 0,1,2] [--days 2] [--kind ekf] [--policy predictive-maxmin]

Prints one markdown row per (truth, PSD): the share of (run, target) pairs whose time-averaged NEES
at the update times lies in the 95% chi-square(6) band, the worst and mean of those averages, the
worst-target position 1-sigma and true error at the end, the wall time per run. The shipped defaults
(configs/*.yaml, README) are the smallest PSD whose pairs are all in band.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from consistency import HEADER, measure_cell  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--truth", default="cr3bp,bcr4bp")
    parser.add_argument("--psd", default="0,1e-13,1e-12,1e-11,1e-10,1e-9,1e-8", help="PSDs, m^2/s^3")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--days", type=float, default=2.0)
    parser.add_argument("--kind", default="ekf")
    parser.add_argument("--policy", default="predictive-maxmin")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    print(f"paper scenario, {args.days} days, seeds {seeds}, {args.kind}, {args.policy}; load {os.getloadavg()[0]:.1f}")
    print(HEADER, flush=True)
    for truth in args.truth.split(","):
        for psd in (float(p) for p in args.psd.split(",")):
            print(measure_cell(truth, args.kind, psd, seeds, args.days, args.policy).row(), flush=True)


if __name__ == "__main__":
    main()
