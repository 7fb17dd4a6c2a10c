"""The paper's open-loop comparison (table "Comparison of the tasking algorithm performance").

One planning window from the catalog scenario at ``t0``: every observer and target is integrated
once (targets with STMs) on the decision grid, the coefficients c_projected (projected to
t_f = t_L) and c_measurement are built, and each policy plans on them. Per policy the four metrics
of the paper are computed from the projected information matrices of the chosen looks
(nondimensional units, prior information zero):

    I_j = sum_{i,k} u_ijk I_ij(t_L, t_k')  (6, 6),
    sum_j tr(I_j),  min_j tr(I_j),  max_j sigma_max(I_j),  min_j sigma_max(I_j).

Policies: ``myopic`` (unrepaired, as in the paper: it may leave targets below ``n_min``),
``myopic-repaired`` (the myopic schedule repaired to ``n_min`` looks with the least loss of
projected trace), ``predictive-max`` and ``predictive-maxmin``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from policies.base import PlanningContext, Schedule, make_policy
from sim.config.schema import PaperTableParameters
from sim.kernels.information import WindowInformation, window_information
from sim.orbits.catalog import Catalog, load_catalog

POLICIES: tuple[str, ...] = ("myopic", "myopic-repaired", "predictive-max", "predictive-maxmin")
"""Rows of the table, in order."""

METRICS: tuple[str, ...] = ("sum_trace", "min_trace", "max_sigma_max", "min_sigma_max")
"""The paper's four metrics, in the paper's column order."""

PAPER_TABLE: dict[str, dict[str, float]] = {
    "myopic": {"sum_trace": 1.846e13, "min_trace": 4.867e9, "max_sigma_max": 7.955e12, "min_sigma_max": 1.035e8},
    "predictive-max": {"sum_trace": 2.807e13, "min_trace": 6.868e9, "max_sigma_max": 9.575e12, "min_sigma_max": 1.035e8},
    "predictive-maxmin": {"sum_trace": 3.885e12, "min_trace": 4.416e11, "max_sigma_max": 1.004e12, "min_sigma_max": 1.036e8},
}
"""The paper's printed table (its scenario parameters are not given)."""


@dataclass(frozen=True)
class PolicyOutcome:
    """One row of the table.

    Attributes:
        policy: row name (one of :data:`POLICIES`).
        schedule: the policy's :class:`~policies.base.Schedule`.
        trace: tr(I_j) per target ``(N,)``.  sigma_max: sigma_max(I_j) per target ``(N,)``.
        look_info: information of each chosen look, ``(M, L)``, NaN where idle (at the measurement
            time for myopic rows, projected to t_L otherwise; the allocation figure's colour).
        wall_time_s: wall time of the plan (repair included), s.
    """

    policy: str
    schedule: Schedule
    trace: np.ndarray
    sigma_max: np.ndarray
    look_info: np.ndarray
    wall_time_s: float

    def metrics(self) -> dict[str, float]:
        """The paper's four metrics."""
        return {
            "sum_trace": float(self.trace.sum()),
            "min_trace": float(self.trace.min()),
            "max_sigma_max": float(self.sigma_max.max()),
            "min_sigma_max": float(self.sigma_max.min()),
        }


@dataclass(frozen=True)
class PaperTableResult:
    """The comparison: parameters, the window's information, and one outcome per policy."""

    parameters: PaperTableParameters
    window: WindowInformation
    context: PlanningContext
    outcomes: tuple[PolicyOutcome, ...]

    def outcome(self, policy: str) -> PolicyOutcome:
        """The row of ``policy``."""
        for out in self.outcomes:
            if out.policy == policy:
                return out
        raise KeyError(f"no policy {policy!r}; rows: {[o.policy for o in self.outcomes]}")

    def to_json(self) -> dict[str, Any]:
        """``{"parameters": {...}, "policies": {name: {metrics, gap, status, looks_per_target, ...}}}``."""
        policies: dict[str, Any] = {}
        for out in self.outcomes:
            s = out.schedule
            policies[out.policy] = {
                **out.metrics(),
                "status": s.status,
                "objective": s.objective,
                "gap": s.gap if s.gap is None or np.isfinite(s.gap) else None,
                "backend": s.backend,
                "looks_per_target": [int(v) for v in s.looks()],
                "trace_per_target": [float(v) for v in out.trace],
                "sigma_max_per_target": [float(v) for v in out.sigma_max],
                "n_min_met": bool(s.looks().min() >= self.parameters.n_min),
                "wall_time_s": out.wall_time_s,
            }
        return {"parameters": self.parameters.to_json(), "policies": policies}


def target_matrices(allocation: np.ndarray, matrices: np.ndarray) -> np.ndarray:
    """I_j = sum_{i,k} u_ijk I_ij(t_L, t_k') ``(N, 6, 6)`` from ``allocation`` ``(M, N, L)`` and
    ``matrices`` ``(M, N, L, 6, 6)``."""
    return np.einsum("ijk,ijkab->jab", np.asarray(allocation, dtype=float), matrices)


def trace_and_sigma_max(info: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """tr and largest singular value (= largest eigenvalue, symmetric PSD) of ``info`` ``(N, 6, 6)``."""
    sym = 0.5 * (info + np.swapaxes(info, -1, -2))
    return np.trace(sym, axis1=-2, axis2=-1), np.linalg.eigvalsh(sym)[:, -1]


def build_window(params: PaperTableParameters, catalog: Catalog | None = None) -> WindowInformation:
    """Integrate the catalog scenario once on the decision grid; coefficients and matrices to t_L."""
    cat = load_catalog() if catalog is None else catalog
    obs0 = np.array([cat.get("observer", i).start_state(params.t0_tu) for i in params.observers])
    tgt0 = np.array([cat.get("target", j).start_state(params.t0_tu) for j in params.targets])
    return window_information(
        obs0, tgt0, params.t0_tu, params.steps, params.exposure_tu, params.buffer_tu, params.sigma_rad,
        return_matrices=True,
    )


def _policy(name: str, params: PaperTableParameters):
    if name == "myopic":
        return make_policy("myopic")
    if name == "myopic-repaired":
        return make_policy("myopic", repair=True)
    return make_policy(name, time_limit_s=params.time_limit_s, mip_rel_gap=params.mip_rel_gap, threads=params.threads,
                       **params.budget_options())


def run_paper_table(params: PaperTableParameters, catalog: Catalog | None = None) -> PaperTableResult:
    """Build the window, run every policy of :data:`POLICIES`, and compute the paper's metrics."""
    window = build_window(params, catalog)
    ctx = PlanningContext(window.grid.decision_times, window.c_projected, window.c_measurement, n_min=params.n_min)
    matrices = window.matrices
    if matrices is None:
        raise RuntimeError("window_information returned no matrices although return_matrices=True")
    outcomes = []
    for name in POLICIES:
        t0 = time.perf_counter()
        schedule = _policy(name, params).plan(ctx)
        wall = time.perf_counter() - t0
        trace, smax = trace_and_sigma_max(target_matrices(schedule.allocation, matrices))
        colour = window.c_measurement if name.startswith("myopic") else window.c_projected
        chosen = schedule.targets()
        m_idx, k_idx = np.indices(chosen.shape)
        look_info = np.where(chosen >= 0, colour[m_idx, np.maximum(chosen, 0), k_idx], np.nan)
        outcomes.append(PolicyOutcome(name, schedule, trace, smax, look_info, wall))
    return PaperTableResult(params, window, ctx, tuple(outcomes))


def markdown_table(result: PaperTableResult) -> str:
    """The comparison as Markdown: our rows, then the paper's rows for reference."""
    p = result.parameters
    head = (
        "| Algorithm | sum_j tr(I_j(t_f)) | min_j tr(I_j(t_f)) | max_j sigma_max(I_j(t_f)) | min_j sigma_max(I_j(t_f)) "
        "| status | gap | looks per target | n_min met | wall time [s] |"
    )
    lines = [
        f"Open-loop comparison, catalog observers {list(p.observers)} x targets {list(p.targets)}, "
        f"sigma = {p.sigma_arcsec:g} arcsec, exposure = {p.exposure_s:g} s, buffer = {p.buffer_s:g} s, "
        f"L = {p.steps} steps, t0 = {p.t0_tu:g} TU, t_f = t_L = {p.t_l_tu:.4f} TU, n_min = {p.n_min}; "
        "Fisher information projected to t_L, nondimensional.",
        "",
        head,
        "|" + "---|" * 10,
    ]
    for out in result.outcomes:
        s, m = out.schedule, out.metrics()
        gap = "-" if s.gap is None else f"{s.gap:.1e}"
        looks = " ".join(str(int(v)) for v in s.looks())
        met = "yes" if s.looks().min() >= p.n_min else "no"
        vals = " | ".join(f"{m[k]:.3e}" for k in METRICS)
        lines.append(f"| {out.policy} | {vals} | {s.status} | {gap} | {looks} | {met} | {out.wall_time_s:.2f} |")
    lines += ["", "Paper (its parameters are not given):", "", "| Algorithm | " + " | ".join(METRICS) + " |", "|---|---|---|---|---|"]
    for name, row in PAPER_TABLE.items():
        lines.append(f"| {name} | " + " | ".join(f"{row[k]:.3e}" for k in METRICS) + " |")
    return "\n".join(lines) + "\n"


def csv_text(result: PaperTableResult) -> str:
    """One CSV row per policy: metrics, status, gap, objective, looks per target, wall time."""
    targets = result.parameters.targets
    cols = ["policy", *METRICS, "status", "gap", "objective", *[f"looks_target_{j}" for j in targets], "wall_time_s"]
    rows = [",".join(cols)]
    for out in result.outcomes:
        s, m = out.schedule, out.metrics()
        gap = "" if s.gap is None else repr(float(s.gap))
        vals = [out.policy, *[repr(m[k]) for k in METRICS], s.status, gap, repr(float(s.objective)),
                *[str(int(v)) for v in s.looks()], f"{out.wall_time_s:.6f}"]
        rows.append(",".join(vals))
    return "\n".join(rows) + "\n"
