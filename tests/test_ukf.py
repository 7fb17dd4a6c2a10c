"""UKF (filterpy adapter): equal to the Kalman filter on a linear model, to the EKF on a nearly linear case,
consistent (average NEES in the chi-square band) over 30 seeded short CR3BP runs."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.linalg import expm
from scipy.stats import chi2

from sim.kernels.constants import km_to_lu, s_to_tu
from sim.kernels.dynamics import flow_jacobian
from sim.estimation import Estimator, UkfEstimator, make_estimator, nees
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.measurement import noise_covariance
from sim.orbits.catalog import load_catalog
from tests.test_estimation import EXPOSURE, P0, SIGMA, _run, _scenario


def test_ukf_equals_the_kalman_filter_on_a_linear_model() -> None:
    # linear flow x -> expm(A dt) x (A: the CR3BP Jacobian at a halo state), linear measurement z = H x
    a = flow_jacobian(load_catalog().get("target", 3).start_state())
    rng = np.random.default_rng(3)
    h = np.eye(6) + 0.3 * rng.standard_normal((6, 6))
    r = noise_covariance(1e-3, 0.01)
    noise = ProcessNoise(1e-6)
    x0 = rng.standard_normal(6)
    p0 = np.diag(rng.uniform(0.5, 2.0, 6)) * 1e-2
    ukf = UkfEstimator(x0, p0, 0.0, noise, flow=lambda x, t0, t1: expm(a * (t1 - t0)) @ x,
                       measurement=lambda obs, x: h @ x)
    kf = KalmanFilter(dim_x=6, dim_z=6)
    kf.x, kf.P, kf.H, kf.R = x0.copy(), p0.copy(), h, r
    t = 0.0
    for k in range(12):
        dt = 0.05 + 0.01 * k
        t += dt
        ukf.predict(t)
        kf.F, kf.Q = expm(a * dt), noise.covariance(dt)
        kf.predict()
        np.testing.assert_allclose(ukf.mean, kf.x, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(ukf.covariance, kf.P, rtol=1e-8, atol=1e-12)
        for _ in range(2 if k % 3 == 0 else 1):  # sometimes two looks at one time
            z = h @ rng.standard_normal(6)
            ukf.update(z, np.zeros(6), 1e-3, 0.01)
            kf.update(z)
            # rounding: S^-1 has cond ~1e4 here (angle and rate variances 1e-6 and 2e-2), and filterpy's KF
            # uses the Joseph form where the UKF subtracts K S K^T
            np.testing.assert_allclose(ukf.mean, kf.x, rtol=1e-8, atol=1e-10)
            np.testing.assert_allclose(ukf.covariance, kf.P, rtol=1e-8, atol=1e-12)


def test_ukf_equals_the_ekf_where_the_problem_is_nearly_linear() -> None:
    # the CR3BP scenario with a 100x smaller initial uncertainty and 100x finer angles: the flow and the
    # measurement are linear over the sigma-point spread, so the two filters coincide to far below 1 sigma
    nominal, _, meas = _scenario(steps=12, seed=4)
    small = P0 * 1e-4
    ekf = make_estimator("ekf", nominal, small, 0.0)
    ukf = make_estimator("ukf", nominal, small, 0.0)
    for t, obs, z in meas:
        for est in (ekf, ukf):
            est.predict(t)
            est.update(z, obs, SIGMA * 1e-2, EXPOSURE)
        sig = np.sqrt(np.diag(ekf.covariance))
        assert np.max(np.abs(ukf.mean - ekf.mean) / sig) < 1e-3
        rel = np.abs(ukf.covariance - ekf.covariance) / np.sqrt(np.outer(np.diag(ekf.covariance), np.diag(ekf.covariance)))
        assert rel.max() < 1e-3


def test_ukf_is_consistent_over_30_seeded_runs() -> None:
    runs = 30
    values = []
    for seed in range(runs):
        nominal, truth, meas = _scenario(steps=20, seed=100 + seed)
        est = _run("ukf", nominal, meas).estimator
        values.append(float(nees(est.mean - truth[len(meas) - 1], est.covariance)))
    low, high = chi2.ppf([0.025, 0.975], 6 * runs) / runs
    assert low <= np.mean(values) <= high, (np.mean(values), low, high)


def test_ukf_protocol() -> None:
    nominal, _, meas = _scenario(steps=3)
    log = _run("ukf", nominal, meas, ProcessNoise(km_to_lu(1e-3) ** 2 / s_to_tu(1.0)))
    est = log.estimator
    assert isinstance(est, Estimator) and len(log.records) == 3 and est.time == meas[-1][0]
    np.testing.assert_allclose(est.information @ est.covariance, np.eye(6), atol=1e-6)
    with pytest.raises(ValueError, match="backward"):
        est.predict(est.time - 0.1)


# ----------------------------------------------------------------------------- the batched UKF


@pytest.fixture(scope="module")
def paper_quarter_day():
    """A quarter-day paper run's world and its executed looks (predictive-max, the batched EKF)."""
    from sim.api import build_scenario, load_config, run

    config = load_config("configs/paper.yaml", overrides={
        "run.duration_days": 0.25, "planner.policy": "predictive-max", "run.recording": False, "run.figures": False})
    scenario = build_scenario(config)
    return scenario, run(scenario).loop.allocation


@pytest.mark.parametrize("noise", [None, ProcessNoise(1e-6)])
def test_batched_ukf_equals_filterpy_per_target(paper_quarter_day, noise: ProcessNoise | None) -> None:
    from sim.estimation.bank import PerTargetFilters
    from sim.estimation.ukf import BatchedUkf
    from tests.test_bank import EXPOSURE as BANK_EXPOSURE, P0 as BANK_P0, _close, replay

    scenario, allocation = paper_quarter_day
    world = scenario.world
    allocation = allocation.copy()
    allocation[1, :, ::10] = allocation[0, :, ::10]  # some targets looked at twice in a step
    assert np.any(allocation.sum(axis=0) > 1)
    nominal = np.stack([t.state for t in world.targets])
    batched = BatchedUkf(nominal, BANK_P0, 0.0, BANK_EXPOSURE, noise)
    reference = PerTargetFilters([UkfEstimator(x, BANK_P0, 0.0, noise) for x in nominal], BANK_EXPOSURE)
    means_b, covs_b = replay(world, batched, allocation)
    means_r, covs_r = replay(world, reference, allocation)
    assert len(means_b) == np.count_nonzero(allocation.any(axis=0)) > 100
    # heyoka's batch mode may round a sigma point's last bit differently; the updates amplify it a little
    assert _close(means_b, means_r, 1e-10) and _close(covs_b, covs_r, 1e-10)
    assert _close(batched.information(), reference.information(), 1e-10)
    assert np.array_equal(batched.times, reference.times)
    with pytest.raises(ValueError, match="at most once"):
        batched.update(np.array([0, 0]), np.zeros((2, 6)), world.observer_states[:2, 0], world.sigma_rad[:2])
    with pytest.raises(ValueError, match="backward"):
        batched.predict(np.arange(2), 0.0, np.zeros((2, 6)), np.zeros((2, 6, 6)))


def test_closed_loop_with_the_batched_ukf_equals_the_filterpy_loop() -> None:
    """A quarter-day bcr4bp paper run (process noise on) with ``ukf`` and ``ukf-filterpy``: the same schedule,
    estimates to 1e-10 of the largest entry."""
    from sim.api import load_config, run
    from tests.test_bank import _close

    def loop(kind: str):
        cfg = load_config("configs/paper.yaml", overrides={
            "run.duration_days": 0.25, "planner.policy": "predictive-max", "planner.time_limit_s": 600.0,
            "truth.dynamics": "bcr4bp",
            "estimator.kind": kind, "run.recording": False, "run.figures": False})
        return run(cfg).loop

    batched, reference = loop("ukf"), loop("ukf-filterpy")
    assert np.array_equal(batched.allocation, reference.allocation)
    assert _close(batched.means.reshape(-1, 6), reference.means.reshape(-1, 6), 1e-10)
    cov_b = batched.position_covariances.reshape(-1, 3, 3)
    assert _close(cov_b, reference.position_covariances.reshape(-1, 3, 3), 1e-10)
    assert _close(batched.final_information, reference.final_information, 1e-10)
