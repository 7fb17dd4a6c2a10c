"""Covariance-aware objectives on each target's posterior information.

Each target's information at t_eval after the looks ``x`` (``(M, N, L)``, 0/1 or relaxed in [0, 1]):

    Lambda_j(x) = Lambda0_j + sum_{i,k} x_ijk F_ijk F_ijk^T

and, for the window objectives, at each step tau of the window from the looks up to it,
``Lambda_j^tau(x) = Lambda0_j + sum_{i, k <= tau} x_ijk F F^T``, whose position covariance at t_tau' is
``A P A^T`` with ``P = (Lambda_j^tau)^-1`` and ``A = Phi_j(t_tau', t_eval)[:3]`` (Q = 0 inside the window).
The evaluated *units* are (target, step) pairs, ``(N, T)`` with T = L (window) or 1 (t_eval).

with ``Lambda0_j`` the filter's current information there and ``F F^T = I_ij(t_eval, t_k')`` the looks'
projected information (:class:`~policies.base.LookInformation`). Process noise Q enters the prior
only: the loop propagates the filter's covariance to t_eval with Q over that span and inverts it.
The looks are added as the Q = 0 sum, which ignores the noise between a look and t_eval (it credits
early looks with the information they would keep without noise: the approximation in this model).

Per-target criteria ``h_j`` (concave in ``Lambda_j``, hence in ``x``) and their gradients
``dh/dLambda`` (symmetric positive semi-definite, so every look has a non-negative gradient):

- ``logdet``: log det Lambda_j (D-optimal; the Gaussian entropy reduction up to constants),
  gradient Lambda_j^-1;
- ``position_trace``: -tr(A P A^T) (A-optimal on position, LU^2), gradient P A^T A P.

Aggregates over targets: ``sum`` or ``min`` (the worst target), then the mean over the units' steps.
Registered: D-sum and D-min at t_eval; A-sum and A-min over the window (the time-averaged worst
target position covariance is what operators read; at t_eval alone a target whose covariance is
small there but large inside the window is neglected). Reported values: D-sum is the mutual
information sum_j log det(Lambda0_j^-1 Lambda_j) (nats); D-min is the worst target's log det minus
the worst prior log det (nats); A-sum is minus the step-averaged total position-covariance trace and
A-min minus the step-averaged largest one (LU^2). The constants do not change the maximiser; they make
the relative gaps mean something.

The gradient of a look is ``tr(W_j F F^T)``: one contraction with the looks' ``F F^T``
``(M, N, L, 6, 6)`` when the window is small enough to keep them (:data:`_OUTER_ENTRIES`), else
``||U^T F||^2``, a contraction over ``(M, N, L, 6, r)``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np

from policies.base import LookInformation, PlanningContext
from policies.stacked_cholesky import position_traces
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
    """Lambda_j(x) at t_eval ``(N, 6, 6)`` for looks ``x`` ``(M, N, L)`` (bool or float)."""
    f = info.factors
    scaled = f * np.asarray(x, dtype=np.float64)[..., None, None]
    return info.prior + np.einsum("mjlar,mjlbr->jab", scaled, f, optimize=True)


def look_gradient(weight: np.ndarray, info: LookInformation) -> np.ndarray:
    """``tr(W_jk F_ijk F_ijk^T)`` ``(M, N, L)`` for symmetric weights ``W`` ``(N, 6, 6)`` or ``(N, L, 6, 6)``."""
    f = info.factors
    if weight.ndim == 3:
        fw = np.einsum("mjlar,jab->mjlbr", f, weight, optimize=True)
    else:
        fw = np.einsum("mjlar,jlab->mjlbr", f, weight, optimize=True)
    return np.einsum("mjlbr,mjlbr->mjl", fw, f, optimize=True)


def criterion_values(criterion: Criterion, lam: np.ndarray, maps: np.ndarray | None = None,
                     gradient: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(h ``(...)``, dh/dLambda ``(..., 6, 6)``, or None without ``gradient``) of information matrices
    ``lam`` ``(..., 6, 6)``.

    ``maps`` ``(..., 3, 6)``: the position map of the trace criterion (default: the position rows);
    the window criteria map the information at t_eval back to each step by Phi(t_k', t_eval)[:3].
    The position trace goes through :func:`policies.stacked_cholesky.position_traces` (one factorisation
    of the whole stack, no inverse)."""
    if criterion == "logdet":
        chol = np.linalg.cholesky(lam)
        h = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
        if not gradient:
            return h, None
        cov = np.linalg.inv(lam)
        return h, 0.5 * (cov + np.swapaxes(cov, -1, -2))
    if criterion == "position_trace":
        return position_traces(lam, maps, gradient=gradient)
    raise ValueError(f"criterion: {criterion!r} is not 'logdet' or 'position_trace'")


def segment_values(criterion: Criterion, start: np.ndarray, end: np.ndarray, maps: np.ndarray | None = None,
                   weights: np.ndarray | None = None) -> Callable[[float], np.ndarray]:
    """``gamma -> h((1 - gamma) start + gamma end)`` ``(...)`` for information matrices ``(..., 6, 6)``, in
    closed form: with ``start = C C^T`` and ``C^-1 (end - start) C^-T = V diag(mu) V^T``,
    log det = log det start + sum log(1 + gamma mu), and the position trace is
    ``sum_i |A C^-T v_i|^2 / (1 + gamma mu_i)`` (A the position map). One eigendecomposition per matrix.
    With ``weights`` ``(...)``: ``gamma -> sum weights * h`` (a scalar; the line search's function)."""
    chol = np.linalg.cholesky(start)
    inv_c = np.linalg.inv(chol)
    mu, vecs = np.linalg.eigh(inv_c @ (end - start) @ np.swapaxes(inv_c, -1, -2))
    if criterion == "logdet":
        base = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)
        if weights is not None:
            total, w = float(np.sum(weights * base)), np.broadcast_to(weights[..., None], mu.shape)
            return lambda gamma: total + float(np.sum(w * np.log1p(gamma * mu)))
        return lambda gamma: base + np.log1p(gamma * mu).sum(axis=-1)
    if criterion == "position_trace":
        back = np.swapaxes(inv_c, -1, -2) @ vecs
        mapped = back[..., :3, :] if maps is None else maps @ back
        weight = np.sum(mapped**2, axis=-2)
        if weights is not None:  # folded once: each evaluation is one pass over the eigenvalues
            weight = (weights[..., None] * weight).reshape(-1)
            mu = mu.reshape(-1)
            return lambda gamma: -float(np.sum(weight / (1.0 + gamma * mu)))
        return lambda gamma: -np.sum(weight / (1.0 + gamma * mu), axis=-1)
    raise ValueError(f"criterion: {criterion!r} is not 'logdet' or 'position_trace'")


def soft_weights(h: np.ndarray, temperature: np.ndarray | float) -> np.ndarray:
    """Soft-min weights ``lam_j ~ exp(-(h_j - min h) / temperature)`` on the simplex, along the first
    axis of ``h`` ``(N, ...)`` (one temperature per column, shape ``h.shape[1:]``)."""
    z = np.exp(-(h - h.min(axis=0)) / np.maximum(temperature, 1e-300))
    return z / z.sum(axis=0)


@dataclass(frozen=True)
class CovarianceObjective:
    """An aggregate of a per-target criterion of the posterior information (see the module docstring).

    Attributes:
        name: identifier; criterion: "logdet" or "position_trace"; aggregate: "sum" or "min" over targets;
        over_window: evaluate at every step of the window (each step's posterior from the looks up
            to it, averaged over the steps) instead of at t_eval only.
    """

    name: str
    criterion: Criterion
    aggregate: Aggregate
    over_window: bool = False

    def bind(self, info: LookInformation) -> Evaluator:
        """The objective's evaluator on one window's look information."""
        return Evaluator(self, info)

    def value(self, allocation: np.ndarray, ctx: PlanningContext) -> float:
        """The reported objective of a schedule (units in the module docstring)."""
        ev = self.bind(look_information(ctx))
        return ev.combine(ev.unit_values(ev.information(allocation))) + ev.offset


_OUTER_ENTRIES = 4_000_000
"""Largest ``M N L 36`` for which an evaluator keeps every look's ``F F^T`` ``(M, N, L, 6, 6)`` (32 MB):
then the information and the gradient are one contraction each, else two through the factors."""


class Evaluator:
    """An objective on one window: the units it evaluates (target x evaluation step, ``(N, T)``; T = L
    over the window, 1 at t_eval), their information, values, gradients and segments."""

    def __init__(self, objective: CovarianceObjective, info: LookInformation) -> None:
        self.objective = objective
        self.info = info
        m, n, l_steps = info.factors.shape[:3]
        self.window = objective.over_window
        self.units = l_steps if self.window else 1
        self.maps: np.ndarray | None = None
        if objective.criterion == "position_trace" and self.window:
            if info.backward_stms is None:
                raise ValueError(f"{objective.name}: the window criterion needs look_information.backward_stms")
            self.maps = info.backward_stms[:, :, :3, :]
        self.outer: np.ndarray | None = None
        if m * n * l_steps * 36 <= _OUTER_ENTRIES:
            self.outer = np.einsum("mjlar,mjlbr->mjlab", info.factors, info.factors, optimize=True)
        self.offset = 0.0
        if objective.criterion == "logdet":
            self.offset = -self.combine(self.unit_values(np.broadcast_to(info.prior[:, None], (n, self.units, 6, 6))))

    def information(self, x: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """Each unit's information ``(N, T, 6, 6)`` at t_eval (over the window: looks up to that step);
        ``targets`` ``(C,)``: only those targets' rows, from their looks ``x`` ``(M, C, L)``."""
        x = np.asarray(x, dtype=np.float64)
        prior = self.info.prior if targets is None else self.info.prior[targets]
        if self.outer is not None:
            outer = self.outer if targets is None else self.outer[:, targets]
            per_step = np.einsum("mjl,mjlab->jlab", x, outer, optimize=True)
        else:
            f = self.info.factors if targets is None else self.info.factors[:, targets]
            per_step = np.einsum("mjlar,mjlbr->jlab", f * x[..., None, None], f, optimize=True)
        if self.window:
            return prior[:, None] + np.cumsum(per_step, axis=1)
        return (prior + per_step.sum(axis=1))[:, None]

    def values(self, lam: np.ndarray, targets: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(h ``(N, T)``, dh/dLambda ``(N, T, 6, 6)``); ``targets`` ``(C,)``: the rows of ``lam`` ``(C, T, 6, 6)``."""
        maps = self.maps if self.maps is None or targets is None else self.maps[targets]
        h, grad = criterion_values(self.objective.criterion, lam, maps)
        assert grad is not None
        return h, grad

    def unit_values(self, lam: np.ndarray, targets: np.ndarray | None = None) -> np.ndarray:
        """h ``(N, T)`` of the unit informations ``lam`` ``(N, T, 6, 6)`` (no gradient); ``targets``
        ``(C,)``: the rows of ``lam`` ``(C, T, 6, 6)``."""
        maps = self.maps if self.maps is None or targets is None else self.maps[targets]
        return criterion_values(self.objective.criterion, lam, maps, gradient=False)[0]

    def combine(self, h: np.ndarray) -> float:
        """The aggregate (offset left out): the mean over units of the sum over targets, or of the minimum."""
        if self.objective.aggregate == "sum":
            return float(h.sum()) / self.units
        return float(h.min(axis=0).sum()) / self.units

    def uniform_weights(self, n: int) -> np.ndarray:
        """Weights ``(N, T)`` whose weighted sum of h is the aggregate (sum) or bounds it (min)."""
        if self.objective.aggregate == "sum":
            return np.full((n, self.units), 1.0 / self.units)
        return np.full((n, self.units), 1.0 / (n * self.units))

    def gradient(self, weights: np.ndarray, grad: np.ndarray) -> np.ndarray:
        """d/dx of ``sum weights * h`` ``(M, N, L)``: a look at step k feeds every unit from k on."""
        w = weights[..., None, None] * grad
        if self.window:
            w = np.flip(np.cumsum(np.flip(w, axis=1), axis=1), axis=1)
            if self.outer is not None:
                return np.einsum("mjlab,jlab->mjl", self.outer, w, optimize=True)
            return look_gradient(w, self.info)
        if self.outer is not None:
            return np.einsum("mjlab,jab->mjl", self.outer, w[:, 0], optimize=True)
        return look_gradient(w[:, 0], self.info)

    def segment(self, start: np.ndarray, end: np.ndarray, weights: np.ndarray) -> Callable[[float], float]:
        """``gamma -> sum weights * h`` along the segment between two unit informations (``weights`` ``(N, T)``)."""
        return segment_values(self.objective.criterion, start, end, self.maps, weights)

    def affected(self, k: np.ndarray) -> np.ndarray:
        """Units a look at step ``k`` ``(C,)`` changes, ``(C, T)`` bool."""
        if not self.window:
            return np.ones((k.size, 1), bool)
        return np.arange(self.units)[None, :] >= k[:, None]


LOGDET_SUM = CovarianceObjective("logdet-sum", "logdet", "sum")
LOGDET_MIN = CovarianceObjective("logdet-min", "logdet", "min")
POSITION_SUM = CovarianceObjective("position-trace-sum", "position_trace", "sum", over_window=True)
POSITION_MAX = CovarianceObjective("position-trace-max", "position_trace", "min", over_window=True)
