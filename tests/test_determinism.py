"""Same config and seed, same bytes: summary.json and schedule.csv of every policy's run are identical on
the local pool and on Dask while CPU hogs load the machine beside the Dask run (on purpose).

The scenario is 6 x 30 (catalog orbits at seeded random phases) for one 20-step window with a small
MIP node budget: predictive-maxmin's window stops on that budget short of its gap (~2% here), the
case where a limit measured in seconds would stop it at a load-dependent incumbent; 3 rounds of its
neighbourhood search follow (not the default 40, for time), seeded as every plan is. Planning budgets
count solver work (rounds, nodes, moves), and the shipped configs set no wall-clock cap, so every
case must hold.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim.campaign.driver import run_campaign
from sim.campaign.spec import load_campaign
from sim.orbits.catalog import load_catalog
from sim.orbits.sampling import scenario_section

ROOT = Path(__file__).resolve().parents[1]
POLICIES = ("myopic", "predictive-max", "predictive-maxmin", "random", "round-robin", "greedy-covariance")
FILES = ("summary.json", "schedule.csv")
pytestmark = pytest.mark.slow  # two campaigns of six runs, one of them on a machine loaded on purpose
HOG = "import time\nend = time.monotonic() + 600\nwhile time.monotonic() < end:\n    pass\n"


def _campaign(tmp: Path) -> Path:
    base = yaml.safe_load((ROOT / "configs" / "paper.yaml").read_text())
    base["scenario"] = scenario_section(load_catalog(), 6, 30, seed=20261216)
    (tmp / "base.yaml").write_text(yaml.safe_dump(base))
    doc = {"name": "determinism", "base": "base.yaml", "seed": 5,
           "overrides": {"run.duration_days": 0.0834, "planner.window_steps": 20, "planner.execute_steps": 20,
                         "planner.node_limit": 50, "planner.options.lns_rounds": 3,
                         "run.recording": False, "run.figures": False},
           "sweep": {"policies": list(POLICIES), "seeds": 1}}
    path = tmp / "campaign.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _files(root: Path) -> dict[str, dict[str, bytes]]:
    """Run id -> compared file -> bytes."""
    return {folder.name: {name: (folder / name).read_bytes() for name in FILES}
            for folder in sorted(root.iterdir()) if (folder / "summary.json").is_file()}


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict, dict]:
    """The campaign on the local pool (2 workers), then on Dask (2 workers) with one hog per core beside it."""
    tmp = tmp_path_factory.mktemp("determinism")
    path = _campaign(tmp)
    with open(os.devnull, "w") as quiet:
        local = run_campaign(load_campaign(path, output=tmp / "local"), "local", 2, stream=quiet)
        hogs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(os.cpu_count() or 2)]
        try:
            dask = run_campaign(load_campaign(path, output=tmp / "dask"), "dask", 2, stream=quiet)
        finally:
            for hog in hogs:
                hog.kill()
                hog.wait()
    assert local.done == dask.done == len(POLICIES) and not local.failed and not dask.failed
    return _files(tmp / "local"), _files(tmp / "dask")


@pytest.mark.parametrize("policy", POLICIES)
def test_same_bytes_on_local_pool_and_loaded_dask(outputs: tuple[dict, dict], policy: str) -> None:
    local, dask = outputs
    (run_id,) = [r for r in local if r.startswith(f"{policy}__")]
    for name in FILES:
        assert local[run_id][name] == dask[run_id][name], f"{run_id}/{name} differs between the executors"
