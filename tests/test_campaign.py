"""Campaign expansion, validation, execution (local and Dask), resume after kill -9, failures."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim import cli
from sim.campaign.driver import run_campaign
from sim.campaign.spec import load_campaign

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
RUNNER = "campaign_fakes:fake_run"


# The CLI with only this command, so these tests do not depend on other command modules.
CLI = "import sys; from sim import cli; cli.COMMAND_MODULES = ('sim.commands.campaign',); sys.exit(cli.main())"


@pytest.fixture(autouse=True)
def _isolated(monkeypatch: pytest.MonkeyPatch) -> None:
    """Worker processes (spawned, or Dask's) import the fake runner from tests/."""
    paths = [str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in paths if p))
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("sim.commands.campaign",))


def write_campaign(tmp: Path, sweep: dict, base: dict | None = None, **extra) -> Path:
    base = base if base is not None else {"fake": {"sleep_s": 0.0, "offset": 0.0, "fail_policies": []},
                                          "sensor": {"sigma_arcsec": 1.0}}
    (tmp / "base.yaml").write_text(yaml.safe_dump(base))
    doc = {"name": "c", "base": "base.yaml", "seed": 7, "runner": RUNNER, "sweep": sweep} | extra
    path = tmp / "campaign.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def summaries(root: Path) -> dict[str, str]:
    return {p.parent.name: p.read_text() for p in sorted(root.glob("*/summary.json"))}


def index_rows(root: Path) -> list[dict[str, str]]:
    with open(root / "index.csv", newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- expansion


def test_expansion_ids_seeds_and_grid(tmp_path: Path) -> None:
    sweep = {"policies": ["myopic", "predictive-maxmin"], "seeds": 3,
             "grid": {"sensor.sigma_arcsec": [1, 5], "fake.offset": {"lo": 0.0, "hi": 2.0}}}
    camp = load_campaign(write_campaign(tmp_path, sweep, overrides={"fake.sleep_s": 0.25}))
    assert len(camp.runs) == 2 * 2 * 2 * 3
    ids = [r.run_id for r in camp.runs]
    assert len(set(ids)) == len(ids)
    assert ids[0] == "myopic__sensor.sigma_arcsec=1_fake.offset=lo__s000"
    expected = [int(c.generate_state(1, dtype=np.uint32)[0])
                for c in np.random.SeedSequence(7).spawn(3)]
    for run in camp.runs:  # same seed index -> same seed, whatever the policy and grid point
        assert run.seed == expected[run.seed_index]
        assert run.config["fake"]["sleep_s"] == 0.25
    hi5 = next(r for r in camp.runs if r.grid == {"sensor.sigma_arcsec": "5", "fake.offset": "hi"})
    assert hi5.config["sensor"]["sigma_arcsec"] == 5 and hi5.config["fake"]["offset"] == 2.0
    # More seeds later: the existing runs keep their ids and seeds.
    more = load_campaign(write_campaign(tmp_path, sweep | {"seeds": 5}, overrides={"fake.sleep_s": 0.25}))
    old = {(r.run_id, r.seed) for r in camp.runs}
    assert old <= {(r.run_id, r.seed) for r in more.runs}


@pytest.mark.parametrize(("sweep", "extra", "words"), [
    ({"policies": ["myopic"], "seeds": 2, "grid": {"sensor.sigma_arcsc": [1, 2]}}, {},
     ["unknown config path", "sensor.sigma_arcsc", "sensor.sigma_arcsec"]),
    ({"policies": ["myopic"], "seeds": 2}, {"overrides": {"nope.x": 1}}, ["overrides", "nope.x"]),
    ({"policies": [], "seeds": 2}, {}, ["sweep.policies", "empty sweep"]),
    ({"policies": ["myopic"], "seeds": 2, "grid": {"sensor.sigma_arcsec": []}}, {},
     ["empty sweep", "sensor.sigma_arcsec"]),
    ({"policies": ["myopic"], "seeds": 0}, {}, ["sweep.seeds", "positive"]),
    ({"policies": ["myopic"], "seeds": -3}, {}, ["sweep.seeds", "positive", "-3"]),
    ({"policies": ["myopic"], "seeds": 2, "extra": 1}, {}, ["sweep.extra", "unknown key"]),
    (None, {}, ["sweep", "missing"]),
])
def test_bad_campaign_exits_2_with_one_line(tmp_path: Path, capsys: pytest.CaptureFixture,
                                            sweep: dict | None, extra: dict, words: list[str]) -> None:
    path = write_campaign(tmp_path, sweep, **extra)
    if sweep is None:
        doc = yaml.safe_load(path.read_text())
        del doc["sweep"]
        path.write_text(yaml.safe_dump(doc))
    assert cli.main(["campaign", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(path) in err
    for word in words:
        assert word in err, (word, err)
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------- execution


def test_local_run_resume_and_failures(tmp_path: Path, capsys: pytest.CaptureFixture,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    sweep = {"policies": ["myopic", "boom"], "seeds": 3}
    path = write_campaign(tmp_path, sweep, overrides={"fake.fail_policies": ["boom"]})
    out = tmp_path / "out"
    assert cli.main(["campaign", str(path), "--workers", "2", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert "3 failed" in captured.out
    assert "failed boom__s000: RuntimeError: injected failure for policy boom" in captured.err
    assert "done 3, failed 3" in captured.err  # progress line
    rows = {r["run_id"]: r for r in index_rows(out)}
    assert {r["status"] for r in rows.values()} == {"done", "failed"}
    for idx in range(3):
        good, bad = out / f"myopic__s{idx:03d}", out / f"boom__s{idx:03d}"
        assert (good / "summary.json").is_file() and not (good / "failed.json").exists()
        failure = json.loads((bad / "failed.json").read_text())
        assert "injected failure" in failure["error"] and "Traceback" in failure["traceback"]
        assert not (bad / "summary.json").exists()
        assert json.loads((good / "timings.json").read_text())["omp_threads"] == "1"
        record = json.loads((good / "run.json").read_text())
        assert record["seed"] == int(rows[good.name]["seed"])
        assert yaml.safe_load((good / "run-config.yaml").read_text())["fake"]["fail_policies"] == ["boom"]
    # Rerun: finished runs are skipped (untouched), failed ones retried.
    stamps = {p: p.stat().st_mtime_ns for p in out.glob("myopic__*/summary.json")}
    camp = load_campaign(path, output=out)
    result = run_campaign(camp, workers=2, stream=open(os.devnull, "w"))
    assert (result.skipped, result.done, len(result.failed)) == (3, 0, 3)
    assert all("injected failure" in r["error"] for r in index_rows(out) if r["status"] == "failed")
    assert stamps == {p: p.stat().st_mtime_ns for p in out.glob("myopic__*/summary.json")}
    assert "OMP_NUM_THREADS" not in os.environ  # the parent's environment is restored
    # A changed base config is not silently mixed with the old runs.
    write_campaign(tmp_path, sweep, overrides={"fake.fail_policies": ["boom"], "fake.offset": 1.0})
    assert cli.main(["campaign", str(path), "--out", str(out)]) == 2
    assert "different config" in capsys.readouterr().err


def test_local_and_dask_give_identical_summaries(tmp_path: Path) -> None:
    sweep = {"policies": ["myopic", "predictive-maxmin"], "seeds": 3, "grid": {"fake.offset": [0, 1]}}
    path = write_campaign(tmp_path, sweep)
    local = run_campaign(load_campaign(path, output=tmp_path / "local"), "local", 2,
                         stream=open(os.devnull, "w"))
    dask = run_campaign(load_campaign(path, output=tmp_path / "dask"), "dask", 2,
                        stream=open(os.devnull, "w"))
    assert local.done == dask.done == 12 and not local.failed and not dask.failed
    assert summaries(tmp_path / "local") == summaries(tmp_path / "dask")
    assert len(summaries(tmp_path / "local")) == 12
    # An existing scheduler (--address) instead of a LocalCluster of our own.
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        remote = run_campaign(load_campaign(path, output=tmp_path / "remote"), "dask", 1,
                              address=cluster.scheduler_address, stream=open(os.devnull, "w"))
    assert remote.done == 12 and summaries(tmp_path / "remote") == summaries(tmp_path / "local")


def test_dask_executor_without_the_extra_names_it(tmp_path: Path) -> None:
    """Without dask installed (imports blocked), ``--executor dask`` exits 2 with one line naming the extra."""
    path = write_campaign(tmp_path, {"policies": ["myopic"], "seeds": 1})
    blocked = "import sys; sys.modules['dask'] = None; sys.modules['distributed'] = None; " + CLI
    cmd = [sys.executable, "-c", blocked, "campaign", str(path), "--executor", "dask", "--out", str(tmp_path / "o")]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install -e '.[dask]'" in lines[0], proc.stderr


@pytest.mark.parametrize(("command", "own_option"), [("campaign", "--executor"), ("compare", "--baseline")])
def test_real_cli_registers_the_command(command: str, own_option: str) -> None:
    """The subcommand itself parses (argparse exits 2 on an unknown one) and shows its own option."""
    out = subprocess.run([sys.executable, "-m", "sim.cli", command, "--help"], cwd=ROOT, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith(f"usage: cislunar {command}") and own_option in out.stdout


def test_killed_campaign_resumes_without_redoing_runs(tmp_path: Path) -> None:
    sweep = {"policies": ["myopic", "predictive-max"], "seeds": 8}
    path = write_campaign(tmp_path, sweep, overrides={"fake.sleep_s": 0.3})
    out = tmp_path / "out"
    cmd = [sys.executable, "-c", CLI, "campaign", str(path), "--workers", "2", "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while len(list(out.glob("*/summary.json"))) < 4:
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() < deadline, "campaign made no progress"
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
        time.sleep(0.5)  # let orphaned pool workers notice; then end any left in our session
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.stderr.close()
    finished = sorted(p.parent for p in out.glob("*/summary.json"))
    assert 4 <= len(finished) < 16
    # Every run folder present is complete: nothing half-written outside .partial/.
    for folder in (p for p in out.iterdir() if p.is_dir() and not p.name.startswith(".")):
        assert (folder / "summary.json").is_file() and json.loads((folder / "run.json").read_text())
    stamps = {f: ((f / "summary.json").stat().st_mtime_ns, f.stat().st_ino) for f in finished}
    result = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert f"{len(finished)} earlier" in result.stdout
    assert stamps == {f: ((f / "summary.json").stat().st_mtime_ns, f.stat().st_ino) for f in finished}
    assert len(summaries(out)) == 16 and not (out / ".partial").exists()
    assert {r["status"] for r in index_rows(out)} == {"done"}
    for p in out.glob("*/*.json"):
        json.loads(p.read_text())


# ----------------------------------------------------------------------------- the real simulator


def test_tiny_real_campaign_is_executor_independent_and_replayable(tmp_path: Path) -> None:
    """Two cheap policies x 2 seeds of a short paper scenario: local == Dask, and a run replays alone."""
    from sim.campaign.worker import execute_run
    from sim.campaign.compare import compare

    doc = {"name": "tiny", "base": str(ROOT / "configs" / "paper.yaml"), "seed": 11,
           "overrides": {"run.duration_days": 0.0625, "planner.window_steps": 10,
                         "planner.execute_steps": 5, "run.recording": False, "run.figures": False},
           "sweep": {"policies": ["myopic", "predictive-max"], "seeds": 2}}
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(doc))
    # One worker each: every worker pays the simulator's imports once (seconds); 2 workers are
    # exercised with the fake runner above.
    local = run_campaign(load_campaign(path, output=tmp_path / "local"), "local", 1,
                         stream=open(os.devnull, "w"))
    dask = run_campaign(load_campaign(path, output=tmp_path / "dask"), "dask", 1,
                        stream=open(os.devnull, "w"))
    assert local.done == dask.done == 4 and not local.failed and not dask.failed
    assert summaries(tmp_path / "local") == summaries(tmp_path / "dask")
    # Paired draws: both policies of one seed index start from the same truth error (same seed).
    seeds = {r["run_id"]: r["seed"] for r in index_rows(tmp_path / "local")}
    assert seeds["myopic__s001"] == seeds["predictive-max__s001"] != seeds["myopic__s000"]
    folder = tmp_path / "local" / "predictive-max__s001"
    record = json.loads((folder / "run.json").read_text())
    replay = tmp_path / "replay"
    replay.mkdir()
    summary = execute_run(yaml.safe_load((folder / "run-config.yaml").read_text()), record["seed"],
                          record["policy"], replay)
    assert summary == json.loads((folder / "summary.json").read_text())
    report = compare(tmp_path / "local", baseline="myopic")
    assert "worst-sigma-bands.png" in {p.name for p in report.files}
