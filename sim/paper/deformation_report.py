"""Compose the deformation analysis: compute (a), (b), (c), build the figures, write PNGs and a summary.

Inputs are explicit states (any orbits); the ``cislunar analyze deformation`` command feeds it from the
orbit catalog. Units: TU, LU, rad inside; the summary also gives the physical inputs it was called with.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from sim.paper.deformation import (
    DeformationSeries,
    InformationSeries,
    SampleCloud,
    deformation_series,
    information_series,
    sample_cloud,
)
from sim.paper.figures import plot_deformation, plot_information_bounds, plot_sample_cloud
from sim.kernels.propagate import propagate_state
from sim.records.runfolder import save_figure_atomic, write_json_atomic

FIGURE_FILES: dict[str, str] = {
    "deformation": "deformation-sigma-max.png",
    "samples": "deformation-samples.png",
    "bounds": "information-bounds.png",
}


@dataclass(frozen=True)
class DeformationSetup:
    """What to analyse: one target and M observers at epoch ``t0`` (TU), on a decision grid.

    Attributes:
        target_label: e.g. ``"target 7 (Dragonfly Northern)"``; target_state0: ``(6,)`` at t0.
        observer_labels: M names; observer_states0: ``(M, 6)`` at t0.
        steps, exposure_tu, buffer_tu: the decision grid; t_L = t0 + steps (dt + eps).
        sigma_rad: angle noise; samples, sample_sigma: the Monte Carlo cloud at t_L (nondimensional).
        series_points: resolution of the deformation curve.
    """

    target_label: str
    target_state0: np.ndarray
    observer_labels: tuple[str, ...]
    observer_states0: np.ndarray
    t0: float
    steps: int
    exposure_tu: float
    buffer_tu: float
    sigma_rad: float
    samples: int
    sample_sigma: float
    series_points: int = 801

    @property
    def t_ref(self) -> float:
        """Evaluation time t_L, TU."""
        return self.t0 + self.steps * (self.exposure_tu + self.buffer_tu)


@dataclass(frozen=True)
class DeformationResults:
    """The three computed parts of the analysis."""

    series: DeformationSeries
    cloud: SampleCloud
    info: InformationSeries


def snapshot_times(series: DeformationSeries) -> np.ndarray:
    """Four snapshot times ``(4,)``: quarter points back to the window start, the nearest one moved to the peak."""
    horizon = series.t_ref - series.times[0]
    snaps = series.t_ref - horizon * np.array([1.0, 0.75, 0.5, 0.25])
    t_peak = series.times[int(np.argmax(series.cgt_max))]
    snaps[int(np.argmin(np.abs(snaps - t_peak)))] = t_peak
    return np.sort(snaps)


def compute(setup: DeformationSetup, rng: np.random.Generator) -> DeformationResults:
    """Run parts (a), (b), (c)."""
    t_ref = setup.t_ref
    state_ref, _ = propagate_state(setup.target_state0, t_ref, setup.t0, stm=False)
    series = deformation_series(state_ref, t_ref, np.linspace(setup.t0, t_ref, setup.series_points))
    cloud = sample_cloud(state_ref, t_ref, snapshot_times(series), setup.samples, setup.sample_sigma, rng)
    info = information_series(
        setup.observer_states0, setup.target_state0, setup.t0, setup.steps, setup.exposure_tu, setup.buffer_tu,
        setup.sigma_rad,
    )
    return DeformationResults(series, cloud, info)


def build_figures(setup: DeformationSetup, results: DeformationResults) -> dict[str, Figure]:
    """The three figures keyed as :data:`FIGURE_FILES`."""
    return {
        "deformation": plot_deformation(results.series, f"Deformation backward from $t_L$, {setup.target_label}"),
        "samples": plot_sample_cloud(
            results.cloud, results.series.t_ref, f"{setup.samples} samples from $t_L$, {setup.target_label}"
        ),
        "bounds": plot_information_bounds(
            results.info, list(setup.observer_labels), f"Projected information and Theorem 1, {setup.target_label}"
        ),
    }


def summarize(setup: DeformationSetup, results: DeformationResults) -> dict:
    """Plain-JSON summary: deformation peak, Monte Carlo spread vs the linear CGT prediction, bound checks."""
    series, cloud, info = results.series, results.cloud, results.info
    peak = int(np.argmax(series.cgt_max))
    spread = np.std(cloud.projections, axis=1) / cloud.linear_std
    tight = info.lower / info.sigma_max
    return {
        "target": setup.target_label,
        "t0_tu": setup.t0,
        "t_L_tu": setup.t_ref,
        "steps": setup.steps,
        "deformation_peak": {"t_minus_t_L_tu": float(series.times[peak] - series.t_ref),
                             "sigma_max": float(series.cgt_max[peak])},
        "deformation_at_window_start": float(series.cgt_max[0]),
        "samples": {
            "count": setup.samples,
            "sigma0": setup.sample_sigma,
            "snapshot_t_minus_t_L_tu": [float(t - series.t_ref) for t in cloud.times],
            "spread_over_linear_e1": [float(v) for v in spread[:, 0]],
            "spread_over_linear_e2": [float(v) for v in spread[:, 1]],
        },
        "theorem1": {
            label: {
                "lower_violations": int(np.sum(info.lower[i] > info.sigma_max[i] * (1 + 1e-10))),
                "upper_violations": int(np.sum(info.sigma_max[i] > info.upper[i] * (1 + 1e-10))),
                "lower_over_sigma_max_median": float(np.median(tight[i])),
                "lower_over_sigma_max_min": float(np.min(tight[i])),
                "t_of_max_information_tu": float(info.times[int(np.argmax(info.sigma_max[i]))]),
            }
            for i, label in enumerate(setup.observer_labels)
        },
    }


def write_report(setup: DeformationSetup, rng: np.random.Generator, out_dir: Path) -> dict:
    """Compute, save the PNGs and ``summary.json`` into ``out_dir``; return the summary (with file names)."""
    results = compute(setup, rng)
    figures = build_figures(setup, results)
    out_dir.mkdir(parents=True, exist_ok=True)
    for key, fig in figures.items():
        save_figure_atomic(fig, out_dir / FIGURE_FILES[key], dpi=120)
    summary = summarize(setup, results)
    summary["files"] = sorted(FIGURE_FILES.values()) + ["summary.json"]
    write_json_atomic(out_dir / "summary.json", summary)
    return summary
