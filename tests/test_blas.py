"""The BLAS pin: set before numpy loads, respected when the user chose, absent once numpy was loaded."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from sim import blas

PROBE = "import json, os, sys; {first}; print(json.dumps(os.environ.get('OPENBLAS_CORETYPE')))"


def _run(first: str, **env: str) -> str | None:
    clean = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | env
    out = subprocess.run([sys.executable, "-c", PROBE.format(first=first)], env=clean, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout)


@pytest.mark.skipif(not blas._REQUIRED_FLAGS <= blas._cpu_flags(), reason="CPU without AVX2/FMA keeps its own kernels")
def test_importing_the_package_pins_the_kernels_before_numpy() -> None:
    assert _run("import sim, numpy") == blas.PINNED_CORETYPE


def test_a_users_choice_and_an_earlier_numpy_are_left_alone() -> None:
    assert _run("import sim", OPENBLAS_CORETYPE="Zen") == "Zen"
    assert _run("import numpy, sim") is None


def test_the_manifest_names_the_kernels() -> None:
    from sim.records.runfolder import manifest

    data = manifest(seed=0, policy="random", config_source=None, status="running")
    assert data["blas_kernels"] == os.environ.get("OPENBLAS_CORETYPE", "cpu default")
