"""Covariance-aware objectives on each target's posterior information at the evaluation time.

Each target's information at t_eval after the looks ``x`` (``(M, N, L)``, 0/1 or relaxed in [0, 1]):

    Lambda_j(x) = Lambda0_j + sum_{i,k} x_ijk F_ijk F_ijk^T

with ``Lambda0_j`` the filter's current information there and ``F F^T = I_ij(t_eval, t_k')`` the looks'
projected information (:class:`~policies.base.LookInformation`). Process noise Q enters the prior
only: the loop propagates the filter's covariance to t_eval with Q over that span and inverts it.
The looks are added as the Q = 0 sum, which ignores the noise between a look and t_eval (it credits
early looks with the information they would keep without noise: the approximation in this model).

Per-target criteria ``h_j`` (concave in ``Lambda_j``, hence in ``x``) and their gradients
``dh/dLambda`` (symmetric positive semi-definite, so every look has a non-negative gradient):

- ``logdet``: log det Lambda_j (D-optimal; the Gaussian entropy reduction up to constants),
  gradient Lambda_j^-1;
- ``position_trace``: -tr(P_j[:3, :3]) with P_j = Lambda_j^-1 (A-optimal on position, LU^2),
  gradient P_j S^T S P_j (S selects position).

Aggregates: ``sum`` over targets or ``min`` (the worst target). Reported values: D-sum is the
mutual information sum_j log det(Lambda0_j^-1 Lambda_j) (nats); D-min is the worst target's
log det minus the worst prior log det (nats); A-sum is minus the total position-covariance trace and
A-min minus the largest one (LU^2). The constants do not change the maximiser; they make the relative
gaps mean something.

The gradient of a look is ``tr(W_j F F^T) = ||U^T F||^2``, a contraction over ``(M, N, L, 6, r)``:
never an ``(M, N, L, 6, 6)`` array.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from policies.base import LookInformation, PlanningContext
from sim.errors import UserError

Criterion = Literal["logdet", "position_trace"]
Aggregate = Literal["sum", "min"]


def look_information(ctx: PlanningContext) -> LookInformation:
    """The context's :class:`LookInformation`, or a UserError naming what is missing."""
    if ctx.look_information is None:
        raise UserError(
            "PlanningContext.look_information: the covariance-aware policies need each look's projected "
            "information and each target's current information (the closed loop supplies them)"
        )
    return ctx.look_information


def information(x: np.ndarray, info: LookInformation) -> np.ndarray:
    """Lambda_j(x) ``(N, 6, 6)`` for looks ``x`` ``(M, N, L)`` (bool or float)."""
    f = info.factors
    scaled = f * np.asarray(x, dtype=np.float64)[..., None, None]
    return info.prior + np.einsum("mjlar,mjlbr->jab", scaled, f, optimize=True)


def look_gradient(weight: np.ndarray, info: LookInformation) -> np.ndarray:
    """``tr(W_j F_ijk F_ijk^T)`` ``(M, N, L)`` for symmetric weights ``W`` ``(N, 6, 6)``."""
    f = info.factors
    fw = np.einsum("mjlar,jab->mjlbr", f, weight, optimize=True)
    return np.einsum("mjlbr,mjlbr->mjl", fw, f, optimize=True)


def criterion_values(criterion: Criterion, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(h ``(...)``, dh/dLambda ``(..., 6, 6)``) of information matrices ``lam`` ``(..., 6, 6)``."""
    chol = np.linalg.cholesky(lam)
    cov = np.linalg.inv(lam)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    if criterion == "logdet":
        h = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
        return h, cov
    if criterion == "position_trace":
        h = -np.trace(cov[..., :3, :3], axis1=-2, axis2=-1)
        return h, cov[..., :, :3] @ cov[..., :3, :]
    raise ValueError(f"criterion: {criterion!r} is not 'logdet' or 'position_trace'")


def segment_values(criterion: Criterion, start: np.ndarray, end: np.ndarray) -> Callable[[float], np.ndarray]:
    """``gamma -> h((1 - gamma) start + gamma end)`` ``(N,)`` for information matrices ``(N, 6, 6)``, in
    closed form: with ``start = C C^T`` and ``C^-1 (end - start) C^-T = V diag(mu) V^T``,
    log det = log det start + sum log(1 + gamma mu), and the position trace is
    ``sum_i |S C^-T v_i|^2 / (1 + gamma mu_i)``. One eigendecomposition per target, then scalars."""
    chol = np.linalg.cholesky(start)
    inv_c = np.linalg.inv(chol)
    mu, vecs = np.linalg.eigh(inv_c @ (end - start) @ np.swapaxes(inv_c, -1, -2))
    if criterion == "logdet":
        base = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
        return lambda gamma: base + np.log1p(gamma * mu).sum(axis=-1)
    if criterion == "position_trace":
        weight = np.sum((np.swapaxes(inv_c, -1, -2) @ vecs)[:, :3, :] ** 2, axis=1)
        return lambda gamma: -np.sum(weight / (1.0 + gamma * mu), axis=-1)
    raise ValueError(f"criterion: {criterion!r} is not 'logdet' or 'position_trace'")


def soft_weights(h: np.ndarray, temperature: float) -> np.ndarray:
    """Soft-min weights ``lam_j ~ exp(-(h_j - min h) / temperature)`` on the simplex ``(N,)``."""
    z = np.exp(-(h - h.min()) / max(temperature, 1e-300))
    return z / z.sum()


@dataclass(frozen=True)
class CovarianceObjective:
    """An aggregate of a per-target criterion of the posterior information (see the module docstring).

    Attributes:
        name: identifier; criterion: "logdet" or "position_trace"; aggregate: "sum" or "min".
    """

    name: str
    criterion: Criterion
    aggregate: Aggregate

    def per_target(self, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h ``(N,)``, dh/dLambda ``(N, 6, 6)``)."""
        return criterion_values(self.criterion, lam)

    def offset(self, info: LookInformation) -> float:
        """The constant added to the aggregate in the reported value (0 for the traces)."""
        if self.criterion != "logdet":
            return 0.0
        h0, _ = self.per_target(info.prior)
        return -float(h0.sum()) if self.aggregate == "sum" else -float(h0.min())

    def combine(self, h: np.ndarray) -> float:
        """The aggregate of per-target values (without the offset)."""
        return float(h.sum()) if self.aggregate == "sum" else float(h.min())

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        """The reported objective of a schedule (units in the module docstring)."""
        info = look_information(ctx)
        h, _ = self.per_target(information(allocation, info))
        return self.combine(h) + self.offset(info)


LOGDET_SUM = CovarianceObjective("logdet-sum", "logdet", "sum")
LOGDET_MIN = CovarianceObjective("logdet-min", "logdet", "min")
POSITION_SUM = CovarianceObjective("position-trace-sum", "position_trace", "sum")
POSITION_MAX = CovarianceObjective("position-trace-max", "position_trace", "min")
