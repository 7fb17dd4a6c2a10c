"""Python API of the closed-loop simulator: build a scenario, run it, read or write the results.

    from sim.api import build_scenario, load_config, run

    config = load_config("configs/paper.yaml", overrides={"run.duration_days": 2, "planner.policy": "predictive-max"})
    scenario = build_scenario(config)              # world (truth, observers, noise), filters, policy
    result = run(scenario)                         # the receding-horizon loop
    print(result.summary["overall"]["worst_pos_sigma_km"])
    result.write("runs/my-run")                    # the same folder `cislunar run` writes

Units: the config is physical (km, m/s, s, arcsec, days); :func:`build_scenario` converts it to
nondimensional CR3BP units once; summaries and CSVs are physical again (see :mod:`sim.metrics`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from policies.base import Policy, make_policy
from sim.config import RunConfig, apply_overrides, config_from_dict, config_to_yaml, load_config, policy_options
from sim.constants import ARCSEC_RAD, LU_KM, TU_S, VU_KMS, km_to_lu, mps_to_vu, s_to_tu
from sim.estimation import Estimator, ProcessNoise, make_estimator
from sim.loop import LoopResult, LoopSettings, Recorder, run_loop
from sim.metrics import (
    PLANNER_COLUMNS,
    SCHEDULE_COLUMNS,
    STEP_COLUMNS,
    VISIBILITY_PAIR_COLUMNS,
    VISIBILITY_STEP_COLUMNS,
    planner_rows,
    schedule_rows,
    step_rows,
    summarize,
    visibility_pair_rows,
    visibility_step_rows,
)
from sim.orbits.catalog import load_catalog
from sim.realism import Realism, is_active, magnitude_offsets
from sim.runio import manifest, prepare_run_dir, write_csv_atomic, write_json_atomic, write_text_atomic
from sim.visuals import write_run_visuals
from sim.world import Spacecraft, World, build_world, mission_grid

__all__ = ["RunResult", "Scenario", "build_scenario", "execute_run", "load_config", "run"]


@dataclass(frozen=True)
class Scenario:
    """A configured run in nondimensional units, ready to execute.

    Attributes:
        config: the validated :class:`~sim.config.RunConfig`.
        world: truth, observers and measurement noise.
        settings: receding-horizon settings.
        initial_covariance: ``(6, 6)`` the filters' initial covariance (= that of the truth's error).
        process_noise: the white acceleration noise of truth and filters, or None.
        build_s: wall-clock seconds spent building it (mostly integrating the world).
        realism: the observation-feasibility model, or None when the config's ``visibility`` is all off.
    """

    config: RunConfig
    world: World
    settings: LoopSettings
    initial_covariance: np.ndarray
    process_noise: ProcessNoise | None
    build_s: float = 0.0
    realism: Realism | None = None

    def estimators(self) -> list[Estimator]:
        """Fresh filters, one per target, at the nominal states and the start time."""
        return [
            make_estimator(self.config.estimator.kind, t.state, self.initial_covariance, self.world.grid.t0, self.process_noise)
            for t in self.world.targets
        ]

    def policy(self) -> Policy:
        """A fresh policy instance of the configured id and options."""
        return make_policy(self.config.planner.policy, **_policy_options(self.config))


def _policy_options(config: RunConfig) -> dict[str, Any]:
    """Policy options; a seeded policy (random) defaults to the run seed."""
    from policies.base import policy_options as valid_options

    options = policy_options(config)
    if "seed" in valid_options(config.planner.policy) and "seed" not in options:
        options["seed"] = config.run.seed
    return options


def initial_covariance(config: RunConfig) -> np.ndarray:
    """The initial covariance ``(6, 6)`` in nondimensional units."""
    init = config.estimator.initial
    scale = np.array([1.0 / LU_KM] * 3 + [1.0 / (VU_KMS * 1000.0)] * 3)
    if init.covariance is not None:
        return np.asarray(init.covariance, dtype=float) * np.outer(scale, scale)
    return np.diag([km_to_lu(init.pos_sigma_km) ** 2] * 3 + [mps_to_vu(init.vel_sigma_mps) ** 2] * 3)


def _spacecraft(config: RunConfig, role: str) -> tuple[Spacecraft, ...]:
    catalog = load_catalog()
    refs = config.scenario.observers if role == "observer" else config.scenario.targets
    out = []
    for ref in refs:
        if ref.state is not None:
            out.append(Spacecraft(ref.id, ref.family or "", ref.label or f"{role} {ref.id}", np.array(ref.state, float)))
        else:
            rec = catalog.get(role, ref.id)
            out.append(Spacecraft(rec.id, rec.family, ref.label or rec.label, rec.start_state(config.scenario.start_tu)))
    return tuple(out)


def build_scenario(config: RunConfig) -> Scenario:
    """Convert the config to nondimensional units and integrate the world (observers, truth)."""
    tic = time.perf_counter()
    sensor = config.sensor
    grid = mission_grid(config.scenario.start_tu, s_to_tu(sensor.exposure_s), s_to_tu(sensor.buffer_s), config.run.duration)
    observers = _spacecraft(config, "observer")
    targets = _spacecraft(config, "target")
    sigma = np.array(
        [(sensor.observers[o.id].sigma_arcsec if o.id in sensor.observers else sensor.sigma_arcsec) * ARCSEC_RAD for o in observers]
    )
    p0 = initial_covariance(config)
    pn = config.estimator.process_noise
    # PSD m^2/s^3 -> LU^2/TU^3
    noise = None if pn is None else ProcessNoise(pn.accel_psd_m2_s3 * TU_S**3 / (LU_KM * 1000.0) ** 2)
    world = build_world(
        grid, observers, targets, sigma_rad=sigma, initial_covariance=p0, seed=config.run.seed,
        noise_on=sensor.noise, process_noise=noise, initial_error=config.estimator.initial.draw_error,
    )
    settings = LoopSettings(
        window_steps=config.planner.window_steps,
        execute_steps=config.planner.execute_steps,
        evaluation=config.planner.evaluation,
        n_min=sensor.n_min,
    )
    return Scenario(config, world, settings, p0, noise, time.perf_counter() - tic, build_realism(config, grid.buffer_tu))


def build_realism(config: RunConfig, buffer_tu: float) -> Realism | None:
    """The config's feasibility model with per-target optics, or None when every constraint is off."""
    model = config.visibility.model()
    if not is_active(model):
        return None
    diameters, albedos = config.visibility.optics([ref.id for ref in config.scenario.targets])
    return Realism(model, buffer_tu, magnitude_offsets(np.array(diameters), np.array(albedos), model))


@dataclass(frozen=True)
class RunResult:
    """A finished (or interrupted) run: the loop's arrays, the summary and the timings."""

    scenario: Scenario
    loop: LoopResult
    summary: dict[str, Any]
    timings: dict[str, float]

    @property
    def interrupted(self) -> bool:
        return self.loop.interrupted

    def write(self, folder: str | Path, *, force: bool = False, config_source: str | None = None) -> Path:
        """Write the run folder (see :mod:`sim.runio`); refuses a non-empty folder unless ``force``."""
        out = prepare_run_dir(Path(folder), force)
        write_run_files(out, self, config_source)
        return out


def write_header(out: Path, config: RunConfig, config_source: str | None, status: str) -> None:
    """The resolved config and the manifest (written first, so an interrupted run is identifiable)."""
    write_text_atomic(out / "config.yaml", config_to_yaml(config))
    write_json_atomic(
        out / "manifest.json",
        manifest(seed=config.run.seed, policy=config.planner.policy, config_source=config_source, status=status),
    )


def write_run_files(out: Path, result: RunResult, config_source: str | None) -> None:
    """Every file of the run folder, each atomically (``visibility.csv`` per observer and target and
    ``visibility-steps.csv`` per step when the run had a feasibility model)."""
    scen = result.scenario
    status = "interrupted" if result.interrupted else "complete"
    write_header(out, scen.config, config_source, status)
    threshold = scen.config.run.custody_threshold_km
    write_csv_atomic(out / "metrics.csv", step_rows(result.loop, scen.world, threshold), STEP_COLUMNS)
    write_csv_atomic(out / "schedule.csv", schedule_rows(result.loop, scen.world), SCHEDULE_COLUMNS)
    write_csv_atomic(out / "planner.csv", planner_rows(result.loop), PLANNER_COLUMNS)
    if result.loop.visibility is not None:
        write_csv_atomic(out / "visibility.csv", visibility_pair_rows(result.loop, scen.world), VISIBILITY_PAIR_COLUMNS)
        write_csv_atomic(
            out / "visibility-steps.csv", visibility_step_rows(result.loop, scen.world), VISIBILITY_STEP_COLUMNS
        )
    run_cfg = scen.config.run
    result.timings.update(
        write_run_visuals(
            out, scen.world, result.loop, scen.config.planner.policy,
            recording=run_cfg.recording, figures=run_cfg.figures,
        )
    )
    write_json_atomic(out / "timings.json", result.timings)
    write_json_atomic(out / "summary.json", result.summary)


def run(
    scenario: Scenario | RunConfig | str | Path,
    *,
    recorders: Sequence[Recorder] = (),
) -> RunResult:
    """Run the closed loop on a :class:`Scenario` (or a config, or a config file path), with its
    feasibility model (``scenario.realism``) when the config turns one on.

    Ctrl-C ends the loop after the last completed window; the result then has ``interrupted`` set.
    """
    if isinstance(scenario, (str, Path)):
        scenario = load_config(scenario)
    if isinstance(scenario, RunConfig):
        scenario = build_scenario(scenario)
    world_s = scenario.build_s
    loop = run_loop(
        scenario.world, scenario.estimators(), scenario.policy(), scenario.settings,
        process_noise=scenario.process_noise, recorders=recorders, visibility=scenario.realism,
    )
    summary = summarize(loop, scenario.world, scenario.config.run.custody_threshold_km)
    timings = dict(loop.timings)
    timings["world_s"] = world_s
    timings["integration_s"] += world_s
    timings["total_s"] += world_s
    return RunResult(scenario, loop, summary, timings)


def execute_run(config: dict[str, Any], seed: int, policy: str, out_dir: str | Path) -> dict[str, Any]:
    """Campaign runner: run the raw config mapping with ``seed`` and ``policy`` into ``out_dir``; returns the summary."""
    data = apply_overrides(config, {"run.seed": int(seed), "planner.policy": policy})
    cfg = config_from_dict(data, source=f"campaign run ({policy}, seed {seed})")
    result = run(cfg)
    if result.interrupted:
        raise KeyboardInterrupt
    write_run_files(Path(out_dir), result, None)
    return result.summary
