"""Benchmark: tasking coefficient tensor c[i, j, k] = tr(I_ij(t_L, t_k')) for the paper scenario.

3 catalog observers x 7 catalog targets, exposure 600 s, buffer 300 s, 1 arcsec, L = 100, 500, 2000.
Columns: total wall time of ``window_information`` (STM integration included); kernel time of
``coefficient_tensor`` on precomputed trajectories (traces only, and with the (M, N, L, 6, 6) matrices);
a straightforward per-(i, j, k) Python loop on the same inputs; their ratio; peak traced memory
(tracemalloc: numpy allocations, not heyoka's own C++ memory); and the agreement with the loop (which
inverts Phi(t_L, t0) with np.linalg.inv) relative to the largest entry, for the default symplectic
inverse and for ``stm_method="solve"``; the differences grow with cond(Phi(t_L, t0)).
Single-threaded (BLAS/OpenMP threads pinned to 1). Run: ``.venv/bin/python benchmarks/bench_information.py``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

from sim.kernels.constants import ARCSEC_RAD, s_to_tu  # noqa: E402
from sim.kernels.information import coefficient_tensor, decision_grid, window_information  # noqa: E402
from sim.orbits.catalog import load_catalog  # noqa: E402
from sim.kernels.propagate import propagate_many  # noqa: E402

SIGMA = ARCSEC_RAD
DT = s_to_tu(600.0)
EPS = s_to_tu(300.0)


def loop_coefficients(obs, tgt, stms, stm_eval, sigma, dt) -> np.ndarray:
    """Per-(i, j, k) reference: explicit H blocks, R^-1, inverse STM, generic matmuls."""
    m, length, _ = obs.shape
    n = tgt.shape[0]
    c = np.empty((m, n, length))
    r_inv = np.diag([sigma**-2] * 3 + [sigma**-2 * dt**2 / 2] * 3)
    for i in range(m):
        for j in range(n):
            inv_eval = np.linalg.inv(stm_eval[j])
            for k in range(length):
                phi = stms[j, k] @ inv_eval
                rel = tgt[j, k] - obs[i, k]
                r_vec, v_vec = rel[:3], rel[3:]
                r = np.linalg.norm(r_vec)
                rv = r_vec @ v_vec
                h11 = np.eye(3) / r - np.outer(r_vec, r_vec) / r**3
                h21 = (-np.outer(v_vec, r_vec) - np.outer(r_vec, v_vec) - rv * np.eye(3)) / r**3 + 3 * rv * np.outer(
                    r_vec, r_vec
                ) / r**5
                h = np.block([[h11, np.zeros((3, 3))], [h21, h11]])
                c[i, j, k] = np.trace(phi.T @ h.T @ r_inv @ h @ phi)
    return c


def best_time(fn, repeats: int) -> float:
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def peak_mib(fn) -> float:
    tracemalloc.start()
    fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / 2**20


def main() -> None:
    cat = load_catalog()
    obs0 = np.stack([o.start_state(0.0) for o in cat.observers])
    tgt0 = np.stack([t.start_state(0.0) for t in cat.targets])
    window_information(obs0, tgt0, 0.0, 5, DT, EPS, SIGMA)  # compile / load heyoka once
    header = (
        f"{'L':>5} {'t_L TU':>7} {'total s':>8} {'total MiB':>9} {'integ s':>8} {'kernel s':>9} {'kern MiB':>8} "
        f"{'+mats s':>8} {'mats MiB':>8} {'loop s':>7} {'loop/kern':>9} {'diff sympl':>10} {'diff solve':>10}"
    )
    print(f"coefficient tensor, {obs0.shape[0]} observers x {tgt0.shape[0]} targets, dt = 600 s, eps = 300 s")
    print(header)
    print("-" * len(header))
    for steps in (100, 500, 2000):
        grid = decision_grid(0.0, steps, DT, EPS)

        def total(steps: int = steps):
            return window_information(obs0, tgt0, 0.0, steps, DT, EPS, SIGMA)

        def integrate(grid=grid):
            obs, _ = propagate_many(obs0, grid.measurement_times, 0.0, stm=False)
            tgt, stms = propagate_many(tgt0, np.append(grid.measurement_times, grid.evaluation_time), 0.0)
            return obs, tgt, stms

        t_total = best_time(total, 3)
        m_total = peak_mib(total)
        t_integ = best_time(integrate, 3)
        obs, tgt_all, stm_all = integrate()
        tgt, stms, stm_eval = tgt_all[:, :-1], stm_all[:, :-1], stm_all[:, -1]

        def kernel():
            return coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT)

        def kernel_mats():
            return coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT, return_matrices=True)

        t_kernel = best_time(kernel, 7)
        m_kernel = peak_mib(kernel)
        t_mats = best_time(kernel_mats, 3)
        m_mats = peak_mib(kernel_mats)
        start = time.perf_counter()
        ref = loop_coefficients(obs, tgt, stms, stm_eval, SIGMA, DT)
        t_loop = time.perf_counter() - start
        diff = np.abs(kernel() - ref).max() / np.abs(ref).max()
        solve = coefficient_tensor(obs, tgt, stms, stm_eval, SIGMA, DT, stm_method="solve")
        diff_solve = np.abs(solve - ref).max() / np.abs(ref).max()
        print(
            f"{steps:>5} {grid.evaluation_time:>7.3f} {t_total:>8.4f} {m_total:>9.1f} {t_integ:>8.4f} {t_kernel:>9.5f} "
            f"{m_kernel:>8.1f} {t_mats:>8.4f} {m_mats:>8.1f} {t_loop:>7.2f} {t_loop / t_kernel:>9.0f} {diff:>10.2e} {diff_solve:>10.2e}"
        )


if __name__ == "__main__":
    main()
