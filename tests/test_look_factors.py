"""The rank-4 look factors of the information kernels reproduce the 6 x 6 information matrices."""

from __future__ import annotations

import numpy as np

from sim.kernels.information import backward_stm, coefficient_tensor, projected_factors
from sim.kernels.measurement import information_factor, information_gain


def test_factor_reproduces_information_gain() -> None:
    rng = np.random.default_rng(0)
    obs, tgt = rng.normal(size=(3, 5, 6)), rng.normal(size=(4, 5, 6))
    tgt[0, 0, :3] = obs[0, 0, :3] + np.array([0.0, 0.0, 1e-3])  # line of sight along an axis
    sigma = rng.uniform(1e-6, 1e-5, (3, 1, 1))
    g = information_factor(obs[:, None], tgt[None], sigma, 0.01)
    j = information_gain(obs[:, None], tgt[None], sigma, 0.01)
    assert g.shape == (3, 4, 5, 6, 4)
    np.testing.assert_allclose(g @ np.swapaxes(g, -1, -2), j, rtol=1e-10, atol=1e-12 * np.abs(j).max())


def test_projected_factors_reproduce_projected_matrices() -> None:
    rng = np.random.default_rng(1)
    obs, tgt = rng.normal(size=(2, 6, 6)), rng.normal(size=(3, 6, 6))
    stms, stm_eval = np.eye(6) + 0.3 * rng.normal(size=(3, 6, 6, 6)), np.eye(6) + 0.3 * rng.normal(size=(3, 6, 6))
    c, mats = coefficient_tensor(obs, tgt, stms, stm_eval, 2e-6, 0.02, return_matrices=True)
    f = projected_factors(obs, tgt, backward_stm(stms, stm_eval), 2e-6, 0.02)
    np.testing.assert_allclose(f @ np.swapaxes(f, -1, -2), mats, rtol=1e-9, atol=1e-12 * np.abs(mats).max())
    np.testing.assert_allclose(np.sum(f * f, axis=(-2, -1)), c, rtol=1e-9)
