"""The policy study's table and figure from finished campaign folders: per policy and panel the
time-averaged worst-target position 1-sigma (per seed and mean) and the planning share of the run time.

    .venv/bin/python benchmarks/study_policies.py [--out docs/study-policies.png] \
        "paper, 1 day=runs/campaign-policies-1d:visibility=paper" \
        "realistic, 1 day=runs/campaign-policies-1d:visibility=realistic" \
        "paper, 28 days=runs/campaign-policies-28d-paper" ...

Each panel is ``title=folder[:grid-label]``; run folders are ``<policy>__[<grid-label>__]s<iii>``.
Panels with the same title are drawn in one axis (runs of several campaigns at the same seeds); a
covariance-aware policy run with ``planner.options.targets: observable`` is named ``<policy> (observable)``.
Paired differences with the project's intervals come from ``cislunar compare``; this script only draws.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sim.config.loading import read_yaml  # noqa: E402

METRIC = "worst_pos_sigma_km_mean"
COVARIANCE = ("predictive-position", "predictive-minmax-position", "predictive-logdet", "predictive-maxmin-logdet")


def _runs(folder: Path, label: str | None) -> dict[str, list[tuple[float, float]]]:
    """policy -> [(metric, planning share)] over the finished runs of one grid point."""
    out: dict[str, list[tuple[float, float]]] = {}
    pattern = re.compile(r"^(?P<policy>.+?)__" + (re.escape(label) + "__" if label else "") + r"s\d{3}$")
    for run in sorted(folder.iterdir()):
        match = pattern.match(run.name)
        if not match or not (run / "summary.json").is_file():
            continue
        summary = json.loads((run / "summary.json").read_text())
        timings = json.loads((run / "timings.json").read_text())
        share = (timings["planning_s"] + timings["coefficients_s"]) / timings["total_s"]
        options = (read_yaml(run / "run-config.yaml").get("planner") or {}).get("options") or {}
        name = match["policy"] + (" (observable)" if options.get("targets") == "observable" and match["policy"] in COVARIANCE else "")
        out.setdefault(name, []).append((float(summary["overall"][METRIC]), share))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("panels", nargs="+", help="title=folder[:grid-label]")
    parser.add_argument("--out", default="docs/study-policies.png")
    args = parser.parse_args()
    panels: dict[str, dict[str, list[tuple[float, float]]]] = {}
    for panel in args.panels:
        title, _, where = panel.partition("=")
        folder, _, label = where.partition(":")
        merged = panels.setdefault(title, {})
        for policy, values in _runs(Path(folder), label or None).items():
            if policy in merged:
                raise SystemExit(f"{title}: {policy} comes from two folders")
            merged[policy] = values
    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 5.2), squeeze=False)
    for ax, (title, runs) in zip(axes[0], panels.items(), strict=True):
        order = sorted(runs, key=lambda p: -np.mean([v for v, _ in runs[p]]))
        print(f"\n{title}\n{'policy':<40} {'n':>3} {'mean km':>10} {'min':>9} {'max':>9} {'plan share':>10}")
        for x, policy in enumerate(order):
            values = np.array([v for v, _ in runs[policy]])
            share = np.mean([s for _, s in runs[policy]])
            colour = "tab:green" if policy.split(" ")[0] in COVARIANCE else "tab:orange" if policy == "greedy-covariance" else "grey"
            ax.scatter(np.full(values.size, x) + np.linspace(-0.15, 0.15, values.size), values, s=14, color=colour, zorder=3)
            ax.hlines(values.mean(), x - 0.3, x + 0.3, color="crimson", lw=2, zorder=4)
            print(f"{policy:<40} {values.size:>3d} {values.mean():>10.4g} {values.min():>9.4g} {values.max():>9.4g} {100 * share:>9.1f}%")
        ax.set_yscale("log")
        ax.set_xticks(range(len(order)))
        ax.set_xticklabels([f"{p}\n(plan {100 * np.mean([s for _, s in runs[p]]):.0f}%)" for p in order],
                           rotation=60, ha="right", fontsize=8)
        n_seeds = max(len(v) for v in runs.values())
        ax.set_title(f"{title} ({n_seeds} seeds)", fontsize=10)
        ax.grid(True, which="both", axis="y", alpha=0.3)
    axes[0][0].set_ylabel("time-averaged worst-target position 1-sigma [km]")
    fig.suptitle("Which tasking keeps the worst target best known: per-seed values (dots), mean (red);\n"
                 "green = covariance-aware predictive, orange = greedy-covariance; plan = planning share of the run",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
