"""The rerun recording of a run (the only module that imports rerun).

:func:`write_recording` logs a finished :class:`~sim.records.runtrace.RunTrace` in bulk (one
``send_columns`` call per entity) into an offline ``.rrd`` file with a default blueprint: a 3-D
view of the Earth-Moon rotating frame beside the time-series panels. Lengths in km (barycentric
rotating frame), time on the ``mission_time`` timeline as a duration in seconds since the start.

Entity paths (``<i>`` observer id, ``<j>`` target id; rows = time points):

- ``world/earth``, ``world/moon``: static ellipsoids with the bodies' radii.
- ``world/orbits/observer/<i>``, ``world/orbits/target/<j>``: static line strips, one period.
- ``world/observers/<i>``: point, L rows.
- ``world/targets/<j>/truth``, ``world/targets/<j>/estimate``: points, L rows.
- ``world/targets/<j>/covariance``: 3-sigma position ellipsoid of the estimate, L rows.
- ``world/looks``: line strips observer -> target of the looks executed at each sample, L rows
  (a sample without looks has none, so each look shows until the next sample).
- ``metrics/pos_sigma_km/<j>``: position 1-sigma sqrt(trace P_rr), km, L rows.
- ``metrics/info_trace/<j>``: trace of the target's information, L rows.
- ``planner/gap``, ``planner/wall_time_s``: per window, W rows; ``planner/status``: text, W rows.
- with a feasibility model: ``visibility/refused/<reason>``: (observer, target) pairs the reason refused
  on the truth, L rows per reason; ``visibility/pairs/<i>/<j>``: text, one row where the pair's state
  changes (``visible`` or the first refusing reason), so the log stays light.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from sim.kernels.constants import EARTH_RADIUS_KM, LU_KM, MOON_RADIUS_KM, MU, TU_S
from sim.records.runtrace import RunTrace

TIMELINE: str = "mission_time"
APP_ID: str = "cislunar-tasking"
SIGMA_SCALE: float = 3.0
"""The covariance ellipsoids are drawn at this many sigma."""

OBSERVER_RGB: tuple[int, int, int] = (40, 110, 230)
TARGET_RGB: tuple[int, int, int] = (220, 50, 40)
ESTIMATE_RGB: tuple[int, int, int] = (250, 170, 30)
LOOK_RGB: tuple[int, int, int] = (120, 220, 120)


def entity_paths(trace: RunTrace) -> dict[str, int]:
    """Every logged entity path and its number of rows (0 for static entities)."""
    length, windows = trace.times.size, trace.window_times.size
    rows: dict[str, int] = {"world/earth": 0, "world/moon": 0}
    for path in trace.orbits:
        rows[f"world/orbits/{path.role}/{path.id}"] = 0
    for i in trace.observer_ids:
        rows[f"world/observers/{i}"] = length
    for j in trace.target_ids:
        for part in ("truth", "estimate", "covariance"):
            rows[f"world/targets/{j}/{part}"] = length
        rows[f"metrics/pos_sigma_km/{j}"] = length
        rows[f"metrics/info_trace/{j}"] = length
    rows["world/looks"] = length
    for name in ("gap", "wall_time_s", "status"):
        rows[f"planner/{name}"] = windows
    if trace.refusal is not None:
        for name in trace.refusal_names:
            rows[f"visibility/refused/{name}"] = length
        changes = _refusal_changes(trace.refusal)
        for a, i in enumerate(trace.observer_ids):
            for b, j in enumerate(trace.target_ids):
                rows[f"visibility/pairs/{i}/{j}"] = int(changes[a, b].sum())
    return rows


def _refusal_changes(refusal: np.ndarray) -> np.ndarray:
    """``(M, N, L)`` bool: the first sample and every sample whose refusal code differs from the previous."""
    changes = np.ones(refusal.shape, dtype=bool)
    changes[..., 1:] = refusal[..., 1:] != refusal[..., :-1]
    return changes


def covariance_ellipsoids(covariance: np.ndarray, scale: float = SIGMA_SCALE) -> tuple[np.ndarray, np.ndarray]:
    """Half sizes and rotations of the position ellipsoids of ``(..., 6, 6)`` covariances (LU^2).

    Returns ``(half_sizes_km (..., 3), quaternions_xyzw (..., 4))``: ``scale`` times the square roots of
    the eigenvalues of the 3x3 position block in km^2, and the rotation whose columns are the eigenvectors
    (so that ``R diag((h / scale)^2) R^T`` is the position covariance).
    """
    pos = covariance[..., :3, :3] * LU_KM**2
    pos = 0.5 * (pos + np.swapaxes(pos, -1, -2))
    vals, vecs = np.linalg.eigh(pos)
    flip = np.linalg.det(vecs) < 0.0
    vecs[..., :, 2] = np.where(flip[..., None], -vecs[..., :, 2], vecs[..., :, 2])
    lead = vals.shape[:-1]
    quats = Rotation.from_matrix(vecs.reshape(-1, 3, 3)).as_quat().reshape(*lead, 4)
    return scale * np.sqrt(np.clip(vals, 0.0, None)), quats


def blueprint(trace: RunTrace) -> rrb.Blueprint:
    """The viewer layout: the 3-D rotating frame left, the time series right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="Earth-Moon rotating frame (km)"),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="metrics/pos_sigma_km", name="position 1-sigma (km)"),
                rrb.TimeSeriesView(origin="metrics/info_trace", name="information trace"),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="planner/gap", name="planner gap"),
                    rrb.TimeSeriesView(origin="planner/wall_time_s", name="planner wall time (s)"),
                ),
                *(
                    [rrb.TimeSeriesView(origin="visibility/refused", name="looks refused, by reason (pairs)")]
                    if trace.refusal is not None
                    else []
                ),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="expanded", timeline=TIMELINE),
        collapse_panels=False,
    )


def _time_index(times_tu: np.ndarray, t0: float) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=(np.asarray(times_tu, dtype=float) - t0) * TU_S)


def _log_static(rec: rr.RecordingStream, trace: RunTrace) -> None:
    for path, x, radius in (("world/earth", -MU, EARTH_RADIUS_KM), ("world/moon", 1.0 - MU, MOON_RADIUS_KM)):
        rec.log(
            path,
            rr.Ellipsoids3D(
                centers=[[x * LU_KM, 0.0, 0.0]],
                half_sizes=[[radius] * 3],
                labels=[path.split("/")[-1].capitalize()],
                fill_mode="solid",
                colors=[(70, 120, 200) if "earth" in path else (170, 170, 170)],
            ),
            static=True,
        )
    for orbit in trace.orbits:
        rgb = OBSERVER_RGB if orbit.role == "observer" else TARGET_RGB
        rec.log(
            f"world/orbits/{orbit.role}/{orbit.id}",
            rr.LineStrips3D([orbit.positions * LU_KM], colors=[rgb], labels=[f"{orbit.role} {orbit.id}: {orbit.label}"]),
            static=True,
        )


def _rows(rgb: tuple[int, int, int], count: int) -> np.ndarray:
    """``(count, 3)`` uint8 colours, one per row (styling travels with the data: no static rows)."""
    return np.tile(np.asarray(rgb, dtype=np.uint8), (count, 1))


def _log_points(rec: rr.RecordingStream, path: str, index: rr.TimeColumn, states: np.ndarray, rgb, label: str) -> None:
    count = states.shape[0]
    columns = rr.Points3D.columns(
        positions=states[:, :3] * LU_KM, colors=_rows(rgb, count), radii=np.full(count, -4.0), labels=[label] * count
    )
    rec.send_columns(path, indexes=[index], columns=columns)


def _log_scalars(rec: rr.RecordingStream, path: str, index: rr.TimeColumn, values: np.ndarray) -> None:
    rec.send_columns(path, indexes=[index], columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=float)))


def _log_looks(rec: rr.RecordingStream, trace: RunTrace, index: rr.TimeColumn) -> None:
    obs_row = {i: k for k, i in enumerate(trace.observer_ids)}
    tgt_row = {j: k for k, j in enumerate(trace.target_ids)}
    order = np.argsort(trace.look_step, kind="stable")
    steps = trace.look_step[order]
    obs = np.array([obs_row[int(i)] for i in trace.look_observer[order]], dtype=int)
    tgt = np.array([tgt_row[int(j)] for j in trace.look_target[order]], dtype=int)
    start = trace.observer_states[obs, steps, :3] * LU_KM
    end = trace.truth[tgt, steps, :3] * LU_KM
    strips = np.stack([start, end], axis=1)
    lengths = np.bincount(steps, minlength=trace.times.size)
    count = strips.shape[0]
    columns = rr.LineStrips3D.columns(strips=strips, colors=_rows(LOOK_RGB, count), radii=np.full(count, -1.5))
    rec.send_columns("world/looks", indexes=[index], columns=columns.partition(lengths))


def _log_refusals(rec: rr.RecordingStream, trace: RunTrace, index: rr.TimeColumn) -> None:
    assert trace.refusal is not None and trace.refusal_counts is not None
    for r, name in enumerate(trace.refusal_names):
        _log_scalars(rec, f"visibility/refused/{name}", index, trace.refusal_counts[r])
    labels = np.array(("visible",) + tuple(trace.refusal_names), dtype=object)
    changes = _refusal_changes(trace.refusal)
    seconds = (np.asarray(trace.times, dtype=float) - trace.t0) * TU_S
    for a, i in enumerate(trace.observer_ids):
        for b, j in enumerate(trace.target_ids):
            at = np.flatnonzero(changes[a, b])
            rec.send_columns(
                f"visibility/pairs/{i}/{j}",
                indexes=[rr.TimeColumn(TIMELINE, duration=seconds[at])],
                columns=rr.TextLog.columns(text=list(labels[trace.refusal[a, b, at]])),
            )


def write_recording(path: str | Path, trace: RunTrace) -> Path:
    """Write ``trace`` to the ``.rrd`` file ``path`` (offline, no viewer) with the default blueprint.

    The file appears complete or not at all (written beside ``path`` as ``.part``, then renamed).
    """
    out = Path(path)
    partial = out.with_name(out.name + ".part")
    rec = rr.RecordingStream(APP_ID, recording_id=f"{out.parent.name}/{out.stem}")
    rec.save(partial, default_blueprint=blueprint(trace))
    index = _time_index(trace.times, trace.t0)
    _log_static(rec, trace)
    for k, i in enumerate(trace.observer_ids):
        _log_points(rec, f"world/observers/{i}", index, trace.observer_states[k], OBSERVER_RGB, f"observer {i}")
    half_sizes, quats = covariance_ellipsoids(trace.covariance)
    pos_sigma_km = trace.pos_sigma * LU_KM
    for k, j in enumerate(trace.target_ids):
        base = f"world/targets/{j}"
        _log_points(rec, f"{base}/truth", index, trace.truth[k], TARGET_RGB, f"target {j}")
        _log_points(rec, f"{base}/estimate", index, trace.estimate[k], ESTIMATE_RGB, f"estimate {j}")
        rec.send_columns(
            f"{base}/covariance",
            indexes=[index],
            columns=rr.Ellipsoids3D.columns(
                centers=trace.estimate[k, :, :3] * LU_KM,
                half_sizes=half_sizes[k],
                quaternions=quats[k],
                colors=_rows(ESTIMATE_RGB, trace.times.size),
            ),
        )
        _log_scalars(rec, f"metrics/pos_sigma_km/{j}", index, pos_sigma_km[k])
        _log_scalars(rec, f"metrics/info_trace/{j}", index, trace.info_trace[k])
    _log_looks(rec, trace, index)
    windows = _time_index(trace.window_times, trace.t0)
    _log_scalars(rec, "planner/gap", windows, trace.window_gap)
    _log_scalars(rec, "planner/wall_time_s", windows, trace.window_wall_s)
    rec.send_columns("planner/status", indexes=[windows], columns=rr.TextLog.columns(text=list(trace.window_status)))
    if trace.refusal is not None:
        _log_refusals(rec, trace, index)
    rec.flush()
    rec.disconnect()
    partial.replace(out)
    return out
