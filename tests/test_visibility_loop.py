"""Observation realism in the closed loop: all-off equality, truth-feasible execution, relaxed n_min, config errors."""

from __future__ import annotations

import copy
import csv
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_recording import recorded_rows

import sim.loop.feasibility
from sim.api import build_scenario, run
from sim.cli import main
from sim.api import config_from_dict
from sim.loop.feasibility import Previous, Realism
from sim.config.schema import VisibilityConfig
from sim.kernels.constants import LU_KM, TU_S
from sim.kernels.visibility import REASONS, VisibilityModel

TINY = {
    "scenario": {"observers": [1, 3], "targets": [2, 6]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "predictive-max", "window_steps": 10, "execute_steps": 5},
    "run": {"seed": 1, "duration_days": 0.2, "output_dir": "runs", "recording": False, "figures": False},
}
ALL_OFF = {
    "sun_exclusion_deg": None, "earth_limb_deg": None, "moon_limb_deg": None, "occlusion": False, "eclipse": False,
    "max_range_km": None, "limiting_magnitude": None, "noise_ref_magnitude": None, "slew_rate_deg_s": None,
    "settle_s": 30.0, "target_diameter_m": 3.0,
}
# Binding on the paper's orbits: observers 1-3 see targets 1, 4, 6, 7 at magnitude ~14-20.
REALISTIC = {
    "sun_exclusion_deg": 40.0, "earth_limb_deg": 10.0, "moon_limb_deg": 5.0, "occlusion": True, "eclipse": True,
    "limiting_magnitude": 17.0, "noise_ref_magnitude": 15.0, "slew_rate_deg_s": 2.0, "settle_s": 10.0,
}
SMALL = {
    **TINY,
    "scenario": {"observers": [1, 2, 3], "targets": [1, 4, 6, 7]},
    "planner": {"policy": "predictive-max", "window_steps": 12, "execute_steps": 6},
    "run": {**TINY["run"], "duration_days": 0.5},
}


def _write(tmp_path: Path, data: dict, name: str) -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _with(data: dict, visibility: dict | None) -> dict:
    out = copy.deepcopy(data)
    if visibility is not None:
        out["visibility"] = visibility
    return out


def test_all_off_is_bit_for_bit_the_run_without_the_model_and_skips_the_kernel(tmp_path, monkeypatch, capsys):
    def kernel_called(*args, **kwargs):
        raise AssertionError("the feasibility kernel ran although every constraint is off")

    monkeypatch.setattr(sim.loop.feasibility, "feasibility", kernel_called)
    absent, off = tmp_path / "absent", tmp_path / "off"
    assert main(["run", str(_write(tmp_path, TINY, "absent.yaml")), "--out", str(absent)]) == 0
    assert main(["run", str(_write(tmp_path, _with(TINY, ALL_OFF), "off.yaml")), "--out", str(off)]) == 0
    for name in ("summary.json", "schedule.csv", "metrics.csv"):
        assert (absent / name).read_bytes() == (off / name).read_bytes(), name
    plans = []
    for folder in (absent, off):
        with open(folder / "planner.csv") as fh:
            plans.append([{k: v for k, v in row.items() if k != "wall_time_s"} for row in csv.DictReader(fh)])
    assert plans[0] == plans[1]
    assert not (off / "visibility.csv").exists()
    assert set(json.loads((off / "summary.json").read_text())) == {"targets", "overall"}
    capsys.readouterr()


def test_non_binding_constraints_run_the_kernel_and_change_nothing(tmp_path):
    data = _with(TINY, {"sun_exclusion_deg": 0.0, "max_range_km": 1.0e7, "limiting_magnitude": 40.0})  # the schema maxima
    scen = build_scenario(config_from_dict(data))
    assert isinstance(scen.feasibility, Realism)
    with_model = run(scen)
    without = run(config_from_dict(TINY))
    assert with_model.loop.visibility is not None and with_model.loop.visibility.allowed.all()
    for key in ("targets", "overall"):
        assert json.dumps(with_model.summary[key]) == json.dumps(without.summary[key])
    np.testing.assert_array_equal(with_model.loop.allocation, without.loop.allocation)
    for name in ("position_covariances", "velocity_variance", "nees"):
        np.testing.assert_array_equal(getattr(with_model.loop, name), getattr(without.loop, name))
    assert with_model.summary["visibility"]["allowed_fraction"] == 1.0


@pytest.fixture(scope="module")
def realistic_run(tmp_path_factory):
    """A binding realistic run written to a folder (figures and recording on)."""
    data = _with(SMALL, REALISTIC)
    data["run"] = {**data["run"], "recording": True, "figures": True}
    result = run(config_from_dict(data))
    folder = result.write(tmp_path_factory.mktemp("realistic") / "run")
    return result, folder


def test_executed_looks_satisfy_the_truth_mask_and_the_slew_constraint(realistic_run):
    result, folder = realistic_run
    scen = result.scenario
    world = scen.world
    truth = scen.feasibility.evaluate(world.observer_states, world.truth_states, world.grid.measurement_times)
    assert 0.2 < truth.allowed.mean() < 0.9  # the model binds, but not everywhere
    obs_row = {o.id: i for i, o in enumerate(world.observers)}
    tgt_row = {t.id: j for j, t in enumerate(world.targets)}
    with open(folder / "schedule.csv") as fh:
        looks = [(int(r["step"]), obs_row[int(r["observer"])], tgt_row[int(r["target"])]) for r in csv.DictReader(fh)]
    assert len(looks) > 50
    for k, i, j in looks:
        assert truth.allowed[i, j, k], (k, i, j, truth.why(i, j, k))
    by_slot = {(k, i): j for k, i, j in looks}
    assert len(by_slot) == len(looks)  # one look per observer and step
    transitions = 0
    for (k, i), j in by_slot.items():
        nxt = by_slot.get((k + 1, i))
        if nxt is not None and nxt != j:
            transitions += 1
            assert not truth.slew_conflicts.step(k)[i, j, nxt], (k, i, j, nxt)
    assert transitions > 0 and truth.slew_conflicts.dense().any()  # retargets happen, some are forbidden
    vis = result.loop.visibility
    np.testing.assert_array_equal(vis.reasons, truth.reasons)
    assert vis.sigma_scale is not None and vis.sigma_scale[result.loop.allocation].max() > 1.0


def test_realistic_run_folder_reports_why_looks_were_impossible(realistic_run, tmp_path):
    result, folder = realistic_run
    world = result.scenario.world
    k, m, n = result.loop.steps_done, len(world.observers), len(world.targets)
    with open(folder / "visibility.csv") as fh:
        pairs = list(csv.DictReader(fh))
    with open(folder / "visibility-steps.csv") as fh:
        steps = list(csv.DictReader(fh))
    assert len(pairs) == m * n and len(steps) == k
    vis = result.loop.visibility
    for row in pairs:
        i = [o.id for o in world.observers].index(int(row["observer"]))
        j = [t.id for t in world.targets].index(int(row["target"]))
        assert float(row["allowed_fraction"]) == pytest.approx(vis.allowed[i, j].mean())
        assert float(row["faint_fraction"]) == pytest.approx(vis.reasons[REASONS.index("faint"), i, j].mean())
    assert sum(int(s["sun"]) for s in steps) == int(vis.reasons[REASONS.index("sun")].sum()) > 0
    assert all(int(s["allowed"]) == vis.allowed[:, :, int(s["step"])].sum() for s in steps)
    summary = json.loads((folder / "summary.json").read_text())
    shares = summary["visibility"]["first_reason_share"]
    assert set(shares) == set(REASONS) and sum(shares.values()) == pytest.approx(1.0)
    assert (folder / "visibility.png").stat().st_size > 10_000
    home = tmp_path / "home"
    home.mkdir()
    from sim.records.recording import entity_paths
    from sim.records.visuals import run_trace

    # The run folder's recording carries the custody-threshold and initial 1-sigma lines.
    trace = replace(run_trace(world, result.loop, "predictive-max"), custody_threshold_km=1.0, initial_pos_sigma_km=1.0)
    rows = recorded_rows(folder / "recording.rrd", home)
    assert dict(rows) == entity_paths(trace)
    assert rows["visibility/refused/faint"] == k
    first = vis.first_reason()[0, 0]
    assert rows[f"visibility/pairs/{world.observers[0].id}/{world.targets[0].id}"] == 1 + int((first[1:] != first[:-1]).sum())


def test_the_truth_drops_planned_looks_it_forbids():
    scen = build_scenario(config_from_dict(_with(SMALL, REALISTIC)))
    world, real = scen.world, scen.feasibility
    steps = np.arange(40, 60)
    m, n = len(world.observers), len(world.targets)
    planned = np.zeros((m, n, steps.size), dtype=bool)
    for i in range(m):  # every observer alternates between two targets, every step
        planned[i, (np.arange(steps.size) + i) % 2 * 2, np.arange(steps.size)] = True
    prev = Previous(float(world.grid.measurement_times[39]), world.observer_states[:, 39], world.truth_states[:, 39],
                    np.eye(m, n, dtype=bool))
    out = real.execute(planned, world.grid.measurement_times[steps], world.observer_states[:, steps],
                       world.truth_states[:, steps], prev)
    truth = real.evaluate(world.observer_states[:, 39:60], world.truth_states[:, 39:60], world.grid.measurement_times[39:60])
    assert not np.any(out.executed & ~truth.allowed[:, :, 1:])
    np.testing.assert_array_equal(out.dropped_mask, planned & ~truth.allowed[:, :, 1:])
    np.testing.assert_array_equal(out.executed | out.dropped_mask | out.dropped_slew, planned)
    assert out.dropped_slew.any() and out.dropped_mask.any()
    for k in range(steps.size):  # executed looks never break the slew from the previous executed look
        last = prev.looks if k == 0 else out.executed[:, :, k - 1]
        conflicts = truth.slew_conflicts.step(k)
        for i in range(m):
            for j in np.flatnonzero(last[i]):
                assert not np.any(conflicts[i, j] & out.executed[i, :, k])


def test_brightness_noise_scales_the_measurement_noise():
    world = build_scenario(config_from_dict(TINY)).world
    exact = world.measurement(0, 1, 7, sigma_scale=0.0)
    one, three = world.measurement(0, 1, 7), world.measurement(0, 1, 7, sigma_scale=3.0)
    np.testing.assert_allclose(three - exact, 3.0 * (one - exact), rtol=1e-9, atol=0.0)


def test_a_target_that_is_never_bright_enough_is_relaxed_and_reported(tmp_path, capsys):
    vis = {"limiting_magnitude": 19.0, "targets": {6: {"diameter_m": 0.01}}}
    out = tmp_path / "faint"
    assert main(["run", str(_write(tmp_path, _with(TINY, vis), "faint.yaml")), "--out", str(out)]) == 0
    printed = capsys.readouterr()
    assert "n_min could not hold" in printed.err and "planner.csv" in printed.err
    assert "of looks possible on the truth" in printed.out and "faint" in printed.out
    with open(out / "planner.csv") as fh:
        planner = list(csv.DictReader(fh))
    assert planner and all("1:1" in row["relaxed"].split(";") for row in planner)  # target 6 is index 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["targets"]["6"]["looks"] == 0 and summary["targets"]["2"]["looks"] > 0
    assert summary["visibility"]["target_visible_fraction"]["6"] == 0.0
    assert summary["visibility"]["first_reason_share"]["faint"] > 0.0


def test_magnitude_offsets_follow_size_and_albedo():
    metre = 1e-3 / LU_KM
    model = VisibilityModel(target_diameter_lu=2.0 * metre, target_albedo=0.2)
    offsets = sim.loop.feasibility.magnitude_offsets(
        np.array([2.0, 20.0, 2.0]) * metre, np.array([0.2, 0.2, 0.02]), model
    )
    np.testing.assert_allclose(offsets, [0.0, -5.0, 2.5], atol=1e-12)
    assert sim.loop.feasibility.magnitude_offsets(np.array([2.0 * metre]), np.array([0.2]), model) is None


def test_config_converts_visibility_once_into_the_kernels_units():
    config = VisibilityConfig(
        sun_exclusion_deg=40.0, earth_limb_deg=10.0, moon_limb_deg=5.0, max_range_km=4.0e5, target_diameter_m=3.0,
        slew_rate_deg_s=1.0, settle_s=10.0, sun_angle0_deg=90.0, targets={2: {"diameter_m": 30.0}},
    )
    model = config.model()
    assert model.sun_exclusion_rad == pytest.approx(math.radians(40.0))
    assert (model.earth_limb_rad, model.moon_limb_rad) == pytest.approx((math.radians(10.0), math.radians(5.0)))
    assert model.max_range_lu == pytest.approx(4.0e5 / LU_KM)
    assert model.target_diameter_lu == pytest.approx(3.0e-3 / LU_KM)
    assert model.slew_rate_rad_tu == pytest.approx(math.radians(1.0) * TU_S)
    assert model.settle_tu == pytest.approx(10.0 / TU_S)
    assert model.sun_angle0_rad == pytest.approx(math.pi / 2)
    diameters, _ = config.optics([1, 2])
    assert diameters == pytest.approx([3.0e-3 / LU_KM, 30.0e-3 / LU_KM])
    assert sim.loop.feasibility.magnitude_offsets(np.array(diameters), np.array([0.2, 0.2]), model) == pytest.approx(
        [0.0, -5.0]
    )
    assert not VisibilityConfig().model().active and model.active


@pytest.mark.parametrize(
    ("visibility", "needle"),
    [
        ({"sun_exclusion": 40.0}, "unknown key 'sun_exclusion'"),
        ({"earth_limb_deg": -5.0}, "visibility.earth_limb_deg"),
        ({"slew_rate_deg_s": 0.0}, "visibility.slew_rate_deg_s"),
        ({"targets": {9: {"albedo": 0.3}}}, "visibility.targets.9"),
        ({"targets": {2: {"size": 3.0}}}, "unknown key 'size'"),
    ],
)
def test_bad_visibility_section_exits_2_with_one_line(tmp_path, capsys, visibility, needle):
    assert main(["run", str(_write(tmp_path, _with(TINY, visibility), "bad.yaml"))]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err
