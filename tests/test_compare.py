"""Campaign comparison: t intervals, paired differences over seed index, tables, CSV, figures."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sim import cli
from sim.campaign.spec import CampaignSpec, expand
from sim.campaign.store import commit_outcome
from sim.campaign.worker import execute_task
from sim.campaign.compare import compare, interval, load_runs, worst_sigma_series
from sim.campaign.statistics import Domain, paired_difference

RUNNER = "campaign_fakes:fake_run"


@pytest.fixture(autouse=True)
def _only_compare(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("sim.commands.compare",))


def make_campaign(root: Path, policies: list[str], seeds: int, grid: dict | None = None,
                  fail: tuple[str, ...] = ()) -> Path:
    """Run a fake campaign in-process (no pool): the same folders the executor would write."""
    spec = CampaignSpec.model_validate({"base": {"fake": {"offset": 0.0, "fail_policies": list(fail)}},
                                        "runner": RUNNER,
                                        "sweep": {"policies": policies, "seeds": seeds, "grid": grid or {}}})
    for run in expand(spec, spec.base):
        commit_outcome(root, run, execute_task(RUNNER, run))
    return root


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_interval_respects_the_domain() -> None:
    x = np.array([1.0, 2.5, 2.0, 4.0, 3.5])
    got = interval(x, Domain.POSITIVE)
    assert got.n == 5 and got.mean == pytest.approx(2.6) and got.std == pytest.approx(x.std(ddof=1))
    assert 1.0 <= got.low < got.mean < got.high <= 4.0 and got.method == "bca"
    assert interval([0.0, 1.0, 2.0], Domain.POSITIVE).low >= 0.0  # a zero: bootstrap as real, still >= 0
    frac = interval([0.9, 1.0, 0.95], Domain.FRACTION)
    assert frac.method == "wilson" and 0 <= frac.low and frac.high <= 1
    one = interval([3.0])
    assert one.mean == 3.0 and math.isnan(one.std) and math.isnan(one.low)


def test_tables_pair_by_seed_index(tmp_path: Path) -> None:
    root = make_campaign(tmp_path / "c", ["myopic", "predictive-max", "predictive-maxmin", "boom"], 6,
                         fail=("boom",))
    report = compare(root, baseline="myopic")
    records, failed = load_runs(root)
    assert len(records) == 18 and sorted(failed) == [f"boom__s{i:03d}" for i in range(6)]
    # Brute force from the summaries: paired differences per seed index.
    def worst(policy: str) -> np.ndarray:
        return np.array([json.loads((root / f"{policy}__s{i:03d}" / "summary.json").read_text())
                         ["overall"]["worst_pos_sigma_km"] for i in range(6)])
    rows = {r["policy"]: r for r in read_csv(root / "compare" / "worst_pos_sigma_km.csv")}
    assert list(rows) == ["myopic", "predictive-max", "predictive-maxmin"]  # baseline first
    d = worst("predictive-max") - worst("myopic")
    expected = paired_difference(worst("predictive-max"), worst("myopic"))
    r = rows["predictive-max"]
    assert int(r["n"]) == 6 and int(r["n_pairs"]) == 6
    assert float(r["mean"]) == pytest.approx(worst("predictive-max").mean())
    assert float(r["diff_mean"]) == pytest.approx(d.mean())
    assert (float(r["diff_ci_low"]), float(r["diff_ci_high"])) == (pytest.approx(expected.low), pytest.approx(expected.high))
    assert d.min() <= float(r["diff_ci_low"]) <= d.mean() <= float(r["diff_ci_high"]) <= d.max()
    assert float(r["ci_low"]) > 0
    # The fake's maxmin factor is exactly 0.5 of myopic's per seed: ratio 0.5, zero-width interval.
    q = rows["predictive-maxmin"]
    assert float(q["ratio"]) == pytest.approx(0.5)
    assert float(q["ratio_ci_low"]) == pytest.approx(0.5) and float(q["ratio_ci_high"]) == pytest.approx(0.5)
    assert rows["myopic"]["diff_mean"] == "" and rows["myopic"]["ratio"] == ""
    planner = {r["policy"]: float(r["mean"]) for r in read_csv(root / "compare" / "planner_wall_s.csv")}
    assert planner == {"myopic": pytest.approx(0.01), "predictive-max": pytest.approx(0.008),
                       "predictive-maxmin": pytest.approx(0.005)}
    assert "### worst target position 1-sigma [km]" in report.markdown
    assert "| predictive-maxmin | 6 |" in report.markdown and "6 failed" in report.markdown
    names = {p.name for p in report.files}
    assert {"box-worst_pos_sigma_km.png", "worst-sigma-bands.png", "runs.csv", "min_trace.csv"} <= names
    assert all(p.stat().st_size > 0 for p in report.files)
    assert len(read_csv(root / "compare" / "runs.csv")) == 18


def test_grid_points_are_compared_separately(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root = make_campaign(tmp_path / "g", ["myopic", "predictive-maxmin"], 3, grid={"fake.offset": [0, 3]})
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(root), "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "| policy | grid | n |" in text
    rows = read_csv(out / "mean_pos_sigma_km.csv")
    assert [(r["policy"], r["grid"]) for r in rows] == [
        ("myopic", "fake.offset=0"), ("predictive-maxmin", "fake.offset=0"),
        ("myopic", "fake.offset=3"), ("predictive-maxmin", "fake.offset=3")]
    assert all(float(r["ratio"]) == pytest.approx(0.5) for r in rows if r["policy"] != "myopic")
    assert not list(out.glob("*.png"))


def test_bad_baseline_or_folder_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    root = make_campaign(tmp_path / "c", ["predictive-max"], 2)
    assert cli.main(["compare", str(root)]) == 2
    err = capsys.readouterr().err
    assert "--baseline" in err and "predictive-max" in err and err.count("\n") == 1
    assert cli.main(["compare", str(tmp_path / "missing")]) == 2
    assert "no such campaign folder" in capsys.readouterr().err


def test_worst_sigma_series_reads_the_run_folders_metrics(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("step,time_days,target,pos_sigma_km\n0,0,a,5\n0,0,b,7\n1,1,a,4\n1,1,b,2\n")
    t, v, label = worst_sigma_series(run)
    assert t.tolist() == [0.0, 1.0] and v.tolist() == [7.0, 4.0] and label == "time [days]"
    other = tmp_path / "other"
    other.mkdir()
    (other / "metrics.csv").write_text("step,t,target,sigma\n0,0,a,5\n")
    assert worst_sigma_series(other) is None
    assert worst_sigma_series(tmp_path / "missing") is None


def test_metric_figure_strip_for_few_runs_box_for_many_log_for_information() -> None:
    from sim.campaign.compare import BOX_MIN_N, METRICS, metric_figure

    by_key = {m.key: m for m in METRICS}
    few = [(("", "myopic"), [1e10, 2e10, 3e10]), (("", "predictive-maxmin"), [1e6, 3e6, 2e6])]
    fig = metric_figure(by_key["min_trace"], few)
    (ax,) = fig.axes
    assert ax.get_yscale() == "log"
    assert ax.get_lines() == [], "no box (whisker, cap and median lines) from 3 points"
    assert sum(len(c.get_offsets()) for c in ax.collections if hasattr(c, "get_offsets")) >= 6  # every run
    title = ax.get_title()
    assert title.startswith("Smallest tr(Fisher information) of any target, by policy")
    assert "n = 3 seeds" in title and "min_trace" not in title
    assert "[nondimensional]" in ax.get_ylabel()
    many = [(("", "myopic"), list(np.linspace(1.0, 2.0, BOX_MIN_N))), (("", "random"), list(np.linspace(2.0, 3.0, BOX_MIN_N)))]
    fig = metric_figure(by_key["worst_pos_sigma_km"], many)
    (ax,) = fig.axes
    assert ax.get_yscale() == "linear"
    assert len(ax.get_lines()) >= 2 * 5, "a box (whiskers, caps, median) per policy"
    assert "boxes" in ax.get_title() and ax.get_title().startswith("Worst target position 1-sigma")
    assert all(m.log_scale for m in METRICS if m.key in ("sum_trace", "min_trace", "max_sigma_max", "min_sigma_max"))
    # a policy that left a target without information (value 0) still gets a logarithmic axis above 0
    zeros = [(("", "myopic"), [0.0, 0.0, 0.0]), (("", "predictive-max"), [1.8e12, 1.9e12, 1.85e12])]
    (ax,) = metric_figure(by_key["min_trace"], zeros).axes
    assert ax.get_yscale() == "symlog"
