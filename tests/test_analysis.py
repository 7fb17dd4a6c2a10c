"""Tests of the deformation analysis: computations, figures (panel counts), files, the CLI command."""

from __future__ import annotations

import json
from functools import lru_cache

import numpy as np
import pytest

from sim.paper.deformation import deformation_series
from sim.paper.deformation_report import (
    FIGURE_FILES,
    DeformationSetup,
    build_figures,
    compute,
    snapshot_times,
    write_report,
)
from sim.cli import main
from sim.kernels.constants import ARCSEC_RAD

OBSERVERS = np.array([[1.1808, 0.0, -0.0551, 0.0, -0.1577, 0.0], [0.8, 0.0, 0.0, 0.0, 0.52, 0.0]])
TARGET = np.array([1.1208, 0.0, 0.0185, 0.0, 0.1804, 0.0])


def small_setup(samples: int = 40, sample_sigma: float = 1e-10) -> DeformationSetup:
    return DeformationSetup(
        target_label="halo-like target",
        target_state0=TARGET,
        observer_labels=("obs A", "obs B"),
        observer_states0=OBSERVERS,
        t0=0.0,
        steps=60,
        exposure_tu=0.02,
        buffer_tu=0.01,
        sigma_rad=ARCSEC_RAD,
        samples=samples,
        sample_sigma=sample_sigma,
        series_points=121,
    )


@lru_cache(maxsize=2)
def small_results(samples: int = 40):
    setup = small_setup(samples)
    return setup, compute(setup, np.random.default_rng(3))


def test_deformation_series_starts_at_identity_and_matches_the_kernel_path() -> None:
    setup, res = small_results()
    series, info = res.series, res.info
    assert series.times[-1] == pytest.approx(setup.t_ref)
    np.testing.assert_allclose(series.stms[-1], np.eye(6), atol=1e-14)
    assert series.cgt_max[-1] == pytest.approx(1.0)
    assert np.all(np.diff(series.cgt_eigenvalues, axis=1) <= 1e-9 * series.cgt_max[:, None])
    # deformation by backward integration from t_L vs forward STMs + symplectic inverse (window_information)
    back = deformation_series(series.states[-1], setup.t_ref, info.times)
    np.testing.assert_allclose(info.cgt_max, back.cgt_max, rtol=1e-7)
    with pytest.raises(ValueError, match="t_ref"):
        deformation_series(TARGET, 0.0, np.array([0.5]))


def test_information_series_satisfies_theorem1() -> None:
    _, res = small_results()
    info = res.info
    assert info.sigma_max.shape == (2, 60) and info.alignments.shape == (2, 60, 4)
    assert np.all(info.lower <= info.sigma_max * (1 + 1e-10))
    assert np.all(info.sigma_max <= info.upper * (1 + 1e-10))
    assert np.all(np.sum(info.alignments**2, axis=-1) <= 1 + 1e-12)


def test_sample_cloud_spread_matches_the_left_cauchy_green_prediction() -> None:
    setup = small_setup(samples=300)
    res = compute(setup, np.random.default_rng(5))
    cloud = res.cloud
    assert cloud.projections.shape == (4, 300, 2)
    np.testing.assert_allclose(cloud.times, snapshot_times(res.series))
    ratio = np.std(cloud.projections, axis=1) / cloud.linear_std
    assert np.all(np.abs(ratio - 1.0) < 0.2)  # ~4 standard errors of a 300-sample spread


def test_figures_have_the_expected_panels_and_are_written(tmp_path) -> None:
    setup, res = small_results()
    figs = build_figures(setup, res)
    assert set(figs) == set(FIGURE_FILES)
    assert len(figs["deformation"].axes) == 1
    assert len(figs["samples"].axes) == 4
    assert len(figs["bounds"].axes) == 4 * 2
    assert all(len(ax.lines) >= 1 for ax in figs["bounds"].axes)
    bounds = np.array(figs["bounds"].axes).reshape(4, 2)
    assert all(ax.get_ylabel() for ax in bounds[:, 0]), "every row says what it shows"
    # lambda_1 = lambda_2 for an angles-only sensor: drawn wide-pale under narrow-dashed, both visible
    l1, l2 = bounds[1, 0].lines[:2]
    assert l1.get_linewidth() > l2.get_linewidth() and l2.get_linestyle() == "--"
    assert all(len(ax.collections) == 1 for ax in figs["samples"].axes)
    summary = write_report(setup, np.random.default_rng(0), tmp_path)
    for name in FIGURE_FILES.values():
        data = (tmp_path / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == summary
    assert all(v["lower_violations"] == 0 and v["upper_violations"] == 0 for v in summary["theorem1"].values())


def test_cli_analyze_deformation_on_the_catalog(tmp_path, capsys) -> None:
    out = tmp_path / "def7"
    code = main(["analyze", "deformation", "--target", "7", "--out", str(out), "--horizon-tu", "0.3",
                 "--exposure-s", "2000", "--buffer-s", "1000", "--samples", "10"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["target"].startswith("target 7") and len(summary["theorem1"]) == 3
    assert sorted(p.name for p in out.iterdir()) == sorted(summary["files"])


@pytest.mark.parametrize(
    ("args", "message"),
    [(["--target", "99"], "no target with id 99"), (["--horizon-tu", "-1"], "--horizon-tu"),
     (["--samples", "1"], "--samples")],
)
def test_cli_rejects_bad_input(tmp_path, capsys, args, message) -> None:
    code = main(["analyze", "deformation", "--out", str(tmp_path), *args])
    assert code == 2
    assert message in capsys.readouterr().err
