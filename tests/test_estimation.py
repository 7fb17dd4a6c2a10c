"""Estimators: EKF (filterpy adapter) against EIF, against a hand-written Kalman update, process noise."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.constants import ARCSEC_RAD, km_to_lu, mps_to_vu, s_to_tu
from sim.estimation import EifEstimator, EkfEstimator, UpdateLog, make_estimator, nees
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.measurement import jacobian, measure, noise_covariance
from sim.orbits.catalog import load_catalog
from sim.kernels.propagate import propagate, propagate_state

SIGMA = 2.0 * ARCSEC_RAD
EXPOSURE = s_to_tu(300.0)
P0 = np.diag([km_to_lu(10.0) ** 2] * 3 + [mps_to_vu(10.0) ** 2] * 3)


def _scenario(steps: int = 40, dt: float = 0.02, seed: int = 0):
    """Observer 1 and 2 alternately measuring target 3 (catalog), truth offset by a draw from P0."""
    cat = load_catalog()
    obs0 = [cat.get("observer", 1).start_state(), cat.get("observer", 2).start_state()]
    nominal = cat.get("target", 3).start_state()
    rng = np.random.default_rng(seed)
    truth0 = nominal + np.linalg.cholesky(P0) @ rng.standard_normal(6)
    times = dt * np.arange(1, steps + 1)
    truth = propagate(truth0, times, 0.0, stm=False).states
    observers = [propagate(o, times, 0.0, stm=False).states for o in obs0]
    std = SIGMA * np.array([1.0] * 3 + [np.sqrt(2.0) / EXPOSURE] * 3)
    meas = []
    for k, t in enumerate(times):
        obs = observers[k % 2][k]
        meas.append((t, obs, measure(obs, truth[k]) + std * rng.standard_normal(6)))
    return nominal, truth, meas


def _run(kind: str, nominal, meas, noise: ProcessNoise | None = None) -> UpdateLog:
    log = UpdateLog(make_estimator(kind, nominal, P0, 0.0, noise))
    for t, obs, z in meas:
        log.estimator.predict(t)
        log.update(z, obs, SIGMA, EXPOSURE)
    return log


@pytest.mark.parametrize("noise", [None, ProcessNoise(1e-6)])
def test_ekf_and_eif_posteriors_agree(noise):
    nominal, truth, meas = _scenario()
    ekf_log, eif_log = _run("ekf", nominal, meas, noise), _run("eif", nominal, meas, noise)
    ekf, eif = ekf_log.estimator, eif_log.estimator
    assert isinstance(ekf, EkfEstimator) and isinstance(eif, EifEstimator)
    assert len(ekf_log.records) == len(eif_log.records) == len(meas)
    for a, b in zip(ekf_log.records, eif_log.records, strict=True):
        cov_rel = np.abs(a.posterior_covariance - b.posterior_covariance).max() / np.abs(a.posterior_covariance).max()
        assert cov_rel < 1e-8
        mean_rel = np.abs(a.posterior_mean - b.posterior_mean).max() / np.abs(a.posterior_mean).max()
        assert mean_rel < 1e-8
        # stronger: the means agree to a tiny fraction of their own uncertainty
        sig = np.sqrt(np.diag(a.posterior_covariance))
        assert np.abs(a.posterior_mean - b.posterior_mean).max() < 1e-6 * sig.min()
        assert abs(a.nis - b.nis) < 1e-8 * max(1.0, a.nis)
    info_rel = np.abs(ekf.information - eif.information).max() / np.abs(eif.information).max()
    assert info_rel < 1e-8
    # the filters actually learned something: the error is within a few sigma and far below the prior
    err = ekf.mean - truth[-1]
    assert nees(err, ekf.covariance) < 40.0
    assert np.sqrt(np.trace(ekf.covariance[:3, :3])) < 0.2 * np.sqrt(np.trace(P0[:3, :3]))


def test_ekf_update_matches_textbook_kalman_update():
    nominal, _, meas = _scenario(steps=3)
    t, obs, z = meas[0]
    est = EkfEstimator(nominal, P0, 0.0)
    est.predict(t)
    prior_x, prior_p = est.mean, est.covariance
    rec = UpdateLog(est).update(z, obs, SIGMA, EXPOSURE)
    h = jacobian(obs, prior_x)
    r = noise_covariance(SIGMA, EXPOSURE)
    s = h @ prior_p @ h.T + r
    k = prior_p @ h.T @ np.linalg.inv(s)
    nu = z - measure(obs, prior_x)
    x_ref = prior_x + k @ nu
    p_ref = (np.eye(6) - k @ h) @ prior_p
    assert np.allclose(rec.posterior_mean, x_ref, rtol=0, atol=1e-12 * np.abs(x_ref).max())
    assert np.abs(rec.posterior_covariance - p_ref).max() < 1e-8 * np.abs(p_ref).max()
    assert rec.nis == pytest.approx(float(nu @ np.linalg.solve(s, nu)), rel=1e-10)


def test_prediction_is_stm_congruence_and_reuses_an_integration():
    nominal, _, _ = _scenario(steps=1)
    state, phi = propagate_state(nominal, 0.3, 0.0)
    for cls in (EkfEstimator, EifEstimator):
        a, b = cls(nominal, P0, 0.0), cls(nominal, P0, 0.0)
        a.predict(0.3)
        b.predict(0.3, propagated=(state, phi))
        ref = phi @ P0 @ phi.T
        # the EIF recovers P by inverting Lambda (cond(P) ~ 3e8 here): ~1e-9 relative is its rounding floor
        assert np.abs(a.covariance - ref).max() < 1e-8 * np.abs(ref).max()
        assert np.array_equal(b.mean, state)
        assert np.abs(a.mean - state).max() < 1e-12
        with pytest.raises(ValueError, match="backward"):
            a.predict(0.1)


def test_process_noise_covariance_composes_like_a_double_integrator():
    """Q(a + b) = F(b) Q(a) F(b)^T + Q(b) for x'' = w with F(b) = [[I, b I], [0, I]] (the model's premise)."""
    noise = ProcessNoise(3.7)
    a, b = 0.013, 0.029
    f = np.block([[np.eye(3), b * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    lhs = noise.covariance(a + b)
    rhs = f @ noise.covariance(a) @ f.T + noise.covariance(b)
    assert np.allclose(lhs, rhs, rtol=1e-13, atol=0)
    assert np.all(np.linalg.eigvalsh(noise.covariance(a)) > 0)
    with pytest.raises(ValueError):
        ProcessNoise(-1.0)


def test_stacked_process_noise_is_the_textbook_block_matrix_bit_for_bit():
    noise = ProcessNoise(3.7e-9)
    dts = np.concatenate([[0.0], np.random.default_rng(1).uniform(0.0, 0.5, 200)])
    eye = np.eye(3)
    blocks = np.stack([
        noise.accel_psd * np.block([[dt**3 / 3.0 * eye, dt**2 / 2.0 * eye], [dt**2 / 2.0 * eye, dt * eye]])
        for dt in dts.tolist()
    ])
    assert np.array_equal(noise.covariances(dts), blocks)
    assert np.array_equal(noise.covariance(float(dts[7])), blocks[7])


def test_exact_measurements_from_the_truth_leave_the_estimate_on_it():
    cat = load_catalog()
    obs = cat.get("observer", 3).start_state()
    tgt = cat.get("target", 6).start_state()
    for kind in ("ekf", "eif"):
        est = make_estimator(kind, tgt, P0, 0.0)
        t = 0.0
        for _ in range(10):
            t += 0.05
            x_true, _ = propagate_state(tgt, t, 0.0, stm=False)
            o, _ = propagate_state(obs, t, 0.0, stm=False)
            est.predict(t)
            est.update(measure(o, x_true), o, SIGMA, EXPOSURE)
            assert np.abs(est.mean - x_true).max() < 1e-11


def test_positive_definite_leaves_a_good_covariance_alone_and_repairs_an_indefinite_one() -> None:
    from sim.estimation.base import EIGENVALUE_FLOOR, inverse_spd, positive_definite

    rng = np.random.default_rng(5)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    good = (q * np.logspace(-11, -17, 6)) @ q.T
    good = 0.5 * (good + good.T)
    assert np.array_equal(positive_definite(good), good)
    bad = (q * np.array([1e-11, 1e-13, 1e-15, 1e-17, 1e-19, -1e-21])) @ q.T
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.cholesky(0.5 * (bad + bad.T))
    fixed = positive_definite(bad)
    np.linalg.cholesky(fixed)
    w = np.linalg.eigvalsh(fixed)
    assert w.min() >= 0.5 * EIGENVALUE_FLOOR * w.max()
    np.testing.assert_allclose(fixed, bad, atol=1e-24)
    np.testing.assert_allclose(inverse_spd(good) @ good, np.eye(6), atol=1e-6)


def test_nees_survives_a_numerically_singular_covariance_in_the_stack() -> None:
    from sim.estimation.base import nees

    rng = np.random.default_rng(6)
    cov = np.stack([np.eye(6) * 2.0, np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 0.0])])
    err = rng.normal(size=(2, 6))
    out = nees(err, cov)
    assert np.all(np.isfinite(out))
    assert out[0] == pytest.approx(err[0] @ err[0] / 2.0)
    assert out[1] == pytest.approx(err[1, :5] @ err[1, :5])
