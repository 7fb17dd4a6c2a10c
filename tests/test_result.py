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
