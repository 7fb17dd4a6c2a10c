"""The paper's open-loop comparison: metrics, the paper-scenario inequalities, the command's outputs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim.cli import main
from sim.kernels.measurement import information_gain
from sim.config.schema import PaperTableParameters
from sim.paper.table import METRICS, POLICIES, build_window, target_matrices, trace_and_sigma_max

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "paper-table.yaml"


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, Path]:
    """`cislunar paper-table --json` on the default (paper) config, in a subprocess so fd 1 is checked."""
    out = tmp_path_factory.mktemp("paper-table")
    proc = subprocess.run(
        [sys.executable, "-m", "sim.cli", "paper-table", "--config", str(DEFAULT_CONFIG), "--json", "--out", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout), out  # the whole of stdout must be one JSON document


def test_json_has_parameters_and_every_policy(paper_run: tuple[dict, Path]) -> None:
    doc, _ = paper_run
    assert set(doc) == {"parameters", "policies"}
    p = doc["parameters"]
    for key in ("sigma_arcsec", "exposure_s", "buffer_s", "steps", "t0_tu", "t_L_tu", "n_min"):
        assert key in p
    assert p["t_L_tu"] == pytest.approx(p["t0_tu"] + p["steps"] * (p["exposure_s"] + p["buffer_s"]) / 382981.289129055)
    assert p["t_L_tu"] - p["t0_tu"] >= 1.0
    assert set(doc["policies"]) == set(POLICIES)
    for entry in doc["policies"].values():
        for key in (*METRICS, "gap", "status", "looks_per_target", "wall_time_s"):
            assert key in entry
        assert len(entry["looks_per_target"]) == len(p["targets"])
        assert sum(entry["looks_per_target"]) <= len(p["observers"]) * p["steps"]


def test_paper_scenario_inequalities(paper_run: tuple[dict, Path]) -> None:
    doc, _ = paper_run
    pol, n_min = doc["policies"], doc["parameters"]["n_min"]
    assert min(pol["myopic-repaired"]["looks_per_target"]) >= n_min
    assert pol["predictive-max"]["sum_trace"] >= pol["myopic-repaired"]["sum_trace"]
    for other in ("myopic", "myopic-repaired", "predictive-max"):
        assert pol["predictive-maxmin"]["min_trace"] >= pol[other]["min_trace"]
    for name in ("predictive-max", "predictive-maxmin"):
        assert min(pol[name]["looks_per_target"]) >= n_min
        assert pol[name]["status"] == "optimal"
    # the optimisers' objectives (from the trace coefficients) equal the metrics from the matrices
    assert pol["predictive-max"]["objective"] == pytest.approx(pol["predictive-max"]["sum_trace"], rel=1e-9)
    assert pol["predictive-maxmin"]["objective"] == pytest.approx(pol["predictive-maxmin"]["min_trace"], rel=1e-9)


def test_outputs_written(paper_run: tuple[dict, Path]) -> None:
    doc, out = paper_run
    for name in POLICIES:
        png = out / f"allocation-{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = (out / "table.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert len(rows) == 1 + len(POLICIES)
    for row in rows[1:]:
        cells = dict(zip(header, row.split(",")))
        assert float(cells["sum_trace"]) == doc["policies"][cells["policy"]]["sum_trace"]
    md = (out / "table.md").read_text()
    assert all(f"| {name} |" in md for name in POLICIES)
    assert json.loads((out / "result.json").read_text()) == doc
    assert not list(out.glob(".*tmp*"))


def test_metrics_match_a_per_look_loop() -> None:
    """I_j from the window's matrices vs a loop building Phi^T H^T R^-1 H Phi look by look; sigma_max by SVD."""
    params = PaperTableParameters(sigma_arcsec=2.0, exposure_s=300.0, buffer_s=5000.0, steps=6, observers=(1, 3), targets=(2, 7, 6))
    win = build_window(params)
    rng = np.random.default_rng(7)
    m, n, l_steps = win.c_projected.shape
    alloc = np.zeros((m, n, l_steps), bool)
    pick = rng.integers(-1, n, size=(m, l_steps))
    for i in range(m):
        for k in range(l_steps):
            if pick[i, k] >= 0:
                alloc[i, pick[i, k], k] = True
    ref = np.zeros((n, 6, 6))
    for i, j, k in zip(*np.nonzero(alloc)):
        gain = information_gain(win.observer_states[i, k], win.target_states[j, k], params.sigma_rad, params.exposure_tu)
        phi = win.backward_stms[j, k]
        ref[j] += phi.T @ gain @ phi
    got = target_matrices(alloc, win.matrices)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
    trace, smax = trace_and_sigma_max(got)
    np.testing.assert_allclose(trace, np.einsum("ijk,ijk->j", alloc, win.c_projected), rtol=1e-9)
    np.testing.assert_allclose(smax, [np.linalg.svd(r, compute_uv=False)[0] for r in ref], rtol=1e-9)


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ("sigma_arcsec: 1.0\nexposure_s: 600\nbuffer_s: 3400\nsteps: 0\n", "steps"),
        ("sigma_arcsec: 1.0\nexposure_s: 600\nbuffer_s: 3400\nsteps: 10\nsigma: 2\n", "sigma"),
        ("sigma_arcsec: -1\nexposure_s: 600\nbuffer_s: 3400\nsteps: 10\n", "sigma_arcsec"),
        ("sigma_arcsec: 1.0\nexposure_s: 600\nbuffer_s: 3400\nsteps: 10\ntargets: [1, 9]\n", "targets"),
    ],
)
def test_bad_config_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], body: str, field: str) -> None:
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(body)
    assert main(["paper-table", "--config", str(cfg), "--out", str(tmp_path / "out")]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and captured.out == ""
    assert str(cfg) in lines[0] and f": {field}:" in lines[0]
    assert not (tmp_path / "out").exists()
