"""Planner at scale inside the closed loop: certified gaps and plan times per window, and replays.

    .venv/bin/python benchmarks/bench_planner.py loop [--sizes 3x7,10x100,20x200] [--days 1]
        [--policies predictive-maxmin,predictive-max] [--save DIR] [--option key=value ...]
    .venv/bin/python benchmarks/bench_planner.py replay DIR [--policy ID] [--option key=value ...]
    .venv/bin/python benchmarks/bench_planner.py repair [--sizes 20x100,20x200,20x400,20x800]
    .venv/bin/python benchmarks/bench_planner.py slew [--days 28] [--policies predictive-maxmin,predictive-max]

``loop``: M observers x N targets on catalog orbits at random phases (seeded), configs/paper.yaml
otherwise (W = 60, E = 20, n_min = 2, mip_rel_gap 1e-2), for ``--days``; per policy: windows, windows
short of the requested gap, median / max certified gap, planning time (total, largest window), and
the backends used. ``--save`` keeps every window's PlanningContext for ``replay``, which plans the
same windows again (e.g. with other options) without the simulator. ``repair``: the exact minimum-look
repair (predictive-max's inner problem) at M x N with E = 20 counted steps of W = 60 (the loop's
regime, where M E = n_min N makes nearly every target short of looks). ``slew``: the realistic
scenario (configs/paper-realistic.yaml) with its slew conflicts, planning time per policy.
Every figure is printed beside ``uptime``.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from policies.base import PlanningContext, make_policy
from sim.api import build_scenario, run
from sim.api import load_config
from sim.orbits.catalog import load_catalog

REPO = Path(__file__).resolve().parents[1]


def uptime() -> str:
    """The load averages of the machine."""
    return "load average %.2f %.2f %.2f" % os.getloadavg()


def _sizes(text: str) -> list[tuple[int, int]]:
    return [tuple(int(v) for v in s.split("x")) for s in text.split(",")]  # type: ignore[misc]


def _options(pairs: list[str]) -> dict:
    out = {}
    for pair in pairs:
        key, value = pair.split("=", 1)
        try:
            out[key] = int(value)
        except ValueError:
            try:
                out[key] = float(value)
            except ValueError:
                out[key] = None if value == "none" else value
    return out


def scaled_overrides(m: int, n: int, seed: int = 0) -> dict:
    """Scenario overrides: ``m`` observers and ``n`` targets on catalog orbits at random phases."""
    catalog = load_catalog()
    rng = np.random.default_rng(seed)

    def refs(records, count: int, first_id: int) -> list[dict]:
        out = []
        for k in range(count):
            rec = records[k % len(records)]
            state = rec.start_state(float(rng.uniform(0.0, rec.period_tu)))
            out.append({"id": first_id + k, "state": [float(v) for v in state], "family": rec.family, "label": f"{rec.label} #{k}"})
        return out

    return {"scenario.observers": refs(catalog.observers, m, 1), "scenario.targets": refs(catalog.targets, n, 1)}


class Recording:
    """A policy wrapper keeping every window's context and schedule."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.windows: list[tuple[PlanningContext, object]] = []

    def plan(self, ctx: PlanningContext):
        schedule = self.inner.plan(ctx)
        self.windows.append((ctx, schedule))
        return schedule


def summarize(label: str, schedules: list, gap: float, wall_s: float | None = None) -> None:
    gaps = np.array([np.inf if s.gap is None else s.gap for s in schedules])
    times = np.array([s.wall_time_s for s in schedules])
    short = int((gaps > gap * (1 + 1e-9)).sum())
    backends = sorted({s.backend for s in schedules})
    statuses = sorted({s.status for s in schedules})
    extra = "" if wall_s is None else f" run {wall_s:7.1f} s"
    print(
        f"{label:<34} windows {len(schedules):4d} short {short:3d} gap median {np.median(gaps):8.2e} max {gaps.max():8.2e} "
        f"plan {times.sum():8.2f} s (max window {times.max():6.2f} s){extra} status {','.join(statuses)} "
        f"backend {','.join(backends)} | {uptime()}",
        flush=True,
    )


def loop(args) -> None:
    options = _options(args.option)
    for m, n in _sizes(args.sizes):
        for policy in args.policies.split(","):
            over = {"run.duration_days": args.days, "planner.policy": policy, "run.recording": False, "run.figures": False}
            over.update(scaled_overrides(m, n))
            cfg = load_config(REPO / "configs" / "paper.yaml", overrides=over)
            scenario = build_scenario(cfg)
            recording = Recording(make_policy(policy, **{**_base_options(cfg), **options}))
            object.__setattr__(scenario, "policy", lambda rec=recording: rec)  # plan through the recorder
            tic = time.perf_counter()
            result = run(scenario)
            wall = time.perf_counter() - tic
            summarize(f"{m}x{n} {policy}", [s for _, s in recording.windows], cfg.planner.mip_rel_gap, wall)
            t = result.timings
            print(f"{'':<34} timings: " + ", ".join(f"{k} {v:.1f}" for k, v in t.items()), flush=True)
            if args.save:
                save_windows(Path(args.save) / f"{m}x{n}-{policy}", recording, cfg.planner.mip_rel_gap)


def save_windows(folder: Path, recording: Recording, gap: float) -> None:
    """Every recorded window's context as ``window-NNN.npz`` in ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    none = np.zeros(0, bool)
    for w, (ctx, _) in enumerate(recording.windows):
        np.savez_compressed(
            folder / f"window-{w:03d}.npz", times=ctx.times, c_projected=ctx.c_projected,
            c_measurement=ctx.c_measurement, prior_trace=ctx.prior_trace, allowed=ctx.allowed,
            n_min=ctx.n_min, executed_steps=ctx.executed_steps or 0,
            warm_start=none if ctx.warm_start is None else ctx.warm_start,
            slew_conflicts=none if ctx.slew_conflicts is None else ctx.slew_conflicts, gap=gap,
        )


def _base_options(cfg) -> dict:
    from sim.api import planner_options as policy_options

    return policy_options(cfg)


def load_windows(folder: Path) -> tuple[list[PlanningContext], float]:
    """The saved contexts of one loop run and its requested gap."""
    out, gap = [], 1e-2
    for path in sorted(folder.glob("window-*.npz")):
        z = np.load(path)
        warm, conf = z["warm_start"], z["slew_conflicts"]
        out.append(PlanningContext(
            times=z["times"], c_projected=z["c_projected"], c_measurement=z["c_measurement"], prior_trace=z["prior_trace"],
            allowed=z["allowed"], n_min=int(z["n_min"]), executed_steps=int(z["executed_steps"]) or None,
            warm_start=warm if warm.size else None, slew_conflicts=conf if conf.size else None,
        ))
        gap = float(z["gap"])
    return out, gap


def replay(args) -> None:
    folder = Path(args.folder)
    policy = args.policy or ("predictive-maxmin" if folder.name.endswith("maxmin") else "predictive-max")
    ctxs, gap = load_windows(folder)
    options = {"backend": "direct", "mip_rel_gap": gap, **_options(args.option)}
    pol = make_policy(policy, **options)
    summarize(f"{folder.name} {options}", [pol.plan(c) for c in ctxs], gap)


def repair(args) -> None:
    from policies.slots import assign_with_minimum_looks

    rng = np.random.default_rng(0)
    w_steps, e_steps, n_min = 60, 20, 2
    for m, n in _sizes(args.sizes):
        c = rng.random((m * w_steps, n)) ** 4
        counted = np.zeros((m, w_steps), bool)
        counted[:, :e_steps] = True
        counted = counted.reshape(-1)
        allowed = np.ones(c.shape, bool)
        tic = time.process_time()
        a = assign_with_minimum_looks(c, allowed, counted, n_min)
        cpu = time.process_time() - tic
        looks = np.bincount(a[counted & (a >= 0)], minlength=n)
        print(f"repair {m}x{n}x{w_steps} (E={e_steps}, n_min={n_min}) cpu {cpu:7.3f} s, min looks {looks.min()} | {uptime()}", flush=True)


def slew(args) -> None:
    for policy in args.policies.split(","):
        over = {"run.duration_days": args.days, "planner.policy": policy, "run.recording": False, "run.figures": False}
        cfg = load_config(REPO / "configs" / "paper-realistic.yaml", overrides=over)
        scenario = build_scenario(cfg)
        recording = Recording(make_policy(policy, **_base_options(cfg)))
        object.__setattr__(scenario, "policy", lambda rec=recording: rec)
        tic = time.perf_counter()
        run(scenario)
        summarize(f"realistic {args.days} d {policy}", [s for _, s in recording.windows], cfg.planner.mip_rel_gap,
                  time.perf_counter() - tic)
        if args.save:
            save_windows(Path(args.save) / f"realistic-{policy}", recording, cfg.planner.mip_rel_gap)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("loop")
    p.add_argument("--sizes", default="3x7,10x100,20x200")
    p.add_argument("--days", type=float, default=1.0)
    p.add_argument("--policies", default="predictive-maxmin,predictive-max")
    p.add_argument("--save", default=None)
    p.add_argument("--option", action="append", default=[], help="policy option key=value (none for None)")
    p = sub.add_parser("replay")
    p.add_argument("folder")
    p.add_argument("--policy", default=None, help="policy id (default: the one the windows were saved with)")
    p.add_argument("--option", action="append", default=[])
    p = sub.add_parser("repair")
    p.add_argument("--sizes", default="20x100,20x200,20x400,20x800")
    p = sub.add_parser("slew")
    p.add_argument("--days", type=float, default=28.0)
    p.add_argument("--policies", default="predictive-maxmin,predictive-max")
    p.add_argument("--save", default=None)
    args = parser.parse_args()
    {"loop": loop, "replay": replay, "repair": repair, "slew": slew}[args.cmd](args)


if __name__ == "__main__":
    main()
