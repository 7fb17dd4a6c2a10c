"""Writing a finished run's folder: the resolved config and manifest first, then every result file.

Each file goes through :mod:`sim.records.runfolder`'s atomic writes. ``visibility.csv`` (per observer
and target) and ``visibility-steps.csv`` (per step) appear only when the run had a feasibility model.
"""

from __future__ import annotations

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
    schedule_rows,
    step_rows,
    visibility_pair_rows,
    visibility_step_rows,
)
from sim.records.runfolder import manifest, write_csv_atomic, write_json_atomic, write_text_atomic
from sim.records.visuals import write_run_visuals


def write_header(out: Path, config: RunConfig, config_source: str | None, status: str) -> None:
    """The resolved config and the manifest (written first, so an interrupted run is identifiable)."""
    write_text_atomic(out / "config.yaml", config_to_yaml(config))
    write_json_atomic(
        out / "manifest.json",
        manifest(seed=config.run.seed, policy=config.planner.policy, config_source=config_source, status=status),
    )


def write_run_folder(
    out: Path, config: RunConfig, loop: LoopResult, world: World, summary: dict[str, Any],
    timings: dict[str, float], config_source: str | None,
) -> None:
    """Every file of the run folder, each atomically; the visuals' wall times are added to ``timings``."""
    status = "interrupted" if loop.interrupted else "complete"
    write_header(out, config, config_source, status)
    threshold = config.run.custody_threshold_km
    write_csv_atomic(out / "metrics.csv", step_rows(loop, world, threshold), STEP_COLUMNS)
    write_csv_atomic(out / "schedule.csv", schedule_rows(loop, world), SCHEDULE_COLUMNS)
    write_csv_atomic(out / "planner.csv", planner_rows(loop), PLANNER_COLUMNS)
    if loop.visibility is not None:
        write_csv_atomic(out / "visibility.csv", visibility_pair_rows(loop, world), VISIBILITY_PAIR_COLUMNS)
        write_csv_atomic(out / "visibility-steps.csv", visibility_step_rows(loop, world), VISIBILITY_STEP_COLUMNS)
    timings.update(
        write_run_visuals(out, world, loop, config.planner.policy, recording=config.run.recording,
                          figures=config.run.figures)
    )
    write_json_atomic(out / "timings.json", timings)
    write_json_atomic(out / "summary.json", summary)
