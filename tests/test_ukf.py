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
