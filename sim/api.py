"""Python API of the closed-loop simulator: build a scenario, run it, read or write the results.

    from sim.api import build_scenario, load_config, run

    config = load_config("configs/paper.yaml", overrides={"run.duration_days": 2, "planner.policy": "predictive-max"})
    scenario = build_scenario(config)              # world (truth, observers, noise), filters, policy
    result = run(scenario)                         # the receding-horizon loop
    print(result.summary["overall"]["worst_pos_sigma_km"])
    result.write("runs/my-run")                    # the same folder `cislunar run` writes

Units: the config is physical (km, m/s, s, arcsec, days); its sections give their nondimensional CR3BP
values (:mod:`sim.config.schema`, the one place units change on the way in), which :func:`build_scenario`
composes; summaries and CSVs are physical again (see :mod:`sim.records.metrics`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from policies.base import Policy, make_policy, policy_ids
from policies.base import policy_options as valid_options
from sim.config import loading
from sim.config.schema import RunConfig
from sim.errors import UserError
from sim.estimation import Filters, make_filters
from sim.kernels.constants import (
    EARTH_RADIUS_KM,
    LU_KM,
    MOON_RADIUS_KM,
    MU,
    TU_S,
)
from sim.kernels import bcr4bp
from sim.kernels.bcr4bp import Sun
from sim.kernels.grid import mission_grid
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.propagate import propagate
from sim.loop.closed_loop import ClosedLoop, LoopSettings, Planner, Recorder
from sim.loop.feasibility import (
    AllowEverything,
    FeasibilityModel,
    Realism,
    magnitude_offsets,
)
from sim.loop.filter_bank import FilterBank
from sim.loop.result import LoopResult
from sim.loop.world import Propagator, Spacecraft, World, build_world
from sim.kernels.propagate import PropagationError
from sim.orbits.bcr4bp import ResonantOrbit, load_resonant_catalog
from sim.orbits.catalog import load_catalog
from sim.records.metrics import summarize
from sim.records.run_writer import write_run_folder
from sim.records.runfolder import (
    prepare_run_dir,
)

__all__ = ["RunResult", "Scenario", "build_scenario", "check_config", "check_references", "config_from_dict", "load_config", "planner_options", "run"]

# ---------------------------------------------------------------- scenario sanity (before any integration)

MIN_EXPOSURE_S: float = 1.0
"""Shortest exposure dt, s. The rate noise is sigma sqrt(2)/dt, so R's condition number is 2/dt^2 (dt in
TU): 2.9e11 at 1 s, beyond double precision's reach (~1e16 with the filters' products) below ~1 ms,
where a run "completes" with singular innovation covariances and errors of 1e14 km."""
MAX_START_TU: float = 100.0
"""Latest |scenario.start_tu|, TU (~1.2 years): catalog states are integrated from t = 0 to the start,
and the unstable libration orbits leave their periodic solution long before that."""
MAX_MISSION_STEPS: int = 200_000
"""Most decision steps in one mission (duration / (exposure_s + buffer_s)): a run keeps ~190 bytes per target
and step (truth and estimate states, the position covariance, the velocity variance, NEES, looks; the
truth's STMs only up to their budget), so 7 targets x 200000 steps hold ~270 MB."""
ESCAPE_RADIUS_KM: float = 1.5e6
"""Farthest distance from the Earth-Moon barycentre, km (~the Earth's Hill radius): beyond it the
Sun dominates and the CR3BP is no model of the motion."""


def check_config(config: RunConfig, source: str | None = None) -> None:
    """Scenario sanity that needs no integration: one UserError line naming the field, else nothing.

    Exposure above :data:`MIN_EXPOSURE_S`, start time within :data:`MAX_START_TU`, at most
    :data:`MAX_MISSION_STEPS` steps, explicit states outside the Earth and the Moon and within
    :data:`ESCAPE_RADIUS_KM`. ``source`` (the config file) prefixes the message.
    """
    try:
        _check_config(config)
    except UserError as exc:
        raise UserError(f"{source}: {exc}" if source else str(exc)) from None


def _check_config(config: RunConfig) -> None:
    sensor = config.sensor
    if sensor.exposure_s < MIN_EXPOSURE_S:
        raise UserError(
            f"sensor.exposure_s: {sensor.exposure_s:g} s is below the {MIN_EXPOSURE_S:g} s minimum (the angle-rate "
            f"noise sigma*sqrt(2)/dt makes the measurement covariance singular); give at least {MIN_EXPOSURE_S:g}"
        )
    if abs(config.scenario.start_tu) > MAX_START_TU:
        raise UserError(
            f"scenario.start_tu: {config.scenario.start_tu:g} TU is outside [-{MAX_START_TU:g}, {MAX_START_TU:g}] "
            "(catalog orbits are integrated from t = 0 to the start); give a start within it"
        )
    steps = config.run.duration * TU_S / config.step_s
    if steps > MAX_MISSION_STEPS:
        which = "duration_tu" if config.run.duration_tu is not None else "duration_days"
        raise UserError(
            f"run.{which}: the mission has {steps:.4g} decision steps (duration / (exposure_s + buffer_s)), more than "
            f"the {MAX_MISSION_STEPS} that fit in memory; shorten it or lengthen the step"
        )
    for role, refs in (("observers", config.scenario.observers), ("targets", config.scenario.targets)):
        for idx, ref in enumerate(refs):
            if ref.state is not None:
                problem = _placement_problem(np.asarray(ref.state, dtype=float)[None, :3])
                if problem:
                    raise UserError(f"scenario.{role}[{idx}].state: {problem}; give a state in cislunar space")


def _placement_problem(positions: np.ndarray) -> str | None:
    """What is impossible about positions ``(..., 3)`` (LU, rotating frame), or None."""
    r = np.asarray(positions, dtype=float)
    for body, centre, radius_km in (("the Earth", -MU, EARTH_RADIUS_KM), ("the Moon", 1.0 - MU, MOON_RADIUS_KM)):
        dist_km = float(np.min(np.linalg.norm(r - np.array([centre, 0.0, 0.0]), axis=-1))) * LU_KM
        if dist_km <= radius_km:
            return f"{dist_km:.6g} km from the centre of {body}, inside it (radius {radius_km:g} km)"
    far_km = float(np.max(np.linalg.norm(r, axis=-1))) * LU_KM
    if far_km > ESCAPE_RADIUS_KM:
        return f"{far_km:.6g} km from the Earth-Moon barycentre, beyond the {ESCAPE_RADIUS_KM:g} km the CR3BP models"
    return None


def check_world(world: World) -> tuple[str, ...]:
    """Trajectories over the mission: UserError when one leaves the system (beyond :data:`ESCAPE_RADIUS_KM`);
    a warning line for each that passes inside the Earth or the Moon.

    The CR3BP's primaries are point masses, and the paper's own L1 halos (catalog targets 4 and 5) pass
    1019 and 1485 km from the Moon's centre: such a pass is reported, not refused, so the paper's
    scenario runs as published."""
    notes: list[str] = []
    for role, craft, states in (("observers", world.observers, world.observer_states),
                                ("targets", world.targets, world.truth_states)):
        for idx, (sc, traj) in enumerate(zip(craft, states, strict=True)):
            problem = _placement_problem(traj[:, :3])
            if problem is None:
                continue
            where = f"scenario.{role}[{idx}] (id {sc.id}): its {'true ' if role == 'targets' else ''}trajectory comes {problem}"
            if "inside" in problem:
                notes.append(f"{where} within the mission (the CR3BP's bodies are point masses; the run goes on)")
            else:
                raise UserError(f"{where} within the mission; choose another orbit or a shorter mission")
    return tuple(notes)


@dataclass(frozen=True)
class Scenario:
    """A configured run in nondimensional units, ready to execute.

    Attributes:
        config: the validated :class:`~sim.config.schema.RunConfig`.
        world: truth, observers and measurement noise.
        settings: receding-horizon settings.
        initial_covariance: ``(6, 6)`` the filters' initial covariance (= that of the truth's error).
        process_noise: the filters' white acceleration noise, or None.
        build_s: wall-clock seconds spent building it (mostly integrating the world).
        warnings: one line per trajectory that passes inside the Earth or the Moon (:func:`check_world`).
        feasibility: what can be observed (:class:`~sim.loop.feasibility.Realism` when the config's
            ``visibility`` turns anything on, else every look is allowed).
    """

    config: RunConfig
    world: World
    settings: LoopSettings
    initial_covariance: np.ndarray
    process_noise: ProcessNoise | None
    build_s: float = 0.0
    feasibility: FeasibilityModel = AllowEverything()
    warnings: tuple[str, ...] = ()

    def filters(self) -> Filters:
        """Fresh filters of every target, at the nominal states and the start time."""
        return make_filters(
            self.config.estimator.kind, np.stack([t.state for t in self.world.targets]), self.initial_covariance,
            self.world.grid.t0, self.world.exposure_tu, self.process_noise,
        )

    def policy(self) -> Policy:
        """A fresh policy instance of the configured id and options."""
        return make_policy(self.config.planner.policy, **_seeded_options(self.config))


def _seeded_options(config: RunConfig) -> dict[str, Any]:
    """Policy options; a seeded policy (random) defaults to the run seed."""
    options = planner_options(config)
    if "seed" in valid_options(config.planner.policy) and "seed" not in options:
        options["seed"] = config.run.seed
    return options


def check_references(config: RunConfig, source: str) -> None:
    """The config's catalog ids and its policy id and options exist; raises UserError naming the field."""
    catalog = load_catalog()
    for role, refs, rows in (
        ("observer", config.scenario.observers, catalog.observers),
        ("target", config.scenario.targets, catalog.targets),
    ):
        valid = [r.id for r in rows]
        for idx, ref in enumerate(refs):
            if ref.state is None and ref.id not in valid:
                raise UserError(
                    f"{source}: scenario.{role}s[{idx}].id: unknown {role} id {ref.id}; valid catalog ids: "
                    f"{', '.join(map(str, valid))} (or give an explicit `state` and `family`)"
                )
    if config.planner.policy not in policy_ids():
        raise UserError(
            f"{source}: planner.policy: unknown policy id {config.planner.policy!r}; valid: {', '.join(policy_ids())}"
        )
    try:
        make_policy(config.planner.policy, **planner_options(config))
    except UserError as exc:
        raise UserError(f"{source}: planner.options: {exc}") from None


def planner_options(config: RunConfig) -> dict[str, Any]:
    """The chosen policy's options: ``planner.options`` plus the solver limits when the policy takes them.

    Options that belong to another registered policy (e.g. ``backend`` of the predictive ones) are
    dropped for a policy without them, so one config serves every policy (``--policy``, campaigns);
    an option no policy knows is kept, and :func:`policies.base.make_policy` rejects it.
    """
    valid = valid_options(config.planner.policy)
    elsewhere = {name for pid in policy_ids() if pid != config.planner.policy for name in valid_options(pid)}
    options = {k: v for k, v in config.planner.options.items() if k in valid or k not in elsewhere}
    planner = config.planner
    limits = {"time_limit_s": planner.time_limit_s, "mip_rel_gap": planner.mip_rel_gap}
    limits.update(planner.budget_options())
    for name, value in limits.items():
        if name in valid and name not in options:
            options[name] = value
    return options


def config_from_dict(data: Any, source: str = "<config>") -> RunConfig:
    """Validate a raw mapping into a :class:`RunConfig` whose catalog and policy ids exist; raises UserError."""
    config = loading.config_from_dict(data, source)
    check_references(config, source)
    return config


def load_config(path: str | Path, overrides: dict[str, Any] | None = None) -> RunConfig:
    """Read a YAML run config, apply dotted-path ``overrides`` (e.g. ``{"run.seed": 3}``) and validate it
    (schema, then catalog and policy ids); raises UserError."""
    config = loading.load_config(path, overrides)
    check_references(config, str(path))
    return config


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


def truth_dynamics(
    config: RunConfig, times: np.ndarray, observers: tuple[Spacecraft, ...], targets: tuple[Spacecraft, ...]
) -> tuple[Propagator, tuple[Spacecraft, ...], tuple[Spacecraft, ...], np.ndarray | None]:
    """The truth's propagator, the spacecraft (with BCR4BP start states) and the observers' states at ``times``.

    ``cr3bp``: the CR3BP propagator, spacecraft unchanged, observers integrated by the world. ``bcr4bp``:
    the Sun of the visibility model (``visibility.sun_angle0_deg``); catalog orbits with a periodic
    counterpart for that Sun angle (:mod:`sim.orbits.bcr4bp`) start on it and the observers fly it
    patch by patch; any other spacecraft (no counterpart, an explicit state, another Sun angle) flies
    the BCR4BP from its CR3BP start state.
    """
    if config.truth.dynamics == "cr3bp":
        return propagate, observers, targets, None
    sun = Sun(angle0=config.visibility.model().sun_angle0_rad)
    resonant = load_resonant_catalog()
    usable = resonant.sun_angle0 == sun.angle0

    def counterpart(role: str, ref_state: Any, sc: Spacecraft) -> ResonantOrbit | None:
        key = (role, sc.id)
        return resonant.orbits.get(key) if usable and ref_state is None else None

    t0 = float(config.scenario.start_tu)
    new_targets = []
    for ref, sc in zip(config.scenario.targets, targets):
        orbit = counterpart("target", ref.state, sc)
        new_targets.append(sc if orbit is None else replace(sc, state=orbit.states(np.array([t0]), sun)[0]))
    flown = []
    for ref, sc in zip(config.scenario.observers, observers):
        orbit = counterpart("observer", ref.state, sc)
        flown.append(
            bcr4bp.propagate(sc.state, times, t0, stm=False, sun=sun).states if orbit is None else orbit.states(times, sun)
        )
    return partial(bcr4bp.propagate, sun=sun), observers, tuple(new_targets), np.stack(flown)


def build_scenario(config: RunConfig) -> Scenario:
    """Convert the config to nondimensional units and integrate the world (observers, truth).

    Impossible scenarios (:func:`check_config`, :func:`check_world`) raise one-line UserErrors.
    """
    check_config(config)
    tic = time.perf_counter()
    sensor = config.sensor
    grid = mission_grid(config.scenario.start_tu, sensor.exposure_tu, sensor.buffer_tu, config.run.duration)
    observers = _spacecraft(config, "observer")
    targets = _spacecraft(config, "target")
    sigma = np.array([sensor.sigma_rad(o.id) for o in observers])
    p0 = config.estimator.initial.covariance_lu()
    noise = config.filter_process_noise
    try:
        dynamics, observers, targets, observer_states = truth_dynamics(config, grid.measurement_times, observers, targets)
        world = build_world(
            grid, observers, targets, sigma_rad=sigma, initial_covariance=p0, seed=config.run.seed, noise_on=sensor.noise,
            process_noise=config.truth.process_noise_model,
            initial_error=config.estimator.initial.draw_error, dynamics=dynamics, observer_states=observer_states,
        )
    except PropagationError as exc:
        raise UserError(
            f"scenario: a trajectory cannot be integrated over the mission ({exc}); a spacecraft (or a target's "
            "true start, nominal + the drawn initial error) meets the Earth or the Moon"
        ) from None
    notes = check_world(world)
    settings = LoopSettings(
        window_steps=config.planner.window_steps,
        execute_steps=config.planner.execute_steps,
        evaluation=config.planner.evaluation,
        n_min=sensor.n_min,
    )
    return Scenario(config, world, settings, p0, noise, time.perf_counter() - tic, build_feasibility(config, grid.buffer_tu),
                    notes)


def build_feasibility(config: RunConfig, buffer_tu: float) -> FeasibilityModel:
    """The config's feasibility model with per-target optics; every look allowed when every constraint is off."""
    model = config.visibility.model()
    if not model.active:
        return AllowEverything()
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
        """Write the run folder (see :mod:`sim.records.run_writer`); refuses a non-empty folder unless ``force``."""
        out = prepare_run_dir(Path(folder), force)
        write_run_folder(out, self.scenario.config, self.loop, self.scenario.world, self.summary, self.timings,
                         config_source)
        return out


def run(
    scenario: Scenario | RunConfig | str | Path,
    *,
    recorders: Sequence[Recorder] = (),
) -> RunResult:
    """Run the closed loop on a :class:`Scenario` (or a config, or a config file path).

    Ctrl-C ends the loop after the last completed window; the result then has ``interrupted`` set.
    """
    if isinstance(scenario, (str, Path)):
        scenario = load_config(scenario)
    if isinstance(scenario, RunConfig):
        scenario = build_scenario(scenario)
    world_s = scenario.build_s
    loop = ClosedLoop(
        world=scenario.world,
        filters=FilterBank(scenario.filters(), scenario.process_noise),
        planner=Planner(scenario.policy(), scenario.settings.n_min, scenario.process_noise),
        settings=scenario.settings,
        feasibility=scenario.feasibility,
        recorders=recorders,
    ).run()
    summary = summarize(loop, scenario.world, scenario.config.run.custody_threshold_km)
    timings = dict(loop.timings)
    timings["world_s"] = world_s
    timings["integration_s"] += world_s
    timings["total_s"] += world_s
    return RunResult(scenario, loop, summary, timings)

