"""tools/screenshots.py renders a recording in the real rerun viewer (headless) at chosen mission times.

Skips, saying why, where the viewer cannot start (no Vulkan adapter, no binary).
"""

from __future__ import annotations

import importlib.util
import struct
import sys
from pathlib import Path

import pytest

from sim.records.recording import write_recording
from trace_fakes import synthetic_trace

ROOT = Path(__file__).resolve().parents[1]


def _load_tool():
    spec = importlib.util.spec_from_file_location("screenshots_tool", ROOT / "tools" / "screenshots.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_screenshots_of_a_recording_at_two_mission_times(tmp_path: Path) -> None:
    tool = _load_tool()
    trace = synthetic_trace(steps=40, step_s=360.0)
    recording = write_recording(tmp_path / "recording.rrd", trace)
    try:
        shots = tool.render(recording, tmp_path / "shots", days=[0.0, 0.1], window_size="800x500")
    except tool.ViewerUnavailable as exc:
        pytest.skip(f"the rerun viewer cannot start here: {exc}")
    assert [s.path.name for s in shots] == ["view-0d.png", "view-0.1d.png"]
    for shot in shots:
        width, height = _png_size(shot.path)
        assert width >= 800 and height >= 500
        assert shot.path.stat().st_size > 20_000, "an empty or black frame compresses to almost nothing"
    assert shots[0].path.read_bytes() != shots[1].path.read_bytes(), "the time cursor did not move"


def test_screenshot_names() -> None:
    tool = _load_tool()
    assert tool.shot_name(0.0) == "view-0d.png"
    assert tool.shot_name(0.5) == "view-0.5d.png"
    assert tool.shot_name(28.0) == "view-28d.png"


def test_missing_recording_exits_2(tmp_path: Path, capsys) -> None:
    tool = _load_tool()
    assert tool.main([str(tmp_path)]) == 2
    assert "no recording here" in capsys.readouterr().err
