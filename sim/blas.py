"""One BLAS kernel family on every machine, so results do not depend on the CPU they ran on.

numpy's and scipy's OpenBLAS choose their kernels by the CPU when they load: SkylakeX kernels on
AVX-512 machines, Haswell kernels on AVX2 ones (Zen included). The kernels sum in different orders,
so a 6x6 product differs in its last bit and a 28-day run in its last digits. Pinning the Haswell
family wherever the CPU can run it makes every such machine compute the same bits. This only works
before numpy is first imported (OpenBLAS reads ``OPENBLAS_CORETYPE`` once, at load); a process that
imported numpy earlier keeps the kernels it loaded, and ``blas_kernels`` in the run manifest says so.
"""

from __future__ import annotations

import os
import platform
import sys

PINNED_CORETYPE = "Haswell"
# The Haswell kernels use AVX2 and FMA: a CPU without them keeps OpenBLAS's own choice.
_REQUIRED_FLAGS = frozenset({"avx2", "fma"})


def _cpu_flags() -> frozenset[str]:
    """The CPU's feature flags from /proc/cpuinfo (empty where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as handle:
            for line in handle:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def pin_openblas_kernels() -> None:
    """Set ``OPENBLAS_CORETYPE`` to the pinned family unless the user set it or numpy is loaded."""
    if "OPENBLAS_CORETYPE" in os.environ or "numpy" in sys.modules:
        return
    if platform.machine() in ("x86_64", "AMD64") and _REQUIRED_FLAGS <= _cpu_flags():
        os.environ["OPENBLAS_CORETYPE"] = PINNED_CORETYPE


def blas_kernels() -> str:
    """What the run's OpenBLAS was asked to use: the pinned family, the user's choice, or 'cpu default'."""
    return os.environ.get("OPENBLAS_CORETYPE", "cpu default")
