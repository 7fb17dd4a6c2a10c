"""Run metrics: pure functions of a loop result and its world -> tidy rows and the summary.

Definitions (physical units at this edge):

- ``pos_sigma_km`` = sqrt(tr P_rr) (the RSS position 1-sigma), ``vel_sigma_mps`` = sqrt(tr P_vv);
- ``pos_err_km`` = |r_hat - r_true|; ``nees`` = e^T P^-1 e on the full 6-D error (chi2 with 6 dof
  when the filter is consistent);
- consistency (:func:`consistency`): at the update times (steps with a look at the target), the
  share of NEES values inside the two-sided 95% chi-square(6) band :data:`NEES_BAND` and their
  time average ``nees_update_mean``; a target is flagged ``inconsistent`` when that average lies
  outside the band (a consistent filter's time average is ~6; a filter locked on a wrong estimate
  averages hundreds);
- custody at a step: 3 ``pos_sigma_km`` below the threshold; ``custody_fraction`` = share of steps;
- operational numbers over the mission (overall): ``worst_pos_sigma_km_mean`` and
  ``worst_pos_sigma_km_p95``, the time average and the 95th percentile over the steps of the worst
  target's ``pos_sigma_km``; ``custody_all_days``, the mission time (days from the start) of the first
  step at which every target is in custody (null when that never happens); ``custody_all_fraction``,
  the share of steps with every target in custody;
- ``info_trace`` and the paper's four metrics use the Fisher information of the executed looks,
  sum over looks of Phi(t_k', t_f)^T H^T R^-1 H Phi(t_k', t_f), along the *true* trajectory, projected
  to the end of the mission grid t_f (nondimensional, as in the paper's table).

Per-step quantities are evaluated at the measurement times t_k', after that step's updates.

With a feasibility model the Fisher information uses each executed look's noise multiplier,
and :func:`visibility_step_rows` / :func:`visibility_pair_rows` / the summary's ``visibility`` section
say why looks were impossible on the truth: per step, how many (observer, target) pairs each reason
refused (reasons overlap, so the counts may sum to more than the refused pairs) and how many planned
looks were dropped; per pair, the share of steps each reason refused. ``first_reason_share`` gives
each refused look to its first reason in :data:`sim.kernels.visibility.REASONS` order (the shares sum to 1).
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from sim.kernels.constants import LU_KM, VU_KMS, tu_to_days
from sim.kernels.information import backward_stm
from sim.loop.result import LoopResult
from sim.kernels.measurement import information_gain
from sim.kernels.visibility import REASONS
from sim.loop.world import World

NEES_BAND: tuple[float, float] = (1.2373442457912027, 14.44937533544792)
"""Two-sided 95% band of one chi-square(6) NEES value, ``chi2.ppf((0.025, 0.975), 6)`` written out so that
recording a run does not import scipy.stats (~2 CPU-s)."""

STEP_COLUMNS: tuple[str, ...] = (
    "step", "time_tu", "time_days", "target", "looks", "looks_total", "pos_sigma_km", "vel_sigma_mps",
    "pos_err_km", "vel_err_mps", "nees", "custody",
)
SCHEDULE_COLUMNS: tuple[str, ...] = (
    "step", "time_tu", "time_days", "observer", "target", "information", "information_measurement",
)
PLANNER_COLUMNS: tuple[str, ...] = (
    "window", "start_step", "steps", "executed_steps", "t_start_tu", "t_eval_tu", "status", "objective",
    "bound", "gap", "wall_time_s", "backend", "relaxed", "iterations",
)
VISIBILITY_STEP_COLUMNS: tuple[str, ...] = (
    "step", "time_tu", "time_days", "pairs", "allowed", *REASONS, "planned_refused", "dropped_mask", "dropped_slew",
)
VISIBILITY_PAIR_COLUMNS: tuple[str, ...] = (
    "observer", "target", "steps", "allowed_fraction", *(f"{r}_fraction" for r in REASONS), "looks",
    "dropped_mask", "dropped_slew",
)


def step_arrays(result: LoopResult, world: World) -> dict[str, np.ndarray]:
    """Per-target, per-step arrays ``(N, K')``: pos/vel sigma and error (km, m/s) and NEES."""
    k = result.steps_done
    err = result.means - world.truth_states[:, :k]
    if k == 0:
        empty = np.zeros((len(world.targets), 0))
        return {"pos_sigma_km": empty, "vel_sigma_mps": empty, "pos_err_km": empty, "vel_err_mps": empty, "nees": empty}
    return {
        "pos_sigma_km": np.sqrt(np.trace(result.position_covariances, axis1=-2, axis2=-1)) * LU_KM,
        "vel_sigma_mps": np.sqrt(result.velocity_variance) * VU_KMS * 1000.0,
        "pos_err_km": np.linalg.norm(err[..., :3], axis=-1) * LU_KM,
        "vel_err_mps": np.linalg.norm(err[..., 3:], axis=-1) * VU_KMS * 1000.0,
        "nees": result.nees,
    }


def look_sigma(result: LoopResult, world: World, i_idx: np.ndarray, j_idx: np.ndarray, k_idx: np.ndarray) -> np.ndarray:
    """Noise sigma (rad) of the looks ``(i, j, k)``: the observer's, times the look's brightness multiplier."""
    sigma = world.sigma_rad[i_idx]
    vis = result.visibility
    if vis is not None and vis.sigma_scale is not None:
        sigma = sigma * vis.sigma_scale[i_idx, j_idx, k_idx]
    return sigma


LOOK_CHUNK: int = 8192
"""Executed looks whose projected information is formed at once (bounds the summary's temporaries)."""


def executed_look_information(result: LoopResult, world: World) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Each executed look's Fisher information projected to the mission end along the truth, in chunks of
    :data:`LOOK_CHUNK` looks (in ``np.nonzero`` order of the allocation; the numbers do not depend on the
    chunking).

    Yields target index ``(P',)``, step index ``(P',)`` and Phi(t_k', t_f)^T H^T R^-1 H Phi(t_k', t_f)
    ``(P', 6, 6)``; nothing without looks.
    """
    i_idx, j_idx, k_idx = np.nonzero(result.allocation)
    if i_idx.size == 0:
        return
    stms = world.truth_stms.at(j_idx, k_idx)
    sigma = look_sigma(result, world, i_idx, j_idx, k_idx)
    for lo in range(0, i_idx.size, LOOK_CHUNK):
        sl = slice(lo, lo + LOOK_CHUNK)
        i, j, k = i_idx[sl], j_idx[sl], k_idx[sl]
        phi = backward_stm(stms[sl][:, None], world.truth_end_stm[j])[:, 0]
        gain = information_gain(world.observer_states[i, k], world.truth_states[j, k], sigma[sl], world.exposure_tu)
        yield j, k, np.swapaxes(phi, -1, -2) @ gain @ phi


def fisher_information(result: LoopResult, world: World) -> np.ndarray:
    """Fisher information of the executed looks projected to the mission end along the truth ``(N, 6, 6)``."""
    out = np.zeros((len(world.targets), 6, 6))
    for j_idx, _, projected in executed_look_information(result, world):
        np.add.at(out, j_idx, projected)
    return out


def cumulative_information_trace(result: LoopResult, world: World) -> np.ndarray:
    """``(N, K')`` running sum over executed looks of tr(Phi^T H^T R^-1 H Phi), Phi = Phi(t_k', t_f), along the truth."""
    per_step = np.zeros((len(world.targets), result.steps_done))
    for j_idx, k_idx, projected in executed_look_information(result, world):
        np.add.at(per_step, (j_idx, k_idx), np.trace(projected, axis1=-2, axis2=-1))
    return np.cumsum(per_step, axis=1)


def step_columns(result: LoopResult, world: World, custody_threshold_km: float) -> dict[str, np.ndarray]:
    """One row per executed step and target, step-major (columns :data:`STEP_COLUMNS`, each ``(K' N,)``)."""
    arr = step_arrays(result, world)
    k, n = result.steps_done, len(world.targets)
    t = world.grid.measurement_times[:k]

    def per_row(a: np.ndarray) -> np.ndarray:  # (N, K') -> step-major (K' N,)
        return np.ascontiguousarray(np.asarray(a).T).reshape(-1)

    return {
        "step": np.repeat(np.arange(k), n),
        "time_tu": np.repeat(t, n),
        "time_days": np.repeat(tu_to_days(t), n),
        "target": np.tile(np.array(world.target_ids, dtype=np.int64), k),
        "looks": per_row(result.looks),
        "looks_total": per_row(np.cumsum(result.looks, axis=1)),
        "pos_sigma_km": per_row(arr["pos_sigma_km"]),
        "vel_sigma_mps": per_row(arr["vel_sigma_mps"]),
        "pos_err_km": per_row(arr["pos_err_km"]),
        "vel_err_mps": per_row(arr["vel_err_mps"]),
        "nees": per_row(arr["nees"]),
        "custody": per_row((3.0 * arr["pos_sigma_km"] < custody_threshold_km).astype(np.int64)),
    }


def schedule_columns(result: LoopResult, world: World) -> dict[str, np.ndarray]:
    """One row per executed look, by step then observer then target (columns :data:`SCHEDULE_COLUMNS`);
    information is nondimensional tr(I)."""
    k_idx, i_idx, j_idx = np.nonzero(np.moveaxis(result.allocation, -1, 0))
    t = world.grid.measurement_times[k_idx]
    return {
        "step": k_idx,
        "time_tu": t,
        "time_days": tu_to_days(t),
        "observer": np.array(world.observer_ids, dtype=np.int64)[i_idx],
        "target": np.array(world.target_ids, dtype=np.int64)[j_idx],
        "information": result.look_information[i_idx, j_idx, k_idx],
        "information_measurement": result.look_information_measurement[i_idx, j_idx, k_idx],
    }


def planner_rows(result: LoopResult) -> list[dict[str, Any]]:
    """One row per planning window (columns :data:`PLANNER_COLUMNS`)."""
    return [
        {
            "window": r.window,
            "start_step": r.start_step,
            "steps": r.steps,
            "executed_steps": r.executed_steps,
            "t_start_tu": r.t_start,
            "t_eval_tu": r.t_eval,
            "status": r.status,
            "objective": r.objective,
            "bound": "" if r.bound is None else r.bound,
            "gap": "" if r.gap is None else r.gap,
            "wall_time_s": r.wall_time_s,
            "backend": r.backend,
            "relaxed": ";".join(f"{j}:{d}" for j, d in sorted(r.relaxed.items())),
            "iterations": "" if r.iterations is None else r.iterations,
        }
        for r in result.planner
    ]


def visibility_step_rows(result: LoopResult, world: World) -> list[dict[str, Any]]:
    """One row per executed step (columns :data:`VISIBILITY_STEP_COLUMNS`); needs ``result.visibility``."""
    vis = result.visibility
    assert vis is not None
    t = world.grid.measurement_times
    pairs = len(world.observers) * len(world.targets)
    by_reason = vis.reasons.sum(axis=(1, 2))  # (R, K')
    allowed = vis.allowed.sum(axis=(0, 1))
    refused_plan = (~vis.planned_allowed).sum(axis=(0, 1))
    drop_mask, drop_slew = vis.dropped_mask.sum(axis=(0, 1)), vis.dropped_slew.sum(axis=(0, 1))
    rows = []
    for k in range(result.steps_done):
        row: dict[str, Any] = {
            "step": k, "time_tu": float(t[k]), "time_days": tu_to_days(float(t[k])), "pairs": pairs,
            "allowed": int(allowed[k]),
        }
        row.update({name: int(by_reason[r, k]) for r, name in enumerate(REASONS)})
        row.update({"planned_refused": int(refused_plan[k]), "dropped_mask": int(drop_mask[k]), "dropped_slew": int(drop_slew[k])})
        rows.append(row)
    return rows


def visibility_pair_rows(result: LoopResult, world: World) -> list[dict[str, Any]]:
    """One row per (observer, target) (columns :data:`VISIBILITY_PAIR_COLUMNS`); needs ``result.visibility``."""
    vis = result.visibility
    assert vis is not None
    k = max(result.steps_done, 1)
    allowed = vis.allowed
    rows = []
    for i, obs in enumerate(world.observers):
        for j, tgt in enumerate(world.targets):
            row: dict[str, Any] = {
                "observer": obs.id, "target": tgt.id, "steps": result.steps_done,
                "allowed_fraction": float(allowed[i, j].sum() / k),
            }
            row.update({f"{name}_fraction": float(vis.reasons[r, i, j].sum() / k) for r, name in enumerate(REASONS)})
            row.update({
                "looks": int(result.allocation[i, j].sum()),
                "dropped_mask": int(vis.dropped_mask[i, j].sum()),
                "dropped_slew": int(vis.dropped_slew[i, j].sum()),
            })
            rows.append(row)
    return rows


def visibility_summary(result: LoopResult, world: World) -> dict[str, Any]:
    """The summary's ``visibility`` section (shares over every (observer, target, executed step))."""
    vis = result.visibility
    assert vis is not None
    total = max(vis.planned_allowed.size, 1)
    refused = ~vis.allowed
    first = vis.first_reason()
    n_refused = int(refused.sum())
    visible = vis.allowed.any(axis=0)  # (N, K'): some observer may look
    k = max(result.steps_done, 1)
    out: dict[str, Any] = {
        "allowed_fraction": float(vis.allowed.sum() / total),
        "refused_fraction_by_reason": {name: float(vis.reasons[r].sum() / total) for r, name in enumerate(REASONS)},
        "first_reason_share": {
            name: float((first == r + 1).sum() / n_refused) if n_refused else 0.0 for r, name in enumerate(REASONS)
        },
        "planner_mask_disagreement": float((vis.planned_allowed != vis.allowed).sum() / total),
        "planned_looks_dropped": {"mask": int(vis.dropped_mask.sum()), "slew": int(vis.dropped_slew.sum())},
        "target_visible_fraction": {str(t.id): float(visible[j].sum() / k) for j, t in enumerate(world.targets)},
    }
    if vis.sigma_scale is not None:
        looks = result.allocation
        out["mean_sigma_scale_of_looks"] = float(vis.sigma_scale[looks].mean()) if looks.any() else 1.0
    return out


def consistency(nees_steps: np.ndarray, looks: np.ndarray) -> dict[str, Any]:
    """NEES at the update times of one target (``(K',)`` NEES, ``(K',)`` looks): share in :data:`NEES_BAND`,
    time average, and the ``inconsistent`` flag (time average outside the band); without updates the
    figures are None (JSON null) and the flag False."""
    at_updates = nees_steps[looks > 0]
    if at_updates.size == 0:
        return {"nees_update_mean": None, "nees_in_band_fraction": None, "inconsistent": False}
    low, high = NEES_BAND
    mean = float(at_updates.mean())
    return {
        "nees_update_mean": mean,
        "nees_in_band_fraction": float(np.mean((at_updates >= low) & (at_updates <= high))),
        "inconsistent": bool(not low <= mean <= high),
    }


def summarize(result: LoopResult, world: World, custody_threshold_km: float) -> dict[str, Any]:
    """``{"targets": {"<id>": {...}}, "overall": {...}}`` (see the module docstring for definitions), plus
    ``"visibility"`` (:func:`visibility_summary`) when the run had a feasibility model."""
    arr = step_arrays(result, world)
    fisher = fisher_information(result, world)
    traces = np.trace(fisher, axis1=-2, axis2=-1)
    sigma_max = np.linalg.eigvalsh(fisher)[:, -1]
    done = result.steps_done
    targets: dict[str, dict[str, float | int]] = {}
    for j, tgt in enumerate(world.targets):
        last = done - 1
        targets[str(tgt.id)] = {
            "pos_sigma_km": float(arr["pos_sigma_km"][j, last]) if done else float("nan"),
            "vel_sigma_mps": float(arr["vel_sigma_mps"][j, last]) if done else float("nan"),
            "pos_err_km": float(arr["pos_err_km"][j, last]) if done else float("nan"),
            "nees_mean": float(arr["nees"][j].mean()) if done else float("nan"),
            "nees_median": float(np.median(arr["nees"][j])) if done else float("nan"),
            **consistency(arr["nees"][j], result.looks[j, :done]),
            "looks": int(result.looks[j].sum()),
            "custody_fraction": float(np.mean(3.0 * arr["pos_sigma_km"][j] < custody_threshold_km)) if done else 0.0,
            "info_trace": float(traces[j]),
        }
    rows = list(targets.values())
    worst = arr["pos_sigma_km"][:, :done].max(axis=0) if done else np.full(1, np.nan)
    all_custody = np.all(3.0 * arr["pos_sigma_km"][:, :done] < custody_threshold_km, axis=0)
    first = int(np.argmax(all_custody)) if all_custody.any() else None
    overall = {
        "worst_pos_sigma_km": max(r["pos_sigma_km"] for r in rows),
        "mean_pos_sigma_km": float(np.mean([r["pos_sigma_km"] for r in rows])),
        "worst_pos_err_km": max(r["pos_err_km"] for r in rows),
        "nees_mean": float(np.mean([r["nees_mean"] for r in rows])),
        "nees_median": float(np.median(arr["nees"][:, :done])) if done else float("nan"),
        "worst_nees_update_mean": max((r["nees_update_mean"] for r in rows if r["nees_update_mean"] is not None), default=None),
        "inconsistent_targets": [int(tid) for tid, r in targets.items() if r["inconsistent"]],
        "min_custody_fraction": min(r["custody_fraction"] for r in rows),
        "sum_trace": float(traces.sum()),
        "min_trace": float(traces.min()),
        "max_sigma_max": float(sigma_max.max()),
        "min_sigma_max": float(sigma_max.min()),
        "worst_pos_sigma_km_mean": float(worst.mean()),
        "worst_pos_sigma_km_p95": float(np.percentile(worst, 95)),
        "custody_all_days": None if first is None else tu_to_days(float(world.grid.measurement_times[first] - world.grid.t0)),
        "custody_all_fraction": float(all_custody.mean()) if done else 0.0,
    }
    summary: dict[str, Any] = {"targets": targets, "overall": overall}
    if result.visibility is not None:
        summary["visibility"] = visibility_summary(result, world)
    return summary
