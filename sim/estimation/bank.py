"""The estimates of all N targets together, predicted and updated a batch of targets at a time.

A :class:`Filters` holds every target's epoch ``(N,)``, mean ``(N, 6)`` and covariance ``(N, 6, 6)``. The loop
hands it, per executed step, the targets looked at (each at most once per call: a target looked at
by several observers in one step gets one :meth:`Filters.update` call per look, in observer order),
so each step costs a few stacked numpy operations instead of one Python filter call per look.

- :class:`BatchedEkf` is the default EKF: filterpy's equations (Joseph form, K = P H^T S^-1 with
  S^-1 by inversion, P^- = Phi P Phi^T + Q) on stacks of targets, in filterpy's order of operations
  and with the same LAPACK routines, so its numbers are filterpy's bit for bit (tests/test_bank.py);
  the line of sight is evaluated once per look for both h(x) and H, R's diagonal is built once per
  noise level, and the positive-definiteness check (one stacked Cholesky) runs once per step instead
  of after every predict and update (the covariances are symmetrized where filterpy's adapter does).
- :class:`PerTargetFilters` runs one :class:`~sim.estimation.base.Estimator` per target (filterpy's EKF,
  our EIF): the reference the batched filter is tested against.

Units: nondimensional (LU, TU, rad).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Protocol

import numpy as np
from scipy.linalg import cho_factor, cho_solve, inv

from sim.estimation.base import Estimator, positive_definite
from sim.kernels.measurement import measure_and_jacobian, noise_covariance
from sim.kernels.process_noise import ProcessNoise

__all__ = ["BatchedEkf", "PerTargetFilters", "Filters", "NoiseDiagonals", "ekf_update_stack", "spd_inverse_stack"]


class NoiseDiagonals:
    """R's diagonals at one exposure dt (TU) for a set of looks' noise levels sigma (rad), each set built once
    (a step's looks usually repeat one set): the numbers of :func:`sim.kernels.measurement.noise_covariance`."""

    def __init__(self, exposure_tu: float) -> None:
        self.exposure_tu = float(exposure_tu)
        self._rows: dict[bytes, np.ndarray] = {}

    def __call__(self, sigma_rad: np.ndarray) -> np.ndarray:
        """Diagonals ``(B, 6)`` for the noise levels ``(B,)``."""
        sigma = np.asarray(sigma_rad, dtype=float).reshape(-1)
        key = sigma.tobytes()
        rows = self._rows.get(key)
        if rows is None:
            rows = self._rows[key] = np.array([np.diagonal(noise_covariance(v, self.exposure_tu)) for v in sigma.tolist()]).reshape(-1, 6)
            if len(self._rows) > 4096:  # faint targets' noise levels vary look by look: keep the cache bounded
                self._rows.clear()
        return rows


def symmetrize_stack(matrices: np.ndarray) -> np.ndarray:
    """(A + A^T) / 2 over a stack ``(..., 6, 6)``."""
    return 0.5 * (matrices + np.swapaxes(matrices, -1, -2))


def positive_definite_stack(matrices: np.ndarray) -> np.ndarray:
    """Symmetrized stack ``(B, 6, 6)``, each matrix unchanged when Cholesky succeeds, else its eigenvalues
    floored (:func:`sim.estimation.base.positive_definite`); one stacked Cholesky when all succeed."""
    sym = symmetrize_stack(matrices)
    try:
        np.linalg.cholesky(sym)
    except np.linalg.LinAlgError:
        return np.stack([positive_definite(m) for m in sym]) if len(sym) else sym
    return sym


def spd_inverse_stack(matrices: np.ndarray) -> np.ndarray:
    """Inverses ``(B, 6, 6)`` of symmetric positive-definite matrices (after :func:`positive_definite_stack`),
    the numbers of :func:`sim.estimation.base.inverse_spd` one matrix at a time."""
    sym = positive_definite_stack(matrices)
    return symmetrize_stack(cho_solve(cho_factor(sym), np.broadcast_to(np.eye(6), sym.shape)))


def ekf_update_stack(
    mean: np.ndarray, covariance: np.ndarray, innovation: np.ndarray, jac: np.ndarray, r_diag: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """filterpy's EKF update on a stack of B targets, in its order of operations (S inverted by LAPACK getri).

    Args:
        mean: ``(B, 6)``; covariance: ``(B, 6, 6)`` priors; innovation: z - h(x^-) ``(B, 6)``;
        jac: H at the prior means ``(B, 6, 6)``; r_diag: diagonal of R ``(B, 6)``.

    Returns:
        posterior means ``(B, 6)``, Joseph-form covariances ``(B, 6, 6)`` and S ``(B, 6, 6)``.
    """
    pht = covariance @ np.swapaxes(jac, -1, -2)
    s = jac @ pht
    s[:, range(6), range(6)] += r_diag
    gain = pht @ inv(s)
    post_mean = mean + (gain @ innovation[:, :, None])[:, :, 0]
    i_kh = np.eye(6) - gain @ jac
    post_cov = i_kh @ covariance @ np.swapaxes(i_kh, -1, -2) + (gain * r_diag[:, None, :]) @ np.swapaxes(gain, -1, -2)
    return post_mean, post_cov, s


class Filters(Protocol):
    """The estimates of all N targets (nondimensional units)."""

    @property
    def times(self) -> np.ndarray:
        """Epoch of each target's estimate ``(N,)``, TU."""
        ...

    @property
    def means(self) -> np.ndarray:
        """Current means ``(N, 6)`` (a copy)."""
        ...

    @property
    def covariances(self) -> np.ndarray:
        """Current covariances ``(N, 6, 6)`` (a copy)."""
        ...

    def information(self) -> np.ndarray:
        """Information matrices (inverse covariances) ``(N, 6, 6)``."""
        ...

    def estimates(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Means ``(B, 6)`` and covariances ``(B, 6, 6)`` of ``targets`` ``(B,)`` (copies)."""
        ...

    def predict(self, targets: np.ndarray, t: float, states: np.ndarray, stms: np.ndarray) -> None:
        """Move ``targets`` ``(B,)`` to time ``t`` >= their epochs, with their means propagated there
        ``(B, 6)`` and the STMs Phi(t, epoch) ``(B, 6, 6)``."""
        ...

    def update(self, targets: np.ndarray, z: np.ndarray, observer_states: np.ndarray, sigma_rad: np.ndarray) -> None:
        """Fold in one look at each of the distinct ``targets`` ``(B,)``: measurements ``(B, 6)`` by observers
        at ``observer_states`` ``(B, 6)`` with angle noise ``sigma_rad`` ``(B,)`` (at the bank's exposure)."""
        ...

    def settle(self, targets: np.ndarray) -> None:
        """End of a step for ``targets``: restore positive definiteness where rounding broke it."""
        ...


class StackedFilters:
    """Every target's epoch ``(N,)``, mean ``(N, 6)`` and covariance ``(N, 6, 6)`` as stacks, with the
    read side of :class:`Filters`; the batched filters add ``predict``, ``update`` and ``settle``.

    Args:
        means: ``(N, 6)`` initial means; covariance: ``(6, 6)`` or ``(N, 6, 6)`` initial covariance(s);
        time: common initial epoch, TU; exposure_tu: dt of every measurement, TU;
        process_noise: optional white acceleration noise.
    """

    def __init__(
        self, means: np.ndarray, covariance: np.ndarray, time: float, exposure_tu: float,
        process_noise: ProcessNoise | None = None,
    ) -> None:
        self._x = np.array(means, dtype=float).reshape(-1, 6)
        n = self._x.shape[0]
        self._p = np.array(np.broadcast_to(np.asarray(covariance, dtype=float), (n, 6, 6)))
        self._t = np.full(n, float(time))
        self._noise = process_noise
        self._r_diag = NoiseDiagonals(exposure_tu)

    @property
    def times(self) -> np.ndarray:
        return self._t.copy()

    @property
    def means(self) -> np.ndarray:
        return self._x.copy()

    @property
    def covariances(self) -> np.ndarray:
        return self._p.copy()

    def information(self) -> np.ndarray:
        return spd_inverse_stack(self._p)

    def estimates(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._x[targets], self._p[targets]


class BatchedEkf(StackedFilters):
    """The EKF of every target as stacks (see the module docstring); arguments as :class:`StackedFilters`."""

    def predict(self, targets: np.ndarray, t: float, states: np.ndarray, stms: np.ndarray) -> None:
        idx = np.asarray(targets, dtype=np.int64)
        dts = float(t) - self._t[idx]
        if dts.min(initial=0.0) < 0.0:
            raise ValueError(f"cannot predict backward to t = {t:.12g} TU (epochs up to {self._t[idx].max():.12g})")
        phi = np.asarray(stms, dtype=float)
        if dts.min(initial=1.0) == 0.0:  # some already there: only the others move
            moving = dts > 0.0
            idx, phi, states, dts = idx[moving], phi[moving], np.asarray(states)[moving], dts[moving]
            if idx.size == 0:
                return
        cov = phi @ self._p[idx] @ np.swapaxes(phi, -1, -2)
        if self._noise is not None and self._noise.accel_psd != 0.0:
            cov = cov + self._noise.covariances(dts)
        self._p[idx] = symmetrize_stack(cov)
        self._x[idx] = states
        self._t[idx] = float(t)

    def update(self, targets: np.ndarray, z: np.ndarray, observer_states: np.ndarray, sigma_rad: np.ndarray) -> None:
        idx = np.asarray(targets, dtype=np.int64)
        if len(set(idx.tolist())) != idx.size:
            raise ValueError("update takes each target at most once per call (one call per look of a target)")
        hx, jac = measure_and_jacobian(np.asarray(observer_states, dtype=float), self._x[idx])
        nu = np.asarray(z, dtype=float) - hx
        self._x[idx], cov, _ = ekf_update_stack(self._x[idx], self._p[idx], nu, jac, self._r_diag(sigma_rad))
        self._p[idx] = symmetrize_stack(cov)

    def settle(self, targets: np.ndarray) -> None:
        idx = np.asarray(targets, dtype=np.int64)
        if idx.size:
            self._p[idx] = positive_definite_stack(self._p[idx])


class PerTargetFilters:
    """One :class:`~sim.estimation.base.Estimator` per target behind the :class:`Filters` interface (the
    reference path: filterpy's EKF, our EIF)."""

    def __init__(self, estimators: Sequence[Estimator], exposure_tu: float) -> None:
        self.estimators = list(estimators)
        self.exposure_tu = float(exposure_tu)

    @property
    def times(self) -> np.ndarray:
        return np.array([est.time for est in self.estimators])

    @property
    def means(self) -> np.ndarray:
        return np.stack([est.mean for est in self.estimators])

    @property
    def covariances(self) -> np.ndarray:
        return np.stack([est.covariance for est in self.estimators])

    def information(self) -> np.ndarray:
        return np.stack([est.information for est in self.estimators])

    def estimates(self, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        chosen = [self.estimators[j] for j in np.asarray(targets, dtype=np.int64)]
        return np.stack([est.mean for est in chosen]), np.stack([est.covariance for est in chosen])

    def predict(self, targets: np.ndarray, t: float, states: np.ndarray, stms: np.ndarray) -> None:
        for b, j in enumerate(np.asarray(targets, dtype=np.int64)):
            self.estimators[j].predict(float(t), (states[b], stms[b]))

    def update(self, targets: np.ndarray, z: np.ndarray, observer_states: np.ndarray, sigma_rad: np.ndarray) -> None:
        for b, j in enumerate(np.asarray(targets, dtype=np.int64)):
            self.estimators[j].update(z[b], observer_states[b], float(sigma_rad[b]), self.exposure_tu)

    def settle(self, targets: np.ndarray) -> None:
        """Nothing to do: each estimator keeps its covariance positive definite after every step."""

