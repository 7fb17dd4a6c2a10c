"""One campaign run on a worker: resolve the run function, run it in a private folder, return its files.

The worker never writes the campaign folder: it returns the run's files as bytes, so the client
(see :mod:`sim.campaign.store`) writes them and no shared filesystem is needed on a cluster.
"""

from __future__ import annotations

import copy
import importlib
import json
import time
import traceback
from pathlib import Path
from typing import Any

from sim.campaign.spec import RunFunction, RunOutcome, RunSpec
from sim.campaign.store import SUMMARY_FILE
from sim.errors import UserError


def execute_run(config: dict[str, Any], seed: int, policy: str, out_dir: Path) -> dict[str, Any]:
    """The default run function: the raw config mapping with ``seed`` and ``policy``, one closed-loop
    run written into ``out_dir``; returns its summary."""
    from sim import api
    from sim.config.loading import apply_overrides

    data = apply_overrides(config, {"run.seed": int(seed), "planner.policy": policy})
    cfg = api.config_from_dict(data, source=f"campaign run ({policy}, seed {seed})")
    result = api.run(cfg)
    if result.interrupted:
        raise KeyboardInterrupt
    result.write(out_dir, force=True)
    return result.summary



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


