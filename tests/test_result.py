"""The loop's result containers: per-look values read like the dense arrays they replace."""

from __future__ import annotations

import numpy as np

from sim.loop.result import LookValues


def test_look_values_read_like_the_dense_array_zero_elsewhere() -> None:
    rng = np.random.default_rng(0)
    dense = np.where(rng.random((3, 5, 8)) < 0.3, rng.random((3, 5, 8)), 0.0)
    k, i, j = np.nonzero(np.moveaxis(dense, -1, 0))  # step-major, as the loop keeps them
    values = LookValues(dense.shape, k, i, j, dense[i, j, k])
    ii, jj, kk = np.nonzero(np.ones(dense.shape, bool))
    assert np.array_equal(values[ii, jj, kk], dense[ii, jj, kk])
    assert np.array_equal(values.dense(), dense)
    empty = LookValues((2, 2, 0), *(np.zeros(0, dtype=np.int64),) * 3, np.zeros(0))
    assert empty[np.array([0]), np.array([1]), np.array([0])].tolist() == [0.0]


def test_look_information_in_chunks_gives_the_numbers_of_one_chunk(monkeypatch) -> None:
    from pathlib import Path

    from sim.api import load_config, run
    from sim.records import metrics

    root = Path(__file__).resolve().parents[1]
    cfg = load_config(root / "configs" / "paper.yaml", overrides={
        "run.duration_days": 0.25, "planner.window_steps": 20, "planner.execute_steps": 10, "planner.policy": "random",
        "run.recording": False, "run.figures": False})
    res = run(cfg)
    whole = metrics.fisher_information(res.loop, res.scenario.world), metrics.cumulative_information_trace(res.loop, res.scenario.world)
    monkeypatch.setattr(metrics, "LOOK_CHUNK", 7)
    chunks = list(metrics.executed_look_information(res.loop, res.scenario.world))
    assert len(chunks) > 10 and sum(j.size for j, _, _ in chunks) == res.loop.allocation.sum()
    assert np.array_equal(metrics.fisher_information(res.loop, res.scenario.world), whole[0])
    assert np.array_equal(metrics.cumulative_information_trace(res.loop, res.scenario.world), whole[1])
