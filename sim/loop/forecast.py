"""Forecasting each target's estimate (never the truth) over a planning window.

All targets are integrated together (heyoka's batch mode, the numbers of one integration per target),
each from its own filter epoch, with STMs, to the window's measurement times and the evaluation time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.estimation.bank import Filters
from sim.kernels.propagate import propagate_batch


@dataclass(frozen=True)
class Forecast:
    """Every target's estimate over one window.

    states: ``(N, L, 6)`` at the measurement times; stms: Phi(t_k', t_filter) ``(N, L, 6, 6)``;
    eval_stms: Phi(t_eval, t_filter) ``(N, 6, 6)``; epochs: the filters' epochs t_filter ``(N,)``;
    covariances: the filters' covariances at those epochs ``(N, 6, 6)``.
    """

    states: np.ndarray
    stms: np.ndarray
    eval_stms: np.ndarray
    epochs: np.ndarray
    covariances: np.ndarray


def forecast(filters: Filters, times: np.ndarray, t_eval: float) -> Forecast:
    """Each estimate propagated with its STM to the window's measurement times ``(L,)`` and ``t_eval`` (TU)."""
    epochs = filters.times
    states, stms = propagate_batch(filters.means, epochs, np.append(times, t_eval), stm=True)
    assert stms is not None
    # contiguous copies: the coefficient kernels' sums run in the same order as on one target's arrays
    return Forecast(np.ascontiguousarray(states[:, :-1]), np.ascontiguousarray(stms[:, :-1]),
                    np.ascontiguousarray(stms[:, -1]), epochs, filters.covariances)
