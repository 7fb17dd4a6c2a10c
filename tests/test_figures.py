"""Static figures: to scale (equal axes), one colour per target everywhere, reference lines, files written."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from matplotlib.colors import to_hex
from trace_fakes import synthetic_trace

from sim.kernels.constants import LU_KM, MU, TU_S
from sim.records.figures import (
    ORBIT_PANELS,
    PROJECTIONS,
    STEP_CHART_MAX_STEPS,
    allocation_counts,
    heatmap_bin_hours,
    orbit_panel,
    plot_allocation,
    plot_orbits,
    plot_uncertainty,
    plot_visibility,
    write_figures,
)
from sim.records.palette import TARGET_COLOURS, target_colour

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _marked(trace):
    return replace(trace, custody_threshold_km=100.0, initial_pos_sigma_km=17.32)


def test_orbit_panels_follow_the_paper_with_equal_axes_in_km() -> None:
    trace = synthetic_trace(steps=4, execute=4, orbit_samples=30)
    panels = {(p.role, p.id): orbit_panel(p) for p in trace.orbits}
    assert {k for k, v in panels.items() if v == 0} == {("observer", 1), ("observer", 2), ("observer", 3)}
    assert {k[1] for k, v in panels.items() if v == 1} == {1, 2, 3}  # L2 halos
    assert {k[1] for k, v in panels.items() if v == 2} == {4, 5}  # L1 halos
    assert {k[1] for k, v in panels.items() if v == 3} == {6, 7}  # DRO and Dragonfly
    fig = plot_orbits(trace.orbits)
    axes = np.array(fig.axes).reshape(len(PROJECTIONS), len(ORBIT_PANELS))
    assert [ax.get_title() for ax in axes[0]] == list(ORBIT_PANELS)
    for ax in axes.ravel():
        # to scale: one km is as long across as up, and the limits span the same length
        assert ax.get_aspect() == 1.0
        (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
        assert np.isclose(x1 - x0, y1 - y0, rtol=1e-9)
        assert ax.get_xlabel() == "x, 10³ km" and ax.get_ylabel() in ("y, 10³ km", "z, 10³ km")
    # the L1 column holds exactly the two L1 halos, in km, between Earth and Moon
    l1 = axes[0, 2]
    assert len(l1.get_lines()) == 2
    x = np.concatenate([line.get_xdata() for line in l1.get_lines()])
    assert 0.7 * LU_KM < x.min() < x.max() < (1.0 - MU) * LU_KM
    # the Moon is a disc of its real radius in the L1 x-y panel; Earth, off the panel, is named
    (moon,) = [p for p in l1.patches if np.isclose(p.center[0], (1.0 - MU) * LU_KM)]
    assert np.isclose(moon.radius, 1737.4)
    assert any(t.get_text().startswith("← Earth off panel") for t in l1.texts)


def _line_colours(ax, prefix: str = "T") -> dict[int, str]:
    return {int(line.get_label().split()[0][1:]): to_hex(line.get_color())
            for line in ax.get_lines() if line.get_label().startswith(prefix)}


def test_one_colour_per_target_across_figures() -> None:
    trace = _marked(synthetic_trace(steps=20, execute=5, observer_ids=(1, 3), target_ids=(2, 5, 6), orbit_samples=30))
    want = {j: target_colour(j) for j in trace.target_ids}
    assert len(set(want.values())) == 3
    orbits = plot_orbits(trace.orbits)
    seen: dict[int, str] = {}
    for ax in orbits.axes:
        seen.update(_line_colours(ax))
    assert seen == want
    assert _line_colours(plot_uncertainty(trace).axes[0]) == want
    allocation = plot_allocation(trace)
    for ax in allocation.axes[:2]:
        ticks = {int(t.get_text()[1:]): to_hex(t.get_color()) for t in ax.get_yticklabels()}
        assert ticks == want
    # ten targets get ten distinct colours; the eleventh repeats the first (labels tell them apart)
    assert len({target_colour(j) for j in range(1, 11)}) == len(TARGET_COLOURS) == 10
    assert target_colour(11) == target_colour(1)


def test_uncertainty_has_the_custody_threshold_and_initial_sigma() -> None:
    trace = _marked(synthetic_trace(steps=20, execute=5, observer_ids=(1, 3), target_ids=(2, 5, 6), orbit_samples=30))
    (ax,) = plot_uncertainty(trace).axes
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "position 1-sigma, km"
    lines = {line.get_label(): line for line in ax.get_lines()}
    threshold = lines["custody threshold 100 km"]
    initial = [line for label, line in lines.items() if label.startswith("initial 1-sigma 17.3 km")]
    assert np.all(np.asarray(threshold.get_ydata()) == 100.0) and threshold.get_linestyle() == "--"
    assert len(initial) == 1 and np.all(np.asarray(initial[0].get_ydata()) == 17.32)
    np.testing.assert_allclose(lines["T2 L2 Halo Southern"].get_ydata(), trace.pos_sigma[0] * LU_KM)
    bare = plot_uncertainty(replace(trace, custody_threshold_km=None, initial_pos_sigma_km=None)).axes[0]
    assert len(bare.get_lines()) == 3


def test_short_runs_get_the_look_chart_long_runs_the_heatmap() -> None:
    short = synthetic_trace(steps=20, execute=5, observer_ids=(1, 3), target_ids=(2, 5, 6), orbit_samples=30)
    fig = plot_allocation(short)
    assert len(fig.axes) == 2 + 1  # one per observer, plus the colour bar
    assert fig.axes[-1].get_ylabel().startswith("information") and fig.axes[-1].get_yscale() == "log"
    assert fig.axes[1].get_xlabel() == "mission time, days"
    assert sum(len(ax.collections[0].get_offsets()) for ax in fig.axes[:2]) == short.look_step.size
    long = synthetic_trace(steps=STEP_CHART_MAX_STEPS + 60, execute=20, observer_ids=(1, 3), target_ids=(2, 5, 6),
                           orbit_samples=30)
    fig = plot_allocation(long)
    assert "looks per" in fig.axes[0].get_title() and fig.axes[-1].get_ylabel().startswith("looks per")
    span_s = float((long.times[-1] - long.t0) * TU_S)
    hours = heatmap_bin_hours(span_s)
    counts, edges = allocation_counts(long, hours * 3600.0)
    assert counts.sum() == long.look_step.size and counts.shape[:2] == (2, 3)
    # one look per observer per step: no bin holds more looks than it has steps
    assert counts.sum(axis=1).max() <= round(hours * 3600.0 / 360.0)
    assert edges[-1] * 86400.0 >= span_s
    assert heatmap_bin_hours(28 * 86400.0) == 6.0 and heatmap_bin_hours(86400.0) == 1.0


def test_figures_are_written(tmp_path: Path) -> None:
    trace = _marked(synthetic_trace(steps=12, execute=4, orbit_samples=40, policy="myopic"))
    written = write_figures(tmp_path, trace)
    assert set(written) == {"orbits", "allocation", "uncertainty"}
    assert written["allocation"].name == "allocation-myopic.png"
    for path in written.values():
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 20_000


def test_visibility_rows_carry_the_target_colours() -> None:
    trace = synthetic_trace(steps=12, execute=4, observer_ids=(1,), target_ids=(3, 4), orbit_samples=20)
    refusal = np.zeros((1, 2, 12), dtype=np.int8)
    refusal[0, 1, :5] = 1
    trace = replace(trace, refusal=refusal, refusal_counts=np.zeros((1, 12), dtype=int), refusal_names=("sun",))
    (ax,) = plot_visibility(trace).axes
    assert {t.get_text(): to_hex(t.get_color()) for t in ax.get_yticklabels()} == {
        "T3": target_colour(3), "T4": target_colour(4)}
