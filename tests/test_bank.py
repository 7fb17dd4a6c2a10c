"""Filter banks: the batched EKF against filterpy's EKF (one estimator per target), batched propagation
against one-state propagation, the one-evaluation measurement kernel against its two halves."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.constants import ARCSEC_RAD, km_to_lu, mps_to_vu, s_to_tu
from sim.estimation import make_estimator
from sim.kernels.process_noise import ProcessNoise
from sim.estimation.bank import BatchedEkf, PerTargetFilters, Filters, NoiseDiagonals, spd_inverse_stack
from sim.estimation.base import inverse_spd
from sim.kernels.measurement import jacobian, measure, measure_and_jacobian, measure_rows, noise_covariance
from sim.orbits.catalog import load_catalog
from sim.kernels.propagate import BATCH_WIDTH, propagate, propagate_batch
from sim.loop.world import World

SIGMA = 2.0 * ARCSEC_RAD
EXPOSURE = s_to_tu(300.0)
P0 = np.diag([km_to_lu(10.0) ** 2] * 3 + [mps_to_vu(10.0) ** 2] * 3)
STEP = s_to_tu(360.0)


def _catalog_states() -> np.ndarray:
    return np.stack([rec.start_state(0.0) for rec in load_catalog().records])


# ----------------------------------------------------------------------------- kernels


@pytest.mark.parametrize("count", [1, 3, 50])
def test_row_kernels_equal_the_broadcasting_kernels_bit_for_bit(count: int) -> None:
    rng = np.random.default_rng(count)
    obs, tgt = rng.normal(size=(count, 6)), rng.normal(size=(count, 6))
    z, h = measure_and_jacobian(obs, tgt)
    assert np.array_equal(z, measure(obs, tgt)) and np.array_equal(h, jacobian(obs, tgt))
    assert np.array_equal(measure_rows(obs, tgt), measure(obs, tgt))
    with pytest.raises(ValueError, match="coincide"):
        measure_rows(obs[:1], obs[:1])


@pytest.mark.parametrize("count", [1, 2, BATCH_WIDTH, BATCH_WIDTH + 1, 10])
def test_batched_propagation_equals_one_state_propagation(count: int) -> None:
    states = _catalog_states()[:count]
    epochs = np.linspace(0.0, 0.9, count) * STEP
    epochs[0] = STEP  # one epoch at the first time: that state goes the one-state way
    times = STEP * (1.0 + np.arange(19))
    out, stms = propagate_batch(states, epochs, times)
    assert out.shape == (count, 19, 6) and stms is not None and stms.shape == (count, 19, 6, 6)
    for b in range(count):  # batch mode's vector code may round the last bit differently (rarely)
        ref = propagate(states[b], times, float(epochs[b]))
        assert np.abs(out[b] - ref.states).max() <= 1e-14 and np.abs(stms[b] - ref.stms).max() <= 1e-13
    only, none = propagate_batch(states, epochs, times, stm=False)
    assert none is None
    for b in range(count):  # without the STM the steps differ: compare with the one-state path without it
        assert np.abs(only[b] - propagate(states[b], times, float(epochs[b]), stm=False).states).max() <= 1e-14


def test_batched_propagation_does_not_depend_on_the_other_lanes() -> None:
    """A trajectory's numbers are its own: the same whatever shares its batch (so runs are reproducible)."""
    states = _catalog_states()
    epochs = np.linspace(0.0, 0.9, states.shape[0]) * STEP
    times = STEP * (1.0 + np.arange(30))
    alone, alone_stm = propagate_batch(states[[2, 2]], epochs[[2, 2]], times)
    mixed, mixed_stm = propagate_batch(states[[7, 2, 5, 0]], epochs[[7, 2, 5, 0]], times)
    assert np.array_equal(alone[0], mixed[1]) and np.array_equal(alone_stm[0], mixed_stm[1])


def test_batched_propagation_agrees_with_the_scipy_reference() -> None:
    states = _catalog_states()[3:8]
    epochs = np.array([0.0, 0.1, 0.2, 0.3, 0.4]) * STEP
    times = np.array([1.0, 5.0, 60.0]) * STEP
    fast, fast_stm = propagate_batch(states, epochs, times)
    ref, ref_stm = propagate_batch(states, epochs, times, backend="scipy")
    assert np.abs(fast - ref).max() < 1e-9
    assert np.abs(fast_stm - ref_stm).max() < 1e-7 * np.abs(ref_stm).max()


def test_batched_propagation_rejects_bad_grids() -> None:
    states, epochs = _catalog_states()[:2], np.array([0.0, 2.0 * STEP])
    with pytest.raises(ValueError, match="before an epoch"):
        propagate_batch(states, epochs, np.array([STEP, 3.0 * STEP]))
    with pytest.raises(ValueError, match="strictly increasing"):
        propagate_batch(states, 0.0 * epochs, np.array([3.0 * STEP, STEP]))
    with pytest.raises(ValueError, match="one epoch per state"):
        propagate_batch(states, epochs[:1], np.array([3.0 * STEP]))


def test_noise_diagonals_are_the_noise_covariance_diagonal() -> None:
    diag = NoiseDiagonals(EXPOSURE)
    sigmas = np.array([SIGMA, 1.5 * SIGMA, SIGMA])
    out = diag(sigmas)
    for row, sigma in zip(out, sigmas):
        assert np.array_equal(np.diag(row), noise_covariance(sigma, EXPOSURE))


def test_stacked_spd_inverse_matches_the_one_matrix_inverse() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 6, 6))
    spd = a @ np.swapaxes(a, -1, -2) + 1e-3 * np.eye(6)
    inv = spd_inverse_stack(spd)
    for b in range(4):
        ref = inverse_spd(spd[b])
        assert np.abs(inv[b] - ref).max() < 1e-10 * np.abs(ref).max()


# ----------------------------------------------------------------------------- the filters


def _banks(means: np.ndarray, noise: ProcessNoise | None) -> tuple[BatchedEkf, PerTargetFilters]:
    batched = BatchedEkf(means, P0, 0.0, EXPOSURE, noise)
    reference = PerTargetFilters([make_estimator("ekf", x, P0, 0.0, noise) for x in means], EXPOSURE)
    return batched, reference


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> bool:
    """Each matrix (or vector) of the stacks equal to ``rel`` times its largest entry."""
    scale = np.abs(b).reshape(b.shape[0], -1).max(axis=1)
    return bool(np.all(np.abs(a - b).reshape(b.shape[0], -1).max(axis=1) <= rel * scale))


@pytest.mark.parametrize("noise", [None, ProcessNoise(1e-6)])
def test_one_batched_step_equals_filterpy(noise: ProcessNoise | None) -> None:
    cat = load_catalog()
    targets = np.stack([cat.get("target", j).start_state() for j in (1, 3, 6)])
    observers = np.stack([cat.get("observer", i).start_state() for i in (1, 2, 3)])
    batched, reference = _banks(targets, noise)
    idx = np.arange(3)
    t = 0.5 * EXPOSURE
    states, stms = propagate_batch(targets, np.zeros(3), np.array([t]))
    for bank in (batched, reference):
        bank.predict(idx, t, states[:, 0], stms[:, 0])
    obs, _ = propagate_batch(observers, np.zeros(3), np.array([t]), stm=False)
    z = measure(obs[:, 0], states[:, 0] + 1e-6)
    sig = np.array([SIGMA, 2 * SIGMA, SIGMA])
    for bank in (batched, reference):
        bank.update(idx, z, obs[:, 0], sig)
        bank.settle(idx)
    assert np.array_equal(batched.means, reference.means)
    assert np.array_equal(batched.covariances, reference.covariances)
    assert np.array_equal(batched.information(), reference.information())
    with pytest.raises(ValueError, match="at most once"):
        batched.update(np.array([0, 0]), z[:2], obs[:2, 0], sig[:2])
    with pytest.raises(ValueError, match="backward"):
        batched.predict(idx, 0.0, states[:, 0], stms[:, 0])


def replay(world: World, bank: Filters, allocation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drive ``bank`` through the looks of ``allocation`` ``(M, N, K)``: per step, the targets looked at are
    predicted from their own means and updated once per look in observer order. Returns the means
    ``(U, 6)`` and covariances ``(U, 6, 6)`` after each step's updates (U target-steps with looks)."""
    t_meas = world.grid.measurement_times
    means, covs = [], []
    for g in range(allocation.shape[2]):
        plan = allocation[:, :, g]
        looked = np.flatnonzero(plan.any(axis=0))
        if looked.size == 0:
            continue
        states, stms = propagate_batch(bank.means[looked], bank.times[looked], t_meas[g : g + 1])
        bank.predict(looked, float(t_meas[g]), states[:, 0], stms[:, 0])
        observers = [np.flatnonzero(plan[:, j]) for j in looked]
        for r in range(max(o.size for o in observers)):
            who = np.array([o[r] for o in observers if o.size > r])
            tgt = np.array([j for j, o in zip(looked, observers) if o.size > r])
            z = np.stack([world.measurement(int(i), int(j), g) for i, j in zip(who, tgt)])
            bank.update(tgt, z, world.observer_states[who, g], world.sigma_rad[who])
        bank.settle(looked)
        means.append(bank.means[looked])
        covs.append(bank.covariances[looked])
    return np.concatenate(means), np.concatenate(covs)


@pytest.fixture(scope="module")
def paper_day():
    """A 1-day paper run's world and its executed looks (the loop with filterpy's EKF, predictive-max)."""
    from sim.api import build_scenario, load_config, run

    config = load_config("configs/paper.yaml", overrides={
        "run.duration_days": 1.0, "planner.policy": "predictive-max", "run.recording": False, "run.figures": False})
    scenario = build_scenario(config)
    result = run(scenario)
    return scenario, result.loop.allocation


def test_batched_ekf_equals_filterpy_on_a_one_day_paper_run(paper_day) -> None:
    scenario, allocation = paper_day
    world = scenario.world
    assert allocation.sum() == 3 * allocation.shape[2]  # every observer looks in every step
    # every 10th step, observer 2 looks where observer 1 does: targets looked at twice in a step
    allocation = allocation.copy()
    allocation[1, :, ::10] = allocation[0, :, ::10]
    assert np.any(allocation.sum(axis=0) > 1)
    nominal = np.stack([t.state for t in world.targets])
    batched, reference = _banks(nominal, None)
    means_b, covs_b = replay(world, batched, allocation)
    means_r, covs_r = replay(world, reference, allocation)
    assert _close(means_b, means_r, 1e-10)
    assert _close(covs_b, covs_r, 1e-10)
    assert _close(batched.information(), reference.information(), 1e-10)
    # stronger, and what keeps the golden files unchanged: filterpy's order of operations and LAPACK
    # routines give its numbers bit for bit
    assert np.array_equal(means_b, means_r) and np.array_equal(covs_b, covs_r)
    assert np.array_equal(batched.information(), reference.information())
    assert len(means_b) == np.count_nonzero(allocation.any(axis=0))  # one row per target and step looked at


@pytest.mark.parametrize(("config", "policy", "days"), [
    ("paper.yaml", "predictive-maxmin", 1.0),  # the paper run
    ("paper.yaml", "random", 0.25),  # targets looked at by several observers in one step
    ("paper-realistic.yaml", "myopic", 0.25),  # faint targets' noise scaled look by look
])
def test_closed_loop_with_the_batched_ekf_equals_the_filterpy_loop(config: str, policy: str, days: float) -> None:
    """The loop with the default batched EKF and with one filterpy EKF per target (no wall-clock limit
    deciding): the same schedule, means and covariances, to 1e-10 and in fact bit for bit."""
    from sim.api import load_config, run

    class Covariances:  # the full covariances of every step, as the windows pass (the result keeps less)
        def __init__(self) -> None:
            self.windows: list[np.ndarray] = []

        def start(self, world, settings) -> None:
            pass

        def window(self, record, world) -> None:
            self.windows.append(record.covariances)

    def loop(kind: str):
        cfg = load_config(f"configs/{config}", overrides={
            "run.duration_days": days, "planner.policy": policy, "planner.time_limit_s": 600.0,
            "estimator.kind": kind, "run.recording": False, "run.figures": False})
        seen = Covariances()
        return run(cfg, recorders=(seen,)).loop, np.concatenate(seen.windows, axis=1)

    (batched, cov_b), (reference, cov_r) = loop("ekf"), loop("ekf-filterpy")
    assert np.array_equal(batched.allocation, reference.allocation)
    assert _close(batched.means.reshape(-1, 6), reference.means.reshape(-1, 6), 1e-10)
    assert cov_b.shape == (reference.means.shape[0], batched.steps_done, 6, 6)
    assert _close(cov_b.reshape(-1, 6, 6), cov_r.reshape(-1, 6, 6), 1e-10)
    assert _close(batched.final_information, reference.final_information, 1e-10)
    assert np.array_equal(batched.means, reference.means) and np.array_equal(cov_b, cov_r)
    assert np.array_equal(batched.position_covariances, cov_b[..., :3, :3])
    assert batched.steps_done == round(240 * days)
    if policy == "random":
        assert np.any(batched.allocation.sum(axis=0) > 1)
    if config == "paper-realistic.yaml":
        assert batched.allocation.sum() > 0 and reference.allocation.sum() == batched.allocation.sum()
