"""Run folders: atomic file writes (temporary file + os.replace), CSV/JSON helpers, the manifest.

A run folder holds ``config.yaml`` (resolved config), ``manifest.json`` (versions, seed, git
revision, status), ``metrics.csv`` (per step and target), ``schedule.csv`` (executed looks),
``planner.csv`` (per window), ``summary.json`` and ``timings.json`` (wall clock only there). Every
file is written whole to a temporary sibling and renamed into place, so an interrupted run never
leaves a half-written file.
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import subprocess
import tempfile
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

from sim.errors import UserError

RUN_FILES: tuple[str, ...] = (
    "config.yaml", "manifest.json", "metrics.csv", "schedule.csv", "planner.csv", "summary.json", "timings.json",
)
_UMASK: int = os.umask(0)
os.umask(_UMASK)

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


def prepare_run_dir(path: Path, force: bool) -> Path:
    """Create the run folder; refuse a non-empty existing one unless ``force``."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise UserError(f"--out {path}: exists and is not a folder")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UserError(f"--out {path}: folder exists and is not empty; pass --force to overwrite it or choose another --out")
    path.mkdir(parents=True, exist_ok=True)
    return path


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
    }
    if extra:
        data.update(extra)
    return data
