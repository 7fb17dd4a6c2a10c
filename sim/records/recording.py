"""The rerun recording of a run (the only module that imports rerun).

:func:`write_recording` logs a finished :class:`~sim.records.runtrace.RunTrace` in bulk (one
``send_columns`` call per entity) into an offline ``.rrd`` file with a default blueprint: a 3-D
view of the Earth-Moon rotating frame beside the time-series panels. Lengths in km (barycentric
rotating frame), time on the ``mission_time`` timeline as a duration in seconds since the start.

Entity paths (``<i>`` observer id, ``<j>`` target id; rows = time points):

- ``world/earth``, ``world/moon``: static ellipsoids with the bodies' radii.
- ``world/orbits/observer/<i>``, ``world/orbits/target/<j>``: static line strips, one period, labelled
  ``O<i>`` / ``T<j>``; the orbit's family, name and role are the entity's properties (``AnyValues``).
- ``world/observers/<i>``: point, L rows.
- ``world/targets/<j>/truth``, ``world/targets/<j>/estimate``: points, L rows.
- ``world/targets/<j>/covariance``: 3-sigma position ellipsoid of the estimate, L rows.
- ``world/looks``: line strips observer -> target of the looks executed at each sample, L rows
  (a sample without looks has none, so each look shows until the next sample).
- ``metrics/pos_sigma_km/<j>``: position 1-sigma sqrt(trace P_rr), km, L rows; with the trace's marks,
  ``metrics/pos_sigma_km/custody_threshold`` and ``.../initial``: two-point constant lines, km.
- ``metrics/info_trace/<j>``: trace of the target's information, L rows.
- ``planner/gap``, ``planner/wall_time_s``: per window, W rows; ``planner/status``: text, W rows.
- with a feasibility model: ``visibility/refused/<reason>``: (observer, target) pairs the reason refused
  on the truth, L rows per reason; ``visibility/pairs/<i>/<j>``: text, one row where the pair's state
  changes (``visible`` or the first refusing reason), so the log stays light.

Colours and labels come from :mod:`sim.records.palette`: target ``j`` has one colour in the 3-D view
and in every time-series panel (and in the figures). The default blueprint shows every time series
over the whole mission (visible time range and time axis unbounded both ways, not a window around the
cursor) and
opens the 3-D view with a camera that frames Earth, Moon and every orbit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from scipy.spatial.transform import Rotation

from sim.kernels.constants import EARTH_RADIUS_KM, LU_KM, MOON_RADIUS_KM, MU, TU_S
from sim.records.palette import OBSERVER_VIEWER_RGB, short_label, target_rgb
from sim.records.runtrace import RunTrace

TIMELINE: str = "mission_time"
APP_ID: str = "cislunar-tasking"
SIGMA_SCALE: float = 3.0
"""The covariance ellipsoids are drawn at this many sigma."""

LOOK_RGB: tuple[int, int, int] = (120, 220, 120)
THRESHOLD_RGB: tuple[int, int, int] = (255, 80, 80)
INITIAL_RGB: tuple[int, int, int] = (160, 160, 160)
CAMERA_DISTANCE: float = 2.1
"""Eye distance from the scene's centre, in units of the scene's bounding radius (orbits, Earth, Moon)."""


def entity_paths(trace: RunTrace) -> dict[str, int]:
    """Every logged entity path and its number of rows in the recording (a static log is one row: the
    bodies, the orbits, and the series' colour and name beside the time-series rows)."""
    length, windows = trace.times.size, trace.window_times.size
    rows: dict[str, int] = {"world/earth": 1, "world/moon": 1}
    for path in trace.orbits:
        rows[f"world/orbits/{path.role}/{path.id}"] = 1
    for i in trace.observer_ids:
        rows[f"world/observers/{i}"] = length
    for j in trace.target_ids:
        for part in ("truth", "estimate", "covariance"):
            rows[f"world/targets/{j}/{part}"] = length
        rows[f"metrics/pos_sigma_km/{j}"] = length + 1
        rows[f"metrics/info_trace/{j}"] = length + 1
    for name, value in (("custody_threshold", trace.custody_threshold_km), ("initial", trace.initial_pos_sigma_km)):
        if value is not None:
            rows[f"metrics/pos_sigma_km/{name}"] = 2 + 1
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
    """Half sizes and rotations of the position ellipsoids of ``(..., 3, 3)`` position covariances (LU^2;
    full ``(..., 6, 6)`` covariances are read at their position block).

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


def whole_mission() -> rrb.VisibleTimeRange:
    """The visible time range of the time-series panels: unbounded both ways (the whole mission)."""
    return rrb.VisibleTimeRange(
        TIMELINE, start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite()
    )


def whole_mission_axis() -> rrb.TimeAxis:
    """The time axis of the time-series panels: zoomed out to the whole mission (not a window at the cursor)."""
    return rrb.TimeAxis(
        view_range=rrb.TimeRange(start=rrb.TimeRangeBoundary.infinite(), end=rrb.TimeRangeBoundary.infinite())
    )


def scene_points_km(trace: RunTrace) -> np.ndarray:
    """``(P, 3)`` km: every orbit's points and the centres of Earth and Moon (what the camera must frame)."""
    bodies = np.array([[-MU * LU_KM, 0.0, 0.0], [(1.0 - MU) * LU_KM, 0.0, 0.0]])
    orbits = [orbit.positions * LU_KM for orbit in trace.orbits]
    return np.concatenate([bodies, *orbits]) if orbits else bodies


def camera(trace: RunTrace) -> rrb.EyeControls3D:
    """An orbital camera looking at the centre of the scene's bounding box from above the orbital plane,
    far enough (:data:`CAMERA_DISTANCE` bounding radii) that Earth, Moon and every orbit are in view."""
    points = scene_points_km(trace)
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 10.0 * EARTH_RADIUS_KM)
    direction = np.array([-0.15, -0.55, 0.82])
    eye = centre + CAMERA_DISTANCE * radius * direction / np.linalg.norm(direction)
    return rrb.EyeControls3D(kind=rrb.Eye3DKind.Orbital, position=eye, look_target=centre, eye_up=(0.0, 0.0, 1.0))


def blueprint(trace: RunTrace) -> rrb.Blueprint:
    """The viewer layout: the 3-D rotating frame left, the time series (whole mission) right."""
    series = {"time_ranges": whole_mission(), "axis_x": whole_mission_axis()}
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                origin="world", name="Earth-Moon rotating frame (km)", eye_controls=camera(trace),
                line_grid=rrb.LineGrid3D(visible=False),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="metrics/pos_sigma_km", name="position 1-sigma (km)",
                                   plot_legend=rrb.PlotLegend(corner="RightTop"), **series),
                rrb.TimeSeriesView(origin="metrics/info_trace", name="information trace (nondimensional)",
                                   plot_legend=rrb.PlotLegend(corner="LeftTop"),
                                   **series),
                rrb.Horizontal(
                    rrb.TimeSeriesView(origin="planner/gap", name="planner MIP gap", **series),
                    rrb.TimeSeriesView(origin="planner/wall_time_s", name="planner wall time (s)", **series),
                ),
                *(
                    [rrb.TimeSeriesView(origin="visibility/refused", name="looks refused, by reason (pairs)",
                                        **series)]
                    if trace.refusal is not None
                    else []
                ),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )


def _time_index(times_tu: np.ndarray, t0: float) -> rr.TimeColumn:
    return rr.TimeColumn(TIMELINE, duration=(np.asarray(times_tu, dtype=float) - t0) * TU_S)


def _log_static(rec: rr.RecordingStream, trace: RunTrace) -> None:
    for path, x, radius, rgb in (
        ("world/earth", -MU, EARTH_RADIUS_KM, (70, 120, 200)), ("world/moon", 1.0 - MU, MOON_RADIUS_KM, (170, 170, 170))
    ):
        rec.log(
            path,
            rr.Ellipsoids3D(
                centers=[[x * LU_KM, 0.0, 0.0]], half_sizes=[[radius] * 3],
                labels=[path.split("/")[-1].capitalize()], fill_mode="solid", colors=[rgb],
            ),
            static=True,
        )
    for orbit in trace.orbits:
        rgb = OBSERVER_VIEWER_RGB if orbit.role == "observer" else target_rgb(orbit.id)
        path = f"world/orbits/{orbit.role}/{orbit.id}"
        rec.log(
            path,
            rr.LineStrips3D([orbit.positions * LU_KM], colors=[rgb], radii=[-1.0]),
            rr.AnyValues(role=orbit.role, orbit=orbit.label, family=orbit.family,
                         libration_point=orbit.libration_point or "none"),
            static=True,
        )
    for j in trace.target_ids:
        label = short_label("target", j)
        for kind in ("pos_sigma_km", "info_trace"):
            rec.log(f"metrics/{kind}/{j}", rr.SeriesLines(colors=[target_rgb(j)], names=[label], widths=[1.5]),
                    static=True)


def _log_marks(rec: rr.RecordingStream, trace: RunTrace) -> None:
    """Constant custody-threshold and initial 1-sigma lines over the mission on the 1-sigma panel."""
    ends = rr.TimeColumn(TIMELINE, duration=(np.array([trace.times[0], trace.times[-1]]) - trace.t0) * TU_S)
    for name, value, rgb, label in (
        ("custody_threshold", trace.custody_threshold_km, THRESHOLD_RGB, "custody threshold"),
        ("initial", trace.initial_pos_sigma_km, INITIAL_RGB, "initial 1-sigma"),
    ):
        if value is None:
            continue
        path = f"metrics/pos_sigma_km/{name}"
        rec.log(path, rr.SeriesLines(colors=[rgb], names=[f"{label} {value:.4g} km"], widths=[1.0]), static=True)
        _log_scalars(rec, path, ends, np.full(2, float(value)))


def _rows(rgb: tuple[int, int, int], count: int) -> np.ndarray:
    """``(count, 3)`` uint8 colours, one per row (styling travels with the data: no static rows)."""
    return np.tile(np.asarray(rgb, dtype=np.uint8), (count, 1))


def _log_points(
    rec: rr.RecordingStream, path: str, index: rr.TimeColumn, states: np.ndarray, rgb, label: str | None
) -> None:
    count = states.shape[0]
    columns = rr.Points3D.columns(
        positions=states[:, :3] * LU_KM, colors=_rows(rgb, count), radii=np.full(count, -4.0),
        **({} if label is None else {"labels": [label] * count}),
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

    The recording is built in memory and written atomically (complete or not at all): rerun's own file
    sink blocks its flush forever once its writer thread dies on a full disk, whereas a failed write
    here is an OSError naming the path, with no partial file left behind.
    """
    from sim.records.runfolder import write_bytes_atomic

    out = Path(path)
    write_bytes_atomic(out, _encode(out, trace))
    return out


def _encode(out: Path, trace: RunTrace) -> bytes:
    """The ``.rrd`` bytes of ``trace`` (recording id from the run folder's name)."""
    rec = rr.RecordingStream(APP_ID, recording_id=f"{out.parent.name}/{out.stem}")
    memory = rec.memory_recording()
    rec.send_blueprint(blueprint(trace), make_active=False, make_default=True)
    index = _time_index(trace.times, trace.t0)
    _log_static(rec, trace)
    for k, i in enumerate(trace.observer_ids):
        _log_points(rec, f"world/observers/{i}", index, trace.observer_states[k], OBSERVER_VIEWER_RGB,
                    short_label("observer", i))
    half_sizes, quats = covariance_ellipsoids(trace.position_covariance)
    pos_sigma_km = trace.pos_sigma * LU_KM
    for k, j in enumerate(trace.target_ids):
        base = f"world/targets/{j}"
        rgb = target_rgb(j)
        _log_points(rec, f"{base}/truth", index, trace.truth[k], rgb, short_label("target", j))
        # The estimate and its ellipsoid carry the target's colour, lighter, and no label (the truth's
        # label is enough; two labels per target pile up at the viewer's default zoom).
        light = tuple(int(c + 0.5 * (255 - c)) for c in rgb)
        _log_points(rec, f"{base}/estimate", index, trace.estimate[k], light, None)
        rec.send_columns(
            f"{base}/covariance",
            indexes=[index],
            columns=rr.Ellipsoids3D.columns(
                centers=trace.estimate[k, :, :3] * LU_KM,
                half_sizes=half_sizes[k],
                quaternions=quats[k],
                colors=_rows(light, trace.times.size),
            ),
        )
        _log_scalars(rec, f"metrics/pos_sigma_km/{j}", index, pos_sigma_km[k])
        _log_scalars(rec, f"metrics/info_trace/{j}", index, trace.info_trace[k])
    _log_marks(rec, trace)
    _log_looks(rec, trace, index)
    windows = _time_index(trace.window_times, trace.t0)
    _log_scalars(rec, "planner/gap", windows, trace.window_gap)
    _log_scalars(rec, "planner/wall_time_s", windows, trace.window_wall_s)
    rec.send_columns("planner/status", indexes=[windows], columns=rr.TextLog.columns(text=list(trace.window_status)))
    if trace.refusal is not None:
        _log_refusals(rec, trace, index)
    rec.flush()
    data = memory.drain_as_bytes()
    rec.disconnect()
    return data
