"""The feasibility model in the closed loop: what the planner may task, what the sensors can execute.

The loop takes any :class:`FeasibilityModel`; :class:`AllowEverything` (the default) allows every look
and never calls the visibility kernel. :class:`Realism` wraps a :class:`~sim.kernels.visibility.VisibilityModel` with per-target optics and the
steering buffer, and evaluates one window twice:

- :meth:`Realism.plan_view` along the *estimated* target trajectories (what the planner knows): the
  allowed mask ``(M, N, L)``, the slew conflicts between consecutive steps ``(M, L-1, N, N)`` and the
  noise multiplier of faint targets. When slewing is on and the previous window executed looks, the
  first step also refuses the targets an observer cannot reach from its last executed look.
- :meth:`Realism.execute` on the *truth*: a planned look is executed only if the truth allows it and
  it does not conflict (slew, on the truth's look directions) with the observer's executed look of
  the previous step; the others are dropped and counted (``dropped_mask``, ``dropped_slew``). The
  executed looks' noise multiplier comes from the truth too: the sensor measures the target's
  signal-to-noise ratio in its own image, so measurement noise and filter R share it.

A look whose reflected flux is zero (magnitude inf, fully backlit) has no signal: with the brightness
noise on it is refused as ``faint`` even without a limiting magnitude.

Per-target optics: a target of diameter D_j and diffuse albedo a_j is ``-2.5 log10(a_j D_j^2 / (a D^2))``
magnitudes brighter-or-fainter than the model's default (D, a); the refusals and noise multipliers
follow its corrected magnitude.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from sim.kernels.visibility import (
    REASONS,
    Feasibility,
    VisibilityModel,
    feasibility,
    noise_scale,
)

_FAINT = REASONS.index("faint")


@dataclass(frozen=True, eq=False)
class VisibilityRecord:
    """Refusals over the K' executed mission steps of a run.

    Attributes:
        reasons: ``(R, M, N, K')`` bool, True where reason r (:data:`sim.kernels.visibility.REASONS`) refuses the
            look on the truth.
        planned_allowed: ``(M, N, K')`` bool, the mask the planner saw (estimates, cross-window slew included).
        dropped_mask: ``(M, N, K')`` bool, planned looks the truth refused (not executed).
        dropped_slew: ``(M, N, K')`` bool, planned looks the truth allowed but the slew from the
            observer's previous executed look did not (not executed).
        sigma_scale: ``(M, N, K')`` noise multiplier on the truth, or None when the brightness noise is off.
    """

    reasons: np.ndarray
    planned_allowed: np.ndarray
    dropped_mask: np.ndarray
    dropped_slew: np.ndarray
    sigma_scale: np.ndarray | None

    @property
    def allowed(self) -> np.ndarray:
        """``(M, N, K')`` bool: looks the truth allows."""
        return ~self.reasons.any(axis=0)

    def first_reason(self) -> np.ndarray:
        """``(M, N, K')`` int8: 0 where allowed, else 1 + the index of the first refusing reason."""
        refused = self.reasons.any(axis=0)
        return np.where(refused, np.argmax(self.reasons, axis=0) + 1, 0).astype(np.int8)


@dataclass(frozen=True)
class PlanView:
    """One window as the planner sees it: allowed ``(M, N, L)`` or None (everything), slew conflicts
    ``(M, L-1, N, N)`` or None, noise multiplier ``(M, N, L)`` or None."""

    allowed: np.ndarray | None
    slew_conflicts: np.ndarray | None
    sigma_scale: np.ndarray | None


@dataclass(frozen=True)
class Execution:
    """The executed part of a window on the truth (E steps): executed looks ``(M, N, E)``, reasons
    ``(R, M, N, E)``, dropped looks ``(M, N, E)`` by mask and by slew, noise multiplier ``(M, N, E)`` or None."""

    executed: np.ndarray
    reasons: np.ndarray
    dropped_mask: np.ndarray
    dropped_slew: np.ndarray
    sigma_scale: np.ndarray | None


class FeasibilityModel(Protocol):
    """What can be observed: a view of each window for the planner, the executed looks on the truth."""

    @property
    def active(self) -> bool:
        """The model constrains anything (the loop then times it and the run reports its refusals)."""
        ...

    def plan_view(
        self, times: np.ndarray, observers: np.ndarray, estimates: np.ndarray, previous: Previous | None
    ) -> PlanView:
        """The window on the estimates: times ``(L,)``, observers ``(M, L, 6)``, estimates ``(N, L, 6)``."""
        ...

    def realise(
        self, planned: np.ndarray, view: PlanView, times: np.ndarray, observers: np.ndarray, truth: np.ndarray,
        previous: Previous | None,
    ) -> Execution:
        """The planned looks ``(M, N, E)`` that happen on the truth ``(N, E, 6)`` at ``times`` ``(E,)``."""
        ...

    def record(self, views: Sequence[PlanView], executions: Sequence[Execution]) -> VisibilityRecord | None:
        """The run's refusals from its windows' views and executions, or None when nothing was constrained."""
        ...


@dataclass(frozen=True)
class AllowEverything:
    """Every look is possible and executes as planned (the paper's assumption)."""

    active: bool = False

    def plan_view(
        self, times: np.ndarray, observers: np.ndarray, estimates: np.ndarray, previous: Previous | None
    ) -> PlanView:
        return PlanView(None, None, None)

    def realise(
        self, planned: np.ndarray, view: PlanView, times: np.ndarray, observers: np.ndarray, truth: np.ndarray,
        previous: Previous | None,
    ) -> Execution:
        none = np.zeros_like(planned)
        return Execution(planned, np.zeros((len(REASONS), *planned.shape), dtype=bool), none, none, None)

    def record(self, views: Sequence[PlanView], executions: Sequence[Execution]) -> VisibilityRecord | None:
        return None


@dataclass(frozen=True, eq=False)
class Realism:
    """The feasibility model of a run.

    model: the kernel's configuration (at least one constraint on); buffer_tu: the steering buffer eps, TU;
    magnitude_offset: ``(N,)`` magnitudes added per target (per-target optics), or None.
    """

    model: VisibilityModel
    buffer_tu: float
    magnitude_offset: np.ndarray | None = None

    active: bool = True

    @property
    def slew(self) -> bool:
        """Slewing is constrained."""
        return self.model.slew_rate_rad_tu is not None

    def evaluate(self, observer_states: np.ndarray, target_states: np.ndarray, times: np.ndarray) -> Feasibility:
        """The kernel's :func:`~sim.kernels.visibility.feasibility` with per-target optics and zero-flux looks refused."""
        feas = feasibility(self.model, observer_states, target_states, times, self.buffer_tu)
        model = self.model
        if self.magnitude_offset is None and model.noise_ref_magnitude is None:
            return feas
        magnitude, reasons = feas.magnitude, feas.reasons
        if self.magnitude_offset is not None:
            magnitude = magnitude + self.magnitude_offset[None, :, None]
            reasons = reasons.copy()
            if model.limiting_magnitude is not None:
                reasons[_FAINT] = ~(magnitude <= model.limiting_magnitude)
        scale = None
        if model.noise_ref_magnitude is not None:
            scale = noise_scale(magnitude, model.noise_ref_magnitude, model.noise_background_ratio)
            dark = ~np.isfinite(scale)
            if dark.any():
                reasons = reasons.copy() if reasons is feas.reasons else reasons
                reasons[_FAINT] |= dark
                scale = np.where(dark, 1.0, scale)
        allowed = feas.allowed if reasons is feas.reasons else ~reasons.any(axis=0)
        return dataclasses.replace(feas, allowed=allowed, reasons=reasons, magnitude=magnitude, sigma_scale=scale)

    def _evaluate_with_previous(
        self, times: np.ndarray, observers: np.ndarray, targets: np.ndarray, previous: Previous | None
    ) -> tuple[Feasibility, int]:
        """Evaluate the window, with the previous step prepended when the slew from it matters."""
        if previous is None or not self.slew:
            return self.evaluate(observers, targets, times), 0
        return (
            self.evaluate(
                np.concatenate([previous.observer_states[:, None], observers], axis=1),
                np.concatenate([previous.target_states[:, None], targets], axis=1),
                np.append(previous.time, times),
            ),
            1,
        )

    def plan_view(
        self, times: np.ndarray, observers: np.ndarray, estimates: np.ndarray, previous: Previous | None
    ) -> PlanView:
        """The window on the estimates: times ``(L,)`` TU, observers ``(M, L, 6)``, estimates ``(N, L, 6)``;
        ``previous`` the last executed step (its estimated target states) or None."""
        feas, off = self._evaluate_with_previous(times, observers, estimates, previous)
        allowed = feas.allowed[:, :, off:].copy()
        conflicts = None
        if feas.slew_conflicts is not None:
            dense = feas.slew_conflicts.dense()
            if off:
                assert previous is not None
                allowed[:, :, 0] &= ~_blocked(previous.looks, dense[:, 0])
            conflicts = dense[:, off:]
        scale = None if feas.sigma_scale is None else feas.sigma_scale[:, :, off:]
        return PlanView(allowed, conflicts, scale)

    def execute(
        self, planned: np.ndarray, times: np.ndarray, observers: np.ndarray, truth: np.ndarray, previous: Previous | None
    ) -> Execution:
        """Which planned looks ``(M, N, E)`` the truth lets happen: times ``(E,)``, observers ``(M, E, 6)``,
        truth ``(N, E, 6)``; ``previous`` the last executed step (true target states) or None."""
        feas, off = self._evaluate_with_previous(times, observers, truth, previous)
        allowed = feas.allowed[:, :, off:]
        executed = planned & allowed
        dropped_mask = planned & ~allowed
        dropped_slew = np.zeros_like(planned)
        slew = feas.slew_conflicts
        if slew is not None:
            for k in range(planned.shape[2]):
                if k == 0 and not off:
                    continue
                last = previous.looks if k == 0 else executed[:, :, k - 1]  # type: ignore[union-attr]
                blocked = _blocked(last, slew.step(k + off - 1)) & executed[:, :, k]
                executed[:, :, k] &= ~blocked
                dropped_slew[:, :, k] = blocked
        scale = None if feas.sigma_scale is None else feas.sigma_scale[:, :, off:]
        return Execution(executed, feas.reasons[:, :, :, off:], dropped_mask, dropped_slew, scale)

    def realise(
        self, planned: np.ndarray, view: PlanView, times: np.ndarray, observers: np.ndarray, truth: np.ndarray,
        previous: Previous | None,
    ) -> Execution:
        """:meth:`execute` of the planned looks the planner's view allowed."""
        assert view.allowed is not None
        return self.execute(planned & view.allowed[:, :, : planned.shape[2]], times, observers, truth, previous)

    def record(self, views: Sequence[PlanView], executions: Sequence[Execution]) -> VisibilityRecord:
        """The windows' refusals joined over the executed steps."""
        m, n = (executions[0].executed.shape[:2]) if executions else (0, 0)
        spans = [e.executed.shape[2] for e in executions]

        def join(parts: list[np.ndarray], empty: tuple[int, ...]) -> np.ndarray:
            return np.concatenate(parts, axis=-1) if parts else np.zeros(empty, dtype=bool)

        scale = None
        if self.model.noise_ref_magnitude is not None:
            scale = join([np.ones(e.executed.shape) if e.sigma_scale is None else e.sigma_scale for e in executions],
                         (m, n, 0)).astype(float)
        planned_allowed = [v.allowed[:, :, :span] for v, span in zip(views, spans, strict=True)]  # type: ignore[index]
        return VisibilityRecord(
            join([e.reasons for e in executions], (len(REASONS), m, n, 0)),
            join(planned_allowed, (m, n, 0)),
            join([e.dropped_mask for e in executions], (m, n, 0)),
            join([e.dropped_slew for e in executions], (m, n, 0)),
            scale,
        )


@dataclass(frozen=True)
class Previous:
    """The last executed step before a window: time (TU), observer states ``(M, 6)``, target states
    ``(N, 6)`` (estimated or true), executed looks ``(M, N)`` bool."""

    time: float
    observer_states: np.ndarray
    target_states: np.ndarray
    looks: np.ndarray


def _blocked(looks: np.ndarray, conflicts: np.ndarray) -> np.ndarray:
    """``(M, N)``: targets j' that observer i cannot reach from its looks ``(M, N)`` given ``[i, j, j']`` conflicts."""
    return np.any(looks[:, :, None] & conflicts, axis=1)


def magnitude_offsets(diameters_lu: np.ndarray, albedos: np.ndarray, model: VisibilityModel) -> np.ndarray | None:
    """Per-target magnitude corrections ``(N,)`` relative to the model's default optics (diameters in LU);
    None if all default."""
    d = np.asarray(diameters_lu, dtype=float)
    a = np.asarray(albedos, dtype=float)
    if np.all(d == model.target_diameter_lu) and np.all(a == model.target_albedo):
        return None
    return -2.5 * np.log10(a * d**2 / (model.target_albedo * model.target_diameter_lu**2))
