"""The per-target filters of a run and how a window's executed looks reach them.

For each executed step, a target without looks gets its predicted mean and covariance (forecast
reused, plus process noise); a target with looks is predicted to the measurement time (reusing the
forecast while the filter has not changed) and updated with each look in observer order, and its
forecast is redone from the posterior over the rest of the executed steps, so between updates rows
come from one integration.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from sim.estimation.base import Estimator
from sim.kernels.process_noise import ProcessNoise, process_covariance
from sim.kernels.propagate import propagate
from sim.loop.forecast import Track
from sim.loop.world import World


class FilterBank:
    """One estimator per target, in the world's target order; ``process_noise``: the filters' Q model."""

    def __init__(self, estimators: Sequence[Estimator], process_noise: ProcessNoise | None = None) -> None:
        self.estimators = list(estimators)
        self.process_noise = process_noise

    def __len__(self) -> int:
        return len(self.estimators)

    def information(self) -> np.ndarray:
        """Each filter's current information matrix ``(N, 6, 6)``."""
        return np.stack([est.information for est in self.estimators])

    def execute(
        self, looks: np.ndarray, first_step: int, times: np.ndarray, tracks: list[Track], world: World,
        sigma_scale: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """Fold the executed looks ``(M, N, E)`` of steps ``first_step ..`` at ``times`` ``(>= E,)`` into the filters.

        ``tracks`` (one per target, replaced as filters change) carry the forecasts; ``sigma_scale``
        ``(M, N, E)`` multiplies the noise of each look (faint targets), or None. Returns means
        ``(N, E, 6)`` and covariances ``(N, E, 6, 6)`` after each step, and the seconds spent
        re-forecasting (integration, not filtering).
        """
        n, executed = len(self.estimators), looks.shape[2]
        sigma, dt = world.sigma_rad, world.exposure_tu
        means = np.empty((n, executed, 6))
        covs = np.empty((n, executed, 6, 6))
        refresh = 0.0
        for k in range(executed):
            g = first_step + k
            for j, est in enumerate(self.estimators):
                track = tracks[j]
                who = np.flatnonzero(looks[:, j, k])
                if who.size == 0:
                    state, stm = track.at(g)
                    q = process_covariance(self.process_noise, float(times[k]) - track.time)
                    cov = stm @ track.covariance @ stm.T
                    means[j, k], covs[j, k] = state, cov if q is None else cov + q
                    continue
                est.predict(float(times[k]), track.at(g) if est.time == track.time else None)
                for i in who:
                    if sigma_scale is None:
                        est.update(world.measurement(int(i), j, g), world.observer_states[i, g], float(sigma[i]), dt)
                    else:
                        scale = float(sigma_scale[i, j, k])
                        z = world.measurement(int(i), j, g, sigma_scale=scale)
                        est.update(z, world.observer_states[i, g], float(sigma[i]) * scale, dt)
                means[j, k], covs[j, k] = est.mean, est.covariance
                if k + 1 < executed:
                    tic = time.perf_counter()
                    traj = propagate(est.mean, times[k + 1 : executed], est.time, stm=True)
                    assert traj.stms is not None
                    tracks[j] = Track(est, g + 1, traj.states, traj.stms)
                    refresh += time.perf_counter() - tic
        return means, covs, refresh
