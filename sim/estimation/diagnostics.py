"""Opt-in diagnostics of a filter's measurement updates, recorded from outside the filter.

Like filterpy's ``Saver``: the filters themselves keep nothing, so a run pays for priors, innovations
and NIS only where :class:`UpdateLog` wraps an estimator (tests, consistency studies).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.estimation.base import Estimator
from sim.kernels.measurement import jacobian, measure, noise_covariance


@dataclass(frozen=True)
class UpdateRecord:
    """One measurement update of one estimator.

    Attributes:
        time: measurement time, TU.
        prior_mean, posterior_mean: ``(6,)``.
        prior_covariance, posterior_covariance: ``(6, 6)``.
        innovation: z - h(prior mean) ``(6,)``.
        innovation_covariance: S = H P^- H^T + R ``(6, 6)``.
        nis: normalised innovation squared nu^T S^-1 nu (chi2 with 6 dof when consistent).
    """

    time: float
    prior_mean: np.ndarray
    prior_covariance: np.ndarray
    posterior_mean: np.ndarray
    posterior_covariance: np.ndarray
    innovation: np.ndarray
    innovation_covariance: np.ndarray
    nis: float

    @classmethod
    def of(
        cls, time: float, prior: tuple[np.ndarray, np.ndarray], posterior: tuple[np.ndarray, np.ndarray],
        innovation: np.ndarray, innovation_covariance: np.ndarray,
    ) -> UpdateRecord:
        """A record from (mean, covariance) before and after the update; computes the NIS."""
        return cls(
            time=time,
            prior_mean=prior[0],
            prior_covariance=prior[1],
            posterior_mean=posterior[0],
            posterior_covariance=posterior[1],
            innovation=innovation,
            innovation_covariance=innovation_covariance,
            nis=float(innovation @ np.linalg.solve(innovation_covariance, innovation)),
        )


class UpdateLog:
    """An estimator whose updates are recorded: ``log.update(...)`` updates ``log.estimator`` and keeps an
    :class:`UpdateRecord` in ``log.records`` (innovation and S = H P^- H^T + R evaluated at the prior)."""

    def __init__(self, estimator: Estimator) -> None:
        self.estimator = estimator
        self.records: list[UpdateRecord] = []

    def update(self, z: np.ndarray, observer_state: np.ndarray, sigma_rad: float, exposure_tu: float) -> UpdateRecord:
        est = self.estimator
        obs = np.asarray(observer_state, dtype=float).reshape(6)
        prior = (est.mean, est.covariance)
        h = jacobian(obs, prior[0])
        nu = np.asarray(z, dtype=float).reshape(6) - measure(obs, prior[0])
        s = h @ prior[1] @ h.T + noise_covariance(sigma_rad, exposure_tu)
        est.update(z, observer_state, sigma_rad, exposure_tu)
        record = UpdateRecord.of(est.time, prior, (est.mean, est.covariance), nu, s)
        self.records.append(record)
        return record
