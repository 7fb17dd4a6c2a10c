"""The viewable outputs of a run folder: ``recording.rrd`` (rerun) and the PNG figures.

:func:`write_run_visuals` is what the run writer calls after a closed-loop run; rerun is imported
only when the recording is on, matplotlib (the figures) only when the figures are.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from sim.orbits.catalog import load_catalog
from sim.records.runtrace import RunTrace, trace_from_loop, world_orbit_paths
from sim.loop.world import World

if TYPE_CHECKING:
    from sim.loop.result import LoopResult

RECORDING_FILE: str = "recording.rrd"


def run_trace(world: World, loop: LoopResult, policy: str) -> RunTrace:
    """The :class:`RunTrace` of a finished run, with its orbits drawn from the catalog where they come from it."""
    return trace_from_loop(world, loop, policy, world_orbit_paths(world, load_catalog()))


def write_run_visuals(
    out: Path, world: World, loop: LoopResult, policy: str, *, recording: bool = True, figures: bool = True,
    custody_threshold_km: float | None = None, initial_pos_sigma_km: float | None = None,
) -> dict[str, float]:
    """Write ``out/recording.rrd`` and/or the figures; returns wall times ``{"recording_s", "figures_s"}``.

    ``custody_threshold_km`` and ``initial_pos_sigma_km`` (km) are drawn as reference lines on the
    uncertainty plot and panel."""
    timings: dict[str, float] = {}
    if not (recording or figures) or loop.steps_done == 0:
        return timings
    tic = time.perf_counter()
    trace = replace(run_trace(world, loop, policy), custody_threshold_km=custody_threshold_km,
                    initial_pos_sigma_km=initial_pos_sigma_km)
    build_s = time.perf_counter() - tic
    if recording:
        from sim.records.recording import write_recording

        tic = time.perf_counter()
        write_recording(Path(out) / RECORDING_FILE, trace)
        timings["recording_s"] = build_s + time.perf_counter() - tic
    if figures:
        from sim.records.figures import write_figures

        tic = time.perf_counter()
        write_figures(out, trace)
        timings["figures_s"] = time.perf_counter() - tic + (0.0 if recording else build_s)
    return timings
