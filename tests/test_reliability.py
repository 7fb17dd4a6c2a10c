"""Faults a new user meets: each a clean line (exit 2, or 130 when interrupted), each folder honest.

Scenario sanity, I/O errors (a pseudo-filesystem, an injected ENOSPC, a real full tmpfs), the run
folder's lifecycle (manifest order, SIGTERM in a real process, stale folders, --force), the campaign
store (corrupt summaries and records, full disk, workers outliving their parent), the messages the
issue found wrong, and the analysis command's numeric options.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from sim import cli
from sim.records import runfolder

ROOT = Path(__file__).resolve().parents[1]
TESTS = ROOT / "tests"
TINY = {
    "scenario": {"observers": [1, 3], "targets": [2, 6]},
    "sensor": {"sigma_arcsec": 2.0, "exposure_s": 300, "buffer_s": 60, "n_min": 1},
    "planner": {"policy": "myopic", "window_steps": 10, "execute_steps": 5},
    "run": {"seed": 1, "duration_days": 0.1, "recording": False, "figures": False},
}


def _config(tmp_path: Path, change: dict | None = None, name: str = "tiny.yaml") -> Path:
    data = json.loads(json.dumps(TINY))
    for dotted, value in (change or {}).items():
        *parents, last = dotted.split(".")
        node = data
        for key in parents:
            node = node.setdefault(key, {})
        node[last] = value
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _one_line(capsys: pytest.CaptureFixture) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cislunar: error: "), err
    return err[0]


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.name.endswith((".tmp", ".part")))


@pytest.fixture(autouse=True)
def _commands(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(cli, "COMMAND_MODULES", ("sim.commands.run", "sim.commands.campaign", "sim.commands.compare",
                                                 "sim.commands.analyze"))
    paths = [str(TESTS), str(ROOT), os.environ.get("PYTHONPATH", "")]
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(p for p in paths if p))


# ----------------------------------------------------------------------------- scenario sanity


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"scenario.targets": [{"id": 9, "state": [0.98785, 0.001, 0, 0, 0, 0], "family": "halo"}]},
         "scenario.targets[0].state: 389.703 km from the centre of the Moon, inside it"),
        ({"scenario.observers": [{"id": 9, "state": [-0.01215, 0, 0, 0, 0, 0], "family": "halo"}]},
         "scenario.observers[0].state"),
        ({"scenario.targets": [{"id": 9, "state": [5.0, 0, 0, 0, 0, 0], "family": "halo"}]}, "barycentre"),
        ({"scenario.start_tu": 1e12}, "scenario.start_tu"),
        ({"sensor.exposure_s": 1e-12}, "sensor.exposure_s: 1e-12 s is below the 1 s minimum"),
        ({"sensor.exposure_s": 1.0, "sensor.buffer_s": 0.0, "run.duration_days": 3000}, "decision steps"),
        ({"sensor.sigma_arcsec": 1e-300}, "sensor.sigma_arcsec"),
        ({"sensor.observers": {1: {"sigma_arcsec": float("inf")}}}, "sigma_arcsec: Input should be a finite number"),
        ({"estimator.initial.pos_sigma_km": 1e30}, "estimator.initial.pos_sigma_km"),
        ({"estimator.process_noise": {"accel_psd_m2_s3": 1e30}}, "accel_psd_m2_s3"),
        ({"run.duration_tu": float("inf"), "run.duration_days": None}, "run.duration_tu: Input should be a finite number"),
        ({"scenario.start_tu": float("nan")}, "scenario.start_tu: Input should be a finite number"),
    ],
)
def test_impossible_scenarios_are_one_line_before_anything_runs(tmp_path, capsys, change, field) -> None:
    cfg = _config(tmp_path, change)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys)
    assert field in line and str(cfg) in line
    assert not (tmp_path / "out").exists()  # refused before the run folder exists


def test_a_state_that_escapes_within_the_mission_is_named(tmp_path, capsys) -> None:
    cfg = _config(tmp_path, {"scenario.targets": [{"id": 9, "state": [1.1, 0, 0, 0, 1e6, 0], "family": "halo"}]})
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys)
    assert "scenario.targets[0] (id 9): its true trajectory comes" in line and "barycentre" in line
    assert json.loads((tmp_path / "out" / "manifest.json").read_text())["status"] == "failed"


def test_analyze_refuses_non_finite_and_unbounded_options(capsys) -> None:
    for option, value in (("--horizon-tu", "inf"), ("--horizon-tu", "1e12"), ("--t0-tu", "nan"), ("--exposure-s", "nan")):
        assert cli.main(["analyze", "deformation", option, value]) == 2
        assert option in _one_line(capsys)


# ----------------------------------------------------------------------------- I/O errors


def test_output_where_nothing_can_be_written_is_one_line(tmp_path, capsys) -> None:
    cfg = _config(tmp_path)
    assert cli.main(["run", str(cfg), "--out", "/proc/cislunar-test/run"]) == 2
    assert "/proc/cislunar-test" in _one_line(capsys)
    a_file = tmp_path / "file"
    a_file.write_text("x")
    assert cli.main(["run", str(cfg), "--out", str(a_file)]) == 2
    assert "exists and is not a folder" in _one_line(capsys)
    cfg2 = _config(tmp_path, {"run.output_dir": str(a_file)}, name="odir.yaml")
    assert cli.main(["run", str(cfg2)]) == 2
    assert str(a_file) in _one_line(capsys)


def test_injected_enospc_names_the_file_fails_the_manifest_and_leaves_no_temporary(tmp_path, capsys, monkeypatch) -> None:
    real_fsync = os.fsync

    def fsync(fd: int) -> None:
        if ".summary.json." in os.readlink(f"/proc/self/fd/{fd}"):
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(fd)

    monkeypatch.setattr(runfolder.os, "fsync", fsync)
    out = tmp_path / "out"
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(out)]) == 2
    assert _one_line(capsys) == f"cislunar: error: {out / 'summary.json'}: No space left on device"
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "failed" and "summary.json" in manifest["error"] and "process" not in manifest
    assert not (out / "summary.json").exists() and _leftovers(out) == []


def _unshare_works() -> bool:
    if shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs -o size=8k tmpfs /mnt 2>/dev/null || "
                            "mount -t tmpfs -o size=8k tmpfs /tmp"], capture_output=True, timeout=30)
    return probe.returncode == 0


def _in_namespace(script: str) -> subprocess.CompletedProcess:
    """Run a shell script as root of a new user + mount namespace (its mounts vanish with it)."""
    return subprocess.run(["unshare", "-rm", "sh", "-c", script], cwd=ROOT, capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -rm (user + mount namespaces) to mount a tiny tmpfs")
@pytest.mark.parametrize(("size", "file"), [("40k", "recording.rrd"), ("8k", "")])
def test_a_real_full_disk_is_one_line_and_an_honest_folder(tmp_path, size, file) -> None:
    cfg = _config(tmp_path, {"run.recording": True})
    disk = tmp_path / "disk"
    disk.mkdir()
    script = (f"mount -t tmpfs -o size={size} tmpfs {disk} && "
              f"{sys.executable} -m sim.cli run {cfg} --out {disk}/run; echo rc=$?; "
              f"cat {disk}/run/manifest.json; ls -a {disk}/run")
    proc = _in_namespace(script)
    err = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(err) == 1 and "No space left on device" in err[0] and f"{disk}/run/{file}" in err[0], proc.stderr
    assert "rc=2" in proc.stdout and '"status": "failed"' in proc.stdout
    assert ".tmp" not in proc.stdout and ".part" not in proc.stdout and "summary.json\n" not in proc.stdout


@pytest.mark.skipif(not _unshare_works(), reason="needs unshare -rm (user + mount namespaces) to mount a tmpfs")
def test_a_read_only_mount_is_one_line_for_runs_and_campaigns(tmp_path) -> None:
    cfg = _config(tmp_path)
    campaign = tmp_path / "campaign.yaml"
    campaign.write_text(yaml.safe_dump({"name": "ro", "base": cfg.name, "sweep": {"policies": ["myopic"], "seeds": 1}}))
    disk = tmp_path / "disk"
    disk.mkdir()
    script = (f"mount -t tmpfs -o ro tmpfs {disk} && "
              f"{sys.executable} -m sim.cli run {cfg} --out {disk}/run; echo rc=$?; "
              f"{sys.executable} -m sim.cli campaign {campaign} --out {disk}/campaign --workers 1; echo rc=$?")
    proc = _in_namespace(script)
    err = [line for line in proc.stderr.splitlines() if line.strip()]
    assert err == [f"cislunar: error: {disk}/run: Read-only file system",
                   f"cislunar: error: {disk}/campaign: Read-only file system"], proc.stderr
    assert proc.stdout.split() == ["rc=2", "rc=2"]


# ----------------------------------------------------------------------------- run-folder lifecycle


def test_manifest_is_written_last_and_says_complete(tmp_path, monkeypatch) -> None:
    order: list[str] = []
    real = runfolder.write_bytes_atomic

    def spy(path: Path, data: bytes) -> None:
        order.append(Path(path).name)
        real(path, data)

    monkeypatch.setattr(runfolder, "write_bytes_atomic", spy)
    out = tmp_path / "out"
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(out)]) == 0
    assert order[0] == "config.yaml" and order[1] == "manifest.json" and order[-1] == "manifest.json"
    assert order.index("summary.json") < len(order) - 1
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "complete" and "process" not in manifest


def test_an_interrupt_met_inside_string_compiled_code_still_exits_130_under_python_m(tmp_path) -> None:
    # A KeyboardInterrupt that surfaces inside exec/eval of a string (dataclasses do that while a lazy
    # import runs) makes CPython end a ``python -m`` process by SIGINT unless the command clears the mark.
    (tmp_path / "interrupted_command.py").write_text(
        "import sys\n"
        "from sim import cli\n"
        "build = cli.build_parser\n"
        "def parser():\n"
        "    p = build()\n"
        "    p._subparsers._group_actions[0].choices['run'].set_defaults(\n"
        "        handler=lambda args: exec('raise KeyboardInterrupt'))\n"
        "    return p\n"
        "cli.build_parser = parser\n"
        "sys.exit(cli.main(['run', 'unread.yaml']))\n"
    )
    env = os.environ | {"PYTHONPATH": os.pathsep.join([str(ROOT), str(tmp_path)])}
    proc = subprocess.run([sys.executable, "-m", "interrupted_command"], cwd=tmp_path, env=env, check=False,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip() == "cislunar: interrupted"


def test_sigterm_in_a_real_process_is_handled_like_ctrl_c(tmp_path) -> None:
    cfg = _config(tmp_path, {"run.duration_days": 300.0, "planner.policy": "predictive-max"})  # minutes even batched: stopped early
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "run", str(cfg), "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and runfolder.folder_state(out) != "running":
            time.sleep(0.1)
        running = json.loads((out / "manifest.json").read_text())
        assert running["process"]["pid"] == proc.pid
        time.sleep(1.5)
        assert proc.poll() is None
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
    finally:
        proc.kill()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted" in err.strip().splitlines()[-1]
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "interrupted" and "process" not in manifest


def _interrupt_lost_in_an_extension_import(*args, **kwargs):
    """What SIGTERM during heyoka's or highspy's module initialisation leaves: the interrupt is printed and
    an ImportError reaches the caller."""
    try:
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    except KeyboardInterrupt:
        raise ImportError("initialization failed") from None
    raise AssertionError("SIGTERM did not interrupt")


def test_an_interrupt_a_library_swallowed_still_stops_the_run(tmp_path, capsys, monkeypatch) -> None:
    import sim.api

    real = sim.api.build_scenario

    def build_swallowing_an_interrupt(*args, **kwargs):
        # what an optional import does with the ImportError an interrupt left: takes it for a missing package
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            pass
        return real(*args, **kwargs)

    monkeypatch.setattr(sim.api, "build_scenario", build_swallowing_an_interrupt)
    out = tmp_path / "out"
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err.strip().splitlines()[-1]
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"


def test_an_error_left_by_an_interrupt_is_read_as_the_interrupt(tmp_path, capsys, monkeypatch) -> None:
    import sim.api

    monkeypatch.setattr(sim.api, "build_scenario", _interrupt_lost_in_an_extension_import)
    out = tmp_path / "out"
    before = [signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)]
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(out)]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"cislunar: interrupted; {out} is incomplete (manifest.json: interrupted)"]
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"
    assert [signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)] == before


def test_a_signal_the_process_ignores_stays_ignored_during_a_command() -> None:
    from sim.commands import interrupts

    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with interrupts.interruptible():
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            assert signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_an_error_after_an_interrupt_outside_a_run_folder_exits_130(tmp_path, capsys, monkeypatch) -> None:
    import sim.campaign.spec

    monkeypatch.setattr(sim.campaign.spec, "load_campaign", _interrupt_lost_in_an_extension_import)
    assert cli.main(["campaign", str(tmp_path / "unread.yaml")]) == 130
    assert capsys.readouterr().err.strip() == "cislunar: interrupted"


def test_a_running_folder_of_a_dead_process_is_stale(tmp_path) -> None:
    dead = subprocess.Popen(["true"])
    dead.wait()
    data = runfolder.manifest(seed=0, policy="myopic", config_source=None, status="running")
    for pid, beat, expected in ((dead.pid, time.time(), "stale"), (os.getpid(), time.time(), "running"),
                                (os.getpid(), time.time() - runfolder.STALE_AFTER_S - 1, "stale")):
        folder = tmp_path / f"{pid}-{expected}-{int(beat)}"
        folder.mkdir()
        process = {"pid": pid, "host": os.uname().nodename, "heartbeat_unix": beat}
        (folder / "manifest.json").write_text(json.dumps(data | {"process": process}))
        assert runfolder.folder_state(folder) == expected
        if expected == "running":
            with pytest.raises(cli.UserError, match="a live run is writing this folder"):
                runfolder.prepare_run_dir(folder, force=True)
        else:
            with pytest.raises(cli.UserError, match="it holds a stale run"):
                runfolder.prepare_run_dir(folder, force=False)


def test_heartbeat_refreshes_and_finish_stops_it(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(runfolder, "HEARTBEAT_S", 0.05)
    with runfolder.Heartbeat(tmp_path, {"seed": 0}) as beat:
        first = json.loads((tmp_path / "manifest.json").read_text())["process"]["heartbeat_unix"]
        time.sleep(0.4)
        later = json.loads((tmp_path / "manifest.json").read_text())["process"]["heartbeat_unix"]
        beat.finish("complete")
    time.sleep(0.2)
    assert later > first
    assert json.loads((tmp_path / "manifest.json").read_text()) == {"seed": 0, "status": "complete"}


def test_force_starts_from_an_empty_folder_and_only_replaces_run_folders(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"status": "complete"}))
    for name in ("recording.rrd", "orbits.png", "summary.json"):
        (out / name).write_text("old")
    (out / "sub").mkdir()
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(out), "--force"]) == 0
    names = {p.name for p in out.iterdir()}
    assert "recording.rrd" not in names and "orbits.png" not in names and "sub" not in names
    assert json.loads((out / "summary.json").read_text()) != "old"
    other = tmp_path / "notes"
    other.mkdir()
    (other / "thesis.tex").write_text("precious")
    capsys.readouterr()
    assert cli.main(["run", str(_config(tmp_path)), "--out", str(other), "--force"]) == 2
    assert "not a run folder" in _one_line(capsys) and (other / "thesis.tex").read_text() == "precious"


# ----------------------------------------------------------------------------- campaign store


def _fake_campaign(tmp_path: Path, seeds: int = 3, sleep_s: float = 0.0) -> Path:
    base = {"fake": {"sleep_s": sleep_s, "offset": 0.0, "fail_policies": []}}
    (tmp_path / "base.yaml").write_text(yaml.safe_dump(base))
    doc = {"name": "c", "base": "base.yaml", "seed": 7, "runner": "campaign_fakes:fake_run",
           "sweep": {"policies": ["myopic", "predictive-max"], "seeds": seeds}}
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_corrupt_summaries_and_records_are_redone_with_a_warning(tmp_path, capsys) -> None:
    camp, out = _fake_campaign(tmp_path), tmp_path / "out"
    assert cli.main(["campaign", str(camp), "--out", str(out), "--workers", "1"]) == 0
    (out / "myopic__s000" / "summary.json").write_text("{not json")
    (out / "myopic__s001" / "summary.json").write_text("[1, 2]")
    (out / "myopic__s002" / "summary.json").write_text("{}")
    (out / "predictive-max__s000" / "run.json").write_text("garbage")
    capsys.readouterr()
    assert cli.main(["campaign", str(camp), "--out", str(out), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    for folder, why in (("myopic__s000", "summary.json: not valid JSON"), ("myopic__s001", "summary.json: not a JSON object"),
                        ("myopic__s002", "summary.json: no 'targets' mapping"), ("predictive-max__s000", "run.json: not valid JSON")):
        assert f"warning: {out / folder}/{why}" in err
    assert "4 to run" in err
    assert all(json.loads((out / r / "summary.json").read_text()).get("targets")
               for r in ("myopic__s000", "myopic__s001", "myopic__s002"))


def test_compare_names_each_excluded_run_and_counts_only_the_statistics(tmp_path, capsys) -> None:
    camp, out = _fake_campaign(tmp_path, seeds=4), tmp_path / "out"
    assert cli.main(["campaign", str(camp), "--out", str(out), "--workers", "1"]) == 0
    (out / "myopic__s000" / "summary.json").write_text("{not json")
    (out / "myopic__s001" / "summary.json").write_text("[1, 2]")
    summary = json.loads((out / "predictive-max__s003" / "summary.json").read_text())
    summary["overall"]["worst_pos_sigma_km"] = float("nan")
    (out / "predictive-max__s003" / "summary.json").write_text(json.dumps(summary))
    capsys.readouterr()
    assert cli.main(["compare", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "6 finished runs, 0 failed, 2 excluded" in text
    assert "- myopic__s000: summary.json not valid JSON" in text and "- myopic__s001: summary.json not a JSON object" in text
    worst = text[text.index("`worst_pos_sigma_km`"):text.index("`mean_pos_sigma_km`")]
    assert "Not in n (1): predictive-max__s003 (nan)" in worst
    assert "| myopic | 2 |" in worst and "| predictive-max | 3 |" in worst


def test_a_full_disk_while_committing_a_run_removes_its_partial_folder(tmp_path, monkeypatch) -> None:
    from sim.campaign import store
    from sim.campaign.spec import CampaignSpec, expand
    from sim.campaign.worker import execute_task

    spec = CampaignSpec.model_validate({"base": {"fake": {}}, "runner": "campaign_fakes:fake_run",
                                        "sweep": {"policies": ["myopic"], "seeds": 1}})
    run = expand(spec, spec.base)[0]
    outcome = execute_task(spec.runner, run)
    real = Path.write_bytes

    def full(self: Path, data: bytes) -> int:
        if self.name == "metrics.csv":
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(Path, "write_bytes", full)
    with pytest.raises(OSError, match="No space left on device") as caught:
        store.commit_outcome(tmp_path, run, outcome)
    assert caught.value.filename.endswith("metrics.csv")
    assert list((tmp_path / store.PARTIAL_DIR).iterdir()) == [] and not (tmp_path / run.run_id).exists()


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_pool_workers_end_with_a_killed_parent_and_remove_their_temp_folders(tmp_path) -> None:
    camp, out = _fake_campaign(tmp_path, seeds=2, sleep_s=60.0), tmp_path / "out"
    temp = tmp_path / "tmp"
    temp.mkdir()
    env = dict(os.environ, TMPDIR=str(temp))
    proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "campaign", str(camp), "--out", str(out), "--workers", "2"],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    workers: list[int] = []
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and len(list(temp.glob("cislunar-*"))) < 2:
            time.sleep(0.2)
        workers = [k for k in _children(proc.pid) if "multiprocessing" in Path(f"/proc/{k}/cmdline").read_text()
                   and "resource_tracker" not in Path(f"/proc/{k}/cmdline").read_text()]
        assert len(workers) == 2 and len(list(temp.glob("cislunar-*"))) == 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        assert not any(_alive(w) for w in workers)
        assert list(temp.glob("cislunar-*")) == []
    finally:
        for pid in workers:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def test_orphan_temp_folders_of_dead_workers_are_removed(tmp_path) -> None:
    from sim.campaign.worker import remove_orphan_folders

    dead = subprocess.Popen(["true"])
    dead.wait()
    orphan = tmp_path / f"cislunar-myopic__s000-pid{dead.pid}-abc123"
    live = tmp_path / f"cislunar-myopic__s001-pid{os.getpid()}-def456"
    other = tmp_path / "cislunar-unrelated"
    for folder in (orphan, live, other):
        (folder / "run").mkdir(parents=True)
    remove_orphan_folders(tmp_path)
    assert not orphan.exists() and live.exists() and other.exists()


def test_address_is_validated_before_anything_is_written(tmp_path, capsys) -> None:
    camp, out = _fake_campaign(tmp_path), tmp_path / "out"
    assert cli.main(["campaign", str(camp), "--out", str(out), "--executor", "dask", "--address", "notahost"]) == 2
    assert "--address: 'notahost' is not a scheduler address" in _one_line(capsys)
    assert cli.main(["campaign", str(camp), "--out", str(out), "--address", "127.0.0.1:8786"]) == 2
    assert "only with --executor dask" in _one_line(capsys)
    assert not out.exists()


# ----------------------------------------------------------------------------- messages


def test_the_messages_the_issue_found_wrong(tmp_path, capsys) -> None:
    from sim.campaign.spec import CampaignSpec, expand

    spec = CampaignSpec.model_validate({"base": {"fake": {"angle": 0}}, "runner": "campaign_fakes:fake_run",
                                        "sweep": {"policies": ["myopic"], "seeds": 1,
                                                  "grid": {"fake.angle": [30, -30]}}})
    assert [r.grid_label for r in expand(spec, spec.base)] == ["fake.angle=30", "fake.angle=-30"]
    twice = CampaignSpec.model_validate({"base": {"fake": {"angle": 0}}, "runner": "campaign_fakes:fake_run",
                                         "sweep": {"policies": ["myopic"], "seeds": 1, "grid": {"fake.angle": [30, 30]}}})
    with pytest.raises(cli.UserError, match="lists 30 twice"):
        expand(twice, twice.base)
    typo = tmp_path / "typo.yaml"
    typo.write_text(yaml.safe_dump({"base": {"fake": {}}, "swept": {"policies": ["myopic"], "seeds": 1}}))
    assert cli.main(["campaign", str(typo)]) == 2
    assert "unknown key 'swept'; did you mean 'sweep'?" in _one_line(capsys)
    help_text = subprocess.run([sys.executable, "-m", "sim.cli", "compare", "--help"], cwd=ROOT, capture_output=True,
                               text=True, timeout=60).stdout
    assert "95% CI" in help_text and "%%" not in help_text


def test_a_loop_interrupted_before_its_first_window_has_an_empty_result() -> None:
    """Ctrl-C or SIGTERM during the first window: an empty, interrupted result, not a crash."""
    import numpy as np

    from sim.loop.result import History

    result = History(2, 3, 10).result(np.zeros((3, 6, 6)), {}, True, None)
    assert result.steps_done == 0 and result.interrupted and result.means.shape == (3, 0, 6)


def test_a_catalog_orbit_passing_inside_the_moon_is_a_warning_not_a_refusal() -> None:
    """The paper's L1 halo (catalog target 4) passes ~1019 km from the Moon's centre in the point-mass CR3BP:
    the scenario builds, with one warning line naming the target."""
    from sim.api import build_scenario, config_from_dict

    data = {"scenario": {"observers": [1], "targets": [4]}, "run": {"duration_days": 28.0},
            "planner": {"policy": "round-robin", "window_steps": 10, "execute_steps": 5}}
    scenario = build_scenario(config_from_dict(data))
    assert len(scenario.warnings) == 1
    note = scenario.warnings[0]
    assert "scenario.targets[0] (id 4)" in note and "the Moon" in note and "\n" not in note
