"""Forecasting each target's estimate (never the truth) over a planning window, one integration each.

A :class:`Track` is a filter's forecast since its last change: states and STMs Phi(t_k', t_filter) at a
run of mission steps, reused by the filter bank while the filter has not been updated since.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim.estimation.base import Estimator
from sim.kernels.propagate import propagate


class Track:
    """A filter's forecast since its last change: states ``(S, 6)`` and STMs ``(S, 6, 6)`` from ``first_step``."""

    def __init__(self, est: Estimator, first_step: int, states: np.ndarray, stms: np.ndarray) -> None:
        self.time = est.time
        self.first = first_step
        self.states = states
        self.stms = stms
        self.covariance = est.covariance

    def at(self, step: int) -> tuple[np.ndarray, np.ndarray]:
        """State ``(6,)`` and Phi(t_step, time) ``(6, 6)`` at mission step ``step``."""
        idx = step - self.first
        return self.states[idx], self.stms[idx]


@dataclass(frozen=True)
class Forecast:
    """Every target's estimate over one window.

    states: ``(N, L, 6)`` at the measurement times; stms: Phi(t_k', t_filter) ``(N, L, 6, 6)``;
    eval_stms: Phi(t_eval, t_filter) ``(N, 6, 6)``; tracks: one :class:`Track` per target.
    """

    states: np.ndarray
    stms: np.ndarray
    eval_stms: np.ndarray
    tracks: list[Track]


def forecast(estimators: Sequence[Estimator], first_step: int, times: np.ndarray, t_eval: float) -> Forecast:
    """Each estimate propagated with its STM to the window's measurement times ``(L,)`` and ``t_eval`` (TU)."""
    n, length = len(estimators), times.size
    states = np.empty((n, length, 6))
    stms = np.empty((n, length, 6, 6))
    eval_stms = np.empty((n, 6, 6))
    tracks: list[Track] = []
    for j, est in enumerate(estimators):
        traj = propagate(est.mean, np.append(times, t_eval), est.time, stm=True)
        assert traj.stms is not None
        states[j], stms[j], eval_stms[j] = traj.states[:-1], traj.stms[:-1], traj.stms[-1]
        tracks.append(Track(est, first_step, states[j], stms[j]))
    return Forecast(states, stms, eval_stms, tracks)
