"""``cislunar view RUN_DIR``: open a run's ``recording.rrd`` in the rerun viewer shipped with rerun-sdk."""

from __future__ import annotations

import argparse
import importlib.util
import os
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from sim.errors import UserError

RECORDING_FILE: str = "recording.rrd"
VIEWER_BIND: str = "127.0.0.1"
"""Address the viewer's server listens on: loopback, so no other machine can reach it (rerun's own
default is every interface); ``--bind`` opens it up on request."""


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``view``."""
    parser = subparsers.add_parser("view", help="open a run folder's recording.rrd in the rerun viewer")
    parser.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder written by `cislunar run`")
    parser.add_argument("--bind", default=VIEWER_BIND, metavar="ADDR",
                        help=f"address the viewer listens on (default {VIEWER_BIND}; 0.0.0.0 or :: for every interface)")
    parser.set_defaults(handler=view)


def rerun_binary() -> Path:
    """The ``rerun`` executable of the installed rerun-sdk (the rerun_cli package, else next to python)."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin is not None:
        candidate = Path(spec.origin).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        if candidate.is_file():
            return candidate
    candidate = Path(sys.executable).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if candidate.is_file():
        return candidate
    raise UserError("the rerun viewer was not found: install rerun-sdk (pip install rerun-sdk) in this environment")


def viewer_command(recording: Path) -> list[str]:
    """A command that opens ``recording`` in this environment's viewer: ``rerun FILE`` when the ``rerun``
    on PATH is that viewer, else the viewer's full path, else ``python -m rerun FILE`` with this python."""
    target = str(recording.resolve())
    try:
        binary = rerun_binary()
    except UserError:
        return [sys.executable, "-m", "rerun", target]
    on_path = shutil.which(binary.name)
    if on_path is not None and Path(on_path).resolve() == binary.resolve():
        return [binary.name, target]
    return [str(binary), target]


def has_display(environ: dict[str, str] | os._Environ[str] = os.environ, platform: str = sys.platform) -> bool:
    """False on Linux without DISPLAY or WAYLAND_DISPLAY; True elsewhere."""
    if not platform.startswith("linux"):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def view(args: argparse.Namespace) -> int:
    """Open the recording; without a display, say so and print the command to run elsewhere."""
    recording = Path(args.run_dir) / RECORDING_FILE
    if not recording.is_file():
        raise UserError(
            f"{recording}: no recording here; RUN_DIR must be a run folder written by `cislunar run` "
            "with the recording on"
        )
    if not has_display():
        print("no display available (DISPLAY and WAYLAND_DISPLAY are unset); where there is one, run:")
        print(f"  {shlex.join(viewer_command(recording))}")
        print(f"or, with this python: {shlex.join([sys.executable, '-m', 'rerun', str(recording.resolve())])}")
        return 0
    subprocess.run([str(rerun_binary()), "--bind", args.bind, str(recording)], check=False)
    return 0
