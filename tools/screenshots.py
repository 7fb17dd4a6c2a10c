#!/usr/bin/env python
"""Render a run's ``recording.rrd`` in the real rerun viewer, headless, and save PNGs of its default layout.

    .venv/bin/python tools/screenshots.py RUN_DIR [--days 0 0.5 1] [--out DIR] [--window-size 1600x1000]

Starts the viewer shipped with rerun-sdk in headless mode (``rerun --headless``: no window and no X
display, but a Vulkan adapter is needed; on a bare Linux box ``apt-get install -y mesa-vulkan-drivers``
gives a software one), opens the recording, waits until it has loaded, then for each mission time
(days; default the start, the middle and the end of the run) pauses the time cursor there and writes
``view-<days>d.png`` (default into ``RUN_DIR/screenshots/``). The viewer runs with a throw-away HOME,
so it neither reads nor changes the user's viewer settings, and is stopped at the end.
Exit status 0 on success, 3 when the viewer cannot start here (the reason on stderr), 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

TIMELINE = "mission_time"
"""The recording's timeline (a duration in seconds since the start of the run)."""
DAY_S = 86400.0
VIEWER_START_S = 30.0
LOAD_TIMEOUT_S = 120.0


class ViewerUnavailable(RuntimeError):
    """The viewer could not start or answer on this machine (no graphics adapter, no binary, ...)."""


@dataclass(frozen=True)
class Shot:
    """One written screenshot: its mission time (days) and file."""

    days: float
    path: Path


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _log_reason(log: Path) -> str:
    """The viewer's panic or error lines from its log (else its last lines), joined into one."""
    try:
        lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    except OSError:
        return "(no viewer log)"
    marked = [line for line in lines if "panicked" in line or "ERROR" in line or "error:" in line.lower()]
    return " | ".join((marked or lines)[-4:]) or "(empty viewer log)"


class HeadlessViewer:
    """A ``rerun --headless`` process of our own and the SDK's client to it (a context manager)."""

    def __init__(self, window_size: str = "1600x1000") -> None:
        from sim.commands.view import rerun_binary
        from sim.errors import UserError

        try:
            self.binary = rerun_binary()
        except UserError as exc:
            raise ViewerUnavailable(str(exc)) from None
        self.window_size = window_size
        self.home = tempfile.TemporaryDirectory(prefix="cislunar-viewer-")
        self.log = Path(self.home.name) / "viewer.log"
        self.process: subprocess.Popen | None = None
        self.client = None

    def __enter__(self) -> "HeadlessViewer":
        import rerun as rr

        port = _free_port()
        env = dict(os.environ, HOME=self.home.name, XDG_RUNTIME_DIR=self.home.name, RUST_LOG="warn")
        with self.log.open("wb") as sink:
            self.process = subprocess.Popen(
                [str(self.binary), "--headless", "--port", str(port), "--bind", "127.0.0.1",
                 "--window-size", self.window_size, "--hide-welcome-screen"],
                stdin=subprocess.DEVNULL, stdout=sink, stderr=subprocess.STDOUT, env=env,
            )
        deadline = time.monotonic() + VIEWER_START_S
        last_error = ""
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                reason = f"the viewer exited with status {self.process.returncode}: {_log_reason(self.log)}"
                self._stop()
                raise ViewerUnavailable(reason)
            try:
                self.client = rr.Viewer.connect(f"rerun+http://127.0.0.1:{port}/proxy")
                self.client.get_state()
                break
            except Exception as exc:  # the server is not listening yet
                last_error = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
                time.sleep(0.3)
        else:
            reason = f"the viewer did not answer within {VIEWER_START_S:.0f} s ({last_error}): {_log_reason(self.log)}"
            self._stop()
            raise ViewerUnavailable(reason)
        # Load the whole file directly (not chunk by chunk through the viewer catalog), no toasts
        # over the layout, no network check.
        try:
            self.client.set_settings(
                {"use_viewer_catalog": False, "show_notification_toasts": False, "check_for_updates_on_startup": False}
            )
        except ConnectionError as exc:
            error = self._exited(exc)
            self._stop()
            raise error from None
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop()

    def _stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(timeout=10)
        self.home.cleanup()

    def _exited(self, exc: ConnectionError) -> ViewerUnavailable | ConnectionError:
        """A lost connection to a viewer that has exited means it could not run here (its render context
        fails after its server started, e.g. without a Vulkan adapter); any other is an error."""
        try:
            self.process.wait(timeout=5)
        except subprocess.TimeoutExpired:
            return exc
        return ViewerUnavailable(f"the viewer exited with status {self.process.returncode}: {_log_reason(self.log)}")

    def open_recording(self, recording: Path) -> tuple[float, float]:
        """Open ``recording`` and wait until it has loaded; returns the timeline's (start, end) in seconds."""
        try:
            return self._open_recording(recording)
        except ConnectionError as exc:
            raise self._exited(exc) from None

    def _open_recording(self, recording: Path) -> tuple[float, float]:
        self.client.open(str(recording.resolve()))
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        previous = None
        while time.monotonic() < deadline:
            state = self.client.get_state()
            span = _timeline_span(state)
            # Loaded: nothing left loading, and the timeline's extent unchanged over one more poll.
            if not state.loading and span is not None and span == previous:
                return span
            previous = span
            time.sleep(0.5)
        raise ViewerUnavailable(f"{recording}: still loading after {LOAD_TIMEOUT_S:.0f} s")

    def screenshot(self, seconds: float, path: Path) -> Path:
        """Pause the time cursor at ``seconds`` of mission time and save the whole viewer as a PNG."""
        try:
            self.client.set_time(TIMELINE, duration=float(seconds), play_state="paused")
            png = self.client.take_screenshot()
        except ConnectionError as exc:
            raise self._exited(exc) from None
        partial = path.with_name(path.name + ".part")
        partial.write_bytes(png)
        partial.replace(path)
        return path


def _timeline_span(state) -> tuple[float, float] | None:
    for recording in state.recordings:
        for timeline in recording.timelines:
            if timeline.name == TIMELINE and timeline.start is not None and timeline.end is not None:
                return timeline.start * 1e-9, timeline.end * 1e-9
    return None


def shot_name(days: float) -> str:
    """``view-0.5d.png`` for half a day (at most three decimals, no trailing zeros)."""
    return f"view-{days:.3f}".rstrip("0").rstrip(".") + "d.png"


def render(recording: Path, out: Path, days: list[float] | None = None, window_size: str = "1600x1000") -> list[Shot]:
    """Screenshots of ``recording`` at ``days`` (default start, middle, end), written into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    with HeadlessViewer(window_size) as viewer:
        start_s, end_s = viewer.open_recording(recording)
        if days is None:
            days = [start_s / DAY_S, 0.5 * (start_s + end_s) / DAY_S, end_s / DAY_S]
        shots = []
        for day in days:
            seconds = min(max(day * DAY_S, start_s), end_s)
            shots.append(Shot(day, viewer.screenshot(seconds, out / shot_name(day))))
    return shots


def _window_size(text: str) -> str:
    width, _, height = text.partition("x")
    if not (width.isdigit() and height.isdigit()):
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, e.g. 1600x1000, got {text!r}")
    return text


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run_dir", type=Path, help="a run folder with recording.rrd (or the .rrd file itself)")
    parser.add_argument("--days", type=float, nargs="+", default=None, help="mission times, days (default start, middle, end)")
    parser.add_argument("--out", type=Path, default=None, help="folder for the PNGs (default RUN_DIR/screenshots)")
    parser.add_argument("--window-size", type=_window_size, default="1600x1000", help="viewer size in points")
    args = parser.parse_args(argv)
    recording = args.run_dir if args.run_dir.suffix == ".rrd" else args.run_dir / "recording.rrd"
    if not recording.is_file():
        print(f"screenshots: {recording}: no recording here (a run folder written with the recording on)", file=sys.stderr)
        return 2
    out = args.out or recording.parent / "screenshots"
    tic = time.perf_counter()
    try:
        shots = render(recording, out, args.days, args.window_size)
    except ViewerUnavailable as exc:
        print(f"screenshots: the rerun viewer cannot run here: {exc}", file=sys.stderr)
        return 3
    for shot in shots:
        print(f"{shot.days:g} d: {shot.path}")
    print(f"{len(shots)} screenshot(s) in {time.perf_counter() - tic:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
