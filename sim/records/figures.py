"""Static figures of a run (matplotlib object API on the Agg canvas, PNG).

- :func:`plot_orbits`: the paper's four panels (observers; L2 targets; L1 targets; DRO and
  Dragonfly), 3-D, km, barycentric rotating frame, Earth and Moon marked.
- :func:`plot_allocation`: one panel per observer, executed looks as target id against time,
  coloured by the look's information on a log scale (the paper's allocation figure), plus a colour bar.
- :func:`plot_uncertainty`: each target's position 1-sigma against time, km, log scale.
- :func:`plot_visibility` (runs with a feasibility model): one panel per observer, target against
  time, coloured by the first reason the look was impossible on the truth (white: allowed), with
  the executed looks as black ticks.

:func:`write_figures` saves them into a run folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap, LogNorm
from matplotlib.patches import Patch
from matplotlib.figure import Figure

from sim.kernels.constants import LU_KM, MU, tu_to_days
from sim.records.runfolder import save_figure_atomic
from sim.records.runtrace import OrbitPath, RunTrace

ORBIT_PANELS: tuple[str, ...] = ("Observers", "L2 targets", "L1 targets", "DRO and Dragonfly targets")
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
DPI: int = 120


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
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


def plot_orbits(paths: tuple[OrbitPath, ...]) -> Figure:
    """Four 3-D panels of the orbits, km; observers blue, targets red (as in the paper)."""
    fig = _figure(11.0, 9.5)
    axes = [fig.add_subplot(2, 2, k + 1, projection="3d") for k in range(len(ORBIT_PANELS))]
    shades = {"observer": ("tab:blue", "navy", "deepskyblue"), "target": ("tab:red", "darkred", "salmon", "orange")}
    counts = [0] * len(ORBIT_PANELS)
    for path in paths:
        panel = orbit_panel(path)
        palette = shades["observer" if path.role == "observer" else "target"]
        colour = palette[counts[panel] % len(palette)]
        counts[panel] += 1
        xyz = path.positions * LU_KM
        axes[panel].plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=colour, lw=1.2, label=f"{path.id}: {path.label}")
    for ax, title, count in zip(axes, ORBIT_PANELS, counts):
        ax.scatter([-MU * LU_KM], [0.0], [0.0], color="tab:blue", s=30, marker="o", label="Earth")
        ax.scatter([(1.0 - MU) * LU_KM], [0.0], [0.0], color="0.4", s=12, marker="o", label="Moon")
        ax.set_xlabel("x, km")
        ax.set_ylabel("y, km")
        ax.set_zlabel("z, km")
        ax.set_title(title if count else f"{title} (none)")
        ax.legend(fontsize=7, loc="upper left")
        ax.ticklabel_format(style="sci", scilimits=(0, 0))
    return fig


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
    """The paper's allocation chart: one panel per observer, each look a square at (time, target id),
    coloured by its information on a log scale. Looks are ``(K,)`` arrays; ids as in the catalog."""
    m = len(observer_ids)
    fig = _figure(10.0, 1.2 + 1.6 * m)
    axes = fig.subplots(m, 1, sharex=True, squeeze=False)[:, 0]
    info = np.asarray(look_info, dtype=float)
    positive = info[np.isfinite(info) & (info > 0)]
    lo, hi = (positive.min(), positive.max()) if positive.size else (1.0, 10.0)
    norm = LogNorm(vmin=lo, vmax=max(hi, lo * 10.0))
    scatter = None
    for ax, obs in zip(axes, observer_ids):
        mine = (np.asarray(look_observer) == obs) & (info > 0)
        scatter = ax.scatter(
            np.asarray(look_time)[mine], np.asarray(look_target)[mine], c=info[mine], norm=norm,
            cmap="viridis", s=10, marker="s",
        )
        ax.set_yticks(list(target_ids))
        ax.set_ylim(min(target_ids) - 0.5, max(target_ids) + 0.5)
        ax.set_ylabel(f"observer {obs}\ntarget id")
        ax.grid(True, axis="y", alpha=0.3)
    axes[-1].set_xlabel(time_label)
    axes[0].set_title(title)
    if scatter is not None:
        fig.colorbar(scatter, ax=list(axes), label=info_label)
    return fig


def plot_allocation(trace: RunTrace) -> Figure:
    """One panel per observer: executed looks (target id vs time, days), colour = information (log)."""
    return allocation_panels(
        tu_to_days(trace.times[trace.look_step] - trace.t0), trace.look_observer, trace.look_target,
        trace.look_info, trace.observer_ids, trace.target_ids,
        title=f"Allocation, policy {trace.policy}", time_label="mission time, days",
    )


def plot_uncertainty(trace: RunTrace) -> Figure:
    """Position 1-sigma sqrt(trace P_rr) of each target against time: one panel, km, log y."""
    fig = _figure(8.0, 4.5)
    ax = fig.add_subplot()
    days = tu_to_days(trace.times - trace.t0)
    for j, sigma in zip(trace.target_ids, trace.pos_sigma * LU_KM):
        ax.semilogy(days, sigma, lw=1.2, label=f"target {j}")
    ax.set_xlabel("mission time, days")
    ax.set_ylabel("position 1-sigma, km")
    ax.set_title(f"Position uncertainty, policy {trace.policy}")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, ncol=2)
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
    fig = _figure(10.0, 1.4 + (0.9 + 0.25 * n) * m)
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
        ax.set_yticks(range(n), [str(j) for j in trace.target_ids])
        ax.set_ylabel(f"observer {obs}\ntarget id")
        refused = float(np.mean(trace.refusal[i] > 0))
        ax.set_title(f"observer {obs}: {refused:.0%} of looks impossible", fontsize=9, loc="left")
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
