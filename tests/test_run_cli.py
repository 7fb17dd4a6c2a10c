"""`cislunar run`: run folder, summary schema, determinism, refusal without --force, bad input, Ctrl-C."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from sim.cli import main

ROOT = Path(__file__).resolve().parents[1]

TINY = {
    "scenario": {"observers": [1, 3], "targets": [2, 6]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "predictive-max", "window_steps": 10, "execute_steps": 5},
    "run": {"seed": 1, "duration_days": 0.2, "output_dir": "runs"},
}
TARGET_KEYS = {
    "pos_sigma_km", "vel_sigma_mps", "pos_err_km", "nees_mean", "nees_median", "nees_update_mean",
    "nees_in_band_fraction", "inconsistent", "looks", "custody_fraction", "info_trace",
}
OVERALL_KEYS = {
    "worst_pos_sigma_km", "mean_pos_sigma_km", "worst_pos_err_km", "nees_mean", "nees_median", "worst_nees_update_mean",
    "inconsistent_targets", "min_custody_fraction",
    "sum_trace", "min_trace", "max_sigma_max", "min_sigma_max", "worst_pos_sigma_km_mean", "worst_pos_sigma_km_p95",
    "custody_all_days", "custody_all_fraction",
}


def _config(tmp_path: Path, data: dict = TINY, name: str = "tiny.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def test_run_writes_the_folder_with_the_documented_files(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    cfg = _config(tmp_path)
    assert main(["run", str(cfg)]) == 0
    out = tmp_path / "runs" / "tiny-predictive-max-s1"
    names = {p.name for p in out.iterdir()}
    assert {"config.yaml", "manifest.json", "metrics.csv", "schedule.csv", "planner.csv", "summary.json", "timings.json"} <= names
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) == {"targets", "overall"}
    assert set(summary["targets"]) == {"2", "6"}
    assert all(set(row) == TARGET_KEYS for row in summary["targets"].values())
    assert set(summary["overall"]) == OVERALL_KEYS
    timings = json.loads((out / "timings.json").read_text())
    assert {"integration_s", "coefficients_s", "planning_s", "filtering_s", "total_s"} <= set(timings)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and manifest["seed"] == 1 and manifest["packages"]["numpy"]
    assert "filter_psd_m2_s3" in manifest and "blas_kernels" in manifest
    with open(out / "schedule.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert rows and set(rows[0]) >= {"time_tu", "observer", "target", "information"}
    assert sum(r["target"] == "2" for r in rows) == summary["targets"]["2"]["looks"]
    with open(out / "metrics.csv") as fh:
        steps = list(csv.DictReader(fh))
    assert len(steps) == 2 * 48
    resolved = yaml.safe_load((out / "config.yaml").read_text())
    assert resolved["run"]["seed"] == 1 and resolved["sensor"]["noise"] is True
    printed = capsys.readouterr().out
    assert "pos 1-sigma km" in printed and "runs/tiny-predictive-max-s1" in printed


def test_same_seed_same_files_other_seed_differs_and_non_empty_folder_needs_force(tmp_path, capsys):
    cfg = _config(tmp_path)
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    assert main(["run", str(cfg), "--out", str(a)]) == 0
    assert main(["run", str(cfg), "--out", str(b)]) == 0
    assert main(["run", str(cfg), "--out", str(c), "--seed", "2", "--policy", "round-robin"]) == 0
    for name in ("summary.json", "schedule.csv", "metrics.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes()
    assert (a / "summary.json").read_bytes() != (c / "summary.json").read_bytes()
    assert json.loads((c / "manifest.json").read_text())["policy"] == "round-robin"
    capsys.readouterr()
    assert main(["run", str(cfg), "--out", str(a)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--force" in err and str(a) in err
    assert main(["run", str(cfg), "--out", str(a), "--force"]) == 0


@pytest.mark.parametrize(
    ("edit", "expect"),
    [
        (lambda d: d["sensor"].update(gain=3), "sensor.gain: unknown key 'gain'; valid keys here:"),
        (lambda d: d["sensor"].update(sigma_arcsec=-2.0), "sensor.sigma_arcsec: Input should be greater than or equal to 0.001"),
        (lambda d: d["scenario"].update(targets=[2, 11]), "scenario.targets[1].id: unknown target id 11; valid catalog ids"),
        (lambda d: d["planner"].update(policy="oracle"), "planner.policy: unknown policy id 'oracle'; valid: myopic"),
        (lambda d: d["run"].update(duration_days=0.01), "run.duration_days: the mission"),
    ],
)
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, edit, expect):
    data = yaml.safe_load(yaml.safe_dump(TINY))
    edit(data)
    cfg = _config(tmp_path, data)
    assert main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and str(cfg) in lines[0] and expect in lines[0], lines
    assert not (tmp_path / "out").exists()


def _ctrl_c_as_in_a_terminal() -> None:
    # A test run started in the background inherits SIGINT ignored, which the child would keep.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _cli(*args: str, cwd: Path) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", "import sys; from sim.cli import main; sys.exit(main())", *args],
        cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])},
        preexec_fn=_ctrl_c_as_in_a_terminal,
    )


def test_bad_input_in_a_real_process_prints_no_traceback(tmp_path):
    data = yaml.safe_load(yaml.safe_dump(TINY))
    data["planner"]["policy"] = "oracle"
    proc = _cli("run", str(_config(tmp_path, data)), cwd=tmp_path)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_ctrl_c_leaves_readable_files_and_says_where(tmp_path):
    data = yaml.safe_load(yaml.safe_dump(TINY))
    data["run"]["duration_days"] = 100.0  # ~40 s of loop on an idle machine: the signal lands inside it
    data["planner"].update(policy="round-robin", window_steps=10, execute_steps=2)
    out = tmp_path / "long"
    proc = _cli("run", str(_config(tmp_path, data)), "--out", str(out), cwd=tmp_path)
    deadline = time.time() + 120
    while not (out / "manifest.json").exists() and time.time() < deadline:
        time.sleep(0.1)
    time.sleep(2.0)  # inside the loop (world setup takes well under a second)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and str(out) in err
    for path in out.iterdir():
        assert not path.name.startswith("."), f"temporary file left behind: {path.name}"
        if path.suffix == ".json":
            json.loads(path.read_text())
        elif path.suffix == ".csv":
            with open(path) as fh:
                list(csv.DictReader(fh))
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] in ("interrupted", "running")
    if manifest["status"] == "interrupted":
        summary = json.loads((out / "summary.json").read_text())
        assert set(summary) == {"targets", "overall"}


@pytest.mark.parametrize(("dynamics", "psd"), [("cr3bp", 1e-12), ("bcr4bp", 1.5e-5)])
def test_the_manifest_records_the_psd_auto_resolved_to(dynamics: str, psd: float) -> None:
    from sim.config.loading import load_config
    from sim.records.run_writer import run_manifest

    config = load_config(ROOT / "configs" / "paper.yaml", {"truth.dynamics": dynamics})
    assert config.estimator.process_noise.accel_psd_m2_s3 == "auto"
    assert run_manifest(config, None)["filter_psd_m2_s3"] == psd
