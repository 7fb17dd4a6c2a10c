"""``cislunar run CONFIG [--set PATH=VALUE ...] [--seed N] [--policy ID] [--out DIR] [--force]``: one closed-loop
run into a folder. ``CONFIG`` may name a shipped config (``configs/paper.yaml``) from any working directory."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from sim.commands.interrupts import received as interrupt_received
from sim.commands.options import add_set_option, find_config, parse_sets


def register(subparsers: Any) -> None:
    """Add the ``run`` subcommand."""
    parser = subparsers.add_parser(
        "run",
        help="run the closed-loop receding-horizon simulation of a config",
        description=(
            "Run the closed loop (truth, noisy measurements, per-target filters, re-planning every window) "
            "and write a run folder: config.yaml, manifest.json, metrics.csv, schedule.csv, planner.csv, "
            "summary.json, timings.json (with a `visibility:` model on, also visibility.csv per observer and target "
            "and visibility-steps.csv per step: why looks were impossible, planned looks dropped on the truth)."
        ),
    )
    parser.add_argument("config", help="run config (YAML), e.g. configs/paper.yaml (shipped configs are found from any folder)")
    add_set_option(parser)
    parser.add_argument("--seed", type=int, default=None, help="seed of truth and noise draws (overrides run.seed)")
    parser.add_argument("--policy", default=None, help="policy id (overrides planner.policy)")
    parser.add_argument("--out", default=None, help="run folder (default runs/<config-stem>-<policy>-s<seed>/)")
    parser.add_argument("--force", action="store_true", help="write into a non-empty existing folder")
    parser.add_argument("--no-recording", action="store_true", help="skip recording.rrd (overrides run.recording)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures (overrides run.figures)")
    parser.add_argument("--check", action="store_true",
                        help="only validate the config and the scenario's sanity (no integration, nothing written)")
    parser.set_defaults(handler=handle)


class _LostInterruptStop:
    """Stops the run at the next window when SIGINT or SIGTERM arrived but its KeyboardInterrupt was swallowed
    on the way: raised inside an extension module's initialisation it becomes an ImportError, which a
    library's optional import reads as a missing package and goes on."""

    def start(self, world: Any, settings: Any) -> None:
        self.window(None, world)

    def window(self, record: Any, world: Any) -> None:
        if interrupt_received():
            raise KeyboardInterrupt("an interrupt arrived earlier")


class _Progress:
    """A one-line progress bar on stderr (only when it is a terminal)."""

    def __init__(self, stream: TextIO, total: int) -> None:
        self.stream = stream
        self.total = max(total, 1)
        self.start_time = time.perf_counter()

    def start(self, world: Any, settings: Any) -> None:
        self.stream.write(f"\r[{' ' * 30}] window 0/{self.total}")
        self.stream.flush()

    def window(self, record: Any, world: Any) -> None:
        import numpy as np

        from sim.kernels.constants import LU_KM, tu_to_days

        done = record.index + 1
        filled = int(30 * done / self.total)
        worst = float(np.sqrt(np.trace(record.covariances[:, -1, :3, :3], axis1=-2, axis2=-1)).max() * LU_KM)
        t_days = tu_to_days(float(world.grid.measurement_times[record.steps[-1]] - world.grid.t0))
        elapsed = time.perf_counter() - self.start_time
        eta = elapsed / done * (self.total - done)
        self.stream.write(
            f"\r[{'#' * filled}{' ' * (30 - filled)}] window {done}/{self.total}  t = {t_days:6.2f} d  "
            f"worst 1-sigma {worst:10.3f} km  {record.planner.status:<15s} ETA {eta:5.0f} s "
        )
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def _table(summary: dict[str, Any], labels: dict[str, str]) -> str:
    from sim.records.metrics import NEES_BAND

    head = (
        f"{'target':>6}  {'orbit':<22} {'looks':>6} {'pos 1-sigma km':>15} {'pos err km':>11} {'NEES':>8} "
        f"{'in band':>8} {'custody':>8}"
    )
    lines = [head, "-" * len(head)]
    for tid, row in summary["targets"].items():
        lines.append(
            f"{tid:>6}  {labels.get(tid, ''):<22} {row['looks']:>6d} {row['pos_sigma_km']:>15.4g} {row['pos_err_km']:>11.4g} "
            + (f"{'-':>8} {'-':>8}" if row["nees_update_mean"] is None
               else f"{row['nees_update_mean']:>8.3g} {row['nees_in_band_fraction']:>8.1%}")
            + f" {row['custody_fraction']:>8.1%}"
            + ("  INCONSISTENT" if row["inconsistent"] else "")
        )
    o = summary["overall"]
    lines.append(
        f"worst 1-sigma {o['worst_pos_sigma_km']:.4g} km, mean {o['mean_pos_sigma_km']:.4g} km, worst error "
        f"{o['worst_pos_err_km']:.4g} km, NEES {o['nees_mean']:.3g}, min custody {o['min_custody_fraction']:.1%}; "
        f"Fisher at the end: sum tr {o['sum_trace']:.4g}, min tr {o['min_trace']:.4g}"
    )
    low, high = NEES_BAND
    lines.append(f"NEES: time average at the update times, and their share in the 95% chi-square(6) band [{low:.3g}, {high:.3g}]")
    if o["inconsistent_targets"]:
        lines.append(
            "warning: filter inconsistent (time-averaged NEES outside the band) for target(s) "
            + ", ".join(map(str, o["inconsistent_targets"]))
            + ": its 1-sigma understates its error; see the nees column of metrics.csv"
        )
    return "\n".join(lines)


def _finish_quietly(heartbeat: Any, status: str, error: str) -> None:
    """Record a failed or interrupted run in its manifest; a disk that refuses even that is reported by the caller."""
    try:
        heartbeat.finish(status, error)
    except OSError:
        pass


def handle(args: argparse.Namespace) -> int:
    """Load, run, write; Ctrl-C writes what was completed and says where."""
    from sim.api import build_scenario, check_config, load_config, run
    from sim.errors import UserError
    from sim.kernels.constants import TU_S
    from sim.loop.closed_loop import window_count
    from sim.records.run_writer import start_run_folder, write_run_folder
    from sim.records.runfolder import prepare_run_dir

    config_path = find_config(args.config)
    overrides = parse_sets(args.sets)
    flags = {
        "--seed": ("run.seed", args.seed),
        "--policy": ("planner.policy", args.policy),
        "--no-recording": ("run.recording", False if args.no_recording else None),
        "--no-figures": ("run.figures", False if args.no_figures else None),
    }
    for flag, (dotted, value) in flags.items():
        if value is None:
            continue
        if dotted in overrides:
            raise UserError(f"--set {dotted} and {flag} both given; use one")
        overrides[dotted] = value
    config = load_config(config_path, overrides=overrides)
    check_config(config, str(config_path))
    if args.check:
        steps = int(config.run.duration * TU_S / config.step_s)
        print(f"{config_path}: ok ({len(config.scenario.observers)} observers, {len(config.scenario.targets)} targets, "
              f"{steps} steps of {config.step_s:g} s, policy {config.planner.policy})")
        return 0
    out = Path(args.out) if args.out else (
        Path(config.run.output_dir) / f"{config_path.stem}-{config.planner.policy}-s{config.run.seed}"
    )
    out = prepare_run_dir(out, args.force)
    source = str(config_path)
    progress = None
    with start_run_folder(out, config, source) as heartbeat:
        try:
            scenario = build_scenario(config)
            for note in scenario.warnings:
                print(f"cislunar: warning: {note}", file=sys.stderr)
            recorders: list[Any] = [_LostInterruptStop()]
            if sys.stderr.isatty():
                progress = _Progress(sys.stderr, window_count(scenario.world.grid.steps, scenario.settings.execute_steps))
                recorders.append(progress)
            result = run(scenario, recorders=recorders)
            if progress is not None:
                progress.close()
                progress = None
            write_run_folder(out, config, result.loop, scenario.world, result.summary, result.timings, source, heartbeat)
        except BaseException as exc:
            if progress is not None:
                progress.close()
            if isinstance(exc, KeyboardInterrupt) or interrupt_received():
                _finish_quietly(heartbeat, "interrupted", "interrupted before the run folder was complete")
                print(f"cislunar: interrupted; {out} is incomplete (manifest.json: interrupted)", file=sys.stderr)
                return 130
            _finish_quietly(heartbeat, "failed", f"{type(exc).__name__}: {exc}")
            raise
    relaxed = [r for r in result.loop.planner if r.relaxed and r.status != "heuristic"]
    if relaxed:
        print(
            f"cislunar: warning: n_min could not hold in {len(relaxed)} of {len(result.loop.planner)} windows "
            f"(relaxed with a penalised slack; see {out / 'planner.csv'})",
            file=sys.stderr,
        )
    fallback = sum(r.status == "fallback-myopic" for r in result.loop.planner)
    if fallback:
        print(f"cislunar: warning: {fallback} window(s) fell back to the myopic schedule (no solver incumbent)", file=sys.stderr)
    if result.interrupted:
        print(
            f"cislunar: interrupted after {result.loop.steps_done} of {scenario.world.grid.steps} steps; "
            f"the completed part is written to {out}",
            file=sys.stderr,
        )
        return 130
    labels = {str(t.id): t.label for t in scenario.world.targets}
    print(_table(result.summary, labels))
    vis = result.summary.get("visibility")
    if vis is not None:
        shares = ", ".join(f"{name} {share:.0%}" for name, share in vis["first_reason_share"].items() if share > 0)
        dropped = vis["planned_looks_dropped"]
        print(
            f"visibility: {vis['allowed_fraction']:.1%} of looks possible on the truth (impossible by first reason: "
            f"{shares or 'none'}); planned looks dropped on the truth: {dropped['mask']} by the mask, "
            f"{dropped['slew']} by slewing (see {out / 'visibility.csv'})"
        )
    print(f"run folder: {out}  (wall {result.timings['total_s']:.1f} s, planning {result.timings['planning_s']:.1f} s)")
    return 0
