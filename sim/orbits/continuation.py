"""Pseudo-arclength continuation of a one-parameter family of periodic orbits.

The family is the solution curve of ``F(X) = 0`` for a :class:`ShootingProblem` whose
Jacobian ``DF (m, n)`` has a one-dimensional null space (its tangent). From a converged
member ``X_k`` with unit tangent ``t_k``, the predictor is ``X_k + ds t_k`` and the
corrector solves ``F(X) = 0`` together with ``t_k . (X - X_k) = ds`` by Newton with
minimum-norm least-squares updates; the step length adapts to the corrector's effort.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sim.orbits.correction import CorrectionError, ShootingProblem, correct


@dataclass(frozen=True)
class FamilyCurve:
    """Members of a family in continuation order.

    Attributes:
        members: ``(K, n)`` converged free variables.
        periods: ``(K,)`` TU.
    """

    members: np.ndarray
    periods: np.ndarray


def tangent(problem: ShootingProblem, x: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Unit null vector ``(n,)`` of ``DF(x)``, oriented along ``previous`` when given."""
    _, jac = problem.residual(x)
    _, _, vt = np.linalg.svd(jac)
    t = vt[-1]
    if previous is not None and t @ previous < 0.0:
        t = -t
    return t


def continue_family(
    problem: ShootingProblem,
    x_start: np.ndarray,
    direction: np.ndarray,
    *,
    max_steps: int,
    ds: float = 0.01,
    ds_min: float = 1e-5,
    ds_max: float = 0.05,
    stop: Callable[[np.ndarray], bool] | None = None,
) -> FamilyCurve:
    """Walk the family from the converged member ``x_start`` along ``direction``.

    Args:
        problem: the shooting problem (its residual must vanish at ``x_start``).
        x_start: ``(n,)`` converged member.
        direction: ``(n,)`` rough direction; the first tangent is oriented along it.
        max_steps: number of members to add.
        stop: predicate on a new member ``(n,)``; True ends the walk before adding it.

    Returns:
        The curve, ``x_start`` first.
    """
    members = [np.asarray(x_start, dtype=float)]
    t = tangent(problem, members[0], np.asarray(direction, dtype=float))
    step = ds
    while len(members) <= max_steps:
        x_prev = members[-1]
        predicted = x_prev + step * t
        try:
            result = correct(problem, predicted, extra=(t, t @ x_prev + step), max_iter=8)
        except CorrectionError:
            step /= 2.0
            if step < ds_min:
                break
            continue
        if stop is not None and stop(result.x):
            break
        members.append(result.x)
        t = tangent(problem, result.x, t)
        if result.iterations <= 3:
            step = min(ds_max, step * 1.5)
    arr = np.array(members)
    return FamilyCurve(members=arr, periods=np.array([problem.period(m) for m in arr]))
