"""Static figures of a run (matplotlib object API on the Agg canvas, PNG), to scale and in one palette.

Every target has one colour in every figure (:mod:`sim.records.palette`, shared with the recording) and
a short label ``T<j>``; observers are black, told apart by line style and ``O<i>``.

- :func:`plot_orbits`: the paper's four groups (observers; L2 targets; L1 targets; DRO and Dragonfly),
  each as two projections of the barycentric rotating frame (x-y above, x-z below) in 10^3 km with
  equal axes, so shapes and tilts are true; Earth and Moon are discs of their real radii, marked by
  name (a body outside a panel is named at the panel's edge with its distance).
- :func:`plot_allocation`: runs of up to :data:`STEP_CHART_MAX_STEPS` steps: the paper's chart, one
  panel per observer, each executed look a square at (time, target) coloured by its information (log);
  longer runs: :func:`allocation_heatmap`, looks per target per observer per time bin.
- :func:`plot_uncertainty`: each target's position 1-sigma against time, km, log scale, with the
  custody threshold and the initial 1-sigma as reference lines when the trace carries them.
- :func:`plot_visibility` (runs with a feasibility model): one panel per observer, target against
  time, coloured by the first reason the look was impossible on the truth (white: allowed), with
  the executed looks as black ticks.

:func:`write_figures` saves them into a run folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import rc_context
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import FuncFormatter, MaxNLocator

from sim.kernels.constants import EARTH_RADIUS_KM, LU_KM, MOON_RADIUS_KM, MU, TU_S, tu_to_days
from sim.records.palette import OBSERVER_COLOUR, observer_linestyle, short_label, target_colour
from sim.records.runfolder import save_figure_atomic
from sim.records.runtrace import OrbitPath, RunTrace

ORBIT_PANELS: tuple[str, ...] = ("Observers", "L2 targets", "L1 targets", "DRO and Dragonfly targets")
PROJECTIONS: tuple[tuple[int, int], ...] = ((0, 1), (0, 2))
"""The (horizontal, vertical) axes of the orbit projections: x-y (top row), x-z (bottom row)."""
FIGURE_FILES: dict[str, str] = {
    "orbits": "orbits.png",
    "allocation": "allocation-{policy}.png",
    "uncertainty": "uncertainty.png",
    "visibility": "visibility.png",
}
REASON_COLOURS: dict[str, str] = {
    "sun": "gold",
    "earth_occluded": "navy",
    "moon_occluded": "dimgray",
    "earth_limb": "cornflowerblue",
    "moon_limb": "silver",
    "range": "purple",
    "eclipsed": "darkgreen",
    "faint": "lightcoral",
}
"""Colour of each refusal reason in :func:`plot_visibility` (a reason not listed is drawn tan)."""
STEP_CHART_MAX_STEPS: int = 300
"""Longest run (samples) drawn look by look; longer runs get the per-bin heatmap."""
HEATMAP_BINS_H: tuple[float, ...] = (1.0, 2.0, 3.0, 6.0, 12.0, 24.0, 48.0)
"""Candidate heatmap bin widths, hours: the smallest giving at most :data:`HEATMAP_MAX_BINS` bins."""
HEATMAP_MAX_BINS: int = 160
DPI: int = 100
BODIES: tuple[tuple[str, float, float, str], ...] = (
    ("Earth", -MU * LU_KM, EARTH_RADIUS_KM, "tab:blue"),
    ("Moon", (1.0 - MU) * LU_KM, MOON_RADIUS_KM, "0.45"),
)
"""Name, x (km, barycentric rotating frame), radius (km) and colour of the primaries."""
_THOUSANDS = FuncFormatter(lambda value, _: f"{value / 1e3:g}")


def _figure(width: float, height: float, layout: str | None = None) -> Figure:
    """A figure on the Agg canvas. Fixed margins by default: the constrained layout engine measures every
    tick label before drawing and took about half of a figure's time."""
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def orbit_panel(path: OrbitPath) -> int:
    """Index into :data:`ORBIT_PANELS` of an orbit: observers; L2 targets; L1 targets; the rest."""
    if path.role == "observer":
        return 0
    if path.libration_point == "L2":
        return 1
    if path.libration_point == "L1":
        return 2
    return 3


def orbit_style(path: OrbitPath, observer_index: int = 0) -> dict[str, object]:
    """Matplotlib line style of an orbit: the target's colour, or black with the observer's line style."""
    if path.role == "observer":
        return {"color": OBSERVER_COLOUR, "linestyle": observer_linestyle(observer_index)}
    return {"color": target_colour(path.id), "linestyle": "-"}


def _square_limits(ax: Axes, points: np.ndarray, pad: float = 0.08) -> None:
    """Limits holding ``points`` ``(P, 2)`` with equal spans on both axes (so an equal aspect fills the box)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * float(np.max(hi - lo)) * (1.0 + pad) + MOON_RADIUS_KM
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)


def _draw_bodies(ax: Axes) -> None:
    """Earth and Moon as discs of their real radii where they fall inside the panel, else named at its edge."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    for name, x, radius, colour in BODIES:
        if x0 <= x <= x1 and y0 <= 0.0 <= y1:
            ax.add_patch(Circle((x, 0.0), radius, color=colour, zorder=3))
            ax.annotate(name, (x, 0.0), xytext=(4, 4), textcoords="offset points", fontsize=7, color=colour)
        else:
            left = x < x0
            ax.annotate(
                f"{'← ' if left else ''}{name} off panel (x = {x:,.0f} km){'' if left else ' →'}",
                (0.01 if left else 0.99, 0.02), xycoords="axes fraction", ha="left" if left else "right",
                va="bottom", fontsize=7, color=colour,
            )


def plot_orbits(paths: tuple[OrbitPath, ...]) -> Figure:
    """Four groups of orbits, two projections each (x-y, x-z), 10^3 km, equal axes; Earth and Moon to scale."""
    fig = _figure(15.0, 8.2)
    fig.subplots_adjust(left=0.045, right=0.99, bottom=0.07, top=0.91, wspace=0.28, hspace=0.22)
    with rc_context({"xtick.labelsize": 7, "ytick.labelsize": 7}):  # set before the ticks exist, not after
        axes = fig.subplots(len(PROJECTIONS), len(ORBIT_PANELS), squeeze=False)
    groups: list[list[OrbitPath]] = [[] for _ in ORBIT_PANELS]
    for path in paths:
        groups[orbit_panel(path)].append(path)
    observer_index = {p.id: k for k, p in enumerate(p for p in paths if p.role == "observer")}
    names = ("x", "y", "z")
    moon = np.array([[(1.0 - MU) * LU_KM, 0.0, 0.0]])
    for col, (title, members) in enumerate(zip(ORBIT_PANELS, groups)):
        for row, (h, v) in enumerate(PROJECTIONS):
            ax = axes[row, col]
            for path in members:
                xyz = path.positions * LU_KM
                ax.plot(xyz[:, h], xyz[:, v], lw=1.1, **orbit_style(path, observer_index.get(path.id, 0)),
                        label=f"{short_label(path.role, path.id)} {path.label}")
            points = np.concatenate([p.positions * LU_KM for p in members] + [moon])
            _square_limits(ax, points[:, [h, v]])
            ax.set_aspect("equal", adjustable="box")
            _draw_bodies(ax)
            for axis in (ax.xaxis, ax.yaxis):
                # few ticks: each one is a text object, and ticks were most of this figure's drawing time
                axis.set_major_locator(MaxNLocator(4))
                axis.set_major_formatter(_THOUSANDS)
            ax.set_xlabel(f"{names[h]}, 10³ km")
            ax.set_ylabel(f"{names[v]}, 10³ km")
            ax.grid(True, alpha=0.25)
            if row == 0:
                ax.set_title(title if members else f"{title} (none)")
                if members:
                    ax.legend(fontsize=7, loc="upper left", framealpha=0.85)
    fig.suptitle("Orbits, one period, barycentric Earth-Moon rotating frame (equal axes; Earth and Moon to scale)",
                 fontsize=10)
    return fig


def _target_ticks(ax: Axes, target_ids: Sequence[int], positions: Sequence[float] | None = None) -> None:
    """Target rows labelled ``T<j>`` in the target's colour."""
    ax.set_yticks(list(target_ids) if positions is None else list(positions),
                  [short_label("target", j) for j in target_ids])
    for label, j in zip(ax.get_yticklabels(), target_ids):
        label.set_color(target_colour(j))


def allocation_panels(
    look_time: np.ndarray,
    look_observer: np.ndarray,
    look_target: np.ndarray,
    look_info: np.ndarray,
    observer_ids: Sequence[int],
    target_ids: Sequence[int],
    *,
    title: str,
    time_label: str,
    info_label: str = "information of the look (nondimensional)",
) -> Figure:
    """The paper's allocation chart: one panel per observer, each look a square at (time, target row
    ``T<j>``), coloured by its information on a log scale. Looks are ``(K,)`` arrays; ids as in the catalog.

    Meant for short spans (one look per observer per step stays legible); see :func:`allocation_heatmap`."""
    m = len(observer_ids)
    height = 1.3 + (0.5 + 0.22 * len(target_ids)) * m
    fig = _figure(10.0, height)
    fig.subplots_adjust(left=0.09, right=0.86, bottom=0.55 / height, top=1.0 - 0.45 / height, hspace=0.12)
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    info = np.asarray(look_info, dtype=float)
    positive = info[np.isfinite(info) & (info > 0)]
    lo, hi = (positive.min(), positive.max()) if positive.size else (1.0, 10.0)
    norm = LogNorm(vmin=lo, vmax=max(hi, lo * 10.0))
    row_of = {int(j): r for r, j in enumerate(target_ids)}
    rows = np.array([row_of[int(j)] for j in np.asarray(look_target)], dtype=int)
    scatter = None
    for ax, obs in zip(axes, observer_ids):
        mine = (np.asarray(look_observer) == obs) & (info > 0)
        scatter = ax.scatter(
            np.asarray(look_time)[mine], rows[mine], c=info[mine], norm=norm, cmap="viridis", s=10, marker="s",
        )
        _target_ticks(ax, target_ids, range(len(target_ids)))
        ax.set_ylim(-0.5, len(target_ids) - 0.5)
        ax.set_ylabel(f"{short_label('observer', obs)}: target")
        ax.grid(True, axis="y", alpha=0.3)
    axes[-1].set_xlabel(time_label)
    axes[0].set_title(title)
    if scatter is not None:
        fig.colorbar(scatter, ax=list(axes), label=info_label, fraction=0.04, pad=0.015)
    return fig


def heatmap_bin_hours(span_s: float) -> float:
    """The smallest of :data:`HEATMAP_BINS_H` that cuts ``span_s`` seconds into at most :data:`HEATMAP_MAX_BINS` bins."""
    for hours in HEATMAP_BINS_H:
        if span_s / (hours * 3600.0) <= HEATMAP_MAX_BINS:
            return hours
    return HEATMAP_BINS_H[-1]


def allocation_counts(trace: RunTrace, bin_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Looks per observer, target and time bin: ``(counts (M, N, B), bin edges (B + 1,) days)``."""
    seconds = (trace.times - trace.t0) * TU_S
    bins = max(int(np.ceil((seconds[-1] + 1e-9) / bin_s)), 1)
    edges_s = np.arange(bins + 1) * bin_s
    obs_row = {i: a for a, i in enumerate(trace.observer_ids)}
    tgt_row = {j: b for b, j in enumerate(trace.target_ids)}
    counts = np.zeros((len(trace.observer_ids), len(trace.target_ids), bins), dtype=int)
    a = np.array([obs_row[int(i)] for i in trace.look_observer], dtype=int)
    b = np.array([tgt_row[int(j)] for j in trace.look_target], dtype=int)
    t = np.minimum((seconds[trace.look_step] // bin_s).astype(int), bins - 1)
    np.add.at(counts, (a, b, t), 1)
    return counts, edges_s / 86400.0


def allocation_heatmap(trace: RunTrace) -> Figure:
    """Looks per target per observer per time bin: one panel per observer (rows ``T<j>``, columns bins)."""
    span_s = float((trace.times[-1] - trace.t0) * TU_S)
    hours = heatmap_bin_hours(span_s)
    counts, edges = allocation_counts(trace, hours * 3600.0)
    m, n = counts.shape[:2]
    height = 1.4 + (0.5 + 0.24 * n) * m
    fig = _figure(11.0, height)
    fig.subplots_adjust(left=0.08, right=0.88, bottom=0.55 / height, top=1.0 - 0.45 / height, hspace=0.12)
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    step_s = float(np.median(np.diff(trace.times)) * TU_S) if trace.times.size > 1 else hours * 3600.0
    per_bin = max(int(round(hours * 3600.0 / step_s)), 1)
    image = None
    for ax, obs, grid in zip(axes, trace.observer_ids, counts):
        image = ax.pcolormesh(edges, np.arange(n + 1) - 0.5, grid, cmap="magma_r", vmin=0, vmax=per_bin,
                              shading="flat")
        _target_ticks(ax, trace.target_ids, range(n))
        ax.set_ylim(-0.5, n - 0.5)
        ax.set_ylabel(f"{short_label('observer', obs)}: target")
    axes[-1].set_xlabel("mission time, days")
    axes[0].set_title(
        f"Allocation, policy {trace.policy}: looks per {hours:g}-h bin (one look per observer per step, "
        f"at most {per_bin} per bin)", fontsize=10,
    )
    if image is not None:
        fig.colorbar(image, ax=list(axes), label=f"looks per {hours:g} h", fraction=0.04, pad=0.015)
    return fig


def plot_allocation(trace: RunTrace) -> Figure:
    """The allocation: look by look for runs of up to :data:`STEP_CHART_MAX_STEPS` samples (colour =
    information, log), else the per-bin heatmap."""
    if trace.times.size > STEP_CHART_MAX_STEPS:
        return allocation_heatmap(trace)
    return allocation_panels(
        tu_to_days(trace.times[trace.look_step] - trace.t0), trace.look_observer, trace.look_target,
        trace.look_info, trace.observer_ids, trace.target_ids,
        title=f"Allocation, policy {trace.policy}", time_label="mission time, days",
    )


def _target_labels(trace: RunTrace) -> dict[int, str]:
    """``T<j> <orbit label>`` for each target (the orbit label from the trace's orbits, where present)."""
    names = {p.id: p.label for p in trace.orbits if p.role == "target"}
    return {j: f"{short_label('target', j)} {names.get(j, '')}".rstrip() for j in trace.target_ids}


def plot_uncertainty(trace: RunTrace) -> Figure:
    """Position 1-sigma sqrt(trace P_rr) of each target against time: one panel, km, log y, with the custody
    threshold (dashed) and the initial 1-sigma (dotted) when the trace carries them."""
    fig = _figure(10.5, 4.8)
    fig.subplots_adjust(left=0.07, right=0.70, bottom=0.11, top=0.92)
    ax = fig.add_subplot()
    days = tu_to_days(trace.times - trace.t0)
    labels = _target_labels(trace)
    for j, sigma in zip(trace.target_ids, trace.pos_sigma * LU_KM):
        ax.semilogy(days, sigma, lw=1.1, color=target_colour(j), label=labels[j])
    if trace.custody_threshold_km is not None:
        ax.axhline(trace.custody_threshold_km, color="crimson", ls="--", lw=1.2,
                   label=f"custody threshold {trace.custody_threshold_km:g} km")
    if trace.initial_pos_sigma_km is not None:
        ax.axhline(trace.initial_pos_sigma_km, color="0.35", ls=":", lw=1.2,
                   label=f"initial 1-sigma {trace.initial_pos_sigma_km:.3g} km = sqrt(tr P0_rr)")
    ax.set_xlabel("mission time, days")
    ax.set_ylabel("position 1-sigma, km")
    ax.set_title(f"Position uncertainty sqrt(tr P_rr), policy {trace.policy}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    return fig


def plot_visibility(trace: RunTrace) -> Figure:
    """One panel per observer: target vs time (days), colour = first refusal reason (white = allowed),
    black ticks = executed looks. Needs ``trace.refusal``."""
    if trace.refusal is None:
        raise ValueError("plot_visibility: the trace has no refusals (the run had no feasibility model)")
    names = trace.refusal_names
    colours = ["white"] + [REASON_COLOURS.get(name, "tan") for name in names]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(len(colours) + 1) - 0.5, len(colours))
    m, n = len(trace.observer_ids), len(trace.target_ids)
    fig = _figure(10.0, 1.4 + (0.9 + 0.25 * n) * m, layout="constrained")
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    days = tu_to_days(trace.times - trace.t0)
    half = 0.5 * (days[1] - days[0]) if days.size > 1 else 0.5
    extent = (days[0] - half, days[-1] + half, -0.5, n - 0.5)
    row = {j: r for r, j in enumerate(trace.target_ids)}
    look_days = days[trace.look_step]
    for i, (ax, obs) in enumerate(zip(axes, trace.observer_ids)):
        ax.imshow(trace.refusal[i], cmap=cmap, norm=norm, aspect="auto", origin="lower", extent=extent,
                  interpolation="nearest")
        mine = trace.look_observer == obs
        ax.scatter(look_days[mine], [row[int(j)] for j in trace.look_target[mine]], c="k", s=4, marker="|", lw=0.6)
        _target_ticks(ax, trace.target_ids, range(n))
        ax.set_ylabel(f"{short_label('observer', obs)}: target")
        refused = float(np.mean(trace.refusal[i] > 0))
        ax.set_title(f"{short_label('observer', obs)}: {refused:.0%} of looks impossible", fontsize=9, loc="left")
    axes[-1].set_xlabel("mission time, days")
    present = sorted({int(c) for c in np.unique(trace.refusal)} - {0})
    handles = [Patch(facecolor=colours[c], edgecolor="0.5", label=names[c - 1]) for c in present]
    handles.append(Patch(facecolor="white", edgecolor="0.5", label="allowed"))
    fig.legend(handles=handles, loc="outside upper center", ncol=min(len(handles), 5), fontsize=8,
               title=f"first reason a look was impossible (truth), policy {trace.policy}; ticks: executed looks")
    return fig


def write_figures(run_dir: str | Path, trace: RunTrace) -> dict[str, Path]:
    """Save the orbits, allocation and uncertainty PNGs (and the visibility chart when the trace has
    refusals) into ``run_dir``; returns name -> path."""
    folder = Path(run_dir)
    figures = {
        "orbits": plot_orbits(trace.orbits),
        "allocation": plot_allocation(trace),
        "uncertainty": plot_uncertainty(trace),
    }
    if trace.refusal is not None:
        figures["visibility"] = plot_visibility(trace)
    written = {}
    for name, fig in figures.items():
        path = folder / FIGURE_FILES[name].format(policy=trace.policy)
        save_figure_atomic(fig, path, dpi=DPI)
        written[name] = path
    return written
