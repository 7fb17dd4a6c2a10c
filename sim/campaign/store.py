"""The campaign folder: run status from the files, atomic run folders, the index, the folder lock.

:func:`commit_outcome` writes each run under ``<output>/<run-id>/`` atomically (assembled in
``.partial/`` and renamed into place), so a killed campaign loses only the runs in flight. A finished
run has ``summary.json``; a failed run has ``failed.json`` (error and traceback) and is retried by the
next invocation. ``index.csv`` lists every run with its status.

A run counts as finished only when its ``summary.json`` parses and validates (:func:`summary_problem`)
and its ``run.json`` parses; any other state is redone, with a warning naming the file. A write that
fails (a full disk) removes its temporary folder or file and raises an OSError naming the path.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import os
import shutil
import uuid
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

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


def read_json(path: Path) -> tuple[Any, str | None]:
    """The parsed JSON of ``path`` and None, or None and why it cannot be read."""
    try:
        return json.loads(Path(path).read_bytes()), None
    except FileNotFoundError:
        return None, "missing"
    except OSError as exc:
        return None, f"unreadable ({exc.strerror or exc})"
    except ValueError as exc:  # JSONDecodeError and UnicodeDecodeError
        return None, f"not valid JSON ({str(exc).splitlines()[0]})"


def summary_problem(path: Path) -> str | None:
    """Why ``path`` is not a run summary (a JSON object with ``targets`` and ``overall`` mappings), or None."""
    data, problem = read_json(path)
    if problem is not None:
        return problem
    if not isinstance(data, dict):
        return f"not a JSON object (a {type(data).__name__})"
    for key in ("targets", "overall"):
        if not isinstance(data.get(key), dict):
            return f"no {key!r} mapping"
    return None


def run_status(root: Path, run: RunSpec, warn: Callable[[str], None] = lambda message: None) -> str:
    """``done``, ``failed`` or ``pending`` from the files in ``root/<run-id>``.

    A summary or run record that does not parse and validate makes the run ``pending`` (redone), with
    ``warn`` told which file and why. Raises UserError when a finished run was made from a different
    config, policy or seed.
    """
    folder = root / run.run_id
    summary = folder / SUMMARY_FILE
    if summary.is_file():
        problem = summary_problem(summary)
        record, record_problem = read_json(folder / RUN_FILE)
        if record_problem is None and not isinstance(record, dict):
            record_problem = "not a JSON object"
        if problem is not None:
            warn(f"{summary}: {problem}; the run is redone")
            return "pending"
        if record_problem is not None:
            warn(f"{folder / RUN_FILE}: {record_problem}; the run is redone")
            return "pending"
        if record.get("fingerprint") != run.fingerprint():
            raise UserError(f"{folder}: this finished run was made from a different config; "
                            "use another output folder (--out) or remove the old runs")
        return "done"
    if (folder / FAILED_FILE).is_file():
        return "failed"
    if folder.is_dir() and any(folder.iterdir()):
        warn(f"{folder}: no {SUMMARY_FILE} and no {FAILED_FILE}; the run is redone")
    return "pending"


def _write_bytes(path: Path, data: bytes) -> None:
    """Write ``data``; an OSError names ``path`` (a failed write() names no file)."""
    try:
        path.write_bytes(data)
    except OSError as exc:
        if exc.filename is None:
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise


def commit_outcome(root: Path, run: RunSpec, outcome: RunOutcome) -> str:
    """Write a run's folder atomically; returns its status (``done`` or ``failed``).

    The folder is assembled under ``.partial/`` and renamed to ``root/<run-id>``; an earlier
    failed attempt is moved aside first, so at every instant the run folder is complete or absent.
    """
    partial = root / PARTIAL_DIR
    partial.mkdir(parents=True, exist_ok=True)
    tmp = partial / f"{run.run_id}.{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    record = run.record() | {"status": "done" if outcome.ok else "failed",
                             "wall_s": round(outcome.wall_s, 3)}
    files = dict(outcome.files)
    files[RUN_FILE] = (json.dumps(record, indent=2) + "\n").encode()
    files[RUN_CONFIG_FILE] = yaml.safe_dump(run.config, sort_keys=False).encode()
    if not outcome.ok:
        failure = {"run_id": run.run_id, "error": outcome.error, "traceback": outcome.traceback}
        files[FAILED_FILE] = (json.dumps(failure, indent=2) + "\n").encode()
    try:
        for rel, data in files.items():
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            _write_bytes(target, data)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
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


