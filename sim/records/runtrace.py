"""What a run leaves to look at: the arrays that the recording and the figures draw.

:class:`RunTrace` is the narrow interface between the closed loop and its viewers
(:mod:`sim.records.recording`, :mod:`sim.records.figures`): sampled states, estimates and covariances on the
run's sample grid, the executed looks, the planner's per-window records, and the orbits as
polylines. Everything is nondimensional (LU, TU) as in the kernels; the viewers convert to km
and seconds. :func:`orbit_paths` samples one period of catalog orbits for the static orbit drawings;
:func:`trace_from_loop` builds the trace of a closed-loop run from its world and result.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sim.orbits.catalog import Catalog, OrbitRecord
from sim.kernels.propagate import propagate
from sim.kernels.visibility import REASONS
from sim.loop.world import Spacecraft, World
from sim.records.metrics import cumulative_information_trace

if TYPE_CHECKING:
    from sim.loop.result import LoopResult


@dataclass(frozen=True)
class OrbitPath:
    """One orbit drawn as a polyline.

    Attributes:
        role: ``"observer"`` or ``"target"``; id: table id; label: e.g. ``"L2 Halo Southern"``.
        family: ``"halo"``, ``"dro"``, ``"dragonfly"`` or another family name.
        libration_point: ``"L1"``/``"L2"`` for libration point orbits, else None.
        positions: ``(P, 3)`` positions, LU, rotating frame.
    """

    role: str
    id: int
    label: str
    family: str
    libration_point: str | None
    positions: np.ndarray


@dataclass(frozen=True)
class RunTrace:
    """A finished run, sampled on its grid ``times`` (length L).

    Attributes:
        policy: policy id; t0: mission start, TU.
        times: ``(L,)`` sample times, TU (the measurement times t_k').
        observer_ids: ``(M,)``; target_ids: ``(N,)``.
        observer_states: ``(M, L, 6)``; truth, estimate: ``(N, L, 6)``; position_covariance: P_rr ``(N, L, 3, 3)`` (LU^2).
        info_trace: ``(N, L)`` trace of the Fisher information of the target's looks executed up to each
            sample, projected to the mission end along the truth (nondimensional; the last value is the
            summary's ``info_trace``).
        look_step: ``(K,)`` sample index of each executed look; look_observer, look_target: ``(K,)`` ids;
        look_info: ``(K,)`` information of the look (the planner's objective coefficient).
        window_times: ``(W,)`` planning times, TU; window_status: W strings;
        window_gap: ``(W,)`` relative MIP gap (NaN when not a MIP); window_wall_s: ``(W,)`` planning wall time, s.
        orbits: observers' and targets' orbit polylines.
        refusal: ``(M, N, L)`` int8 why looks were impossible on the truth: 0 allowed, else 1 + the index of
            the first refusing reason in ``refusal_names``; None when the run had no feasibility model.
        refusal_counts: ``(R, L)`` int, (observer, target) pairs each reason refused (reasons overlap), or None.
        refusal_names: the reason names (:data:`sim.kernels.visibility.REASONS`), empty without a model.
        custody_threshold_km: the run's custody threshold on the position 1-sigma, km (None: not drawn).
        initial_pos_sigma_km: sqrt(trace P_rr) of the filters' initial covariance, km (None: not drawn).
    """

    policy: str
    t0: float
    times: np.ndarray
    observer_ids: tuple[int, ...]
    target_ids: tuple[int, ...]
    observer_states: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    position_covariance: np.ndarray
    info_trace: np.ndarray
    look_step: np.ndarray
    look_observer: np.ndarray
    look_target: np.ndarray
    look_info: np.ndarray
    window_times: np.ndarray
    window_status: tuple[str, ...]
    window_gap: np.ndarray
    window_wall_s: np.ndarray
    orbits: tuple[OrbitPath, ...]
    refusal: np.ndarray | None = None
    refusal_counts: np.ndarray | None = None
    refusal_names: tuple[str, ...] = ()
    custody_threshold_km: float | None = None
    initial_pos_sigma_km: float | None = None

    def __post_init__(self) -> None:
        m, n, length = len(self.observer_ids), len(self.target_ids), self.times.size
        shapes = {
            "observer_states": (self.observer_states.shape, (m, length, 6)),
            "truth": (self.truth.shape, (n, length, 6)),
            "estimate": (self.estimate.shape, (n, length, 6)),
            "position_covariance": (self.position_covariance.shape, (n, length, 3, 3)),
            "info_trace": (self.info_trace.shape, (n, length)),
        }
        for name, (got, want) in shapes.items():
            if got != want:
                raise ValueError(f"RunTrace.{name}: shape {got}, expected {want} (M={m}, N={n}, L={length})")
        k = self.look_step.size
        for name in ("look_observer", "look_target", "look_info"):
            if getattr(self, name).shape != (k,):
                raise ValueError(f"RunTrace.{name}: shape {getattr(self, name).shape}, expected ({k},) like look_step")
        if k and (self.look_step.min() < 0 or self.look_step.max() >= length):
            raise ValueError(f"RunTrace.look_step: indices must lie in [0, {length})")
        w = self.window_times.size
        if len(self.window_status) != w or self.window_gap.shape != (w,) or self.window_wall_s.shape != (w,):
            raise ValueError(f"RunTrace.window_*: status, gap and wall time need one entry per window ({w})")
        if self.refusal is not None:
            r = len(self.refusal_names)
            counts = None if self.refusal_counts is None else self.refusal_counts.shape
            if self.refusal.shape != (m, n, length) or counts != (r, length) or r == 0:
                raise ValueError(
                    f"RunTrace.refusal: shape {self.refusal.shape} and refusal_counts {counts}, expected {(m, n, length)} "
                    f"and ({r}, {length}) with reason names"
                )

    @property
    def pos_sigma(self) -> np.ndarray:
        """``(N, L)`` position 1-sigma sqrt(trace P_rr), LU."""
        return np.sqrt(np.trace(self.position_covariance, axis1=-2, axis2=-1))


def orbit_paths(records: tuple[OrbitRecord, ...], samples: int = 400) -> tuple[OrbitPath, ...]:
    """One period of each record, ``samples`` points from its phase-0 state (LU)."""
    paths = []
    for rec in records:
        times = np.linspace(0.0, rec.period_tu, samples)
        traj = propagate(rec.state0, times, 0.0, stm=False)
        paths.append(
            OrbitPath(rec.role, rec.id, rec.label, rec.family, rec.libration_point, traj.states[:, :3].copy())
        )
    return tuple(paths)


def _libration_point(label: str) -> str | None:
    head = label.split(" ", 1)[0]
    return head if head in ("L1", "L2") else None


def world_orbit_paths(world: World, catalog: Catalog, samples: int = 400) -> tuple[OrbitPath, ...]:
    """Orbit polylines of a world's spacecraft: one catalog period for catalog orbits (same role, id,
    family and label), else the nominal start state flown over the mission grid (LU)."""
    paths = []
    t0, t_end = world.grid.t0, world.grid.end_time
    crafts: list[tuple[str, Spacecraft]] = [("observer", c) for c in world.observers]
    crafts += [("target", c) for c in world.targets]
    for role, craft in crafts:
        rows = catalog.observers if role == "observer" else catalog.targets
        rec = next((r for r in rows if r.id == craft.id and r.family == craft.family and r.label == craft.label), None)
        if rec is not None:
            paths.extend(orbit_paths((rec,), samples))
            continue
        times = np.linspace(t0, t_end, samples)
        traj = propagate(craft.state, times, t0, stm=False)
        lp = _libration_point(craft.label)
        paths.append(OrbitPath(role, craft.id, craft.label, craft.family, lp, traj.states[:, :3].copy()))
    return tuple(paths)


def trace_from_loop(world: World, result: LoopResult, policy: str, orbits: tuple[OrbitPath, ...]) -> RunTrace:
    """The :class:`RunTrace` of a closed-loop run over its ``steps_done`` completed steps (samples at t_k')."""
    k = result.steps_done
    obs_ids = np.array([c.id for c in world.observers], dtype=int)
    tgt_ids = np.array([c.id for c in world.targets], dtype=int)
    i_idx, j_idx, k_idx = np.nonzero(result.allocation)
    planner = result.planner
    vis = result.visibility
    return RunTrace(
        policy=policy,
        t0=world.grid.t0,
        times=world.grid.measurement_times[:k],
        observer_ids=tuple(int(i) for i in obs_ids),
        target_ids=tuple(int(j) for j in tgt_ids),
        observer_states=world.observer_states[:, :k],
        truth=world.truth_states[:, :k],
        estimate=result.means,
        position_covariance=result.position_covariances,
        info_trace=cumulative_information_trace(result, world),
        look_step=k_idx,
        look_observer=obs_ids[i_idx],
        look_target=tgt_ids[j_idx],
        look_info=result.look_information[i_idx, j_idx, k_idx],
        window_times=np.array([p.t_start for p in planner], dtype=float),
        window_status=tuple(p.status for p in planner),
        window_gap=np.array([np.nan if p.gap is None else p.gap for p in planner], dtype=float),
        window_wall_s=np.array([p.wall_time_s for p in planner], dtype=float),
        orbits=orbits,
        refusal=None if vis is None else vis.first_reason(),
        refusal_counts=None if vis is None else vis.reasons.sum(axis=(1, 2)),
        refusal_names=() if vis is None else REASONS,
    )
