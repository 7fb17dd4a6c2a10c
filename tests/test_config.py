"""Run config: schema, YAML loading, one-line errors naming file, field and what is valid; overrides."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from sim.api import config_from_dict, load_config, planner_options
from sim.config.loading import apply_overrides, config_to_yaml
from sim.errors import UserError

REPO = Path(__file__).resolve().parents[1]

BASE = {
    "scenario": {"observers": [1, 2], "targets": [3, {"id": 6}]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "round-robin", "window_steps": 10, "execute_steps": 5},
    "run": {"seed": 1, "duration_days": 0.5},
}


def _write(tmp_path: Path, data: dict, name: str = "c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _error(tmp_path: Path, data: dict) -> str:
    path = _write(tmp_path, data)
    with pytest.raises(UserError) as info:
        load_config(path)
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(str(path) + ": ")
    return message


def test_valid_config_loads_with_defaults_and_shorthand(tmp_path):
    cfg = load_config(_write(tmp_path, BASE))
    assert [o.id for o in cfg.scenario.observers] == [1, 2]
    assert [t.id for t in cfg.scenario.targets] == [3, 6]
    assert cfg.estimator.kind == "ekf" and cfg.estimator.initial.pos_sigma_km == 10.0
    assert cfg.run.duration == pytest.approx(0.5 * 86400 / 382981.289129055)
    assert cfg.step_s == 360.0
    again = config_from_dict(yaml.safe_load(config_to_yaml(cfg)))
    assert again == cfg


def test_explicit_orbit_and_per_observer_override(tmp_path):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    data["scenario"]["targets"].append({"id": 99, "state": [0.85, 0, 0.1, 0, 0.2, 0], "family": "halo"})
    data["sensor"]["observers"] = {2: {"sigma_arcsec": 5.0}}
    cfg = load_config(_write(tmp_path, data))
    assert cfg.scenario.targets[-1].state == [0.85, 0, 0.1, 0, 0.2, 0]
    assert cfg.sensor.observers[2].sigma_arcsec == 5.0


@pytest.mark.parametrize(
    ("edit", "field", "valid"),
    [
        (lambda d: d["sensor"].update(colour="red"), "sensor.colour", "valid keys here: sigma_arcsec"),
        (lambda d: d.update(extra={}), "extra", "valid keys here: scenario, sensor"),
        (lambda d: d["sensor"].update(sigma_arcsec=-1.0), "sensor.sigma_arcsec", "greater than or equal to 0.001"),
        (lambda d: d["scenario"]["targets"].append(42), "scenario.targets[2].id", "valid catalog ids: 1, 2, 3"),
        (lambda d: d["scenario"]["observers"].append(9), "scenario.observers[2].id", "valid catalog ids: 1, 2, 3"),
        (lambda d: d["planner"].update(policy="greedy-ish"), "planner.policy", "valid: myopic, predictive-max"),
        (lambda d: d["run"].update(duration_days=0.01), "run.duration_days", "shorter than one planning window"),
        (lambda d: d["planner"].update(execute_steps=11), "planner", "must be <= window_steps"),
        (lambda d: d.update(estimator={"kind": "pf"}), "estimator.kind", "'ekf', 'ekf-filterpy', 'eif', 'ukf' or 'ukf-filterpy'"),
        (lambda d: d["run"].update(duration_tu=1.0), "run", "exactly one of duration_days or duration_tu"),
        (lambda d: d["sensor"].update(observers={7: {"sigma_arcsec": 1.0}}), "sensor.observers.7", "valid: 1, 2"),
        (lambda d: d["planner"].update(options={"bogus": 1}), "planner.options", "unknown option"),
        (lambda d: d["scenario"].update(targets=[3, 3]), "scenario.targets", "unique"),
    ],
)
def test_bad_input_names_file_field_and_what_is_valid(tmp_path, edit, field, valid):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    edit(data)
    message = _error(tmp_path, data)
    assert f": {field}: " in message
    assert valid in message


def test_unreadable_and_non_yaml_files(tmp_path):
    with pytest.raises(UserError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: [1, 2\n")
    with pytest.raises(UserError, match="not valid YAML"):
        load_config(bad)


def test_dotted_overrides(tmp_path):
    path = _write(tmp_path, BASE)
    cfg = load_config(path, overrides={"run.seed": 7, "sensor.sigma_arcsec": 4.0, "estimator.process_noise.accel_psd_m2_s3": 1e-12})
    assert cfg.run.seed == 7 and cfg.sensor.sigma_arcsec == 4.0
    assert cfg.estimator.process_noise is not None
    with pytest.raises(UserError, match=r"sensor\.sigma: unknown field 'sigma'; valid here: sigma_arcsec"):
        apply_overrides(BASE, {"sensor.sigma": 1.0})


def test_solver_limits_reach_only_policies_that_take_them(tmp_path):
    cfg = load_config(_write(tmp_path, BASE))
    assert planner_options(cfg) == {}
    data = yaml.safe_load(yaml.safe_dump(BASE))
    data["planner"].update(policy="predictive-max", time_limit_s=3.0)
    opts = planner_options(load_config(_write(tmp_path, data)))
    assert opts["time_limit_s"] == 3.0


def test_paper_config_loads():
    cfg = load_config(REPO / "configs" / "paper.yaml")
    assert [o.id for o in cfg.scenario.observers] == [1, 2, 3]
    assert [t.id for t in cfg.scenario.targets] == [1, 2, 3, 4, 5, 6, 7]


def test_options_of_other_policies_are_dropped_but_typos_are_not(tmp_path):
    data = yaml.safe_load(yaml.safe_dump(BASE))
    data["planner"].update(policy="myopic", options={"backend": "direct"})
    assert planner_options(load_config(_write(tmp_path, data))) == {}
    data["planner"].update(policy="predictive-max")
    assert planner_options(load_config(_write(tmp_path, data)))["backend"] == "direct"
    data["planner"].update(policy="myopic", options={"backend": "direct", "bakend": "x"})
    with pytest.raises(UserError, match="planner.options: .*unknown option"):
        load_config(_write(tmp_path, data))


def test_benchmark_cases_keep_the_configs_planner_options():
    """The scaling benchmark adds its options inside the config's (setting ``planner.options`` whole
    would drop ``backend: direct`` and time another HiGHS path than the one it names)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_scaling.py"
    spec = importlib.util.spec_from_file_location("bench_scaling", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    assert bench.config_for("3x7", "predictive-maxmin", 1.0, False, 40).planner.options == {"backend": "direct", "lns_rounds": 40}
    assert bench.config_for("3x7", "predictive-max", 1.0, False, 40).planner.options == {"backend": "direct"}
    assert bench.config_for("3x7", "predictive-maxmin", 1.0, False, None, "pyomo").planner.options == {"backend": "pyomo"}
    assert bench.config_for("3x7", "predictive-maxmin", 1.0, False, 0).planner.options == {"backend": "direct", "lns_rounds": 0}
