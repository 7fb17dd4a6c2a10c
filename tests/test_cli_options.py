"""``--set PATH=VALUE`` on `cislunar run` / `cislunar paper-table`, and shipped configs found from any folder."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from sim.cli import main
from sim.commands.options import SHIPPED_CONFIGS, find_config, parse_sets
from sim.errors import UserError


def test_parse_sets_reads_values_as_yaml() -> None:
    got = parse_sets(["run.duration_days=0.25", "planner.policy=round-robin", "run.recording=false",
                      "scenario.targets=[1, 2]", "run.output_dir="])
    assert got == {"run.duration_days": 0.25, "planner.policy": "round-robin", "run.recording": False,
                   "scenario.targets": [1, 2], "run.output_dir": ""}


@pytest.mark.parametrize("item, expect", [
    ("run.duration_days", "--set run.duration_days: expected PATH=VALUE"),
    ("=3", "--set =3: expected PATH=VALUE"),
    ("run..seed=3", "--set run..seed=3: expected PATH=VALUE"),
    ("sensor.sigma_arcsec=[1", "--set sensor.sigma_arcsec: the value '[1' is not valid YAML"),
])
def test_parse_sets_rejects_malformed_items(item: str, expect: str) -> None:
    with pytest.raises(UserError, match=expect.replace("[", r"\[").replace(".", r"\.")):
        parse_sets([item])


@pytest.mark.parametrize("sets, path", [
    (["run.duration_dayz=1"], "run.duration_dayz"),
    (["run.duration_days=-1"], "run.duration_days"),
    (["planner.policy=nope"], "planner.policy"),
    (["sensor.sigma_arcsec=abc"], "sensor.sigma_arcsec"),
    (["run.seed=1", "run.seed=2"], "run.seed"),
])
def test_run_set_errors_exit_2_naming_the_path(tmp_path: Path, capsys, sets: list[str], path: str) -> None:
    argv = ["run", "configs/paper.yaml", "--out", str(tmp_path / "out")]
    for item in sets:
        argv += ["--set", item]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and path in err, err
    assert not (tmp_path / "out").exists(), "nothing is written for a rejected config"


def test_set_and_the_matching_flag_together_is_an_error(tmp_path: Path, capsys) -> None:
    assert main(["run", "configs/paper.yaml", "--set", "run.seed=1", "--seed", "2", "--out", str(tmp_path)]) == 2
    assert "--set run.seed and --seed" in capsys.readouterr().err


def test_run_with_set_from_another_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    """The shipped config from an unrelated working directory, shortened and re-policied by --set."""
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "run"
    assert main(["run", "configs/paper.yaml", "--set", "run.duration_days=0.25", "--set", "planner.policy=round-robin",
                 "--set", "scenario.targets=[1, 4]", "--no-recording", "--no-figures", "--out", str(out)]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert sorted(summary["targets"]) == ["1", "4"]
    resolved = (out / "config.yaml").read_text()
    assert "round-robin" in resolved and "duration_days: 0.25" in resolved


def test_paper_table_set_errors_exit_2_naming_the_key(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)  # the default config is found from here too
    assert main(["paper-table", "--set", "stepz=3", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--set: stepz: unknown field" in err and "sigma_arcsec" in err
    assert main(["paper-table", "--set", "steps=0", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "with --set steps" in err and "steps:" in err


def test_paper_table_with_set_from_another_folder(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["paper-table", "--set", "steps=6", "--set", "targets=[1, 2, 3]", "--set", "n_min=1",
                 "--json", "--out", "pt"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["parameters"]["steps"] == 6 and list(doc["parameters"]["targets"]) == [1, 2, 3]
    assert (tmp_path / "pt" / "table.md").is_file()


def test_find_config(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert find_config("configs/paper.yaml") == SHIPPED_CONFIGS / "paper.yaml"
    assert find_config("paper.yaml") == SHIPPED_CONFIGS / "paper.yaml"
    (tmp_path / "paper.yaml").write_text("mine")
    assert find_config("paper.yaml") == Path("paper.yaml"), "a file in the working directory comes first"
    with pytest.raises(UserError, match="nope.yaml: no such file in .* nor among the shipped configs"):
        find_config("nope.yaml")
