"""Plan time and certified gap of the predictive policies, Pyomo path vs direct path.

Usage: ``.venv/bin/python benchmarks/bench_policies.py [--sizes 3x7x100,10x50x500] [--limit 60]
[--policies predictive-maxmin] [--no-real]``

Sizes M x N x L (observers x targets x steps): 3x7x100 (paper), 3x7x1000, 10x50x500, 20x200x1000.
Coefficients are SYNTHETIC (see :func:`synthetic_coefficients`) at every size, plus one row of REAL
coefficients: the paper-table window (3 observers x 7 targets x 100 steps on the catalog orbits,
``configs/paper-table.yaml``, via :func:`sim.paper.table.build_window`); skip it with ``--no-real``.
Each max-min run asks for the issue's target gap at its size (1e-3 up to 3x7x1000, 1e-2 above) and
reports the certified gap it reached. Pyomo runs only where the model has at most ``PYOMO_MAX_VARS``
look variables (build time ~1 s per 100k variables).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from policies.base import PlanningContext, make_policy

SIZES = ((3, 7, 100), (3, 7, 1000), (10, 50, 500), (20, 200, 1000))
PYOMO_MAX_VARS = 300_000


def synthetic_coefficients(m: int, n: int, l_steps: int, rng: np.random.Generator) -> np.ndarray:
    """Trace-like coefficients ``(M, N, L)``: log10 c in [6, 13], smooth in time per (observer, target).

    Each (i, j) has a log-uniform level and a random low-frequency Fourier series in time (periods of
    0.3..3 windows) of amplitude up to 2 decades, like traces along orbits whose geometry changes.
    """
    k = np.linspace(0.0, 1.0, l_steps)
    level = rng.uniform(7.0, 12.0, (m, n, 1))
    out = np.zeros((m, n, l_steps))
    for _ in range(4):
        freq = rng.uniform(1 / 3, 3.0, (m, n, 1))
        phase = rng.uniform(0.0, 2 * np.pi, (m, n, 1))
        amp = rng.uniform(0.0, 1.0, (m, n, 1))
        out += amp * np.sin(2 * np.pi * freq * k[None, None, :] + phase)
    return 10.0 ** np.clip(level + out, 6.0, 13.0)


def target_gap(m: int, n: int, l_steps: int) -> float:
    """The issue's gap aim at this size."""
    return 1e-3 if n * l_steps <= 7 * 1000 else 1e-2


POLICIES = ("predictive-max", "predictive-maxmin")


def bench_coefficients(
    c: np.ndarray, limit_s: float = 60.0, pyomo: bool = True, gap: float | None = None, policies: tuple[str, ...] = POLICIES
) -> list[dict]:
    """Plan the predictive ``policies`` on coefficients ``c`` ``(M, N, L)`` with each path; rows of results."""
    m, n, l_steps = c.shape
    ctx = PlanningContext(times=np.arange(l_steps, dtype=float), c_projected=c)
    gap = target_gap(m, n, l_steps) if gap is None else gap
    rows = []
    for pid in policies:
        for backend in ("pyomo", "direct"):
            if backend == "pyomo" and (not pyomo or c.size > PYOMO_MAX_VARS):
                rows.append({"size": f"{m}x{n}x{l_steps}", "policy": pid, "backend": backend, "skipped": True})
                continue
            opts = {"backend": backend, "time_limit_s": limit_s}
            if pid == "predictive-maxmin":
                opts["mip_rel_gap"] = gap
            t0 = time.perf_counter()
            s = make_policy(pid, **opts).plan(ctx)
            total = time.perf_counter() - t0
            rows.append({
                "size": f"{m}x{n}x{l_steps}", "policy": pid, "backend": s.backend, "skipped": False,
                "build_s": s.timings.get("build_s", 0.0), "solve_s": s.timings.get("solve_s", 0.0),
                "heuristic_s": s.timings.get("heuristic_s", 0.0), "total_s": total, "gap": s.gap,
                "status": s.status, "objective": s.objective, "min_looks": int(s.looks().min()),
            })
    return rows


def real_coefficients() -> np.ndarray:
    """``c_projected`` ``(3, 7, 100)`` of the paper-table window on the catalog orbits."""
    from pathlib import Path

    import yaml

    from sim.config.schema import PaperTableParameters
    from sim.paper.table import build_window

    raw = yaml.safe_load((Path(__file__).resolve().parents[1] / "configs" / "paper-table.yaml").read_text())
    names = set(PaperTableParameters.model_fields)
    kw = {k: tuple(v) if isinstance(v, list) else v for k, v in raw.items() if k in names}
    return build_window(PaperTableParameters(**kw)).c_projected


def _print_rows(label: str, rows: list[dict]) -> None:
    by = {}
    for r in rows:
        if r["skipped"]:
            print(f"{label:>14} {r['policy']:>18} {'pyomo':>16} {'skipped (too large for the Pyomo build)':>50}")
            continue
        by[(r["policy"], r["backend"].split("-")[0])] = r
        print(
            f"{label:>14} {r['policy']:>18} {r['backend']:>16} {r['build_s']:8.3f} {r['heuristic_s']:8.3f} "
            f"{r['solve_s']:8.3f} {r['total_s']:8.3f} {r['gap']:9.2e} {r['status']:>10} {r['min_looks']:7d}"
        )
    for pid in ("predictive-max", "predictive-maxmin"):
        if (pid, "pyomo") in by and (pid, "direct") in by:
            py, di = by[pid, "pyomo"], by[pid, "direct"]
            print(f"{'':>14} {pid:>18} pyomo/direct total time ratio {py['total_s'] / di['total_s']:.1f}")
    sys.stdout.flush()


def _warm_up() -> None:
    """Import Pyomo and HiGHS once so the first timing does not include imports."""
    rng = np.random.default_rng(0)
    bench_coefficients(synthetic_coefficients(2, 3, 4, rng), limit_s=5.0)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default=",".join("x".join(map(str, s)) for s in SIZES))
    parser.add_argument("--limit", type=float, default=60.0, help="time limit per plan, s")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--policies", default=",".join(POLICIES), help="comma-separated subset of " + ",".join(POLICIES))
    parser.add_argument("--no-real", dest="real", action="store_false", help="skip the catalog-orbit row")
    args = parser.parse_args(argv)
    policies = tuple(p for p in args.policies.split(",") if p)
    if not policies or set(policies) - set(POLICIES):
        parser.error(f"--policies: expected a comma-separated subset of {','.join(POLICIES)}, got {args.policies!r}")
    _warm_up()
    print("gap = certified (bound - obj)/|bound|; max-min asks for 1e-3 up to 3x7x1000, 1e-2 above")
    head = f"{'size':>14} {'policy':>18} {'backend':>16} {'build_s':>8} {'heur_s':>8} {'solve_s':>8} {'total_s':>8} {'gap':>9} {'status':>10} {'minlook':>7}"
    print(head)
    if args.real:
        _print_rows("3x7x100 real", bench_coefficients(real_coefficients(), limit_s=args.limit, policies=policies))
    for spec in args.sizes.split(","):
        m, n, l_steps = (int(v) for v in spec.split("x"))
        c = synthetic_coefficients(m, n, l_steps, np.random.default_rng(args.seed))
        _print_rows(spec + " syn", bench_coefficients(c, limit_s=args.limit, policies=policies))
    return 0


if __name__ == "__main__":
    sys.exit(main())
