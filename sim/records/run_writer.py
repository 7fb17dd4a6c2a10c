"""Writing a finished run's folder: the resolved config first, then every result file, the manifest last.

The manifest says ``complete`` (or ``interrupted`` for a run stopped by Ctrl-C) only once every other
file is in place; an error or interrupt while writing leaves ``failed`` (with the error) or
``interrupted`` (see :mod:`sim.records.runfolder` for the lifecycle).

Each file goes through :mod:`sim.records.runfolder`'s atomic writes. ``visibility.csv`` (per observer
and target) and ``visibility-steps.csv`` (per step) appear only when the run had a feasibility model.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from sim.config.loading import config_to_yaml
from sim.config.schema import RunConfig
from sim.loop.result import LoopResult
from sim.loop.world import World
from sim.records.metrics import (
    PLANNER_COLUMNS,
    SCHEDULE_COLUMNS,
    STEP_COLUMNS,
    VISIBILITY_PAIR_COLUMNS,
    VISIBILITY_STEP_COLUMNS,
    planner_rows,
    schedule_columns,
    step_columns,
    visibility_pair_rows,
    visibility_step_rows,
)
from sim.records.runfolder import (
    MANIFEST_FILE,
    Heartbeat,
    manifest,
    write_columns_csv_atomic,
    write_csv_atomic,
    write_json_atomic,
    write_text_atomic,
)
from sim.records.visuals import write_run_visuals


def run_manifest(config: RunConfig, config_source: str | None) -> dict[str, Any]:
    """The manifest of a run of ``config`` (without its status)."""
    return manifest(seed=config.run.seed, policy=config.planner.policy, config_source=config_source, status="running",
                    extra={"filter_psd_m2_s3": config.filter_psd_m2_s3})


def start_run_folder(out: Path, config: RunConfig, config_source: str | None) -> Heartbeat:
    """Write the resolved config and start the ``running`` manifest's heartbeat (use as a context manager)."""
    write_text_atomic(out / "config.yaml", config_to_yaml(config))
    return Heartbeat(out, run_manifest(config, config_source))


def finish_manifest(out: Path, config: RunConfig, config_source: str | None, status: str,
                    heartbeat: Heartbeat | None = None, error: str | None = None) -> None:
    """The final manifest (through the heartbeat when one runs); ``error`` kept for ``failed``."""
    if heartbeat is not None:
        heartbeat.finish(status, error)
        return
    data = run_manifest(config, config_source) | {"status": status}
    if error is not None:
        data["error"] = error
    write_json_atomic(out / MANIFEST_FILE, data)


def initial_pos_sigma_km(config: RunConfig) -> float:
    """sqrt(trace P_rr) of the filters' initial covariance, km (sqrt(3) x the per-axis 1-sigma by default)."""
    init = config.estimator.initial
    if init.covariance is not None:
        return math.sqrt(sum(init.covariance[a][a] for a in range(3)))
    return math.sqrt(3.0) * init.pos_sigma_km


def write_run_folder(
    out: Path, config: RunConfig, loop: LoopResult, world: World, summary: dict[str, Any],
    timings: dict[str, float], config_source: str | None, heartbeat: Heartbeat | None = None,
) -> None:
    """Every file of the run folder, each atomically, then the manifest; the visuals' wall times are added
    to ``timings``. Without a ``heartbeat`` (the API) a failure while writing is recorded in the manifest here."""
    try:
        if heartbeat is None:  # else start_run_folder wrote it
            write_text_atomic(out / "config.yaml", config_to_yaml(config))
        _write_files(out, config, loop, world, summary, timings)
    except KeyboardInterrupt:
        if heartbeat is None:
            _record_failure(out, config, config_source, "interrupted", "interrupted while writing the run folder")
        raise
    except BaseException as exc:
        if heartbeat is None:
            _record_failure(out, config, config_source, "failed", f"{type(exc).__name__}: {exc}")
        raise
    finish_manifest(out, config, config_source, "interrupted" if loop.interrupted else "complete", heartbeat)


def _record_failure(out: Path, config: RunConfig, config_source: str | None, status: str, error: str) -> None:
    try:
        finish_manifest(out, config, config_source, status, error=error)
    except OSError:  # the disk that failed the run may refuse the manifest too; the error is raised anyway
        pass


def _write_files(
    out: Path, config: RunConfig, loop: LoopResult, world: World, summary: dict[str, Any], timings: dict[str, float],
) -> None:
    threshold = config.run.custody_threshold_km
    write_columns_csv_atomic(out / "metrics.csv", step_columns(loop, world, threshold), STEP_COLUMNS)
    write_columns_csv_atomic(out / "schedule.csv", schedule_columns(loop, world), SCHEDULE_COLUMNS)
    write_csv_atomic(out / "planner.csv", planner_rows(loop), PLANNER_COLUMNS)
    if loop.visibility is not None:
        write_csv_atomic(out / "visibility.csv", visibility_pair_rows(loop, world), VISIBILITY_PAIR_COLUMNS)
        write_csv_atomic(out / "visibility-steps.csv", visibility_step_rows(loop, world), VISIBILITY_STEP_COLUMNS)
    timings.update(
        write_run_visuals(out, world, loop, config.planner.policy, recording=config.run.recording,
                          figures=config.run.figures, custody_threshold_km=threshold,
                          initial_pos_sigma_km=initial_pos_sigma_km(config))
    )
    write_json_atomic(out / "timings.json", timings)
    write_json_atomic(out / "summary.json", summary)
