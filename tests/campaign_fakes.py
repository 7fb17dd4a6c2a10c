"""Fake run functions for the campaign tests: the ``execute_run`` seam without the simulator.

``fake_run`` reads its knobs from the config's ``fake`` section: ``sleep_s`` (wall time to
spend), ``fail_policies`` (policies that raise), ``offset`` (added to every uncertainty, so a grid
over it changes results). Results are a deterministic function of (config, seed, policy), with the
policy entering as a fixed factor so that paired differences across policies are exact.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

POLICY_FACTOR = {"myopic": 1.0, "predictive-max": 0.8, "predictive-maxmin": 0.5, "boom": 1.0}
TARGETS = ("t1", "t2", "t3")
STEPS = 20


def fake_run(config: dict, seed: int, policy: str, out_dir: Path) -> dict:
    """Write summary.json, timings.json and metrics.csv like a closed-loop run; return the summary."""
    knobs = config.get("fake", {})
    time.sleep(float(knobs.get("sleep_s", 0.0)))
    if policy in knobs.get("fail_policies", []):
        raise RuntimeError(f"injected failure for policy {policy}")
    rng = np.random.default_rng(seed)
    factor = POLICY_FACTOR.get(policy, 1.0)
    base = rng.uniform(1.0, 2.0, size=len(TARGETS)) + float(knobs.get("offset", 0.0))
    decay = np.exp(-np.arange(STEPS) / 5.0)
    sigma = factor * base[None, :] * (1.0 + 9.0 * decay[:, None])  # (STEPS, N)
    targets = {
        t: {"pos_sigma_km": float(sigma[-1, j]), "vel_sigma_mps": float(sigma[-1, j] / 10),
            "pos_err_km": float(abs(rng.normal()) * sigma[-1, j]), "nees_mean": float(6 + rng.normal()),
            "looks": int(10 + j), "custody_fraction": float(1.0 / (1.0 + factor * base[j])),
            "info_trace": float(1e6 / (factor * base[j]))}
        for j, t in enumerate(TARGETS)
    }
    vals = list(targets.values())
    summary = {"targets": targets, "overall": {
        "worst_pos_sigma_km": max(v["pos_sigma_km"] for v in vals),
        "mean_pos_sigma_km": float(np.mean([v["pos_sigma_km"] for v in vals])),
        "worst_pos_err_km": max(v["pos_err_km"] for v in vals),
        "nees_mean": float(np.mean([v["nees_mean"] for v in vals])),
        "min_custody_fraction": min(v["custody_fraction"] for v in vals),
        "sum_trace": sum(v["info_trace"] for v in vals),
        "min_trace": min(v["info_trace"] for v in vals),
        "max_sigma_max": max(v["info_trace"] for v in vals) / 2,
        "min_sigma_max": min(v["info_trace"] for v in vals) / 2}}
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True))
    timings = {"planning_s": 0.01 * factor, "total_s": 0.1, "omp_threads": os.environ.get("OMP_NUM_THREADS")}
    (out_dir / "timings.json").write_text(json.dumps(timings))
    rows = ["step,time_days,target,pos_sigma_km,pos_err_km"]
    rows += [f"{k},{0.1 * k:.6f},{t},{float(sigma[k, j])!r},{float(0.5 * sigma[k, j])!r}"
             for k in range(STEPS) for j, t in enumerate(TARGETS)]
    (out_dir / "metrics.csv").write_text("\n".join(rows) + "\n")
    return summary

