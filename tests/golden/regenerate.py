"""Regenerate the golden run outputs that ``tests/test_golden.py`` compares byte for byte.

    python tests/golden/regenerate.py

Run it only when a change alters results on purpose, and say so in that commit's message. Each case
is a short closed-loop run of the paper scenario (6 h of mission time, every policy, seeds 0-2) with
time limits far above what any window needs, so no wall-clock limit decides a result.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
POLICIES = ("myopic", "predictive-max", "predictive-maxmin", "random", "round-robin")
SEEDS = (0, 1, 2)
FILES = ("summary.json", "schedule.csv")
OVERRIDES = {
    "run.duration_days": 0.25,
    "planner.window_steps": 20,
    "planner.execute_steps": 10,
    "planner.time_limit_s": 600.0,
    "run.recording": False,
    "run.figures": False,
}


def cases() -> list[tuple[str, int]]:
    return [(policy, seed) for policy in POLICIES for seed in SEEDS]


def case_name(policy: str, seed: int) -> str:
    return f"{policy}-s{seed}"


def produce(policy: str, seed: int, folder: Path) -> Path:
    """Run one case into ``folder`` (the same files ``cislunar run`` writes) and return it."""
    from sim.api import load_config, run

    config = load_config(ROOT / "configs" / "paper.yaml",
                         overrides={**OVERRIDES, "planner.policy": policy, "run.seed": seed})
    run(config).write(folder, force=True)
    return folder


def main() -> int:
    sys.path.insert(0, str(ROOT))
    with tempfile.TemporaryDirectory() as tmp:
        for policy, seed in cases():
            out = produce(policy, seed, Path(tmp) / case_name(policy, seed))
            dest = HERE / case_name(policy, seed)
            dest.mkdir(exist_ok=True)
            for name in FILES:
                (dest / name).write_bytes((out / name).read_bytes())
            print(f"wrote {dest.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
