"""Heavy modules load only when used: ``import sim.api`` and a run without figures or recording pull
neither scipy.integrate / scipy.stats (only reference integrators and statistics need them), nor
matplotlib, filterpy or rerun (figures, the filterpy estimators, the recording)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("scipy.integrate", "scipy.stats", "matplotlib", "filterpy", "rerun")


def _loaded_after(code: str, cwd: Path) -> list[str]:
    """The :data:`HEAVY` modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    out = subprocess.run([sys.executable, "-c", probe], cwd=cwd, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_api_loads_no_heavy_module() -> None:
    assert _loaded_after("import sim.api", ROOT) == []


def test_a_run_without_figures_or_recording_loads_no_heavy_module(tmp_path: Path) -> None:
    overrides = {"run.duration_days": 0.05, "planner.window_steps": 4, "planner.execute_steps": 2,
                 "run.recording": False, "run.figures": False, "planner.policy": "predictive-max"}
    code = (
        "from sim.api import load_config, run\n"
        f"cfg = load_config({str(ROOT / 'configs' / 'paper.yaml')!r}, overrides={overrides!r})\n"
        f"run(cfg).write({str(tmp_path / 'run')!r}, force=True)"
    )
    assert _loaded_after(code, tmp_path) == []


def test_cli_run_without_figures_loads_no_figure_or_statistics_module(tmp_path: Path) -> None:
    args = ["run", str(ROOT / "configs" / "paper.yaml"), "--no-figures", "--set", "run.duration_days=0.05",
            "--set", "planner.window_steps=4", "--set", "planner.execute_steps=2", "--out", str(tmp_path / "run")]
    code = f"from sim.cli import main\nassert main({args!r}) == 0"
    assert _loaded_after(code, tmp_path) == ["rerun"]  # the recording is on: rerun, and nothing else heavy
