"""Run folders: atomic file writes (temporary file + os.replace), CSV/JSON helpers, the manifest.

A run folder holds ``config.yaml`` (resolved config), ``manifest.json`` (versions, seed, git
revision, status), ``metrics.csv`` (per step and target), ``schedule.csv`` (executed looks),
``planner.csv`` (per window), ``summary.json`` and ``timings.json`` (wall clock only there). Every
file is written whole to a temporary sibling and renamed into place, so an interrupted run never
leaves a half-written file.

The manifest's ``status`` is the folder's lifecycle: ``running`` (with the writing process's pid,
host and a heartbeat refreshed every :data:`HEARTBEAT_S`), then ``complete`` only once every other
file is in place; ``interrupted`` (Ctrl-C or SIGTERM) or ``failed`` (with the error) otherwise. A
``running`` folder whose process is gone (same host) or whose heartbeat is older than
:data:`STALE_AFTER_S` is :func:`folder_state` ``stale``: a killed run, not a live one.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import shutil
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

from sim.blas import blas_kernels
from sim.errors import UserError

RUN_FILES: tuple[str, ...] = (
    "config.yaml", "manifest.json", "metrics.csv", "schedule.csv", "planner.csv", "summary.json", "timings.json",
)
_UMASK: int = os.umask(0)
os.umask(_UMASK)

MANIFEST_FILE: str = "manifest.json"
HEARTBEAT_S: float = 10.0
"""How often a running run rewrites its manifest's heartbeat, s."""
STALE_AFTER_S: float = 300.0
"""A ``running`` manifest whose heartbeat is older than this is stale, s (30 missed heartbeats)."""

PACKAGES: tuple[str, ...] = (
    "cislunar-tasking", "numpy", "scipy", "heyoka", "filterpy", "pyomo", "highspy", "pydantic", "pyyaml", "rerun-sdk", "matplotlib",
)


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success it replaces ``path`` (mode 0644 less umask).

    On any exception, Ctrl-C included, the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        if exc.filename is None:  # a failed write() names no file: name the one being written
            raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from exc
        raise
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary sibling, fsync, ``os.replace``)."""
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())


def save_figure_atomic(fig: Any, path: Path, dpi: int) -> None:
    """Save a matplotlib figure atomically, in the format named by the suffix of ``path``."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format=Path(path).suffix.lstrip(".") or "png", dpi=dpi)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: Path, data: Any) -> None:
    """Indented JSON, keys in insertion order."""
    write_text_atomic(path, json.dumps(data, indent=2) + "\n")


def write_csv_atomic(path: Path, rows: Iterable[dict[str, Any]], columns: Sequence[str]) -> None:
    """CSV with a header row; floats in ``repr`` precision."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(columns), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow(row)
    write_text_atomic(path, buf.getvalue())


def write_columns_csv_atomic(path: Path, columns: dict[str, Any], order: Sequence[str]) -> None:
    """CSV with a header row from equal-length numeric columns (arrays), written in one piece; floats
    in ``repr`` precision, the same text :func:`write_csv_atomic` writes for rows of Python numbers."""
    texts = [list(map(str, _as_python(columns[name]))) for name in order]
    lines = [",".join(order)]
    lines.extend(map(",".join, zip(*texts)))
    write_text_atomic(path, "\n".join(lines) + "\n")


def _as_python(values: Any) -> list:
    """Python ints and floats (whose ``str`` is their shortest round-trip text) of a numeric column."""
    return values.tolist() if hasattr(values, "tolist") else list(values)


def prepare_run_dir(path: Path, force: bool) -> Path:
    """Create the run folder, empty; a non-empty one only with ``force``, and only if it is a run folder
    (it has a manifest) whose run is not live, which is then emptied (no old file survives beside the new run)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()):
        state = folder_state(path)
        if not force:
            was = f" (it holds a {state} run)" if state else ""
            raise UserError(f"--out {path}: folder exists and is not empty{was}; pass --force to replace it or choose another --out")
        if state is None:
            raise UserError(f"--out {path}: not a run folder (no readable {MANIFEST_FILE}); --force replaces run folders only; "
                            "choose another --out")
        if state == "running":
            owner = _read_manifest(path).get("process", {})
            raise UserError(f"--out {path}: a live run is writing this folder (pid {owner.get('pid')} on "
                            f"{owner.get('host')}); wait for it or choose another --out")
        for entry in path.iterdir():
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry)
            else:
                entry.unlink()
    path.mkdir(parents=True, exist_ok=True)
    return path


def _read_manifest(folder: Path) -> dict[str, Any]:
    try:
        data = json.loads((Path(folder) / MANIFEST_FILE).read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def folder_state(folder: Path, now: float | None = None) -> str | None:
    """The run folder's lifecycle state: its manifest's status, ``stale`` for a ``running`` folder whose
    process is dead or whose heartbeat stopped, or None without a readable manifest."""
    data = _read_manifest(folder)
    status = data.get("status")
    if not isinstance(status, str):
        return None
    if status != "running":
        return status
    proc = data.get("process") if isinstance(data.get("process"), dict) else {}
    beat = proc.get("heartbeat_unix")
    now = time.time() if now is None else now
    if not isinstance(beat, int | float) or now - beat > STALE_AFTER_S:
        return "stale"
    if proc.get("host") == socket.gethostname() and isinstance(proc.get("pid"), int) and not _pid_alive(proc["pid"]):
        return "stale"
    return "running"


class Heartbeat:
    """While the ``with`` block runs, ``folder``'s manifest says ``running`` with this process's pid, host
    and a heartbeat rewritten every :data:`HEARTBEAT_S` by a daemon thread; :meth:`finish` stops the
    thread and writes the final status (``complete``, ``interrupted`` or ``failed`` with ``error``)."""

    def __init__(self, folder: Path, manifest_data: dict[str, Any]) -> None:
        self.path = Path(folder) / MANIFEST_FILE
        self.data = dict(manifest_data)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._beat, name="run-heartbeat", daemon=True)

    def _write_running(self) -> None:
        process = {"pid": os.getpid(), "host": socket.gethostname(), "heartbeat_unix": round(time.time(), 3)}
        write_json_atomic(self.path, self.data | {"status": "running", "process": process})

    def _beat(self) -> None:
        while not self._stop.wait(HEARTBEAT_S):
            with self._lock:
                if self._stop.is_set():
                    return
                try:
                    self._write_running()
                except OSError:  # a full disk: the main thread meets it too, and reports it
                    pass

    def __enter__(self) -> Heartbeat:
        self._write_running()
        self._thread.start()
        return self

    def finish(self, status: str, error: str | None = None) -> None:
        """Stop the heartbeat and write the final manifest (``error`` recorded for ``failed``)."""
        with self._lock:
            self._stop.set()
        self._thread.join()
        final = self.data | {"status": status}
        if error is not None:
            final["error"] = error
        try:
            write_json_atomic(self.path, final)
        except OSError:
            # A full disk has no room for a temporary copy; truncating the old manifest frees its blocks.
            self.path.write_text(json.dumps(final, indent=2) + "\n")

    def __exit__(self, *exc: object) -> None:
        with self._lock:
            self._stop.set()


def git_revision(start: Path | None = None) -> str | None:
    """``git rev-parse HEAD`` of the source tree (``+dirty`` when modified), or None outside a checkout."""
    where = Path(start) if start is not None else Path(__file__).resolve().parent
    try:
        rev = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=where, capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"], cwd=where, capture_output=True, text=True,
            timeout=5, check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return rev + ("+dirty" if dirty else "") if rev else None


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages a run depends on."""
    out: dict[str, str | None] = {}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def manifest(*, seed: int, policy: str, config_source: str | None, status: str, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """The run manifest (no wall-clock timings; those go to ``timings.json``)."""
    data: dict[str, Any] = {
        "status": status,
        "seed": int(seed),
        "policy": policy,
        "config_source": config_source,
        "git_revision": git_revision(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": package_versions(),
        "blas_kernels": blas_kernels(),
    }
    if extra:
        data.update(extra)
    return data
