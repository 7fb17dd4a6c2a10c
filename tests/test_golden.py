"""Short closed-loop runs reproduce the checked-in golden files byte for byte.

A change that alters results on purpose regenerates them (``python tests/golden/regenerate.py``) and
says so in its commit message; any other difference is a regression.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "golden"))
import regenerate  # noqa: E402


@pytest.mark.parametrize(("policy", "seed"), regenerate.cases(), ids=[regenerate.case_name(*c) for c in regenerate.cases()])
def test_short_run_matches_golden_files(policy: str, seed: int, tmp_path: Path) -> None:
    out = regenerate.produce(policy, seed, tmp_path / "run")
    golden = regenerate.HERE / regenerate.case_name(policy, seed)
    for name in regenerate.FILES:
        assert (out / name).read_bytes() == (golden / name).read_bytes(), f"{golden.name}/{name} differs"
