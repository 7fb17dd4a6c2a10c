"""Closed loop: determinism, common random numbers, filter consistency, exactness, starvation, the paper scenario."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import chi2

from sim.api import build_scenario, run
from sim.api import config_from_dict, load_config
from sim.loop.closed_loop import window_count
from sim.records.metrics import schedule_columns, step_arrays

REPO = Path(__file__).resolve().parents[1]


SMALL = {
    "scenario": {"observers": [1, 2], "targets": [2, 6, 7]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "predictive-max", "window_steps": 12, "execute_steps": 6},
    "run": {"seed": 3, "duration_days": 0.25},
}


def _config(**edits):
    data = copy.deepcopy(SMALL)
    for dotted, value in edits.items():
        node = data
        *head, last = dotted.split(".")
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    return config_from_dict(data)


def test_same_seed_gives_identical_summary_and_schedule_and_seeds_differ():
    a, b = run(_config()), run(_config())
    assert json.dumps(a.summary) == json.dumps(b.summary)
    sa, sb = schedule_columns(a.loop, a.scenario.world), schedule_columns(b.loop, b.scenario.world)
    assert sa.keys() == sb.keys() and all(np.array_equal(sa[c], sb[c]) for c in sa)
    assert all(r.status == "optimal" for r in a.loop.planner)
    c = run(_config(**{"run.seed": 4}))
    assert json.dumps(c.summary) != json.dumps(a.summary)


def test_two_policies_with_one_seed_share_initial_errors_and_noise():
    wa = build_scenario(_config(**{"planner.policy": "myopic"})).world
    wb = build_scenario(_config(**{"planner.policy": "round-robin"})).world
    assert np.array_equal(wa.truth_initial, wb.truth_initial)
    assert np.array_equal(wa.truth_states, wb.truth_states)
    for i, j, k in [(0, 0, 0), (1, 2, 17), (0, 1, 35)]:
        assert np.array_equal(wa.measurement(i, j, k), wb.measurement(i, j, k))
    # and the runs really differ in what they looked at
    ra, rb = run(_config(**{"planner.policy": "myopic"})), run(_config(**{"planner.policy": "round-robin"}))
    assert not np.array_equal(ra.loop.allocation, rb.loop.allocation)


@pytest.mark.parametrize("kind", ["ekf", "eif"])
def test_perfect_start_without_noise_stays_on_the_truth(kind):
    cfg = _config(**{"sensor.noise": False, "estimator.kind": kind, "estimator.initial.draw_error": False})
    res = run(cfg)
    arr = step_arrays(res.loop, res.scenario.world)
    assert res.loop.looks.sum() > 0
    assert arr["pos_err_km"].max() < 1e-6  # km: integration rounding only
    assert arr["vel_err_mps"].max() < 1e-6


def test_ekf_and_eif_loops_agree():
    a = run(_config(**{"estimator.kind": "ekf"}))
    b = run(_config(**{"estimator.kind": "eif"}))
    assert np.array_equal(a.loop.allocation, b.loop.allocation)
    pa, pb = a.loop.position_covariances, b.loop.position_covariances
    rel = np.abs(pa - pb).max(axis=(-2, -1)) / np.abs(pa).max(axis=(-2, -1))
    assert rel.max() < 1e-8
    assert np.abs(a.loop.velocity_variance - b.loop.velocity_variance).max() < 1e-8 * a.loop.velocity_variance.max()
    assert np.abs(a.loop.nees - b.loop.nees).max() < 1e-6 * a.loop.nees.max()
    assert np.abs(a.loop.means - b.loop.means).max() < 1e-8 * np.abs(a.loop.means).max()


def test_interrupt_returns_the_completed_windows():
    class Stop:
        def start(self, world, settings):
            self.seen = 0

        def window(self, record, world):
            self.seen += 1
            if self.seen == 2:
                raise KeyboardInterrupt

    res = run(_config(), recorders=[Stop()])
    assert res.interrupted and res.loop.steps_done == 12
    assert len(res.loop.planner) == 2
    assert res.summary["targets"]["2"]["looks"] == int(res.loop.allocation[:, 0].sum())


@pytest.mark.parametrize("policy", ["predictive-max", "predictive-maxmin"])
def test_no_target_starves_when_the_executed_block_has_enough_slots(policy):
    """M*E >= n_min*N: every executed block gives every target >= n_min looks (gap < 2 blocks)."""
    cfg = config_from_dict({
        "scenario": {"observers": [1, 2, 3], "targets": [1, 2, 3, 4, 5, 6, 7]},
        "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 2},
        "planner": {"policy": policy, "window_steps": 30, "execute_steps": 5, "mip_rel_gap": 1e-2},
        "run": {"seed": 0, "duration_days": 0.5},
    })
    m, n, e, n_min = 3, 7, 5, 2
    assert m * e >= n_min * n
    res = run(cfg)
    alloc = res.loop.allocation
    k = res.loop.steps_done
    assert len(res.loop.planner) == window_count(k, e)
    assert all(r.status != "fallback-myopic" for r in res.loop.planner), [r.status for r in res.loop.planner]
    for start in range(0, k, e):
        block = alloc[:, :, start : start + e].sum(axis=(0, 2))
        assert np.all(block >= n_min), (start, block)
    for j in range(n):
        seen = np.flatnonzero(alloc[:, j].any(axis=0))
        assert seen[0] < e and np.diff(seen).max() < 2 * e and k - 1 - seen[-1] < 2 * e


@pytest.mark.slow
def test_average_nees_is_consistent_over_30_seeded_runs():
    """Average NEES over R runs inside the two-sided 95% chi2(6R)/R interval at >= 90% of update times."""
    runs = 30
    base = {
        "scenario": {"observers": [1, 2], "targets": [2, 6]},
        "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
        "planner": {"policy": "round-robin", "window_steps": 10, "execute_steps": 10},
        "run": {"seed": 0, "duration_days": 0.5},
    }
    values, looks = [], None
    for seed in range(runs):
        base["run"]["seed"] = seed
        res = run(config_from_dict(base))
        values.append(step_arrays(res.loop, res.scenario.world)["nees"])
        looks = res.loop.looks if looks is None else looks
        assert np.array_equal(looks, res.loop.looks)  # round-robin: the same update times in every run
    avg = np.mean(values, axis=0)
    lo, hi = chi2.ppf(0.025, 6 * runs) / runs, chi2.ppf(0.975, 6 * runs) / runs
    for j in range(avg.shape[0]):
        updates = looks[j] > 0
        assert updates.sum() > 50
        inside = (avg[j, updates] > lo) & (avg[j, updates] < hi)
        assert inside.mean() >= 0.9, (j, inside.mean())


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["predictive-max", "predictive-maxmin"])
def test_paper_scenario_closed_loop_shrinks_every_target_far_below_its_initial_uncertainty(policy):
    cfg = load_config(REPO / "configs" / "paper.yaml", overrides={"run.duration_tu": 1.0, "run.duration_days": None,
                                                                  "planner.policy": policy})
    res = run(cfg)
    initial_km = np.sqrt(3.0) * cfg.estimator.initial.pos_sigma_km
    final = {tid: row["pos_sigma_km"] for tid, row in res.summary["targets"].items()}
    assert all(sigma < 0.1 * initial_km for sigma in final.values()), final
    assert all(row["pos_err_km"] < 0.1 * initial_km for row in res.summary["targets"].values())


def test_mission_end_evaluation_projects_every_plan_to_the_end():
    res = run(_config(**{"planner.evaluation": "mission_end"}))
    end = res.scenario.world.grid.end_time
    assert all(r.t_eval == end for r in res.loop.planner)
    window_end = run(_config())
    assert [r.t_eval for r in window_end.loop.planner][0] < end



@pytest.mark.parametrize("policy", ["predictive-logdet", "predictive-minmax-position", "greedy-covariance"])
def test_covariance_policies_run_in_the_loop_and_report_bounds(policy):
    res = run(_config(**{"planner.policy": policy, "run.duration_days": 0.1,
                         "estimator.process_noise": {"accel_psd_m2_s3": 1e-12}}))
    assert res.loop.steps_done == res.scenario.world.grid.steps
    if policy != "greedy-covariance":
        assert all(r.bound is not None and r.gap is not None and r.bound >= r.objective for r in res.loop.planner)


def test_look_information_is_the_projected_information_and_the_noisy_prior():
    """F F^T = I_ij(t_eval, t_k'), and the prior is (Phi P Phi^T + Q(t_eval - t_filter))^-1."""

    from policies.base import make_policy
    from sim.kernels.information import backward_stm, coefficient_tensor
    from sim.kernels.process_noise import ProcessNoise
    from sim.loop.closed_loop import Planner
    from sim.loop.forecast import Forecast

    rng = np.random.default_rng(5)
    m, n, l_steps = 2, 3, 4
    obs, states = rng.normal(size=(m, l_steps, 6)), rng.normal(size=(n, l_steps, 6))
    stms, eval_stms = np.eye(6) + 0.2 * rng.normal(size=(n, l_steps, 6, 6)), np.eye(6) + 0.2 * rng.normal(size=(n, 6, 6))
    covs = []
    for _ in range(n):
        a = rng.normal(size=(6, 6)) * 1e-3
        covs.append(a @ a.T + 1e-8 * np.eye(6))
    fc = Forecast(states, stms, eval_stms, 0.1 * np.arange(n), np.stack(covs), 2.0)
    noise = ProcessNoise(1e-6)
    planner = Planner(make_policy("predictive-logdet"), 1, noise)
    sig = np.full((m, 1, 1), 1e-5)
    info = planner.look_information(obs, fc, sig, 0.01)
    _, mats = coefficient_tensor(obs, states, stms, eval_stms, sig, 0.01, return_matrices=True)
    np.testing.assert_allclose(info.factors @ np.swapaxes(info.factors, -1, -2), mats, rtol=1e-9, atol=1e-12 * np.abs(mats).max())
    np.testing.assert_allclose(info.backward_stms, backward_stm(stms, eval_stms))
    for j in range(n):
        want = eval_stms[j] @ covs[j] @ eval_stms[j].T + noise.covariance(2.0 - 0.1 * j)
        np.testing.assert_allclose(np.linalg.inv(info.prior[j]), want, rtol=1e-8, atol=1e-14)
