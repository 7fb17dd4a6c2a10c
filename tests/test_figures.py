"""Static figures: panels, axis units, files written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from trace_fakes import synthetic_trace

from sim.kernels.constants import LU_KM, MU
from sim.records.figures import ORBIT_PANELS, orbit_panel, plot_allocation, plot_orbits, plot_uncertainty, write_figures

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def test_orbit_panels_follow_the_paper() -> None:
    trace = synthetic_trace(steps=4, execute=4, orbit_samples=30)
    panels = {(p.role, p.id): orbit_panel(p) for p in trace.orbits}
    assert {k for k, v in panels.items() if v == 0} == {("observer", 1), ("observer", 2), ("observer", 3)}
    assert {k[1] for k, v in panels.items() if v == 1} == {1, 2, 3}  # L2 halos
    assert {k[1] for k, v in panels.items() if v == 2} == {4, 5}  # L1 halos
    assert {k[1] for k, v in panels.items() if v == 3} == {6, 7}  # DRO and Dragonfly
    fig = plot_orbits(trace.orbits)
    assert len(fig.axes) == len(ORBIT_PANELS) == 4
    for ax, title in zip(fig.axes, ORBIT_PANELS):
        assert ax.get_title() == title
        assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x, km", "y, km", "z, km")
    # the L1 panel holds exactly the two L1 halos plus Earth and Moon markers, in km
    l1 = fig.axes[2]
    assert len(l1.get_lines()) == 2
    x = np.concatenate([line.get_data_3d()[0] for line in l1.get_lines()])
    assert 0.7 * LU_KM < x.min() < x.max() < (1.0 - MU) * LU_KM  # between Earth and Moon


def test_allocation_and_uncertainty_panels() -> None:
    trace = synthetic_trace(steps=20, execute=5, observer_ids=(1, 3), target_ids=(2, 5, 6), orbit_samples=30)
    fig = plot_allocation(trace)
    assert len(fig.axes) == 2 + 1  # one per observer, plus the colour bar
    assert fig.axes[-1].get_ylabel().startswith("information")
    assert fig.axes[1].get_xlabel() == "mission time, days"
    points = sum(len(ax.collections[0].get_offsets()) for ax in fig.axes[:2])
    assert points == trace.look_step.size
    assert fig.axes[-1].get_yscale() == "log"
    fig = plot_uncertainty(trace)
    (ax,) = fig.axes
    assert ax.get_yscale() == "log" and ax.get_ylabel() == "position 1-sigma, km"
    assert len(ax.get_lines()) == 3
    np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), trace.pos_sigma[0] * LU_KM)


def test_figures_are_written(tmp_path: Path) -> None:
    trace = synthetic_trace(steps=12, execute=4, orbit_samples=40, policy="myopic")
    written = write_figures(tmp_path, trace)
    assert set(written) == {"orbits", "allocation", "uncertainty"}
    assert written["allocation"].name == "allocation-myopic.png"
    for path in written.values():
        data = path.read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 20_000
