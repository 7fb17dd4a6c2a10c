"""Run configuration: the pydantic v2 schema of a run config (YAML reading and errors: :mod:`sim.config.loading`).

A run config has seven sections (physical units, converted to nondimensional once, in
:mod:`sim.api`):

- ``scenario``: observers and targets, each by catalog id (``3`` or ``{id: 3}``) or explicit
  (``{id: 8, state: [6 numbers, LU and LU/TU at the start time], family: halo, label: ...}``), and the
  start time (``start_tu``).
- ``sensor``: angle noise ``sigma_arcsec``, ``exposure_s``, steering ``buffer_s``, ``n_min`` looks per
  target per window, ``noise`` on/off, and per-observer overrides of ``sigma_arcsec``. Exposure and
  buffer are shared because they define the common decision grid t_k = t0 + k (dt + eps).
- ``estimator``: ``kind`` (ekf | eif | ukf), initial 1-sigma ``pos_sigma_km`` / ``vel_sigma_mps`` or a full
  ``covariance`` (km, m/s units), optional ``process_noise`` (the filters' white-acceleration model).
- ``truth``: the truth's ``dynamics`` (cr3bp | bcr4bp: the filters always predict with the CR3BP) and
  optional ``process_noise`` kicks on the truth itself.
- ``planner``: ``policy`` id and its ``options``, ``window_steps`` W, ``execute_steps`` E,
  ``evaluation`` (window_end | mission_end), ``time_limit_s`` and ``mip_rel_gap`` (handed to the
  optimising policies).
- ``run``: ``seed``, ``duration_days`` or ``duration_tu``, ``output_dir``, ``custody_threshold_km``.
- ``visibility``: the observation-feasibility model (Sun exclusion, Earth/Moon limbs and occlusion,
  eclipse, range, target brightness, slewing; see :mod:`sim.kernels.visibility`), every constraint off by
  default; per-target ``diameter_m`` / ``albedo`` overrides by target id.

Unknown keys are errors; each field declares its type, default, range and unit once, here.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from sim.kernels.constants import TU_S, days_to_tu
from sim.errors import UserError


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class OrbitRef(_Section):
    """One spacecraft: a catalog id alone, or an explicit start state with its family."""

    id: int = Field(description="Catalog id (as in the paper's tables) or, with `state`, a free identifier.")
    state: Annotated[list[float], Field(min_length=6, max_length=6)] | None = Field(
        default=None, description="Explicit state at the start time, nondimensional (LU, LU/TU)."
    )
    family: str | None = Field(default=None, description="Family label of an explicit orbit (e.g. halo, dro).")
    label: str | None = Field(default=None, description="Human-readable name.")

    @model_validator(mode="after")
    def _explicit_needs_family(self) -> OrbitRef:
        if self.state is not None and not self.family:
            raise ValueError("an explicit `state` needs a `family` label (e.g. halo, dro, dragonfly)")
        if self.state is None and self.family is not None:
            raise ValueError("`family` is only for explicit orbits given with `state`; catalog orbits carry their own")
        if self.state is not None and not all(math.isfinite(v) for v in self.state):
            raise ValueError("`state` must be six finite numbers")
        return self


def _orbit_refs(value: Any) -> Any:
    if isinstance(value, list):
        return [{"id": v} if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


class Scenario(_Section):
    """Who observes whom, from when."""

    observers: list[OrbitRef] = Field(min_length=1, description="Observer spacecraft (known states).")
    targets: list[OrbitRef] = Field(min_length=1, description="Target spacecraft (estimated).")
    start_tu: float = Field(default=0.0, description="Scenario start time t0, TU (orbit phases refer to t = 0).")

    _refs = field_validator("observers", "targets", mode="before")(_orbit_refs)

    @field_validator("observers", "targets")
    @classmethod
    def _unique_ids(cls, value: list[OrbitRef]) -> list[OrbitRef]:
        ids = [ref.id for ref in value]
        dup = sorted({i for i in ids if ids.count(i) > 1})
        if dup:
            raise ValueError(f"ids must be unique, repeated: {dup}")
        return value


class ObserverSensor(_Section):
    """Per-observer sensor override."""

    sigma_arcsec: float = Field(gt=0, description="Angle noise 1-sigma of this observer, arcsec.")


class Sensor(_Section):
    """Optical sensor shared by the observers (overrides per observer id)."""

    sigma_arcsec: float = Field(default=2.0, gt=0, description="Angle noise 1-sigma, arcsec.")
    exposure_s: float = Field(default=300.0, gt=0, description="Exposure time dt, s.")
    buffer_s: float = Field(default=60.0, ge=0, description="Steering buffer eps between exposures, s.")
    n_min: int = Field(default=2, ge=0, description="Minimum looks per target in each window's executed steps.")
    noise: bool = Field(default=True, description="Add measurement noise (false: exact measurements).")
    observers: dict[int, ObserverSensor] = Field(default_factory=dict, description="Overrides by observer id.")


class InitialUncertainty(_Section):
    """Initial estimate error: diagonal 1-sigmas or a full covariance."""

    pos_sigma_km: float = Field(default=10.0, gt=0, description="Initial 1-sigma per position axis, km.")
    vel_sigma_mps: float = Field(default=10.0, gt=0, description="Initial 1-sigma per velocity axis, m/s.")
    covariance: list[Annotated[list[float], Field(min_length=6, max_length=6)]] | None = Field(
        default=None,
        min_length=6,
        max_length=6,
        description="Full 6x6 covariance in km and m/s (km^2, km m/s, (m/s)^2); replaces the sigmas.",
    )
    draw_error: bool = Field(
        default=True,
        description="Start the truth at nominal + an error drawn from this covariance (false: a perfect initial estimate).",
    )


TUNED_PROCESS_NOISE_M2_S3: dict[str, float] = {"cr3bp": 1e-12, "bcr4bp": 1e-5}
"""The filters' white-acceleration PSD per truth model (``accel_psd_m2_s3: auto``), m^2/s^3, chosen by
``benchmarks/sweep_process_noise.py`` (the smallest PSD keeping the paper scenario's time-averaged NEES
in band; see the README). cr3bp: only linearisation error to cover; bcr4bp: the Sun's unmodelled tidal
acceleration (~1.5e-5 m/s^2 near the Moon)."""


class ProcessNoiseConfig(_Section):
    """White acceleration noise (SNC): the filters' model of what their CR3BP leaves out, or kicks on the truth."""

    accel_psd_m2_s3: float | Literal["auto"] = Field(
        description="Power spectral density per axis, m^2/s^3, >= 0; `auto` (filters only): the tuned value "
        "for the truth model, TUNED_PROCESS_NOISE_M2_S3."
    )

    @field_validator("accel_psd_m2_s3")
    @classmethod
    def _non_negative(cls, value: float | str) -> float | str:
        if value != "auto" and not (math.isfinite(value) and value >= 0.0):
            raise ValueError("must be a finite PSD >= 0 in m^2/s^3, or auto")
        return value


class Estimator(_Section):
    """Per-target estimator."""

    kind: Literal["ekf", "eif", "ukf"] = Field(
        default="ekf", description="Filter: ekf or ukf (filterpy adapters) or eif."
    )
    initial: InitialUncertainty = Field(default_factory=InitialUncertainty)
    process_noise: ProcessNoiseConfig | None = Field(
        default=None, description="The filters' process noise (added to every prediction); off when absent."
    )


class Truth(_Section):
    """How the true targets and the observers move."""

    dynamics: Literal["cr3bp", "bcr4bp"] = Field(
        default="cr3bp",
        description="cr3bp (the filters' own model, the paper's) or bcr4bp (Sun-perturbed; catalog orbits "
        "replaced by their periodic BCR4BP counterparts, the Sun as in the visibility model).",
    )
    process_noise: ProcessNoiseConfig | None = Field(
        default=None, description="Random acceleration kicks on the truth after each step; off when absent."
    )


class Planner(_Section):
    """Receding-horizon planning."""

    policy: str = Field(default="predictive-maxmin", description="Policy id (see policies.base registry).")
    options: dict[str, Any] = Field(default_factory=dict, description="Policy options (see its class).")
    window_steps: int = Field(default=60, ge=1, description="W: decision steps per planning window.")
    execute_steps: int = Field(default=20, ge=1, description="E: steps executed before re-planning (E <= W).")
    evaluation: Literal["window_end", "mission_end"] = Field(
        default="window_end", description="Where the plan's information is evaluated."
    )
    time_limit_s: float = Field(default=10.0, gt=0, description="Solver time limit per window, s.")
    mip_rel_gap: float = Field(default=1e-3, ge=0, description="Relative MIP gap at which a solve stops.")

    @model_validator(mode="after")
    def _execute_within_window(self) -> Planner:
        if self.execute_steps > self.window_steps:
            raise ValueError(
                f"execute_steps ({self.execute_steps}) must be <= window_steps ({self.window_steps})"
            )
        return self


class TargetOptics(_Section):
    """Per-target size and albedo (overrides of the visibility section's defaults)."""

    diameter_m: float | None = Field(default=None, gt=0, description="Diameter of the diffuse sphere, m.")
    albedo: float | None = Field(default=None, gt=0, le=1, description="Diffuse (Lambert) albedo.")


class Visibility(_Section):
    """Observation feasibility; every constraint off (null / false) by default.

    Converted once into :class:`sim.kernels.visibility.VisibilityModel` (:meth:`model`); with everything off
    the loop never calls the kernel and results equal those of a config without this section.
    """

    sun_exclusion_deg: float | None = Field(
        default=None, ge=0, le=180, description="Refuse looks closer than this to the Sun, deg."
    )
    earth_limb_deg: float | None = Field(
        default=None, ge=0, le=180, description="Refuse looks closer than this to the Earth's limb, deg."
    )
    moon_limb_deg: float | None = Field(
        default=None, ge=0, le=180, description="Refuse looks closer than this to the Moon's limb, deg."
    )
    occlusion: bool = Field(default=False, description="Refuse lines of sight through the Earth or the Moon.")
    eclipse: bool = Field(default=False, description="Refuse targets in the shadow of the Earth or the Moon.")
    max_range_km: float | None = Field(default=None, gt=0, description="Refuse targets farther than this, km.")
    limiting_magnitude: float | None = Field(
        default=None, allow_inf_nan=False, description="Refuse targets fainter than this apparent visual magnitude."
    )
    target_diameter_m: float = Field(default=2.0, gt=0, description="Target diameter (diffuse sphere), m.")
    target_albedo: float = Field(default=0.2, gt=0, le=1, description="Target diffuse (Lambert) albedo.")
    targets: dict[int, TargetOptics] = Field(default_factory=dict, description="Per-target optics by target id.")
    noise_ref_magnitude: float | None = Field(
        default=None, allow_inf_nan=False, description="Brightness noise: sigma grows for targets fainter than this magnitude."
    )
    noise_background_ratio: float = Field(
        default=0.0, ge=0, description="Background / source signal at the reference magnitude (0: photon-limited)."
    )
    slew_rate_deg_s: float | None = Field(default=None, gt=0, description="Sensor slew rate, deg/s.")
    settle_s: float = Field(default=0.0, ge=0, description="Settling time after each retarget, s.")
    sun_angle0_deg: float = Field(
        default=0.0, ge=-360, le=360, description="Sun angle from +x in the rotating frame at t = 0, deg (0: new Moon)."
    )

    def model(self) -> Any:
        """The kernel's :class:`sim.kernels.visibility.VisibilityModel` (default target optics)."""
        from sim.kernels.visibility import VisibilityModel

        fields = self.model_dump(exclude={"targets"})
        return VisibilityModel(**fields)

    def optics(self, target_ids: list[int]) -> tuple[list[float], list[float]]:
        """Diameters (m) and albedos of the targets ``target_ids``, overrides applied."""
        diameters, albedos = [], []
        for tid in target_ids:
            own = self.targets.get(tid)
            diameters.append(own.diameter_m if own is not None and own.diameter_m is not None else self.target_diameter_m)
            albedos.append(own.albedo if own is not None and own.albedo is not None else self.target_albedo)
        return diameters, albedos


class Run(_Section):
    """Seed, duration, output."""

    seed: int = Field(default=0, ge=0, description="Seed of the truth and measurement-noise draws.")
    duration_days: float | None = Field(default=None, gt=0, description="Mission duration, days.")
    duration_tu: float | None = Field(default=None, gt=0, description="Mission duration, TU (instead of days).")
    output_dir: str = Field(default="runs", description="Parent folder of the default run folder.")
    custody_threshold_km: float = Field(
        default=100.0, gt=0, description="Custody: 3-sigma position uncertainty below this, km."
    )
    recording: bool = Field(default=True, description="Write recording.rrd (rerun) into the run folder.")
    figures: bool = Field(default=True, description="Write the PNG figures into the run folder.")

    @model_validator(mode="after")
    def _one_duration(self) -> Run:
        if (self.duration_days is None) == (self.duration_tu is None):
            raise ValueError("give exactly one of duration_days or duration_tu")
        return self

    @property
    def duration(self) -> float:
        """Mission duration, TU."""
        return self.duration_tu if self.duration_tu is not None else days_to_tu(self.duration_days or 0.0)


class RunConfig(_Section):
    """A complete closed-loop run."""

    scenario: Scenario
    sensor: Sensor = Field(default_factory=Sensor)
    estimator: Estimator = Field(default_factory=Estimator)
    truth: Truth = Field(default_factory=Truth)
    planner: Planner = Field(default_factory=Planner)
    run: Run
    visibility: Visibility = Field(default_factory=Visibility)

    @property
    def filter_psd_m2_s3(self) -> float | None:
        """The filters' process-noise PSD, m^2/s^3 (``auto`` resolved for the truth model), or None when off."""
        pn = self.estimator.process_noise
        if pn is None:
            return None
        return TUNED_PROCESS_NOISE_M2_S3[self.truth.dynamics] if pn.accel_psd_m2_s3 == "auto" else float(pn.accel_psd_m2_s3)

    @property
    def step_s(self) -> float:
        """Decision-step length dt + eps, s."""
        return self.sensor.exposure_s + self.sensor.buffer_s


# ---------------------------------------------------------------- consistency within one config


def check_consistency(config: RunConfig, source: str) -> None:
    """Checks across sections: per-id overrides name ids of the scenario, the mission holds one
    planning window, a full initial covariance is symmetric positive definite. Raises UserError.

    Catalog ids and policy ids are checked where the catalog and the policy registry are composed
    (:func:`sim.api.check_references`); the schema knows neither.
    """
    truth_noise = config.truth.process_noise
    if truth_noise is not None and truth_noise.accel_psd_m2_s3 == "auto":
        raise UserError(f"{source}: truth.process_noise.accel_psd_m2_s3: auto is for the filters only; give a PSD in m^2/s^3")
    for where, role, ids, refs in (
        ("visibility.targets", "target", config.visibility.targets, config.scenario.targets),
        ("sensor.observers", "observer", config.sensor.observers, config.scenario.observers),
    ):
        present = [ref.id for ref in refs]
        for key in ids:
            if key not in present:
                raise UserError(
                    f"{source}: {where}.{key}: no {role} with id {key} in the scenario; "
                    f"valid: {', '.join(map(str, present))}"
                )
    window_s = config.planner.window_steps * config.step_s
    duration_s = config.run.duration * TU_S
    if duration_s < window_s:
        which = "duration_tu" if config.run.duration_tu is not None else "duration_days"
        raise UserError(
            f"{source}: run.{which}: the mission ({duration_s:.6g} s) is shorter than one planning window "
            f"(window_steps x (exposure_s + buffer_s) = {window_s:.6g} s); give a duration of at least "
            f"{window_s / 86400.0:.6g} days or fewer window_steps"
        )
    cov = config.estimator.initial.covariance
    if cov is not None:
        import numpy as np

        mat = np.array(cov, dtype=float)
        if not np.allclose(mat, mat.T, rtol=1e-12, atol=0.0) or np.any(np.linalg.eigvalsh(0.5 * (mat + mat.T)) <= 0):
            raise UserError(
                f"{source}: estimator.initial.covariance: must be symmetric positive definite (km, m/s units)"
            )
