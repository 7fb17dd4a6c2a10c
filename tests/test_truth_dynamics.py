"""Truth dynamics as a config choice: the BCR4BP truth and observers, the filters' CR3BP + tuned process noise,
and the consistency figures of summary.json; with the shipped defaults the paper scenario's filters are
consistent under both truth models (short runs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from sim.api import build_scenario, load_config, run
from sim.config.schema import TUNED_PROCESS_NOISE_M2_S3
from sim.errors import UserError
from sim.kernels import bcr4bp
from sim.kernels.propagate import propagate
from sim.orbits.bcr4bp import load_resonant_catalog
from sim.records.metrics import NEES_BAND, consistency

PAPER = Path(__file__).resolve().parents[1] / "configs" / "paper.yaml"
SHORT = {"run.duration_days": 0.25, "planner.window_steps": 20, "planner.execute_steps": 10,
         "run.recording": False, "run.figures": False}


def test_bcr4bp_truth_and_observers_fly_the_sun_perturbed_problem() -> None:
    scenario = build_scenario(load_config(PAPER, overrides={**SHORT, "truth.dynamics": "bcr4bp"}))
    world = scenario.world
    times = world.grid.measurement_times
    sun = bcr4bp.Sun()
    for j in range(len(world.targets)):
        expected = bcr4bp.propagate(world.truth_initial[j], times, world.grid.t0, stm=False, sun=sun).states
        np.testing.assert_allclose(world.truth_states[j], expected, atol=1e-12)
        cr3bp = propagate(world.truth_initial[j], times, world.grid.t0, stm=False).states
        assert np.max(np.linalg.norm(world.truth_states[j, :, :3] - cr3bp[:, :3], axis=1)) > 1e-7  # > 40 m apart
    resonant = load_resonant_catalog()
    for i, obs in enumerate(world.observers):
        orbit = resonant.orbits.get(("observer", obs.id))
        if orbit is not None:
            np.testing.assert_allclose(world.observer_states[i], orbit.states(times, sun), atol=0, rtol=0)
    for j, tgt in enumerate(world.targets):
        orbit = resonant.orbits.get(("target", tgt.id))
        if orbit is not None:  # the filters start at the counterpart's state: the nominal is on it
            np.testing.assert_allclose(tgt.state, orbit.states(np.array([0.0]), sun)[0], atol=0, rtol=0)
    # the filters keep the CR3BP and the tuned process noise of the truth model
    assert scenario.config.filter_psd_m2_s3 == TUNED_PROCESS_NOISE_M2_S3["bcr4bp"]


def test_cr3bp_truth_is_the_default_and_unchanged() -> None:
    scenario = build_scenario(load_config(PAPER, overrides=SHORT))
    world = scenario.world
    times = world.grid.measurement_times
    expected = propagate(world.truth_initial[0], times, world.grid.t0, stm=False).states
    np.testing.assert_array_equal(world.truth_states[0], expected)
    assert scenario.config.truth.dynamics == "cr3bp"
    assert scenario.config.filter_psd_m2_s3 == TUNED_PROCESS_NOISE_M2_S3["cr3bp"]


def test_auto_process_noise_is_for_filters_only() -> None:
    with pytest.raises(UserError, match="truth.process_noise.accel_psd_m2_s3: auto is for the filters"):
        load_config(PAPER, overrides={"truth.process_noise": {"accel_psd_m2_s3": "auto"}})
    with pytest.raises(UserError, match="estimator.process_noise.accel_psd_m2_s3"):
        load_config(PAPER, overrides={"estimator.process_noise": {"accel_psd_m2_s3": -1.0}})


def test_consistency_figures() -> None:
    low, high = NEES_BAND
    assert (low, high) == (float(chi2.ppf(0.025, 6)), float(chi2.ppf(0.975, 6)))
    out = consistency(np.array([5.0, 100.0, 6.0, 2.0, 0.5]), np.array([1, 0, 2, 1, 1]))
    assert out["nees_in_band_fraction"] == pytest.approx(0.75)
    assert out["nees_update_mean"] == pytest.approx(13.5 / 4)
    assert out["inconsistent"] is False
    assert consistency(np.array([900.0, 800.0]), np.array([1, 1]))["inconsistent"] is True
    assert consistency(np.array([900.0]), np.array([0]))["inconsistent"] is False


SEEDS = (0, 1, 2)
CONSISTENCY_DAYS = 2.0
"""The horizon and planning cadence (the paper config's W = 60, E = 20) the defaults were tuned on; shorter
runs or a faster cadence leave the bcr4bp filters somewhat conservative (at 1e-5 m^2/s^3: mean NEES 4.2-4.3
at 6 h-1 day, or at 2 days with W = 20, E = 10; the band's floor is 4.36)."""


@pytest.mark.parametrize("truth", ["cr3bp", "bcr4bp"])
def test_shipped_defaults_keep_the_paper_filters_consistent(truth: str) -> None:
    # time-averaged NEES at the update times of every (seed, target) pair; their mean lies in the 95% band of
    # an average of that many chi-square(6) values (the pairs' own averages scatter less than one chi-square)
    values = []
    for seed in SEEDS:
        overrides = {"run.duration_days": CONSISTENCY_DAYS, "run.seed": seed, "truth.dynamics": truth,
                     "run.recording": False, "run.figures": False}
        summary = run(load_config(PAPER, overrides=overrides)).summary
        values += [row["nees_update_mean"] for row in summary["targets"].values() if row["nees_update_mean"] is not None]
    count = len(values)
    low, high = chi2.ppf([0.025, 0.975], 6 * count) / count
    assert low <= np.mean(values) <= high, (truth, np.mean(values), low, high, values)


def test_the_truth_model_campaign_expands_to_every_truth_and_filter() -> None:
    from pathlib import Path

    from sim.campaign.spec import load_campaign

    campaign = load_campaign(Path(__file__).resolve().parents[1] / "configs" / "campaign-truth-models.yaml")
    cells = {(r.grid["truth.dynamics"], r.grid["estimator.kind"]) for r in campaign.runs}
    assert cells == {("cr3bp", "ekf"), ("cr3bp", "ukf"), ("bcr4bp", "ekf"), ("bcr4bp", "ukf")}
    assert len(campaign.runs) == 4 * 30
    assert all(r.config["run"]["duration_days"] == 28.0 and r.policy == "predictive-max" for r in campaign.runs)
