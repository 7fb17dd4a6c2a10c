"""The rerun recording: ellipsoid geometry, a written .rrd checked with the shipped `rerun` CLI, `cislunar view`."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import time
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from trace_fakes import synthetic_trace

from sim.cli import main
from sim.commands import view as view_cmd
from sim.kernels.constants import LU_KM, MU
from sim.records.recording import SIGMA_SCALE, covariance_ellipsoids, entity_paths, write_recording
from sim.records.runtrace import RunTrace

CHUNK = re.compile(r"^Chunk\(\S+\) with (\d+) rows \([^)]*\) - (\S+) - data columns")
BLUEPRINT_ROOTS = ("/container/", "/view/", "/viewport", "/time_panel", "/blueprint_panel", "/selection_panel", "/top_panel")


def rerun_cli(args: list[str], home: Path) -> subprocess.CompletedProcess:
    """The wheel's `rerun` binary with a throwaway HOME (no analytics state written to the real one)."""
    env = dict(os.environ, HOME=str(home), XDG_CONFIG_HOME=str(home / ".config"), XDG_DATA_HOME=str(home / ".local"))
    return subprocess.run([str(view_cmd.rerun_binary()), *args], capture_output=True, text=True, env=env, timeout=120)


def recorded_rows(rrd: Path, home: Path) -> Counter:
    """Entity path -> total rows over its chunks, from `rerun rrd print` (recording store only)."""
    out = rerun_cli(["rrd", "print", str(rrd)], home)
    assert out.returncode == 0, out.stderr
    rows: Counter = Counter()
    for line in out.stdout.splitlines():
        match = CHUNK.match(line)
        if match and not match.group(2).startswith(BLUEPRINT_ROOTS) and match.group(2) != "/__properties":
            rows[match.group(2).lstrip("/")] += int(match.group(1))
    return rows


def test_ellipsoids_rebuild_the_position_covariance() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 4, 6, 6))
    cov = (a @ np.swapaxes(a, -1, -2)) * 1e-10
    cov[0, 0, :3, :3] = np.diag([4.0, 1.0, 1.0]) * 1e-10  # repeated eigenvalue
    half, quat = covariance_ellipsoids(cov)
    assert half.shape == (5, 4, 3) and quat.shape == (5, 4, 4)
    np.testing.assert_allclose(np.linalg.norm(quat, axis=-1), 1.0, rtol=1e-12)
    x, y, z, w = np.moveaxis(quat, -1, 0)
    rot = np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )
    sig = half / SIGMA_SCALE
    rebuilt = rot @ (sig[..., :, None] ** 2 * np.swapaxes(rot, -1, -2))
    expected = cov[..., :3, :3] * LU_KM**2
    np.testing.assert_allclose(rebuilt, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())


def test_trace_rejects_wrong_shapes() -> None:
    good = synthetic_trace(steps=5, execute=5, orbit_samples=20)
    fields = {f: getattr(good, f) for f in good.__dataclass_fields__}
    with pytest.raises(ValueError, match="position_covariance"):
        RunTrace(**{**fields, "position_covariance": good.position_covariance[:, :4]})
    with pytest.raises(ValueError, match="look_step"):
        RunTrace(**{**fields, "look_step": good.look_step + 5})


def test_recording_verifies_and_holds_every_entity(tmp_path: Path) -> None:
    trace = synthetic_trace(steps=30, execute=8, observer_ids=(1, 3), target_ids=(2, 3, 7), orbit_samples=50)
    rrd = write_recording(tmp_path / "recording.rrd", trace)
    assert rrd.stat().st_size > 10_000
    home = tmp_path / "home"
    home.mkdir()
    verify = rerun_cli(["rrd", "verify", str(rrd)], home)
    assert verify.returncode == 0, verify.stderr
    assert "verified without error" in verify.stdout + verify.stderr
    rows = recorded_rows(rrd, home)
    expected = entity_paths(trace)
    assert dict(rows) == expected
    assert rows["world/targets/3/covariance"] == 30 and rows["planner/gap"] == 4  # windows at 0, 8, 16, 24
    for path in ("world/earth", "world/moon", "world/orbits/observer/1", "world/observers/3", "world/targets/7/truth",
                 "world/targets/7/estimate", "world/looks", "metrics/pos_sigma_km/2", "metrics/info_trace/3",
                 "planner/wall_time_s"):
        assert path in rows


def test_view_without_display_prints_the_command(tmp_path: Path, monkeypatch, capsys) -> None:
    (tmp_path / "recording.rrd").write_bytes(b"x")
    monkeypatch.setattr(view_cmd, "has_display", lambda: False)
    assert main(["view", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    recording = str((tmp_path / "recording.rrd").resolve())
    assert "no display" in out
    command = shlex.split(out.splitlines()[1])
    assert command[-1] == recording
    viewer = shutil.which(command[0]) or command[0]
    assert Path(viewer).is_file() and os.access(viewer, os.X_OK), f"{command[0]} is not an executable here"
    assert f"{sys.executable} -m rerun {recording}" in out


def test_printed_viewer_command_runs(tmp_path: Path) -> None:
    """The first printed command starts the shipped rerun (asked only for its version here)."""
    command = view_cmd.viewer_command(tmp_path / "recording.rrd")
    env = dict(os.environ, HOME=str(tmp_path))
    done = subprocess.run([*command[:-1], "--version"], capture_output=True, text=True, env=env, timeout=60)
    assert done.returncode == 0 and "rerun" in done.stdout.lower()


def test_view_launches_the_shipped_viewer(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "recording.rrd").write_bytes(b"x")
    calls = []
    monkeypatch.setattr(view_cmd, "has_display", lambda: True)
    monkeypatch.setattr(view_cmd.subprocess, "run", lambda cmd, check: calls.append(cmd))
    assert main(["view", str(tmp_path)]) == 0
    assert calls == [[str(view_cmd.rerun_binary()), "--bind", "127.0.0.1", str(tmp_path / "recording.rrd")]]
    assert view_cmd.rerun_binary().is_file()
    assert main(["view", str(tmp_path), "--bind", "0.0.0.0"]) == 0
    assert calls[-1][1:3] == ["--bind", "0.0.0.0"]


def test_the_viewer_server_listens_on_loopback_only(tmp_path: Path) -> None:
    """The shipped rerun binary, started with the bind `cislunar view` passes, listens on 127.0.0.1 only."""
    import socket

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    env = dict(os.environ, HOME=str(tmp_path))
    proc = subprocess.Popen([str(view_cmd.rerun_binary()), "--bind", view_cmd.VIEWER_BIND, "--serve-grpc", "--port", str(port)],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        listening: set[str] = set()
        deadline = time.monotonic() + 60
        while not listening and time.monotonic() < deadline:
            time.sleep(0.2)
            for table in ("/proc/net/tcp", "/proc/net/tcp6"):
                for line in Path(table).read_text().splitlines()[1:]:
                    local, state = line.split()[1], line.split()[3]
                    if state == "0A" and int(local.rsplit(":", 1)[1], 16) == port:
                        listening.add(local.rsplit(":", 1)[0])
        assert listening == {"0100007F"}  # 127.0.0.1, nothing on 0.0.0.0 or ::
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_view_missing_recording_is_one_line(tmp_path: Path, capsys) -> None:
    assert main(["view", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "recording.rrd" in err and "no recording" in err


def test_display_detection() -> None:
    assert not view_cmd.has_display({}, "linux")
    assert view_cmd.has_display({"DISPLAY": ":0"}, "linux")
    assert view_cmd.has_display({"WAYLAND_DISPLAY": "wayland-0"}, "linux")
    assert view_cmd.has_display({}, "darwin")


def test_recording_of_a_real_tiny_run(tmp_path: Path) -> None:
    from sim.api import load_config, run
    from sim.records.visuals import RECORDING_FILE, run_trace, write_run_visuals

    config = load_config(
        "configs/paper.yaml",
        overrides={
            "run.duration_days": 1.0,
            "scenario.observers": [1, 3],
            "scenario.targets": [2, 6],
            "planner.policy": "myopic",
            "planner.window_steps": 40,
            "planner.execute_steps": 40,
        },
    )
    result = run(config)
    world, loop = result.scenario.world, result.loop
    trace = run_trace(world, loop, "myopic")
    assert trace.look_step.size == int(loop.allocation.sum()) > 0
    for j, tid in enumerate(trace.target_ids):  # the series ends at the summary's info_trace
        np.testing.assert_allclose(trace.info_trace[j, -1], result.summary["targets"][str(tid)]["info_trace"], rtol=1e-10)
    timings = write_run_visuals(tmp_path, world, loop, "myopic")
    assert set(timings) == {"recording_s", "figures_s"}
    rrd = tmp_path / RECORDING_FILE
    home = tmp_path / "home"
    home.mkdir()
    assert rerun_cli(["rrd", "verify", str(rrd)], home).returncode == 0
    rows = recorded_rows(rrd, home)
    k, w = loop.steps_done, len(loop.planner)
    assert k == 240 and w == 6
    assert rows["world/targets/6/covariance"] == k and rows["world/looks"] == k and rows["planner/gap"] == w
    assert dict(rows) == entity_paths(trace)
    assert {p.name for p in tmp_path.iterdir()} >= {"recording.rrd", "orbits.png", "allocation-myopic.png", "uncertainty.png"}


def printed_rows(rrd: Path, home: Path) -> dict[str, list[dict[str, str]]]:
    """Entity path -> its rows, each {column: cell text}, read back from the .rrd with `rerun rrd print -vvv`
    (blueprint and recording stores alike)."""
    out = rerun_cli(["rrd", "print", "-vvv", str(rrd)], home)
    assert out.returncode == 0, out.stderr
    rows: dict[str, list[dict[str, str]]] = {}
    path, header = None, []
    for line in out.stdout.splitlines():
        match = re.match(r"^Chunk\(\S+\) with \d+ rows \([^)]*\) - (\S+) - ", line)
        if match:
            path, header = match.group(1), []
            continue
        cells = [c.strip().rstrip("│").strip() for c in line.strip().strip("│").strip().split("┆")]
        if line.startswith("│ │ RowId"):
            header = [c.split(":", 1)[-1] if ":" in c else c for c in cells]
        elif line.startswith("│ │ row_") and path is not None:
            rows.setdefault(path, []).append(dict(zip(header, cells)))
    return rows


def _vector(cell: str) -> np.ndarray:
    return np.array([float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", cell)])


def test_blueprint_in_the_file_shows_the_whole_mission_and_frames_the_scene(tmp_path: Path) -> None:
    from sim.records.recording import scene_points_km

    trace = synthetic_trace(steps=30, execute=8, observer_ids=(1, 3), target_ids=(2, 3, 7), orbit_samples=50)
    rrd = write_recording(tmp_path / "recording.rrd", trace)
    home = tmp_path / "home"
    home.mkdir()
    rows = {path: found[-1] for path, found in printed_rows(rrd, home).items()}
    views = {path: row for path, row in rows.items() if path.count("/") == 2 and path.startswith("/view/")}
    series = [p for p, row in views.items() if row.get("class_identifier") == "[TimeSeries]"]
    spatial = [p for p, row in views.items() if row.get("class_identifier") == "[3D]"]
    assert len(series) == 4 and len(spatial) == 1, views
    unbounded = "start: {Infinite=null}, end: {Infinite=null}"
    for view in series:
        assert f"timeline: mission_time, range: {{{unbounded}}}" in rows[f"{view}/VisibleTimeRanges"]["ranges"], view
        assert unbounded in rows[f"{view}/TimeAxis"]["view_range"], view
    eye = rows[f"{spatial[0]}/EyeControls3D"]
    position = _vector(eye["position"])
    target = _vector(eye["look_target"])
    assert position.shape == target.shape == (3,)
    # Every orbit point, Earth and Moon lie within 25 degrees of the line of sight (the viewer's
    # vertical field of view is wider), and in front of the eye.
    axis = (target - position) / np.linalg.norm(target - position)
    rays = scene_points_km(trace) - position
    cos = rays @ axis / np.linalg.norm(rays, axis=1)
    assert np.degrees(np.arccos(cos.min())) < 25.0
    earth = np.array([-MU * LU_KM, 0.0, 0.0])
    assert np.degrees(np.arccos(((earth - position) @ axis) / np.linalg.norm(earth - position))) < 25.0


def test_targets_share_one_colour_and_short_labels_in_the_recording(tmp_path: Path) -> None:
    from sim.records.palette import target_rgb

    trace = synthetic_trace(steps=12, execute=6, observer_ids=(1,), target_ids=(2, 5), orbit_samples=20)
    rrd = write_recording(tmp_path / "recording.rrd", trace)
    home = tmp_path / "home"
    home.mkdir()
    rows = printed_rows(rrd, home)
    for j in (2, 5):
        r, g, b = target_rgb(j)
        packed = str((r << 24) | (g << 16) | (b << 8) | 255)
        style = [row for row in rows[f"/metrics/pos_sigma_km/{j}"] if "colors" in row]
        assert style and packed in style[0]["colors"] and f"T{j}" in style[0]["names"], f"series style of target {j}"
        truth = rows[f"/world/targets/{j}/truth"][0]
        assert packed in truth["colors"] and f"T{j}" in truth["labels"], f"3-D point of target {j}"
        orbit = rows[f"/world/orbits/target/{j}"][0]
        assert packed in orbit["colors"], f"orbit colour of target {j}"
        assert orbit["family"].strip("[]") in {"halo", "dro", "dragonfly"}, orbit
