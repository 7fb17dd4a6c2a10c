"""The greedy over slots of the covariance-aware objectives, with exact marginal gains by rank-r updates.

Slots go in time order, observers in turn; each takes the admissible (mask, slew) target whose look
most raises the exact objective given the looks already chosen (the choice of
:func:`policies.frank_wolfe.greedy_slots` with :func:`policies.frank_wolfe.marginal_score`, computed
without re-inverting any 6 x 6 information matrix):

- in time order, when slot (i, k) is decided every unit a look at step k changes (units tau >= k over
  the window, or t_eval) sees the same information Lambda_j (the looks at steps < k and those already
  chosen at step k), so each target carries one covariance ``P_j = Lambda_j^-1`` ``(6, 6)``;
- a look ``F`` ``(6, r)`` updates it by Woodbury: with ``S = I_r + F^T P F = L L^T`` and
  ``B = P F L^-T``, ``P' = P - B B^T``; the log det gain is ``log det S`` and the position trace of
  unit tau drops by ``||A_tau B||^2`` (``A_tau = Phi_j(t_tau', t_eval)[:3]``);
- the ``min`` aggregate over targets at each unit needs only each unit's two smallest values.

Per slot that is one ``r x r`` Cholesky factor per candidate and an ``(N, T, 3, r)`` contraction, where
the plain greedy inverts ``N x T`` 6 x 6 matrices (T = L over the window). Every gain is exact, so no
stale-gain bookkeeping (lazy evaluation) is needed: the time order already fixes which slot is next,
and within a slot all N candidates are evaluated at once.
"""

from __future__ import annotations

import numpy as np

from policies.base import PlanningContext
from policies.covariance import CovarianceObjective, look_information
from policies.slots import open_targets, to_assignment

_TIE = 1e-9
"""Weight of the total gain in the ``min`` aggregate's score: ties at the minimum go to the larger gain."""


def incremental_greedy(ctx: PlanningContext, objective: CovarianceObjective, keep: np.ndarray | None = None) -> np.ndarray:
    """The greedy schedule ``(M, N, L)`` bool (n_min not repaired; an observer with no admissible
    target idles). ``keep`` ``(M, N, L)`` bool (e.g. the previous window's shifted schedule): a slot
    where it has an admissible look takes that look instead of choosing; a step whose every slot is
    kept costs one rank-r update per observer, not the N candidates' gains."""
    info = look_information(ctx)
    m, n, l_steps = ctx.shape
    conf = ctx.conflicts()
    f = info.factors
    cov = np.linalg.inv(info.prior)
    cov = 0.5 * (cov + np.swapaxes(cov, -1, -2))
    logdet = objective.criterion == "logdet"
    window = objective.over_window
    if logdet:
        h = np.linalg.slogdet(info.prior)[1][:, None]  # (N, 1)
        maps = None
    else:
        if window:
            if info.backward_stms is None:
                raise ValueError(f"{objective.name}: the window criterion needs look_information.backward_stms")
            maps = info.backward_stms[:, :, :3, :]  # (N, L, 3, 6)
        else:
            maps = np.broadcast_to(np.eye(3, 6), (n, 1, 3, 6))
        h = -np.einsum("jtab,jbc,jtac->jt", maps, cov, maps, optimize=True)  # (N, T)
        stacked = np.ascontiguousarray(maps).reshape(n, -1, 6)  # (N, 3 T, 6): unit tau's rows 3 tau .. 3 tau + 2
    alloc = np.zeros(ctx.shape, bool)
    prev = -np.ones(m, np.int64)
    obs = np.arange(m)
    kept = to_assignment(keep).reshape(m, l_steps) if keep is not None else -np.ones((m, l_steps), np.int64)
    for k in range(l_steps):
        first = k if window else 0
        if np.all(kept[:, k] >= 0) and all(kept[i, k] in open_targets(ctx, conf, int(prev[i]), i, k) for i in range(m)):
            for i in range(m):
                j = int(kept[i, k])
                g_j, b_j = _gains(cov[j][None], f[i, j, k][None, None], None if logdet else stacked[j, 3 * first:][None])
                alloc[i, j, k] = True
                h[j, first:] = h[j, first:] + g_j[0, 0]
                cov[j] = cov[j] - b_j[0, 0] @ b_j[0, 0].T
                prev[i] = j
            continue
        # every observer's look at every target from the information before this step's picks
        gain, factor = _gains(cov, f[:, :, k], None if logdet else stacked[:, 3 * first:])  # (M, N, U), (M, N, 6, r)
        for i in range(m):
            js = open_targets(ctx, conf, int(prev[i]), i, k)
            if js.size == 0:
                prev[i] = -1
                continue
            current = h[:, first:]
            g = gain[i, js]
            if kept[i, k] >= 0 and np.any(js == kept[i, k]):
                c = int(np.flatnonzero(js == kept[i, k])[0])
            elif objective.aggregate == "sum":
                c = int(np.argmax(g.sum(axis=1)))
            else:
                score = np.minimum(current[js] + g, _smallest_of_others(current, js)).sum(axis=1) + _TIE * g.sum(axis=1)
                c = int(np.argmax(score))
            j = int(js[c])
            alloc[i, j, k] = True
            h[j, first:] = current[j] + g[c]
            cov[j] = cov[j] - factor[i, j] @ factor[i, j].T
            prev[i] = j
            if i + 1 < m:  # the later observers' looks at j see the updated covariance
                later = obs[i + 1:]
                g_j, b_j = _gains(cov[j][None], f[later, j, k][:, None], None if logdet else stacked[j, 3 * first:][None])
                gain[later, j], factor[later, j] = g_j[:, 0], b_j[:, 0]
    return alloc


def _gains(cov: np.ndarray, looks: np.ndarray, stacked: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Each look's exact gain and Woodbury factor.

    Args:
        cov: covariances ``(N, 6, 6)``; looks: factors ``(M, N, 6, r)``; stacked: the position maps of
            the evaluated units stacked ``(N, 3 U, 6)``, or None for log det (one unit).

    Returns:
        gain ``(M, N, U)`` (log det gain, or each unit's position-trace drop) and ``B`` ``(M, N, 6, r)``
        with the updated covariance ``P - B B^T``.
    """
    r = looks.shape[-1]
    pf = cov[None] @ looks
    chol = np.linalg.cholesky(np.eye(r) + np.swapaxes(looks, -1, -2) @ pf)
    b = np.swapaxes(np.linalg.solve(chol, np.swapaxes(pf, -1, -2)), -1, -2)
    if stacked is None:
        return 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(axis=-1)[..., None], b
    ab = stacked[None] @ b  # (M, N, 3 U, r)
    m, n = looks.shape[:2]
    return np.einsum("mnur,mnur->mnu", ab, ab).reshape(m, n, -1, 3).sum(axis=-1), b


def _smallest_of_others(h: np.ndarray, js: np.ndarray) -> np.ndarray:
    """``min_{j' != j} h[j', t]`` for each candidate ``j`` in ``js`` ``(C, T)`` (+inf with one target)."""
    units = np.arange(h.shape[1])
    lowest = np.argmin(h, axis=0)
    if h.shape[0] == 1:
        return np.full((js.size, h.shape[1]), np.inf)
    rest = h.copy()
    rest[lowest, units] = np.inf
    second = rest.min(axis=0)
    return np.where(lowest[None, :] == js[:, None], second[None, :], h[lowest, units][None, :])
