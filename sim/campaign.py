"""Monte Carlo campaigns: a base run config swept over policies, seeds and a parameter grid.

A campaign YAML holds a base run config (inline or by path), optional ``overrides`` applied to
every run, and a ``sweep`` of policies, a number of Monte Carlo seeds and an optional grid over
dotted config paths::

    name: paper                      # default: the file stem
    base: paper.yaml                 # path (relative to this file) or an inline mapping
    seed: 2024                       # campaign seed: entropy of the numpy SeedSequence
    overrides: {run.duration_days: 0.25}
    sweep:
      policies: [myopic, predictive-max, predictive-maxmin]
      seeds: 20
      grid:                          # optional; cartesian product, YAML order
        sensor.sigma_arcsec: [1, 5]  # a list of values ...
        scenario.observers:          # ... or a mapping label -> value
          three: [a, b, c]
          two: [a, b]
    output: runs/paper               # default: runs/<name>

:func:`expand` turns it into one :class:`RunSpec` per (policy, grid point, seed index). Seed index
``i`` gets the integer seed of ``SeedSequence(seed).spawn(...)[i]``, the same for every policy and
grid point, so runs with one seed index share truth and noise draws (paired comparison); adding seeds
later keeps the existing ones. Run ids are ``<policy>__<grid-label>__s<iii>`` (no grid label
without a grid) and depend only on the sweep entries, never on their count.

:func:`run_campaign` executes the pending runs through :mod:`sim.executors` and writes each one
under ``<output>/<run-id>/`` atomically (assembled in ``.partial/`` and renamed into place), so a
killed campaign loses only the runs in flight and a rerun skips the finished ones. A finished run
has ``summary.json``; a failed run has ``failed.json`` (error and traceback) and is retried by the
next invocation. ``index.csv`` lists every run with its status.
"""

from __future__ import annotations

import copy
import csv
import fcntl
import hashlib
import importlib
import io
import itertools
import json
import os
import re
import shutil
import sys
import time
import traceback
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, TextIO

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, Strict, field_validator

from sim.config import load_yaml_model, read_yaml
from sim.errors import UserError

RunFunction = Callable[[dict, int, str, Path], dict]
"""``run(config, seed, policy, out_dir) -> summary``: writes one run's files into ``out_dir``."""

DEFAULT_RUNNER = "sim.campaign:execute_run"
RUN_FILE = "run.json"
RUN_CONFIG_FILE = "run-config.yaml"
SUMMARY_FILE = "summary.json"
FAILED_FILE = "failed.json"
INDEX_FILE = "index.csv"
MANIFEST_FILE = "campaign.json"
PARTIAL_DIR = ".partial"
LOCK_FILE = ".lock"
INDEX_EVERY_S = 1.0
"""Rewrite ``index.csv`` at most this often while running (and once at the end)."""
INDEX_COLUMNS = ("run_id", "policy", "grid", "seed_index", "seed", "status", "wall_s", "error")


class SweepSpec(BaseModel):
    """What varies between runs."""

    model_config = ConfigDict(extra="forbid")

    policies: list[str] = Field(description="Policy ids, each run with every seed and grid point.")
    seeds: Annotated[int, Strict()] = Field(description="Number of Monte Carlo seeds (> 0).")
    grid: dict[str, list[Any] | dict[str, Any]] = Field(
        default_factory=dict,
        description="Dotted config path -> list of values, or mapping label -> value.",
    )

    @field_validator("policies")
    @classmethod
    def _policies_nonempty(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("empty sweep: list at least one policy id, e.g. [myopic]")
        if len(set(value)) != len(value):
            raise ValueError(f"policy ids repeat in {value}; list each once")
        return value

    @field_validator("seeds")
    @classmethod
    def _seeds_positive(cls, value: int) -> int:
        if value <= 0:
            raise ValueError("must be a positive number of Monte Carlo seeds")
        return value

    @field_validator("grid")
    @classmethod
    def _grid_nonempty(cls, value: dict[str, list | dict]) -> dict[str, list | dict]:
        for path, values in value.items():
            if len(values) == 0:
                raise ValueError(f"empty sweep: grid entry {path!r} has no values; give at least one")
        return value


class CampaignSpec(BaseModel):
    """A campaign file (see the module docstring)."""

    model_config = ConfigDict(extra="forbid")

    name: str | None = Field(default=None, description="Campaign name; default: the file stem.")
    base: str | dict[str, Any] = Field(description="Base run config: a path or an inline mapping.")
    seed: Annotated[int, Strict()] = Field(default=0, ge=0, description="Campaign seed (>= 0).")
    overrides: dict[str, Any] = Field(default_factory=dict, description="Dotted path -> value, all runs.")
    sweep: SweepSpec = Field(description="Policies, seeds and grid.")
    output: str | None = Field(default=None, description="Campaign folder; default runs/<name>.")
    runner: str = Field(default=DEFAULT_RUNNER, description="Run function as 'module:function'.")

    @field_validator("name")
    @classmethod
    def _name_is_slug(cls, value: str | None) -> str | None:
        if value is not None and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", value):
            raise ValueError(f"{value!r} is not a folder name; use letters, digits, '.', '_', '-'")
        return value


@dataclass(frozen=True)
class RunSpec:
    """One run of a campaign: the config to run, with which policy and seed.

    ``grid`` maps each grid path to its label (the value itself for scalars); ``config`` is the base
    config with the overrides and this grid point applied, before the policy is set.
    """

    run_id: str
    policy: str
    seed_index: int
    seed: int
    grid_label: str
    grid: dict[str, str] = field(hash=False)
    config: dict[str, Any] = field(hash=False)

    def fingerprint(self) -> str:
        """Hash of what determines the run's result (config, policy, seed)."""
        blob = json.dumps([self.config, self.policy, self.seed], sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def record(self) -> dict[str, Any]:
        """The ``run.json`` content: enough to replay the run alone."""
        return {
            "run_id": self.run_id,
            "policy": self.policy,
            "seed_index": self.seed_index,
            "seed": self.seed,
            "grid_label": self.grid_label,
            "grid": self.grid,
            "fingerprint": self.fingerprint(),
            "replay": f"cislunar run {RUN_CONFIG_FILE} --seed {self.seed} --policy {self.policy}",
        }


@dataclass(frozen=True)
class Campaign:
    """An expanded campaign: its folder, run function and runs in a stable order."""

    name: str
    root: Path
    runner: str
    seed: int
    runs: tuple[RunSpec, ...]
    source: dict[str, Any] = field(hash=False)


@dataclass(frozen=True)
class RunOutcome:
    """What a worker returns: the run's files (relative path -> bytes) or its error."""

    run_id: str
    ok: bool
    files: dict[str, bytes] = field(hash=False)
    error: str | None
    traceback: str | None
    wall_s: float


# ----------------------------------------------------------------------------- loading, expansion


def load_campaign(path: str | Path, output: str | Path | None = None) -> Campaign:
    """Read, validate and expand a campaign file; ``output`` overrides its output folder.

    Raises UserError (one line naming the file and field) on any bad input.
    """
    path = Path(path)
    spec = load_yaml_model(path, CampaignSpec, "campaign keys (name, base, seed, overrides, sweep, ...)")
    if isinstance(spec.base, str):
        base_path = (path.parent / spec.base).resolve()
        base = read_yaml(base_path)
        if not isinstance(base, dict):
            raise UserError(f"{path}: base: {base_path} does not hold a run config mapping")
    else:
        base_path, base = None, spec.base
    name = spec.name or path.stem
    root = Path(output) if output is not None else Path(spec.output or Path("runs") / name)
    runs = expand(spec, base, where=str(path))
    source = {"file": str(path), "spec": spec.model_dump(), "base": base,
              "base_path": str(base_path) if base_path else None}
    return Campaign(name=name, root=root, runner=spec.runner, seed=spec.seed, runs=runs, source=source)


def expand(spec: CampaignSpec, base: dict[str, Any], where: str = "campaign") -> tuple[RunSpec, ...]:
    """The campaign's runs: policies x grid points x seed indices, in that nesting order.

    Every dotted path (overrides and grid) must exist in the base config or, with the default
    runner, in the run-config schema; otherwise UserError names the path.
    """
    for kind, paths in (("overrides", spec.overrides), ("sweep.grid", spec.sweep.grid)):
        _check_paths(base, list(paths), spec.runner, f"{where}: {kind}")
    common = copy.deepcopy(base)
    for dotted, value in spec.overrides.items():
        _set_path(common, dotted, value)
    seeds = _run_seeds(spec.seed, spec.sweep.seeds)
    axes = [_grid_axis(dotted, values) for dotted, values in spec.sweep.grid.items()]
    runs: list[RunSpec] = []
    for policy in spec.sweep.policies:
        for point in itertools.product(*axes) if axes else [()]:
            config = copy.deepcopy(common)
            for dotted, _, value in point:
                _set_path(config, dotted, copy.deepcopy(value))
            grid = {dotted: label for dotted, label, _ in point}
            label = "_".join(f"{dotted}={label}" for dotted, label, _ in point)
            for index, seed in enumerate(seeds):
                run_id = "__".join(p for p in (_slug(policy), label, f"s{index:03d}") if p)
                runs.append(RunSpec(run_id, policy, index, seed, label, grid, config))
    if spec.runner == DEFAULT_RUNNER:
        _validate_with_schema(runs, where)
    return tuple(runs)


def _check_paths(base: dict[str, Any], paths: list[str], runner: str, where: str) -> None:
    """Each dotted path must exist in the base config or, with the default runner, in the schema."""
    known = set(_dotted_paths(base))
    for dotted in paths:
        if dotted in known:
            continue
        if runner == DEFAULT_RUNNER:
            from sim import config as run_config

            run_config.apply_overrides(base, {dotted: None}, source=where)
            continue
        raise UserError(f"{where}: unknown config path {dotted!r}; valid paths include "
                        f"{_path_hint(dotted, known)}")


def _run_seeds(campaign_seed: int, count: int) -> list[int]:
    """Integer run seeds: child ``i`` of ``SeedSequence(campaign_seed)`` as a uint32."""
    children = np.random.SeedSequence(campaign_seed).spawn(count)
    return [int(child.generate_state(1, dtype=np.uint32)[0]) for child in children]


def _grid_axis(dotted: str, values: list | dict) -> list[tuple[str, str, Any]]:
    """(path, label, value) per grid value; labels from mapping keys, scalars or a content hash."""
    if isinstance(values, dict):
        items = [(_slug(str(key)), value) for key, value in values.items()]
    else:
        items = [(_value_label(value), value) for value in values]
    labels = [label for label, _ in items]
    if len(set(labels)) != len(labels):
        raise UserError(f"sweep.grid: {dotted!r} has repeated values {labels}; list each once")
    return [(dotted, label, value) for label, value in items]


def _value_label(value: Any) -> str:
    if isinstance(value, bool | int | float | str) and len(str(value)) <= 24:
        return _slug(str(value))
    blob = json.dumps(value, sort_keys=True, default=str)
    return "h" + hashlib.sha1(blob.encode()).hexdigest()[:8]


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", text).strip("-") or "x"


def _dotted_paths(tree: Any, prefix: str = "") -> Iterator[str]:
    if isinstance(tree, dict):
        for key, value in tree.items():
            path = f"{prefix}{key}"
            yield path
            yield from _dotted_paths(value, path + ".")
    elif isinstance(tree, list):
        for index, value in enumerate(tree):
            path = f"{prefix}{index}"
            yield path
            yield from _dotted_paths(value, path + ".")


def _path_hint(dotted: str, known: set[str]) -> str:
    head = dotted.rsplit(".", 1)[0] + "." if "." in dotted else ""
    near = sorted(p for p in known if p.startswith(head) and p.count(".") == dotted.count("."))
    near = near or sorted(p for p in known if "." not in p)
    return ", ".join(near[:8]) + (", ..." if len(near) > 8 else "")


def _set_path(tree: dict[str, Any], dotted: str, value: Any) -> None:
    """Set ``tree[a][b][c] = value`` for ``a.b.c`` (integer segments index lists)."""
    *parents, last = dotted.split(".")
    node: Any = tree
    for key in parents:
        if isinstance(node, list):
            node = node[int(key)]
        else:
            node = node.setdefault(key, {})
    if isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value


# ----------------------------------------------------------------------------- the default runner


def execute_run(config: dict[str, Any], seed: int, policy: str, out_dir: Path) -> dict[str, Any]:
    """Run one closed-loop simulation (:func:`sim.api.execute_run`) into ``out_dir``; returns its summary."""
    from sim import api

    return api.execute_run(config, seed, policy, out_dir)


def _validate_with_schema(runs: Iterable[RunSpec], where: str) -> None:
    """Validate each (policy, grid point) config with the run-config schema before any run starts."""
    from sim import config as run_config

    seen: set[tuple[str, str]] = set()
    for run in runs:
        if (run.policy, run.grid_label) in seen:
            continue
        seen.add((run.policy, run.grid_label))
        config = run_config.apply_overrides(run.config, {"planner.policy": run.policy, "run.seed": run.seed},
                                            source=where)
        run_config.config_from_dict(config, source=f"{where} [{run.run_id}]")


# ----------------------------------------------------------------------------- one run (worker side)


def resolve_runner(ref: str) -> RunFunction:
    """The function named by ``'module:function'``."""
    module_name, _, attr = ref.partition(":")
    try:
        fn = getattr(importlib.import_module(module_name), attr)
    except (ImportError, AttributeError) as exc:
        raise UserError(f"runner: cannot import {ref!r} ({exc}); give 'module:function'") from None
    if not callable(fn):
        raise UserError(f"runner: {ref!r} is not a function")
    return fn


def execute_task(runner: str, run: RunSpec) -> RunOutcome:
    """Run one campaign run in a private temporary folder; never raises.

    Returns the files the run function wrote (so the client, not the worker, writes the campaign
    folder: no shared filesystem needed on a cluster) or the error with its traceback.
    """
    import tempfile

    start = time.perf_counter()
    try:
        fn = resolve_runner(runner)
        with tempfile.TemporaryDirectory(prefix=f"cislunar-{run.run_id[:40]}-") as tmp:
            out_dir = Path(tmp) / "run"
            out_dir.mkdir()
            summary = fn(copy.deepcopy(run.config), run.seed, run.policy, out_dir)
            files = {p.relative_to(out_dir).as_posix(): p.read_bytes()
                     for p in sorted(out_dir.rglob("*")) if p.is_file()}
        if SUMMARY_FILE not in files:
            if not isinstance(summary, dict):
                raise RuntimeError(f"run function wrote no {SUMMARY_FILE} and returned {type(summary)}")
            files[SUMMARY_FILE] = (json.dumps(summary, indent=2, sort_keys=True) + "\n").encode()
        return RunOutcome(run.run_id, True, files, None, None, time.perf_counter() - start)
    except BaseException as exc:  # noqa: BLE001 - a failing run must not stop the campaign
        if isinstance(exc, KeyboardInterrupt):
            raise
        message = f"{type(exc).__name__}: {exc}".replace("\n", " ")
        return RunOutcome(run.run_id, False, {}, message, traceback.format_exc(),
                          time.perf_counter() - start)


def failed_outcome(run: RunSpec, exc: BaseException) -> RunOutcome:
    """An outcome for a run whose worker died (the exception came from the executor)."""
    message = f"{type(exc).__name__}: {exc}".replace("\n", " ")
    tb = "".join(traceback.format_exception(exc))
    return RunOutcome(run.run_id, False, {}, f"worker lost: {message}", tb, 0.0)


# ----------------------------------------------------------------------------- the campaign folder


def run_status(root: Path, run: RunSpec) -> str:
    """``done``, ``failed`` or ``pending`` from the files in ``root/<run-id>``.

    Raises UserError when a finished run was made from a different config, policy or seed.
    """
    folder = root / run.run_id
    if (folder / SUMMARY_FILE).is_file():
        record = folder / RUN_FILE
        stored = json.loads(record.read_text()).get("fingerprint") if record.is_file() else None
        if stored != run.fingerprint():
            raise UserError(f"{folder}: this finished run was made from a different config; "
                            "use another output folder (--out) or remove the old runs")
        return "done"
    if (folder / FAILED_FILE).is_file():
        return "failed"
    return "pending"


def commit_outcome(root: Path, run: RunSpec, outcome: RunOutcome) -> str:
    """Write a run's folder atomically; returns its status (``done`` or ``failed``).

    The folder is assembled under ``.partial/`` and renamed to ``root/<run-id>``; an earlier
    failed attempt is moved aside first, so at every instant the run folder is complete or absent.
    """
    partial = root / PARTIAL_DIR
    partial.mkdir(parents=True, exist_ok=True)
    tmp = partial / f"{run.run_id}.{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    for rel, data in outcome.files.items():
        target = tmp / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)
    record = run.record() | {"status": "done" if outcome.ok else "failed",
                             "wall_s": round(outcome.wall_s, 3)}
    (tmp / RUN_FILE).write_text(json.dumps(record, indent=2) + "\n")
    (tmp / RUN_CONFIG_FILE).write_text(yaml.safe_dump(run.config, sort_keys=False))
    if not outcome.ok:
        failure = {"run_id": run.run_id, "error": outcome.error, "traceback": outcome.traceback}
        (tmp / FAILED_FILE).write_text(json.dumps(failure, indent=2) + "\n")
    final = root / run.run_id
    if final.exists():
        trash = partial / f"old-{run.run_id}.{uuid.uuid4().hex[:8]}"
        os.replace(final, trash)
        os.replace(tmp, final)
        shutil.rmtree(trash)
    else:
        os.replace(tmp, final)
    return record["status"]


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary sibling and a rename."""
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def write_index(root: Path, runs: Iterable[RunSpec], status: Mapping[str, str],
                wall: Mapping[str, float], errors: Mapping[str, str]) -> None:
    """``index.csv``: one row per run with its status, wall time and error."""
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(INDEX_COLUMNS)
    for run in runs:
        wall_s = wall.get(run.run_id)
        writer.writerow([run.run_id, run.policy, run.grid_label, run.seed_index, run.seed,
                         status[run.run_id], "" if wall_s is None else f"{wall_s:.3f}",
                         errors.get(run.run_id, "")])
    write_atomic(root / INDEX_FILE, buf.getvalue())


class _FolderLock:
    """An exclusive ``flock`` on ``root/.lock``: one campaign process per folder."""

    def __init__(self, root: Path) -> None:
        self.path = root / LOCK_FILE
        self.handle: TextIO | None = None

    def __enter__(self) -> _FolderLock:
        self.handle = open(self.path, "w")  # noqa: SIM115 - held for the campaign's lifetime
        try:
            fcntl.flock(self.handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self.handle.close()
            raise UserError(f"{self.path.parent}: another campaign process is writing this "
                            "folder; wait for it or use another --out") from None
        return self

    def __exit__(self, *exc: object) -> None:
        assert self.handle is not None
        fcntl.flock(self.handle, fcntl.LOCK_UN)
        self.handle.close()


# ----------------------------------------------------------------------------- progress


class Progress:
    """Runs done, failed and ETA on a stream: one rewritten line on a terminal, else one per run."""

    def __init__(self, total: int, skipped: int, stream: TextIO) -> None:
        self.total, self.skipped, self.stream = total, skipped, stream
        self.done = self.failed = 0
        self.start = time.monotonic()
        self.tty = stream.isatty()

    def update(self, run_id: str, status: str, wall_s: float) -> None:
        """Account one finished run and redraw."""
        if status == "done":
            self.done += 1
        else:
            self.failed += 1
        finished = self.done + self.failed
        left = self.total - self.skipped - finished
        elapsed = time.monotonic() - self.start
        eta = _duration(elapsed / finished * left) if finished else "?"
        line = (f"[{self.skipped + finished}/{self.total}] done {self.skipped + self.done}, "
                f"failed {self.failed} | elapsed {_duration(elapsed)} | ETA {eta} | "
                f"{run_id} {status} {wall_s:.1f}s")
        if self.tty:
            self.stream.write("\r\033[K" + line + ("\n" if left == 0 else ""))
        else:
            self.stream.write(line + "\n")
        self.stream.flush()


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return f"{seconds // 3600}h{seconds % 3600 // 60:02d}m" if seconds >= 3600 else \
        f"{seconds // 60}m{seconds % 60:02d}s"


# ----------------------------------------------------------------------------- the driver


@dataclass(frozen=True)
class CampaignResult:
    """Counts after a campaign invocation; ``failed`` maps run id -> error."""

    root: Path
    total: int
    skipped: int
    done: int
    failed: dict[str, str]


def run_campaign(campaign: Campaign, executor: str = "local", workers: int = 1,
                 address: str | None = None, stream: TextIO | None = None) -> CampaignResult:
    """Run every pending or failed run of ``campaign``; finished runs are skipped.

    ``executor`` is ``local`` (a process pool of ``workers``) or ``dask`` (a LocalCluster of
    ``workers`` single-threaded workers, or the scheduler at ``address``). Must be called from the
    program's main (the executors start processes). Progress goes to ``stream`` (stderr).
    """
    from sim import executors

    executors.require(executor)
    stream = stream if stream is not None else sys.stderr
    root = campaign.root
    root.mkdir(parents=True, exist_ok=True)
    with _FolderLock(root):
        shutil.rmtree(root / PARTIAL_DIR, ignore_errors=True)
        status = {run.run_id: run_status(root, run) for run in campaign.runs}
        errors: dict[str, str] = {}
        wall: dict[str, float] = {}
        for run in campaign.runs:
            if status[run.run_id] != "pending":
                record = json.loads((root / run.run_id / RUN_FILE).read_text())
                wall[run.run_id] = float(record.get("wall_s", 0.0))
            if status[run.run_id] == "failed":
                failure = json.loads((root / run.run_id / FAILED_FILE).read_text())
                errors[run.run_id] = str(failure.get("error"))
        manifest = {"name": campaign.name, "seed": campaign.seed, "runner": campaign.runner,
                    "runs": [run.run_id for run in campaign.runs], **campaign.source}
        write_atomic(root / MANIFEST_FILE, json.dumps(manifest, indent=2, default=str) + "\n")
        todo = [run for run in campaign.runs if status[run.run_id] != "done"]
        skipped = len(campaign.runs) - len(todo)
        write_index(root, campaign.runs, status, wall, errors)
        stream.write(f"campaign {campaign.name}: {len(campaign.runs)} runs, {skipped} finished "
                     f"already, {len(todo)} to run on {executor} x{workers} -> {root}\n")
        progress = Progress(len(campaign.runs), skipped, stream)
        by_id = {run.run_id: run for run in todo}
        new_failed: dict[str, str] = {}
        last_index = time.monotonic()
        try:
            for outcome in executors.run_all(todo, campaign.runner, executor, workers, address):
                run = by_id[outcome.run_id]
                status[run.run_id] = commit_outcome(root, run, outcome)
                wall[run.run_id] = outcome.wall_s
                errors.pop(run.run_id, None)
                if not outcome.ok:
                    errors[run.run_id] = new_failed[run.run_id] = outcome.error or "unknown error"
                if time.monotonic() - last_index >= INDEX_EVERY_S:  # the run folders are the truth
                    write_index(root, campaign.runs, status, wall, errors)
                    last_index = time.monotonic()
                progress.update(run.run_id, status[run.run_id], outcome.wall_s)
        finally:
            write_index(root, campaign.runs, status, wall, errors)
        shutil.rmtree(root / PARTIAL_DIR, ignore_errors=True)
    return CampaignResult(root, len(campaign.runs), skipped, len(todo) - len(new_failed), new_failed)
