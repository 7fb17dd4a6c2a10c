"""Compare the policies of a finished campaign: statistics, paired differences, figures.

For each metric of the runs' final ``summary.json`` (plus the planner wall time from
``timings.json``), per policy and grid point: n, mean, standard deviation and a Student-t 95%
confidence interval of the mean; and, against a baseline policy at the same grid point, the paired
difference over matching seed indices (same truth and noise draws) with its own t interval, and the
geometric-mean ratio policy/baseline with the interval of the mean log ratio (when all values are
positive). Tables go out as Markdown and CSV; figures as PNG (box plots per metric, and the worst
target's position 1-sigma over time with percentile bands across seeds).
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.errors import UserError


@dataclass(frozen=True)
class Metric:
    """A scalar per run: ``key`` (CSV and file name), a label with units, and its extractor."""

    key: str
    label: str
    higher_is_better: bool
    extract: Callable[[dict, dict], float | None]


def _overall(name: str) -> Callable[[dict, dict], float | None]:
    return lambda summary, timings: _number(summary.get("overall", {}).get(name))


def _mean_target(name: str) -> Callable[[dict, dict], float | None]:
    def extract(summary: dict, timings: dict) -> float | None:
        values = [_number(t.get(name)) for t in summary.get("targets", {}).values()]
        return float(np.mean(values)) if values and None not in values else None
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
    Metric("min_custody_fraction", "min custody fraction", True, _overall("min_custody_fraction")),
    Metric("nees_mean", "mean NEES (6 when consistent)", False, _overall("nees_mean")),
    Metric("nees_median", "median NEES (robust to transient spikes; 6 when consistent)", False, _overall("nees_median")),
    Metric("sum_trace", "sum_j tr(I_j)", True, _overall("sum_trace")),
    Metric("min_trace", "min_j tr(I_j)", True, _overall("min_trace")),
    Metric("max_sigma_max", "max_j sigma_max(I_j)", True, _overall("max_sigma_max")),
    Metric("min_sigma_max", "min_j sigma_max(I_j)", True, _overall("min_sigma_max")),
    Metric("planner_wall_s", "planner wall time [s]", False, lambda s, t: planner_wall_s(t)),
)


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class RunRecord:
    """A finished run: identity within the campaign and its metric values (None if absent)."""

    run_id: str
    policy: str
    grid: str
    seed_index: int
    folder: Path
    values: dict[str, float | None]


@dataclass(frozen=True)
class Interval:
    """Sample statistics with a Student-t 95% CI of the mean (nan when n < 2)."""

    n: int
    mean: float
    std: float
    low: float
    high: float


@dataclass(frozen=True)
class Row:
    """One (policy, grid point) line of a metric's table."""

    policy: str
    grid: str
    stats: Interval
    diff: Interval | None
    ratio: Interval | None


def load_runs(root: Path) -> tuple[list[RunRecord], list[str]]:
    """Finished runs under a campaign folder, and the ids of failed ones."""
    if not root.is_dir():
        raise UserError(f"{root}: no such campaign folder; give runs/<campaign>")
    records, failed = [], []
    for folder in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        run_file, summary_file = folder / "run.json", folder / "summary.json"
        if not run_file.is_file():
            continue
        if not summary_file.is_file():
            failed.append(folder.name)
            continue
        run = json.loads(run_file.read_text())
        summary = json.loads(summary_file.read_text())
        timings_file = folder / "timings.json"
        timings = json.loads(timings_file.read_text()) if timings_file.is_file() else {}
        values = {m.key: m.extract(summary, timings) for m in METRICS}
        records.append(RunRecord(run["run_id"], run["policy"], run.get("grid_label", ""),
                                 int(run["seed_index"]), folder, values))
    if not records:
        raise UserError(f"{root}: no finished runs (folders with run.json and summary.json)")
    return records, failed


def interval(values: Sequence[float]) -> Interval:
    """Mean, sample std and the two-sided 95% Student-t interval of the mean."""
    from scipy import stats

    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return Interval(0, math.nan, math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if n < 2:
        return Interval(1, mean, math.nan, math.nan, math.nan)
    std = float(x.std(ddof=1))
    half = float(stats.t.ppf(0.975, n - 1)) * std / math.sqrt(n)
    return Interval(n, mean, std, mean - half, mean + half)


def compare_metric(records: Iterable[RunRecord], metric: str, baseline: str) -> list[Row]:
    """One row per (policy, grid point) for ``metric``; paired against ``baseline`` per grid point."""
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
            diff = interval(a - b)
            if common and (a > 0).all() and (b > 0).all():
                logs = interval(np.log(a / b))
                ratio = Interval(logs.n, math.exp(logs.mean), math.nan,
                                 math.exp(logs.low) if logs.n > 1 else math.nan,
                                 math.exp(logs.high) if logs.n > 1 else math.nan)
        rows.append(Row(policy, grid, interval(list(by_seed.values())), diff, ratio))
    return rows


CSV_COLUMNS = ("policy", "grid", "n", "mean", "std", "ci_low", "ci_high", "n_pairs", "diff_mean",
               "diff_std", "diff_ci_low", "diff_ci_high", "ratio", "ratio_ci_low", "ratio_ci_high")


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
        writer.writerow(["" if isinstance(c, float) and math.isnan(c) else c for c in cells])
    return buf.getvalue()


def rows_to_markdown(metric: Metric, rows: Sequence[Row], baseline: str) -> str:
    """A metric's table as Markdown, with a grid column only when the campaign has a grid."""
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
    return "\n".join(lines) + "\n"


def _g(x: float) -> str:
    return "n/a" if math.isnan(x) else f"{x:.4g}"


def _ci(s: Interval) -> str:
    return "n/a" if math.isnan(s.low) else f"[{s.low:.4g}, {s.high:.4g}]"


# ----------------------------------------------------------------------------- per-step series

TIME_COLUMNS = (("time_days", "time [days]"), ("t_days", "time [days]"), ("time_tu", "time [TU]"),
                ("t_tu", "time [TU]"), ("time_s", "time [s]"), ("t_s", "time [s]"), ("time", "time"),
                ("t", "time"), ("step", "step"))
SIGMA_COLUMNS = ("pos_sigma_km", "sigma_pos_km", "pos_sigma_3d_km", "position_sigma_km")
TARGET_COLUMNS = ("target", "target_id")


def worst_sigma_series(folder: Path) -> tuple[np.ndarray, np.ndarray, str] | None:
    """The worst target's position 1-sigma [km] per step of one run, from its per-step CSV.

    Looks for a CSV in ``folder`` with a time column, a position-sigma column and a target column
    (long format), or one position-sigma column per target (wide: ``<target>.pos_sigma_km`` or
    ``pos_sigma_km.<target>``). Returns (times (K,), worst sigma (K,), time label), or None.
    """
    for path in sorted(folder.glob("*.csv")):
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            columns = reader.fieldnames or []
            rows = list(reader)
        time_col = next(((c, lab) for c, lab in TIME_COLUMNS if c in columns), None)
        if time_col is None or not rows:
            continue
        sigma_col = next((c for c in SIGMA_COLUMNS if c in columns), None)
        target_col = next((c for c in TARGET_COLUMNS if c in columns), None)
        worst: dict[float, float] = {}
        try:
            if sigma_col is not None and target_col is not None:
                for row in rows:
                    t, v = float(row[time_col[0]]), float(row[sigma_col])
                    worst[t] = max(v, worst.get(t, -math.inf))
            else:
                wide = [c for c in columns if any(c.endswith("." + s) or c.startswith(s + ".")
                                                  for s in SIGMA_COLUMNS)]
                if not wide:
                    continue
                for row in rows:
                    worst[float(row[time_col[0]])] = max(float(row[c]) for c in wide)
        except (TypeError, ValueError):
            continue
        times = np.array(sorted(worst))
        return times, np.array([worst[t] for t in times]), time_col[1]
    return None


# ----------------------------------------------------------------------------- figures


def box_plots(records: Sequence[RunRecord], out: Path) -> list[Path]:
    """One PNG per metric: a box per (policy, grid point) over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = sorted({(r.grid, r.policy) for r in records})
    paths = []
    for metric in METRICS:
        data = [[r.values[metric.key] for r in records
                 if (r.grid, r.policy) == g and r.values[metric.key] is not None] for g in groups]
        keep = [(g, d) for g, d in zip(groups, data, strict=True) if d]
        if not keep:
            continue
        fig, ax = plt.subplots(figsize=(max(4.0, 1.2 * len(keep) + 2), 4))
        ax.boxplot([d for _, d in keep], showmeans=True)
        ax.set_xticks(range(1, len(keep) + 1),
                      [f"{p}\n{g}" if g else p for (g, p), _ in keep], fontsize=8)
        ax.set_ylabel(metric.label)
        positive = all(v > 0 for _, d in keep for v in d)
        if positive and max(max(d) for _, d in keep) > 100 * min(min(d) for _, d in keep):
            ax.set_yscale("log")
        ax.set_title(f"{metric.key} over seeds")
        fig.tight_layout()
        path = out / f"box-{metric.key}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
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
    ax.set_title("median, 25-75% and 5-95% over seeds")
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
    records, failed = load_runs(root)
    policies = sorted({r.policy for r in records})
    if baseline not in policies:
        raise UserError(f"--baseline: policy {baseline!r} has no finished runs in {root}; "
                        f"valid: {', '.join(policies)}")
    out = out if out is not None else root / "compare"
    out.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    parts = [f"## Campaign {root.name}: {len(records)} finished runs, {len(failed)} failed; "
             f"baseline {baseline}\n"]
    for metric in METRICS:
        rows = compare_metric(records, metric.key, baseline)
        if not rows:
            continue
        parts.append(rows_to_markdown(metric, rows, baseline))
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
