"""Filter consistency and accuracy of the paper scenario over seeds, for a grid of settings.

One function shared by the process-noise sweep and the truth-model benchmark: each (truth, filter,
PSD) cell runs ``configs/paper.yaml`` for every seed and reports, over the (run, target) pairs, the
time-averaged NEES at the update times (:func:`sim.records.metrics.consistency`): the share of pairs
inside the 95% chi-square(6) band, the worst, the mean; the worst-target position 1-sigma and true
error at the end (km, mean over runs of the worst target); and the wall time per run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.api import build_scenario, load_config, run
from sim.records.metrics import NEES_BAND

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Cell:
    """One setting's figures over its runs."""

    truth: str
    kind: str
    psd_m2_s3: float
    runs: int
    pairs_in_band: float
    worst_nees: float
    mean_nees: float
    worst_sigma_km: float
    worst_err_km: float
    seconds_per_run: float
    filter_seconds_per_run: float

    def row(self) -> str:
        return (
            f"| {self.truth} | {self.kind} | {self.psd_m2_s3:.2g} | {self.runs} | {self.pairs_in_band:.1%} | "
            f"{self.worst_nees:.3g} | {self.mean_nees:.3g} | {self.worst_sigma_km:.3g} | {self.worst_err_km:.3g} | "
            f"{self.seconds_per_run:.0f} | {self.filter_seconds_per_run:.0f} |"
        )


HEADER = (
    "| truth | filter | PSD m^2/s^3 | runs | pairs in band | worst avg NEES | mean avg NEES | worst-target 1-sigma km "
    "| worst-target error km | s per run | filter s per run |\n|---|---|---|---|---|---|---|---|---|---|---|"
)


def measure_cell(truth: str, kind: str, psd_m2_s3: float, seeds: list[int], days: float, policy: str) -> Cell:
    """Run every seed of one setting and summarise it."""
    summaries, walls, filtering = [], [], []
    for seed in seeds:
        overrides = {
            "run.duration_days": days, "run.seed": seed, "truth.dynamics": truth, "estimator.kind": kind,
            "planner.policy": policy, "run.recording": False, "run.figures": False,
        }
        overrides["estimator.process_noise"] = None if psd_m2_s3 == 0 else {"accel_psd_m2_s3": psd_m2_s3}
        cfg = load_config(REPO / "configs" / "paper.yaml", overrides=overrides)
        tic = time.perf_counter()
        result = run(build_scenario(cfg))
        walls.append(time.perf_counter() - tic)
        filtering.append(result.timings.get("filtering_s", np.nan))
        summaries.append(result.summary)
    return summarise(truth, kind, psd_m2_s3, summaries, walls, filtering)


def summarise(
    truth: str, kind: str, psd_m2_s3: float, summaries: list[dict], walls: list[float], filtering: list[float]
) -> Cell:
    """One cell's figures from its runs' ``summary.json`` contents and wall / filtering seconds."""
    low, high = NEES_BAND
    nees = [r["nees_update_mean"] for s in summaries for r in s["targets"].values() if r["nees_update_mean"] is not None]
    arr = np.array(nees)
    return Cell(
        truth, kind, psd_m2_s3, len(summaries), float(np.mean((arr >= low) & (arr <= high))), float(arr.max()),
        float(arr.mean()), float(np.mean([s["overall"]["worst_pos_sigma_km"] for s in summaries])),
        float(np.mean([s["overall"]["worst_pos_err_km"] for s in summaries])), float(np.mean(walls)),
        float(np.mean(filtering)),
    )


def summarise_campaign(*roots: Path, common_seeds: bool = False, auto_psd: dict[str, float] | None = None) -> list[Cell]:
    """Cells of finished campaign folders (pooled) whose grid is ``truth.dynamics`` x ``estimator.kind``, one per
    (truth, filter, PSD) (the PSD read from each run's config; ``auto``: ``auto_psd``'s value for the truth
    model if given, for runs made when the tuned value was another, else today's tuned one);
    ``common_seeds``: only the seed indices finished in every cell, so the cells pair run by run."""
    import json

    from sim.config.loading import read_yaml
    from sim.config.schema import TUNED_PROCESS_NOISE_M2_S3

    runs: dict[tuple[str, str, float], dict[int, Path]] = {}
    for folder in sorted(p for root in roots for p in root.iterdir() if (p / "summary.json").is_file()):
        spec = json.loads((folder / "run.json").read_text())
        truth, kind = spec["grid"]["truth.dynamics"], spec["grid"]["estimator.kind"]
        noise = (read_yaml(folder / "run-config.yaml").get("estimator", {}) or {}).get("process_noise") or {}
        psd = noise.get("accel_psd_m2_s3", 0.0)
        psd = {**TUNED_PROCESS_NOISE_M2_S3, **(auto_psd or {})}[truth] if psd == "auto" else float(psd)
        runs.setdefault((truth, kind, psd), {})[spec["seed_index"]] = folder
    keep = set.intersection(*(set(r) for r in runs.values())) if common_seeds and runs else None
    cells = []
    for (truth, kind, psd), by_seed in sorted(runs.items(), key=lambda item: (item[0][0] != "cr3bp", *item[0])):
        summaries, walls, filtering = [], [], []
        for index in sorted(by_seed if keep is None else keep):
            folder = by_seed[index]
            timings = json.loads((folder / "timings.json").read_text())
            summaries.append(json.loads((folder / "summary.json").read_text()))
            walls.append(timings["total_s"])
            filtering.append(timings["filtering_s"])
        cells.append(summarise(truth, kind, psd, summaries, walls, filtering))
    return cells
