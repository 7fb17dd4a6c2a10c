"""The rerun recording: ellipsoid geometry, a written .rrd checked with the shipped `rerun` CLI, `cislunar view`."""

from __future__ import annotations

import os
import re
import subprocess
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from trace_fakes import synthetic_trace

from sim.cli import main
from sim.commands import view as view_cmd
from sim.kernels.constants import LU_KM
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
    with pytest.raises(ValueError, match="covariance"):
        RunTrace(**{**fields, "covariance": good.covariance[:, :4]})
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
    expected = {path: (count or 1) for path, count in entity_paths(trace).items()}  # static: one row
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
    assert "no display" in out and f"rerun {(tmp_path / 'recording.rrd').resolve()}" in out


def test_view_launches_the_shipped_viewer(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "recording.rrd").write_bytes(b"x")
    calls = []
    monkeypatch.setattr(view_cmd, "has_display", lambda: True)
    monkeypatch.setattr(view_cmd.subprocess, "run", lambda cmd, check: calls.append(cmd))
    assert main(["view", str(tmp_path)]) == 0
    assert calls == [[str(view_cmd.rerun_binary()), str(tmp_path / "recording.rrd")]]
    assert view_cmd.rerun_binary().is_file()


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
    assert dict(rows) == {path: (count or 1) for path, count in entity_paths(trace).items()}
    assert {p.name for p in tmp_path.iterdir()} >= {"recording.rrd", "orbits.png", "allocation-myopic.png", "uncertainty.png"}
