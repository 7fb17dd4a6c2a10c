"""Compare the policies of a finished campaign: statistics, paired differences, figures.

For each metric of the runs' final ``summary.json`` (plus the planner wall time from
``timings.json``), per policy and grid point: n, mean, standard deviation and a 95% confidence
interval of the mean that respects the metric's domain (:mod:`sim.campaign.statistics`: bootstrap
for positive metrics, Wilson for fractions); and, against a baseline policy at the same grid point,
the paired difference over matching seed indices (same truth and noise draws) with its bootstrap
interval, and the geometric-mean ratio policy/baseline with the t interval of the mean log ratio
(when all values are positive). Tables go out as Markdown and CSV; figures as PNG (per metric, every run's value by policy:
a strip of points with the mean, plus a box once a group has :data:`BOX_MIN_N` runs; information
metrics on log axes; and the worst target's position 1-sigma over time with percentile bands across seeds).

Nothing is dropped silently: a run folder whose ``run.json`` or ``summary.json`` does not parse and
validate is listed as excluded with the reason, a run whose value of a metric is not a finite number
is named under that metric's table, and every n counts only the values in the statistics.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.campaign.statistics import Domain, Interval, mean_interval, paired_difference, paired_ratio
from sim.campaign.store import read_json, summary_problem
from sim.errors import UserError
from sim.records.metrics import STEP_COLUMNS

METRICS_FILE = "metrics.csv"
TIME_COLUMN, TARGET_COLUMN, SIGMA_COLUMN = (STEP_COLUMNS[STEP_COLUMNS.index(name)] for name in ("time_days", "target", "pos_sigma_km"))
"""The run folder's per-step columns the comparison reads (ValueError at import if the run folder drops one)."""


@dataclass(frozen=True)
class Metric:
    """A scalar per run: ``key`` (CSV and file name), a label with units, and its extractor."""

    key: str
    label: str
    higher_is_better: bool
    extract: Callable[[dict, dict], object]
    domain: Domain = Domain.POSITIVE
    log_scale: bool = False
    """Draw on a log axis (information metrics span orders of magnitude across policies)."""


def _overall(name: str) -> Callable[[dict, dict], object]:
    return lambda summary, timings: summary.get("overall", {}).get(name)


def _mean_target(name: str) -> Callable[[dict, dict], object]:
    def extract(summary: dict, timings: dict) -> object:
        raw = [t.get(name) if isinstance(t, dict) else None for t in summary.get("targets", {}).values()]
        bad = next((v for v in raw if _number(v) is None), None) if raw else None
        if not raw or bad is not None or None in raw:
            return bad
        return float(np.mean([_number(v) for v in raw]))
    return extract


PLANNING_KEYS = ("planning_s", "planning", "plan_s", "planner_s", "planner", "plan")


def planner_wall_s(timings: dict) -> float | None:
    """Planner wall time [s] from a ``timings.json`` mapping (flat or one level nested)."""
    for key in PLANNING_KEYS:
        value = timings.get(key)
        if isinstance(value, dict):
            value = next((value[k] for k in ("total_s", "wall_s", "s", "total") if k in value), None)
        if _number(value) is not None:
            return _number(value)
    return None


METRICS: tuple[Metric, ...] = (
    Metric("worst_pos_sigma_km", "worst target position 1-sigma [km]", False, _overall("worst_pos_sigma_km")),
    Metric("mean_pos_sigma_km", "mean target position 1-sigma [km]", False, _overall("mean_pos_sigma_km")),
    Metric("worst_pos_err_km", "worst target position error [km]", False, _overall("worst_pos_err_km")),
    Metric("mean_pos_err_km", "mean target position error [km]", False, _mean_target("pos_err_km")),
    Metric("min_custody_fraction", "smallest custody fraction of any target", True, _overall("min_custody_fraction"), Domain.FRACTION),
    Metric("nees_mean", "mean NEES (6 when consistent)", False, _overall("nees_mean")),
    Metric("nees_median", "median NEES (robust to transient spikes; 6 when consistent)", False, _overall("nees_median")),
    Metric("sum_trace", "sum over targets of tr(Fisher information) [nondimensional]", True, _overall("sum_trace"),
           log_scale=True),
    Metric("min_trace", "smallest tr(Fisher information) of any target [nondimensional]", True, _overall("min_trace"),
           log_scale=True),
    Metric("max_sigma_max", "largest sigma_max(Fisher information) of any target [nondimensional]", True,
           _overall("max_sigma_max"), log_scale=True),
    Metric("min_sigma_max", "smallest sigma_max(Fisher information) of any target [nondimensional]", True,
           _overall("min_sigma_max"), log_scale=True),
    Metric("planner_wall_s", "planner wall time [s]", False, lambda s, t: planner_wall_s(t)),
)
BOX_MIN_N: int = 8
"""Fewest runs in a group for a box (quartiles of fewer points mislead); below it, points and the mean only."""


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


def _why_not_a_value(raw: object) -> str:
    if raw is None:
        return "missing"
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        return f"not a number ({type(raw).__name__})"
    return f"{raw!r}"


@dataclass(frozen=True)
class RunRecord:
    """A finished run: identity within the campaign, its metric values (None if absent or not a finite
    number) and, for those, why (``missing``, ``nan``, ...)."""

    run_id: str
    policy: str
    grid: str
    seed_index: int
    folder: Path
    values: dict[str, float | None]
    problems: dict[str, str] = None  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.problems is None:
            object.__setattr__(self, "problems", {})


@dataclass(frozen=True)
class Row:
    """One (policy, grid point) line of a metric's table."""

    policy: str
    grid: str
    stats: Interval
    diff: Interval | None
    ratio: Interval | None


def load_runs(root: Path, excluded: list[tuple[str, str]] | None = None) -> tuple[list[RunRecord], list[str]]:
    """Finished runs under a campaign folder, and the ids of failed ones.

    Run folders that are neither (a ``run.json`` or ``summary.json`` that does not parse and validate,
    no summary and no ``failed.json``) are appended to ``excluded`` as (folder name, reason).
    """
    if not root.is_dir():
        raise UserError(f"{root}: no such campaign folder; give runs/<campaign>")
    records, failed = [], []
    excluded = excluded if excluded is not None else []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        run_file, summary_file = folder / "run.json", folder / "summary.json"
        if not run_file.is_file() and not summary_file.is_file():
            continue  # not a run folder (e.g. compare/)
        run, problem = read_json(run_file)
        if problem is None and not (isinstance(run, dict) and isinstance(run.get("run_id"), str)
                                    and isinstance(run.get("policy"), str) and isinstance(run.get("seed_index"), int)):
            problem = "not a run record (run_id, policy, seed_index)"
        if problem is not None:
            excluded.append((folder.name, f"run.json {problem}"))
            continue
        if not summary_file.is_file():
            if (folder / "failed.json").is_file():
                failed.append(folder.name)
            else:
                excluded.append((folder.name, "no summary.json and no failed.json (unfinished)"))
            continue
        problem = summary_problem(summary_file)
        if problem is not None:
            excluded.append((folder.name, f"summary.json {problem}"))
            continue
        summary, _ = read_json(summary_file)
        timings, _ = read_json(folder / "timings.json")
        timings = timings if isinstance(timings, dict) else {}
        values: dict[str, float | None] = {}
        problems: dict[str, str] = {}
        for m in METRICS:
            raw = m.extract(summary, timings)
            values[m.key] = _number(raw)
            if values[m.key] is None:
                problems[m.key] = _why_not_a_value(raw)
        records.append(RunRecord(run["run_id"], run["policy"], str(run.get("grid_label", "")),
                                 int(run["seed_index"]), folder, values, problems))
    if not records:
        why = "; ".join(f"{name}: {reason}" for name, reason in excluded[:3])
        raise UserError(f"{root}: no finished runs (folders with a valid run.json and summary.json)"
                        + (f"; excluded {why}" if why else ""))
    return records, failed


def interval(values: Sequence[float], domain: Domain = Domain.REAL) -> Interval:
    """Mean, sample std and the domain-respecting 95% interval of the mean (see :mod:`sim.campaign.statistics`);
    a positive metric with a zero is treated as real (its bootstrap interval still stays within the sample)."""
    x = np.asarray(values, dtype=float)
    if domain is Domain.POSITIVE and x.size and (x <= 0).any():
        domain = Domain.REAL
    return mean_interval(x, domain)


def compare_metric(records: Iterable[RunRecord], metric: str, baseline: str) -> list[Row]:
    """One row per (policy, grid point) for ``metric``; paired against ``baseline`` per grid point."""
    domain = next((m.domain for m in METRICS if m.key == metric), Domain.REAL)
    groups: dict[tuple[str, str], dict[int, float]] = {}
    for r in records:
        value = r.values[metric]
        if value is not None:
            groups.setdefault((r.grid, r.policy), {})[r.seed_index] = value
    rows = []
    for (grid, policy), by_seed in sorted(groups.items(), key=lambda kv: (kv[0][0], kv[0][1] != baseline)):
        base = groups.get((grid, baseline))
        diff = ratio = None
        if base is not None and policy != baseline:
            common = sorted(set(by_seed) & set(base))
            a = np.array([by_seed[i] for i in common])
            b = np.array([base[i] for i in common])
            diff = paired_difference(a, b)
            ratio = paired_ratio(a, b)
        rows.append(Row(policy, grid, interval(list(by_seed.values()), domain), diff, ratio))
    return rows


CSV_COLUMNS = ("policy", "grid", "n", "mean", "std", "ci_low", "ci_high", "n_pairs", "diff_mean",
               "diff_std", "diff_ci_low", "diff_ci_high", "ratio", "ratio_ci_low", "ratio_ci_high", "ci_method")


def rows_to_csv(rows: Sequence[Row]) -> str:
    """A metric's table as CSV (empty cells where a value does not apply)."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        s, d, q = row.stats, row.diff, row.ratio
        cells = [row.policy, row.grid, s.n, s.mean, s.std, s.low, s.high]
        cells += [d.n, d.mean, d.std, d.low, d.high] if d else [""] * 5
        cells += [q.mean, q.low, q.high] if q else [""] * 3
        cells.append(s.method)
        writer.writerow(["" if isinstance(c, float) and math.isnan(c) else c for c in cells])
    return buf.getvalue()


def rows_to_markdown(metric: Metric, rows: Sequence[Row], baseline: str, dropped: Sequence[str] = ()) -> str:
    """A metric's table as Markdown, with a grid column only when the campaign has a grid; ``dropped``
    names the runs left out of this metric's n and why."""
    with_grid = any(row.grid for row in rows)
    better = "higher" if metric.higher_is_better else "lower"
    head = ["policy"] + (["grid"] if with_grid else []) + [
        "n", "mean", "std", "95% CI", f"diff vs {baseline} (paired)", "95% CI", "ratio", "95% CI"]
    lines = [f"### {metric.label} (`{metric.key}`, {better} is better)", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in rows:
        s, d, q = row.stats, row.diff, row.ratio
        cells = [row.policy] + ([row.grid] if with_grid else []) + [str(s.n), _g(s.mean), _g(s.std),
                                                                  _ci(s)]
        cells += [_g(d.mean), _ci(d)] if d else ["-", "-"]
        cells += [_g(q.mean), _ci(q)] if q else ["-", "-"]
        lines.append("| " + " | ".join(cells) + " |")
    methods = sorted({row.stats.method for row in rows} - {"none", "constant"})
    if methods:
        lines += ["", f"95% CI of the mean: {', '.join(methods)}; differences: paired bootstrap; ratios: "
                  "geometric mean with the t interval of the mean log ratio."]
    if dropped:
        lines += ["", f"Not in n ({len(dropped)}): " + ", ".join(dropped)]
    return "\n".join(lines) + "\n"


def _g(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.4g}"


def _ci(s: Interval) -> str:
    return "n/a" if math.isnan(s.low) else f"[{s.low:.4g}, {s.high:.4g}]"


# ----------------------------------------------------------------------------- per-step series

def worst_sigma_series(folder: Path) -> tuple[np.ndarray, np.ndarray, str] | None:
    """The worst target's position 1-sigma [km] per step of one run, from its ``metrics.csv``.

    Returns (times in days (K,), worst sigma (K,), time label), or None when the run has no such file
    or the file lacks the run folder's columns (:data:`sim.records.metrics.STEP_COLUMNS`).
    """
    path = folder / METRICS_FILE
    if not path.is_file():
        return None
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        if not {TIME_COLUMN, TARGET_COLUMN, SIGMA_COLUMN} <= set(reader.fieldnames or ()):
            return None
        worst: dict[float, float] = {}
        try:
            for row in reader:
                t, v = float(row[TIME_COLUMN]), float(row[SIGMA_COLUMN])
                worst[t] = max(v, worst.get(t, -math.inf))
        except (TypeError, ValueError):
            return None
    if not worst:
        return None
    times = np.array(sorted(worst))
    return times, np.array([worst[t] for t in times]), "time [days]"


# ----------------------------------------------------------------------------- figures


def metric_figure(metric: Metric, groups: Sequence[tuple[tuple[str, str], Sequence[float]]]):
    """A :class:`~matplotlib.figure.Figure` of one metric: per (grid point, policy) group every run's value
    as a jittered point and the mean as a bar, with a box when the group has :data:`BOX_MIN_N` runs or
    more; a log axis for information metrics (and for any positive metric spanning > 100x)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(max(4.5, 1.3 * len(groups) + 2.5), 4.2))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    jitter = np.random.default_rng(0)
    sizes = sorted({len(d) for _, d in groups})
    for k, (_, data) in enumerate(groups, start=1):
        values = np.asarray(data, dtype=float)
        if values.size >= BOX_MIN_N:
            ax.boxplot([values], positions=[k], widths=0.5, showfliers=False, manage_ticks=False)
        ax.scatter(k + jitter.uniform(-0.12, 0.12, values.size), values, s=14, alpha=0.75, color="tab:blue", zorder=3)
        ax.hlines(values.mean(), k - 0.25, k + 0.25, color="crimson", lw=2, zorder=4)
    ax.set_xticks(range(1, len(groups) + 1), [f"{p}\n{g}" if g else p for (g, p), _ in groups], fontsize=8)
    ax.set_xlim(0.4, len(groups) + 0.6)
    ax.set_ylabel(metric.label, fontsize=8)
    values = np.array([v for _, d in groups for v in d], dtype=float)
    positive = values[values > 0]
    if positive.size == values.size and (metric.log_scale or values.max() > 100 * values.min()):
        ax.set_yscale("log")
    elif metric.log_scale and positive.size and values.min() == 0.0:
        # Zeros (a target that got no information at all) have no place on a log axis: linear up to a
        # tenth of the smallest positive value, logarithmic above, so zeros and decades both show.
        linthresh = float(positive.min()) / 10.0
        ax.set_yscale("symlog", linthresh=linthresh)
        ax.set_ylim(-0.3 * linthresh, 2.0 * float(values.max()))
        ax.axhline(0.0, color="0.5", lw=0.8)
        ax.text(0.01, 0.02, "0: no information (linear below the smallest positive value / 10, log above)",
                transform=ax.transAxes, fontsize=7, color="0.3")
    n_text = f"n = {sizes[0]}" if len(sizes) == 1 else f"n = {sizes[0]}-{sizes[-1]}"
    drawn = "boxes, points and means" if sizes[0] >= BOX_MIN_N else "every run and the mean (red)"
    words = metric.label.split(" [")[0]
    ax.set_title(f"{words[0].upper()}{words[1:]}, by policy\n({n_text} seeds per policy: {drawn})", fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    fig.tight_layout()
    return fig


def box_plots(records: Sequence[RunRecord], out: Path) -> list[Path]:
    """One PNG per metric (``box-<metric>.png``): every run's value by policy (:func:`metric_figure`)."""
    groups = sorted({(r.grid, r.policy) for r in records})
    paths = []
    for metric in METRICS:
        data = [[r.values[metric.key] for r in records
                 if (r.grid, r.policy) == g and r.values[metric.key] is not None] for g in groups]
        keep = [(g, d) for g, d in zip(groups, data, strict=True) if d]
        if not keep:
            continue
        path = out / f"box-{metric.key}.png"
        metric_figure(metric, keep).savefig(path, dpi=110)
        paths.append(path)
    return paths


def uncertainty_bands(records: Sequence[RunRecord], out: Path) -> Path | None:
    """The worst target's position 1-sigma over time: median and 5-95 / 25-75% bands per group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[tuple[str, str], list[tuple[np.ndarray, np.ndarray]]] = {}
    label = "time"
    for r in records:
        found = worst_sigma_series(r.folder)
        if found is not None:
            times, worst, label = found
            series.setdefault((r.grid, r.policy), []).append((times, worst))
    if not series:
        return None
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for (grid, policy), runs in sorted(series.items()):
        grid_t = runs[0][0]
        stack = np.array([np.interp(grid_t, t, v) for t, v in runs])  # (runs, K)
        p5, p25, p50, p75, p95 = np.percentile(stack, [5, 25, 50, 75, 95], axis=0)
        name = f"{policy} {grid}".strip() + f" (n={len(runs)})"
        (line,) = ax.plot(grid_t, p50, label=name)
        ax.fill_between(grid_t, p25, p75, color=line.get_color(), alpha=0.3, linewidth=0)
        ax.fill_between(grid_t, p5, p95, color=line.get_color(), alpha=0.12, linewidth=0)
    ax.set_yscale("log")
    ax.set_xlabel(label)
    ax.set_ylabel("worst target position 1-sigma [km]")
    ax.set_title("Worst target's position 1-sigma: median over seeds (line), 25-75% and 5-95% bands")
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / "worst-sigma-bands.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- the report


@dataclass(frozen=True)
class Report:
    """What :func:`compare` produced: the Markdown text and the files written."""

    markdown: str
    files: tuple[Path, ...]


def compare(root: Path, baseline: str = "myopic", out: Path | None = None,
            figures: bool = True) -> Report:
    """Tables (Markdown + CSV per metric), per-run values (``runs.csv``) and figures for a campaign."""
    excluded: list[tuple[str, str]] = []
    records, failed = load_runs(root, excluded)
    policies = sorted({r.policy for r in records})
    if baseline not in policies:
        raise UserError(f"--baseline: policy {baseline!r} has no finished runs in {root}; "
                        f"valid: {', '.join(policies)}")
    out = out if out is not None else root / "compare"
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    parts = [f"## Campaign {root.name}: {len(records)} finished runs, {len(failed)} failed, {len(excluded)} excluded; "
             f"baseline {baseline}\n"]
    if excluded:
        parts.append("Excluded run folders:\n" + "".join(f"- {name}: {why}\n" for name, why in excluded))
    for metric in METRICS:
        rows = compare_metric(records, metric.key, baseline)
        if not rows:
            continue
        dropped = [f"{r.run_id} ({r.problems[metric.key]})" for r in records if r.values[metric.key] is None]
        parts.append(rows_to_markdown(metric, rows, baseline, dropped))
        path = out / f"{metric.key}.csv"
        path.write_text(rows_to_csv(rows))
        files.append(path)
    per_run = out / "runs.csv"
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(["run_id", "policy", "grid", "seed_index"] + [m.key for m in METRICS])
    for r in sorted(records, key=lambda r: r.run_id):
        writer.writerow([r.run_id, r.policy, r.grid, r.seed_index]
                        + ["" if r.values[m.key] is None else r.values[m.key] for m in METRICS])
    per_run.write_text(buf.getvalue())
    files.append(per_run)
    markdown = "\n".join(parts)
    md_path = out / "compare.md"
    md_path.write_text(markdown)
    files.append(md_path)
    if figures:
        files += box_plots(records, out)
        bands = uncertainty_bands(records, out)
        if bands is not None:
            files.append(bands)
    return Report(markdown, tuple(files))
