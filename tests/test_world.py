"""World: keyed random draws (common random numbers), truth integration, measurement noise statistics."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.constants import ARCSEC_RAD, km_to_lu, mps_to_vu, s_to_tu
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.measurement import measure
from sim.orbits.catalog import load_catalog
from sim.kernels.propagate import propagate
from sim.kernels.grid import mission_grid
from sim.loop.world import NOISE_CHUNK, NoiseSource, Spacecraft, build_world, initial_errors

P0 = np.diag([km_to_lu(10.0) ** 2] * 3 + [mps_to_vu(10.0) ** 2] * 3)
DT, EPS = s_to_tu(300.0), s_to_tu(60.0)


def _craft(role: str, ids: tuple[int, ...]) -> tuple[Spacecraft, ...]:
    cat = load_catalog()
    return tuple(
        Spacecraft(i, cat.get(role, i).family, cat.get(role, i).label, cat.get(role, i).start_state()) for i in ids
    )


def _world(seed=0, obs=(1, 2), tgts=(3, 6), steps=20, noise_on=True, process_noise=None, **kwargs):
    grid = mission_grid(0.0, DT, EPS, steps * (DT + EPS))
    sigma = np.full(len(obs), 2.0 * ARCSEC_RAD)
    return build_world(
        grid, _craft("observer", obs), _craft("target", tgts), sigma_rad=sigma, initial_covariance=P0,
        seed=seed, noise_on=noise_on, process_noise=process_noise, **kwargs,
    )


def _all_stms(world, j):
    k = world.grid.steps
    return world.truth_stms.at(np.full(k, j), np.arange(k))


def test_mission_grid_counts_whole_steps():
    grid = mission_grid(0.5, DT, EPS, 10.5 * (DT + EPS))
    assert grid.steps == 10
    assert grid.decision_times[3] == pytest.approx(0.5 + 3 * (DT + EPS), abs=1e-15)
    assert np.allclose(grid.measurement_times - grid.decision_times, DT / 2)
    assert grid.end_time == pytest.approx(0.5 + 10 * (DT + EPS))
    assert mission_grid(0.0, DT, EPS, 7 * (DT + EPS)).steps == 7


def test_initial_errors_are_keyed_by_seed_and_target_id():
    a = initial_errors(5, (1, 2, 3), P0)
    b = initial_errors(5, (3, 1), P0)
    assert np.array_equal(a[0], b[1]) and np.array_equal(a[2], b[0])
    assert not np.array_equal(a, initial_errors(6, (1, 2, 3), P0))
    # distribution: the sample covariance over many seeds matches P0
    draws = np.concatenate([initial_errors(s, (1, 2), P0) for s in range(600)])
    scale = np.sqrt(np.diag(P0))
    corr = np.cov((draws / scale).T)
    assert np.abs(corr - np.eye(6)).max() < 0.15


def test_measurement_noise_is_keyed_by_look_not_by_draw_order():
    a, b = NoiseSource(3), NoiseSource(3)
    first = a.draw(1, 4, 10)
    b.draw(2, 4, NOISE_CHUNK + 5)
    b.draw(1, 4, 3)
    assert np.array_equal(b.draw(1, 4, 10), first)
    b.forget_before(2 * NOISE_CHUNK)
    assert np.array_equal(b.draw(1, 4, 10), first)
    assert not np.array_equal(NoiseSource(4).draw(1, 4, 10), first)
    assert not np.array_equal(a.draw(1, 4, 11), first)


def test_truth_is_the_flow_of_the_perturbed_start_and_measurements_are_exact_without_noise():
    w = _world(noise_on=False)
    traj = propagate(w.truth_initial[1], w.grid.measurement_times, 0.0)
    assert np.abs(w.truth_states[1] - traj.states).max() < 1e-12
    assert np.abs(_all_stms(w, 1) - traj.stms).max() < 1e-9 * np.abs(traj.stms).max()
    nominal = np.stack([t.state for t in w.targets])
    assert np.allclose(w.truth_initial - nominal, initial_errors(0, (3, 6), P0), rtol=1e-9, atol=1e-15)
    assert np.array_equal(w.measurement(0, 1, 7), measure(w.observer_states[0, 7], w.truth_states[1, 7]))


def test_measurement_noise_has_the_covariance_R():
    w = _world(steps=4)
    z = np.stack([w.measurement(1, 0, k % 4) - measure(w.observer_states[1, k % 4], w.truth_states[0, k % 4])
                  for k in range(4)])
    sigma = w.sigma_rad[1]
    std = sigma * np.array([1.0] * 3 + [np.sqrt(2.0) / DT] * 3)
    # many looks: reuse the source across steps of a long grid
    src = NoiseSource(11)
    draws = np.stack([src.draw(1, 2, k) for k in range(3000)])
    assert np.abs(draws.std(axis=0) - 1.0).max() < 0.05
    assert np.abs(np.corrcoef(draws.T) - np.eye(6)).max() < 0.06
    assert np.allclose(z / std, np.stack([w.noise.draw(2, 3, k) for k in range(4)]))


def test_common_random_numbers_across_observer_sets_and_seeds():
    a = _world(seed=1, obs=(1, 2))
    b = _world(seed=1, obs=(2, 3))
    assert np.array_equal(a.truth_initial, b.truth_initial)
    za = a.measurement(1, 0, 5) - measure(a.observer_states[1, 5], a.truth_states[0, 5])
    zb = b.measurement(0, 0, 5) - measure(b.observer_states[0, 5], b.truth_states[0, 5])
    assert np.array_equal(za, zb)
    c = _world(seed=2)
    assert not np.array_equal(a.truth_initial, c.truth_initial)


def test_process_noise_kicks_spread_the_truth_like_Q():
    steps = 2
    base = _world(steps=steps)
    q = ProcessNoise(5e-7)
    again = [_world(seed=0, steps=steps, process_noise=q) for _ in range(2)]
    assert np.array_equal(again[0].truth_states, again[1].truth_states)
    spread = []
    for seed in range(150):
        w = _world(seed=seed, steps=steps, process_noise=q)
        ref = _world(seed=seed, steps=steps)
        spread.append(w.truth_states[0, 1] - ref.truth_states[0, 1])
    spread = np.array(spread)
    # one kick after t_0' propagated to t_1': covariance Phi Q Phi^T with Phi = Phi(t_1', t_0')
    stms = _all_stms(base, 0)
    phi = stms[1] @ np.linalg.inv(stms[0])
    expected = phi @ q.covariance(base.grid.step_tu) @ phi.T
    ratio = np.diag(np.cov(spread.T)) / np.diag(expected)
    assert np.all((ratio > 0.65) & (ratio < 1.45))
    # with zero spectral density the truth is the deterministic one
    zero = _world(steps=steps, process_noise=ProcessNoise(0.0))
    assert np.array_equal(zero.truth_states, base.truth_states)


@pytest.mark.parametrize("process_noise", [None, ProcessNoise(5e-7)], ids=["deterministic", "process-noise"])
def test_truth_stms_over_the_budget_are_integrated_again_to_the_same_numbers(process_noise):
    kept = _world(steps=6, process_noise=process_noise)
    again = _world(steps=6, process_noise=process_noise, stm_budget_bytes=0)
    assert kept.truth_stms.stms is not None and again.truth_stms.stms is None
    assert np.array_equal(kept.truth_states, again.truth_states)
    targets, steps = np.array([1, 0, 1, 1, 0]), np.array([5, 0, 2, 2, 3])
    expected = kept.truth_stms.at(targets, steps)
    assert np.array_equal(again.truth_stms.at(targets, steps), expected)
    assert np.array_equal(again.truth_stms.at(targets, steps), expected)  # the remembered answer
    assert np.array_equal(again.truth_stms.at(targets[:2], steps[:2]), expected[:2])
