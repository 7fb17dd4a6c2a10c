"""The campaign folder: run status from the files, atomic run folders, the index, the folder lock.

:func:`commit_outcome` writes each run under ``<output>/<run-id>/`` atomically (assembled in
``.partial/`` and renamed into place), so a killed campaign loses only the runs in flight. A finished
run has ``summary.json``; a failed run has ``failed.json`` (error and traceback) and is retried by the
next invocation. ``index.csv`` lists every run with its status.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import shutil
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TextIO

import yaml

from sim.campaign.spec import RUN_CONFIG_FILE, RunOutcome, RunSpec
from sim.errors import UserError
from sim.records.runfolder import write_text_atomic

RUN_FILE = "run.json"
SUMMARY_FILE = "summary.json"
FAILED_FILE = "failed.json"
INDEX_FILE = "index.csv"
MANIFEST_FILE = "campaign.json"
PARTIAL_DIR = ".partial"
LOCK_FILE = ".lock"
INDEX_COLUMNS = ("run_id", "policy", "grid", "seed_index", "seed", "status", "wall_s", "error")


def run_status(root: Path, run: RunSpec) -> str:
    """``done``, ``failed`` or ``pending`` from the files in ``root/<run-id>``.

    Raises UserError when a finished run was made from a different config, policy or seed.
    """
    folder = root / run.run_id
    if (folder / SUMMARY_FILE).is_file():
        record = folder / RUN_FILE
        stored = json.loads(record.read_text()).get("fingerprint") if record.is_file() else None
        if stored != run.fingerprint():
            raise UserError(f"{folder}: this finished run was made from a different config; "
                            "use another output folder (--out) or remove the old runs")
        return "done"
    if (folder / FAILED_FILE).is_file():
        return "failed"
    return "pending"


def commit_outcome(root: Path, run: RunSpec, outcome: RunOutcome) -> str:
    """Write a run's folder atomically; returns its status (``done`` or ``failed``).

    The folder is assembled under ``.partial/`` and renamed to ``root/<run-id>``; an earlier
    failed attempt is moved aside first, so at every instant the run folder is complete or absent.
    """
    partial = root / PARTIAL_DIR
    partial.mkdir(parents=True, exist_ok=True)
    tmp = partial / f"{run.run_id}.{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    for rel, data in outcome.files.items():
        target = tmp / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    record = run.record() | {"status": "done" if outcome.ok else "failed",
                             "wall_s": round(outcome.wall_s, 3)}
    (tmp / RUN_FILE).write_text(json.dumps(record, indent=2) + "\n")
    (tmp / RUN_CONFIG_FILE).write_text(yaml.safe_dump(run.config, sort_keys=False))
    if not outcome.ok:
        failure = {"run_id": run.run_id, "error": outcome.error, "traceback": outcome.traceback}
        (tmp / FAILED_FILE).write_text(json.dumps(failure, indent=2) + "\n")
    final = root / run.run_id
    if final.exists():
        trash = partial / f"old-{run.run_id}.{uuid.uuid4().hex[:8]}"
        os.replace(final, trash)
        os.replace(tmp, final)
        shutil.rmtree(trash)
    else:
        os.replace(tmp, final)
    return record["status"]


def write_index(root: Path, runs: Iterable[RunSpec], status: Mapping[str, str],
                wall: Mapping[str, float], errors: Mapping[str, str]) -> None:
    """``index.csv``: one row per run with its status, wall time and error."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(INDEX_COLUMNS)
    for run in runs:
        wall_s = wall.get(run.run_id)
        writer.writerow([run.run_id, run.policy, run.grid_label, run.seed_index, run.seed,
                         status[run.run_id], "" if wall_s is None else f"{wall_s:.3f}",
                         errors.get(run.run_id, "")])
    write_text_atomic(root / INDEX_FILE, buf.getvalue())


class FolderLock:
    """An exclusive ``flock`` on ``root/.lock``: one campaign process per folder."""

    def __init__(self, root: Path) -> None:
        self.path = root / LOCK_FILE
        self.handle: TextIO | None = None

    def __enter__(self) -> FolderLock:
        self.handle = open(self.path, "w")  # noqa: SIM115 - held for the campaign's lifetime
        try:
            fcntl.flock(self.handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.handle.close()
            raise UserError(f"{self.path.parent}: another campaign process is writing this "
                            "folder; wait for it or use another --out") from None
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.handle is not None
        fcntl.flock(self.handle, fcntl.LOCK_UN)
        self.handle.close()


