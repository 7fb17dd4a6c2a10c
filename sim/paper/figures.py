"""Matplotlib figures of the deformation analysis (object API, Agg canvas; no pyplot global state)."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse

from sim.paper.deformation import DeformationSeries, InformationSeries, SampleCloud


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_deformation(series: DeformationSeries, title: str) -> Figure:
    """(a) sigma_max(Phi(t, t_L) Phi^T) against t - t_L: one axes."""
    fig = _figure(6.0, 4.0)
    ax = fig.add_subplot()
    ax.semilogy(series.times - series.t_ref, series.cgt_max, color="tab:red")
    peak = int(np.argmax(series.cgt_max))
    ax.axvline(series.times[peak] - series.t_ref, color="0.5", ls="--", lw=0.8)
    ax.set_xlabel(r"$t - t_L$, TU")
    ax.set_ylabel(r"$\sigma_{max}(\Phi\Phi^T)$, $\Phi = \Phi(t, t_L)$")
    ax.set_title(title)
    ax.grid(True, which="both", alpha=0.3)
    return fig


def plot_sample_cloud(cloud: SampleCloud, t_ref: float, title: str) -> Figure:
    """(b) one axes per snapshot: samples on (e1, e2) of the left CGT with the linear 3-sigma ellipse.

    The two axes are scaled independently (the spread along e1 exceeds that along e2 by orders)."""
    count = cloud.times.size
    fig = _figure(3.2 * count, 3.4)
    axes = fig.subplots(1, count, squeeze=False)[0]
    for idx, ax in enumerate(axes):
        pts = cloud.projections[idx]
        ax.scatter(pts[:, 0], pts[:, 1], s=2, alpha=0.5, color="tab:blue")
        sx, sy = cloud.linear_std[idx]
        ax.add_patch(Ellipse((0.0, 0.0), 6 * sx, 6 * sy, fill=False, color="tab:red", lw=1.0))
        ax.set_title(f"t - t_L = {cloud.times[idx] - t_ref:.2f} TU", fontsize=9)
        ax.set_xlabel("along $e_1$")
        ax.set_ylabel("along $e_2$")
        xlim = 1.2 * max(np.abs(pts[:, 0]).max(), 3 * sx)
        ylim = 1.2 * max(np.abs(pts[:, 1]).max(), 3 * sy)
        ax.set_xlim(-xlim, xlim)
        ax.set_ylim(-ylim, ylim)
        ax.ticklabel_format(style="sci", scilimits=(0, 0))
    fig.suptitle(title)
    return fig


EIGEN_STYLES: tuple[dict[str, object], ...] = (
    {"color": "tab:blue", "ls": "-", "lw": 3.0, "alpha": 0.55},
    {"color": "navy", "ls": "--", "lw": 1.2},
    {"color": "tab:orange", "ls": "-", "lw": 3.0, "alpha": 0.55},
    {"color": "darkred", "ls": "--", "lw": 1.2},
)
"""Line styles of lambda_1..4 and alpha_1..4: wide pale under narrow dashed, so equal pairs stay visible."""
BOUNDS_ROW_LABELS: tuple[str, ...] = (
    "projected information\n" r"$\sigma_{max}(\mathcal{I}(t_L, t_k'))$, ND",
    "measurement information\n" r"eigenvalues of $H^TR^{-1}H$, ND",
    "alignment with the CGT's\n" r"top direction $\alpha_i^2$",
    "deformation\n" r"$\sigma_{max}(\Phi\Phi^T)$, $\Phi = \Phi(t_k', t_L)$",
)


def _pair_note(values: np.ndarray) -> str:
    """`` (= lambda_2)``-style notes where consecutive columns of ``(L, 4)`` values coincide."""
    equal = [np.allclose(values[:, i], values[:, i + 1], rtol=1e-9) for i in (0, 2)]
    return ", ".join(f"{a} = {b}" for ok, (a, b) in zip(equal, ((1, 2), (3, 4))) if ok)


def plot_information_bounds(info: InformationSeries, observer_labels: list[str], title: str) -> Figure:
    """(c) rows: projected information with bounds, measurement information, alignments, deformation;
    one column per observer (4 x M axes), each row labelled with its quantity and units (ND: nondimensional)."""
    count = info.sigma_max.shape[0]
    fig = _figure(4.0 * count + 1.0, 10.5)
    axes = fig.subplots(4, count, squeeze=False, sharex=True)
    t = info.times
    for col in range(count):
        ax = axes[0, col]
        ax.semilogy(t, info.sigma_max[col], color="k", label=r"$\sigma_{max}(\mathcal{I}(t_L, t_k'))$")
        ax.semilogy(t, info.upper[col], color="tab:red", ls="--", label="Theorem 1 upper bound")
        ax.semilogy(t, np.maximum(info.lower[col], np.finfo(float).tiny), color="tab:blue", ls="--",
                    label="Theorem 1 lower bound")
        ax.set_title(observer_labels[col])
        ax = axes[1, col]
        for i in range(4):
            ax.semilogy(t, info.gain_eigenvalues[col, :, i], label=rf"$\lambda_{i + 1}$", **EIGEN_STYLES[i])
        note = _pair_note(info.gain_eigenvalues[col])
        if note:
            ax.text(0.99, 0.03, f"equal pairs: lambda {note}", transform=ax.transAxes, ha="right", va="bottom",
                    fontsize=7, color="0.3")
        ax = axes[2, col]
        for i in range(4):
            ax.plot(t, info.alignments[col, :, i] ** 2, label=rf"$\alpha_{i + 1}^2$", **EIGEN_STYLES[i])
        ax.set_ylim(-0.05, 1.05)
        axes[3, col].semilogy(t, info.cgt_max, color="tab:red", label=r"$\sigma_{max}(\Phi\Phi^T)$")
        axes[3, col].set_xlabel(r"$t_k'$, TU")
        for row in range(4):
            axes[row, col].grid(True, which="both", alpha=0.3)
            if col == 0:
                axes[row, col].set_ylabel(BOUNDS_ROW_LABELS[row], fontsize=8)
            if col == count - 1:
                axes[row, col].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), frameon=False)
    fig.suptitle(title)
    return fig
