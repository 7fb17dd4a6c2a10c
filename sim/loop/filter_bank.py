"""The filters of a run and how a window's executed looks reach them.

For each executed step, a target without looks gets its predicted mean and covariance (forecast
reused, plus process noise); the targets with looks are predicted to the measurement time together
(reusing their forecasts) and updated together, one call per round of looks (a target looked at by
several observers is updated once per look, in observer order); then their forecasts are redone from
the posteriors over the rest of the executed steps in one batched integration, so between updates
rows come from one integration.
"""

from __future__ import annotations

import time

import numpy as np

from sim.estimation.bank import Filters
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import propagate_batch
from sim.loop.forecast import Forecast
from sim.loop.world import World


class FilterBank:
    """The filters of every target (world target order); ``process_noise``: the filters' Q model."""

    def __init__(self, filters: Filters, process_noise: ProcessNoise | None = None) -> None:
        self.filters = filters
        self.process_noise = process_noise

    def __len__(self) -> int:
        return len(self.filters.times)

    def information(self) -> np.ndarray:
        """Each filter's current information matrix ``(N, 6, 6)``."""
        return self.filters.information()

    def execute(
        self, looks: np.ndarray, first_step: int, times: np.ndarray, fc: Forecast, world: World,
        sigma_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Fold the executed looks ``(M, N, E)`` of steps ``first_step ..`` at ``times`` ``(>= E,)`` into the filters.

        ``fc`` is the window's forecast from the filters' state at its start; ``sigma_scale``
        ``(M, N, E)`` multiplies the noise of each look (faint targets), or None. Returns means
        ``(N, E, 6)`` and covariances ``(N, E, 6, 6)`` after each step, and the seconds spent
        re-forecasting (integration, not filtering).
        """
        filters = self.filters
        executed = looks.shape[2]
        sigma = world.sigma_rad
        # The forecast each row comes from: states and Phi(t_k', t_anchor) per step, from the filter's
        # epoch and covariance at its anchor (the window start, or its last update).
        track_states = fc.states[:, :executed].copy()
        track_stms = fc.stms[:, :executed].copy()
        anchor_time = fc.epochs.copy()
        anchor_cov = fc.covariances.copy()
        means = np.empty(track_states.shape)
        covs = np.empty(track_stms.shape)
        refresh = 0.0
        n = track_states.shape[0]
        for k in range(executed):
            g, t_k = first_step + k, float(times[k])
            tgt_idx, obs_idx = np.nonzero(looks[:, :, k].T)  # by target, then observer
            seen = np.zeros(n, dtype=bool)
            seen[tgt_idx] = True
            idle = np.flatnonzero(~seen)
            if idle.size:
                phi = track_stms[idle, k]
                cov = phi @ anchor_cov[idle] @ np.swapaxes(phi, -1, -2)
                if self.process_noise is not None and self.process_noise.accel_psd != 0.0:
                    cov = cov + self.process_noise.covariances(t_k - anchor_time[idle])
                means[idle, k], covs[idle, k] = track_states[idle, k], cov
            if tgt_idx.size == 0:
                continue
            looked = np.flatnonzero(seen)
            filters.predict(looked, t_k, track_states[looked, k], track_stms[looked, k])
            # round r holds each target's r-th look (observer order); most steps have one round
            new_target = np.empty(tgt_idx.size, dtype=bool)
            new_target[0], new_target[1:] = True, tgt_idx[1:] != tgt_idx[:-1]
            starts = np.flatnonzero(new_target)
            if starts.size == tgt_idx.size:
                rounds = [(obs_idx, tgt_idx)]
            else:
                rank = np.arange(tgt_idx.size) - np.repeat(starts, np.diff(np.append(starts, tgt_idx.size)))
                rounds = [(obs_idx[rank == r], tgt_idx[rank == r]) for r in range(int(rank.max()) + 1)]
            for who, tgt in rounds:
                scale = None if sigma_scale is None else sigma_scale[who, tgt, k]
                z = world.measurements(who, tgt, g, scale)
                sig = sigma[who] if scale is None else sigma[who] * scale
                filters.update(tgt, z, world.observer_states[who, g], sig)
            filters.settle(looked)
            post_means, post_covs = filters.estimates(looked)
            means[looked, k], covs[looked, k] = post_means, post_covs
            if k + 1 < executed:
                tic = time.perf_counter()
                states, stms = propagate_batch(post_means, np.full(looked.size, t_k), times[k + 1 : executed])
                track_states[looked, k + 1 :], track_stms[looked, k + 1 :] = states, stms
                anchor_time[looked], anchor_cov[looked] = t_k, post_covs
                refresh += time.perf_counter() - tic
        return means, covs, refresh
