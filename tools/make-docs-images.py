#!/usr/bin/env python
"""Regenerate every image under ``docs/`` (the README's pictures) from short runs of the shipped configs.

    .venv/bin/python tools/make-docs-images.py [--keep DIR]

Runs, each into a scratch folder (kept under ``--keep`` if given):

- ``cislunar run configs/paper.yaml --set run.duration_days=2``: the orbits, the uncertainty plot, the
  allocation heatmap (a run longer than the look-by-look chart's span), and the viewer screenshot at
  mission day 1 (``tools/screenshots.py``: the real rerun viewer, headless);
- the same for half a day: the look-by-look allocation chart;
- ``configs/paper-realistic.yaml`` for half a day: the visibility chart;
- ``cislunar analyze deformation``: the information-bounds figure;
- a 3-policy x 3-seed campaign of 6-h runs and ``cislunar compare``: one per-metric figure and the
  worst-sigma bands.

Takes a few minutes on two cores; skips the screenshot (with the reason) where the viewer cannot start.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"


def cislunar(*args: str) -> None:
    """Run ``cislunar ARGS`` with this python (fail loudly: the docs must not silently go stale)."""
    print("+ cislunar " + " ".join(args), flush=True)
    subprocess.run([sys.executable, "-m", "sim.cli", *args], check=True, cwd=ROOT, stdout=subprocess.DEVNULL)


def copy(source: Path, name: str) -> None:
    shutil.copyfile(source, DOCS / name)
    print(f"  docs/{name}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--keep", type=Path, default=None, help="keep the scratch runs in this folder")
    args = parser.parse_args()
    DOCS.mkdir(exist_ok=True)
    tic = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="cislunar-docs-") as scratch:
        work = args.keep or Path(scratch)
        work.mkdir(parents=True, exist_ok=True)
        two_days, half_day, realistic = work / "paper-2d", work / "paper-0.5d", work / "realistic-0.5d"
        cislunar("run", "configs/paper.yaml", "--set", "run.duration_days=2", "--out", str(two_days), "--force")
        copy(two_days / "orbits.png", "orbits.png")
        copy(two_days / "uncertainty.png", "uncertainty.png")
        copy(two_days / "allocation-predictive-maxmin.png", "allocation-heatmap.png")
        cislunar("run", "configs/paper.yaml", "--set", "run.duration_days=0.5", "--no-recording",
                 "--out", str(half_day), "--force")
        copy(half_day / "allocation-predictive-maxmin.png", "allocation-looks.png")
        cislunar("run", "configs/paper-realistic.yaml", "--set", "run.duration_days=0.5", "--no-recording",
                 "--out", str(realistic), "--force")
        copy(realistic / "visibility.png", "visibility.png")
        deformation = work / "deformation"
        cislunar("analyze", "deformation", "--target", "7", "--out", str(deformation))
        for png in sorted(deformation.glob("*.png")):
            copy(png, f"deformation-{png.name}")
        campaign = work / "campaign.yaml"
        campaign.write_text(
            f"name: docs-campaign\nbase: {ROOT / 'configs' / 'paper.yaml'}\nseed: 7\n"
            "overrides: {run.duration_days: 0.25, run.recording: false, run.figures: false}\n"
            "sweep:\n  policies: [myopic, predictive-max, predictive-maxmin]\n  seeds: 3\n"
        )
        cislunar("campaign", str(campaign), "--out", str(work / "campaign"))
        cislunar("compare", str(work / "campaign"))
        copy(work / "campaign" / "compare" / "box-min_trace.png", "compare-min_trace.png")
        copy(work / "campaign" / "compare" / "box-worst_pos_sigma_km.png", "compare-worst_pos_sigma_km.png")
        copy(work / "campaign" / "compare" / "worst-sigma-bands.png", "compare-worst-sigma-bands.png")
        print("+ tools/screenshots.py (the rerun viewer, headless)", flush=True)
        shots = subprocess.run([sys.executable, str(ROOT / "tools" / "screenshots.py"), str(two_days), "--days", "1",
                                "--out", str(work / "shots")], cwd=ROOT)
        if shots.returncode == 0:
            copy(work / "shots" / "view-1d.png", "viewer.png")
        else:
            print("  docs/viewer.png not regenerated (see the reason above)")
    print(f"docs/ regenerated in {time.perf_counter() - tic:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
