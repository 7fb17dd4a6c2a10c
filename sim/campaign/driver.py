"""Running a campaign: the pending runs through an executor, their outcomes into the folder, progress.

:func:`run_campaign` executes the pending and failed runs of an expanded
:class:`~sim.campaign.spec.Campaign` through :mod:`sim.campaign.executors` and commits each outcome
with :mod:`sim.campaign.store`; finished runs are skipped, so a killed campaign resumes where it stopped.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from sim.campaign.spec import Campaign
from sim.campaign.store import (
    FAILED_FILE,
    MANIFEST_FILE,
    PARTIAL_DIR,
    RUN_FILE,
    FolderLock,
    commit_outcome,
    read_json,
    run_status,
    write_index,
)
from sim.records.runfolder import write_text_atomic

INDEX_EVERY_S = 1.0
"""Rewrite ``index.csv`` at most this often while running (and once at the end)."""


class Progress:
    """Runs done, failed and ETA on a stream: one rewritten line on a terminal, else one per run."""

    def __init__(self, total: int, skipped: int, stream: TextIO) -> None:
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = 0
        self.start = time.monotonic()
        self.tty = stream.isatty()

    def update(self, run_id: str, status: str, wall_s: float) -> None:
        """Account one finished run and redraw."""
        if status == "done":
            self.done += 1
        else:
            self.failed += 1
        finished = self.done + self.failed
        left = self.total - self.skipped - finished
        elapsed = time.monotonic() - self.start
        eta = _duration(elapsed / finished * left) if finished else "?"
        line = (f"[{self.skipped + finished}/{self.total}] done {self.skipped + self.done}, "
                f"failed {self.failed} | elapsed {_duration(elapsed)} | ETA {eta} | "
                f"{run_id} {status} {wall_s:.1f}s")
        if self.tty:
            self.stream.write("\r\033[K" + line + ("\n" if left == 0 else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else \
        f"{seconds // 60}m{seconds % 60:02d}s"


# ----------------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class CampaignResult:
    """Counts after a campaign invocation; ``failed`` maps run id -> error."""

    root: Path
    total: int
    skipped: int
    done: int
    failed: dict[str, str]


def run_campaign(campaign: Campaign, executor: str = "local", workers: int = 1,
                 address: str | None = None, stream: TextIO | None = None) -> CampaignResult:
    """Run every pending or failed run of ``campaign``; finished runs are skipped.

    ``executor`` is ``local`` (a process pool of ``workers``) or ``dask`` (a LocalCluster of
    ``workers`` single-threaded workers, or the scheduler at ``address``). Must be called from the
    program's main (the executors start processes). Progress goes to ``stream`` (stderr).
    """
    from sim.campaign import executors

    executors.require(executor)
    stream = stream if stream is not None else sys.stderr
    root = campaign.root
    root.mkdir(parents=True, exist_ok=True)
    with FolderLock(root):
        shutil.rmtree(root / PARTIAL_DIR, ignore_errors=True)
        def warn(message: str) -> None:
            stream.write(f"cislunar: warning: {message}\n")

        status = {run.run_id: run_status(root, run, warn) for run in campaign.runs}
        errors: dict[str, str] = {}
        wall: dict[str, float] = {}
        for run in campaign.runs:
            if status[run.run_id] != "pending":
                record, _ = read_json(root / run.run_id / RUN_FILE)
                wall_s = record.get("wall_s") if isinstance(record, dict) else None
                wall[run.run_id] = float(wall_s) if isinstance(wall_s, int | float) else 0.0
            if status[run.run_id] == "failed":
                failure, problem = read_json(root / run.run_id / FAILED_FILE)
                errors[run.run_id] = str(failure.get("error")) if isinstance(failure, dict) else f"{FAILED_FILE} {problem}"
        manifest = {"name": campaign.name, "seed": campaign.seed, "runner": campaign.runner,
                    "runs": [run.run_id for run in campaign.runs], **campaign.source}
        write_text_atomic(root / MANIFEST_FILE, json.dumps(manifest, indent=2, default=str) + "\n")
        todo = [run for run in campaign.runs if status[run.run_id] != "done"]
        skipped = len(campaign.runs) - len(todo)
        write_index(root, campaign.runs, status, wall, errors)
        stream.write(f"campaign {campaign.name}: {len(campaign.runs)} runs, {skipped} finished "
                     f"already, {len(todo)} to run on {executor} x{workers} -> {root}\n")
        progress = Progress(len(campaign.runs), skipped, stream)
        by_id = {run.run_id: run for run in todo}
        new_failed: dict[str, str] = {}
        last_index = time.monotonic()
        try:
            for outcome in executors.run_all(todo, campaign.runner, executor, workers, address):
                run = by_id[outcome.run_id]
                status[run.run_id] = commit_outcome(root, run, outcome)
                wall[run.run_id] = outcome.wall_s
                errors.pop(run.run_id, None)
                if not outcome.ok:
                    errors[run.run_id] = new_failed[run.run_id] = outcome.error or "unknown error"
                if time.monotonic() - last_index >= INDEX_EVERY_S:  # the run folders are the truth
                    write_index(root, campaign.runs, status, wall, errors)
                    last_index = time.monotonic()
                progress.update(run.run_id, status[run.run_id], outcome.wall_s)
        finally:
            write_index(root, campaign.runs, status, wall, errors)
        shutil.rmtree(root / PARTIAL_DIR, ignore_errors=True)
    return CampaignResult(root, len(campaign.runs), skipped, len(todo) - len(new_failed), new_failed)
