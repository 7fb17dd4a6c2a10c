"""Property: any config, however hostile, gets exit 0 or one line and exit 2 from `cislunar run --check`.

Configs are drawn from the run-config schema itself: a valid tiny config with one to three of its
fields (any depth, found by walking the pydantic models) replaced by hostile values (inf, NaN,
huge, tiny, negative, wrong types), or a file of arbitrary (non-UTF-8) bytes. `--check` validates
and runs the scenario sanity without integrating, so no example can hang; a deadline enforces it.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from sim import cli
from sim.config.loading import _unwrap
from sim.config.schema import RunConfig

TINY: dict[str, Any] = {
    "scenario": {"observers": [1, 3], "targets": [2, 6]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "predictive-max", "window_steps": 10, "execute_steps": 5},
    "run": {"seed": 1, "duration_days": 0.1, "recording": False, "figures": False},
}


def schema_paths(model: type[BaseModel] = RunConfig, prefix: str = "") -> list[str]:
    """Every field's dotted path in the schema (sections and leaves)."""
    out = []
    for name, info in model.model_fields.items():
        path = prefix + name
        out.append(path)
        for sub in _unwrap(info.annotation):
            if isinstance(sub, type) and issubclass(sub, BaseModel):
                out += schema_paths(sub, path + ".")
    return out


PATHS = schema_paths()
HOSTILE_FLOATS = [math.inf, -math.inf, math.nan, 1e300, -1e300, 1e-300, -1e-300, 0.0, -1.0, 1e12, 2.0**63]
hostile_scalar = st.one_of(
    st.sampled_from(HOSTILE_FLOATS),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.sampled_from(["", "abc", "1e999", "nan", "-inf", "\u00e9\u00df", True, False, None]),
)
orbit_ref = st.one_of(
    st.integers(min_value=-3, max_value=12),
    st.fixed_dictionaries(
        {"id": st.integers(min_value=0, max_value=50),
         "state": st.lists(st.one_of(st.sampled_from(HOSTILE_FLOATS), st.floats(-2, 2)), min_size=5, max_size=7)},
        optional={"family": st.sampled_from(["halo", "", "dro"])},
    ),
)
hostile_value = st.recursive(
    st.one_of(hostile_scalar, st.lists(orbit_ref, max_size=3)),
    lambda inner: st.one_of(st.lists(inner, max_size=6), st.dictionaries(st.text(max_size=8), inner, max_size=3)),
    max_leaves=12,
)


def _set(tree: dict[str, Any], dotted: str, value: Any) -> None:
    *parents, last = dotted.split(".")
    node = tree
    for key in parents:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    node[last] = value


def _check(tmp_path: Path, capsys: pytest.CaptureFixture, raw: bytes) -> None:
    cfg = tmp_path / "hostile.yaml"
    cfg.write_bytes(raw)
    capsys.readouterr()
    status = cli.main(["run", str(cfg), "--check"])
    captured = capsys.readouterr()
    assert status in (0, 2), captured.err
    if status == 2:
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("cislunar: error: "), captured.err
        assert "Traceback" not in captured.err
    else:
        assert captured.err == "" and captured.out.count("\n") == 1


@pytest.fixture(autouse=True)
def _only_run(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("sim.commands.run",))


@pytest.fixture(scope="module", autouse=True)
def _warm(tmp_path_factory: pytest.TempPathFactory) -> None:
    """One check first, so the deadline measures the check and not the first imports (catalog, policies)."""
    cfg = tmp_path_factory.mktemp("warm") / "tiny.yaml"
    cfg.write_text(yaml.safe_dump(TINY))
    assert cli.main(["run", str(cfg), "--check"]) == 0


@settings(max_examples=150, deadline=5000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.tuples(st.sampled_from(PATHS), hostile_value), min_size=1, max_size=3))
def test_hostile_fields_exit_0_or_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                           changes: list[tuple[str, Any]]) -> None:
    data = copy.deepcopy(TINY)
    for dotted, value in changes:
        _set(data, dotted, value)
    _check(tmp_path, capsys, yaml.safe_dump(data).encode())


@settings(max_examples=60, deadline=5000, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.one_of(st.binary(max_size=200), st.binary(max_size=40).map(lambda b: yaml.safe_dump(TINY).encode() + b)))
def test_arbitrary_bytes_exit_0_or_one_line(tmp_path: Path, capsys: pytest.CaptureFixture, raw: bytes) -> None:
    _check(tmp_path, capsys, raw)


def test_the_valid_tiny_config_checks_ok(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    _check(tmp_path, capsys, yaml.safe_dump(TINY).encode())
    assert cli.main(["run", str(tmp_path / "hostile.yaml"), "--check"]) == 0
    assert not (tmp_path / "runs").exists()  # --check writes nothing
