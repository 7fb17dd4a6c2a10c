"""Run configuration: the pydantic v2 schema of a run config (YAML reading and errors: :mod:`sim.config.loading`).

A run config has seven sections in physical units. The nondimensional values the kernels take (LU,
TU, rad) come from the sections' own properties and methods below (``sensor.exposure_tu``,
``sensor.sigma_rad(id)``, ``estimator.initial.covariance_lu()``, ``filter_process_noise``,
``truth.process_noise_model``, ``visibility.model()``, ``run.duration``): this module is the one
boundary where units change.

- ``scenario``: observers and targets, each by catalog id (``3`` or ``{id: 3}``) or explicit
  (``{id: 8, state: [6 numbers, LU and LU/TU at the start time], family: halo, label: ...}``), and the
  start time (``start_tu``).
- ``sensor``: angle noise ``sigma_arcsec``, ``exposure_s``, steering ``buffer_s``, ``n_min`` looks per
  target per window, ``noise`` on/off, and per-observer overrides of ``sigma_arcsec``. Exposure and
  buffer are shared because they define the common decision grid t_k = t0 + k (dt + eps).
- ``estimator``: ``kind`` (ekf | ekf-filterpy | eif | ukf | ukf-filterpy), initial 1-sigma ``pos_sigma_km`` / ``vel_sigma_mps`` or a full
  ``covariance`` (km, m/s units), optional ``process_noise`` (the filters' white-acceleration model).
- ``truth``: the truth's ``dynamics`` (cr3bp | bcr4bp: the filters always predict with the CR3BP) and
  optional ``process_noise`` kicks on the truth itself.
- ``planner``: ``policy`` id and its ``options``, ``window_steps`` W, ``execute_steps`` E,
  ``evaluation`` (window_end | mission_end), and for the optimising policies ``mip_rel_gap``, the work
  budgets ``rounds`` and ``node_limit`` (they decide results) and the optional wall-clock safety net
  ``time_limit_s``.
- ``run``: ``seed``, ``duration_days`` or ``duration_tu``, ``output_dir``, ``custody_threshold_km``.
- ``visibility``: the observation-feasibility model (Sun exclusion, Earth/Moon limbs and occlusion,
  eclipse, range, target brightness, slewing; see :mod:`sim.kernels.visibility`), every constraint off by
  default; per-target ``diameter_m`` / ``albedo`` overrides by target id.

Unknown keys are errors. Every float must be finite (``.inf`` and ``.nan`` are refused everywhere)
and lie in the physical range declared with its field below (e.g. ``sigma_arcsec`` in [0.001,
3600]); scenario sanity that needs the whole config (exposure, start time, states inside a body)
is checked in :mod:`sim.api`. Every error raised here is a :class:`~sim.errors.UserError` whose
message is one line: ``FILE: FIELD: what is wrong; what is valid``.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

import numpy as np

from sim.errors import UserError
from sim.kernels.constants import ARCSEC_RAD, LU_KM, TU_S, VU_KMS, days_to_tu, km_to_lu, mps_to_vu, s_to_tu
from sim.kernels.process_noise import ProcessNoise
from sim.kernels.visibility import VisibilityModel

# ---------------------------------------------------------------- physical ranges (each declared once)

SigmaArcsec = Annotated[float, Field(ge=1e-3, le=3600.0)]
"""Angle noise 1-sigma, arcsec: a milliarcsecond (the best astrometry) to a degree."""
POS_SIGMA_KM_RANGE: tuple[float, float] = (1e-6, 1e5)
"""Initial position 1-sigma per axis, km: a millimetre to a quarter of the Earth-Moon distance."""
VEL_SIGMA_MPS_RANGE: tuple[float, float] = (1e-6, 1e4)
"""Initial velocity 1-sigma per axis, m/s: a micrometre per second to 10 km/s."""
MAX_DURATION_DAYS: float = 3650.0
"""Longest mission, days (ten years)."""
DiameterM = Annotated[float, Field(gt=0, le=1e4)]
"""Target diameter (diffuse sphere), m: up to 10 km."""
Albedo = Annotated[float, Field(gt=0, le=1)]
"""Diffuse (Lambert) albedo."""
Magnitude = Annotated[float, Field(ge=-30.0, le=40.0)]
"""Apparent visual magnitude: brighter than the Sun (-26.7) to fainter than any telescope's limit."""
Seconds = Annotated[float, Field(ge=0, le=86400.0)]
"""A duration of at most one day, s."""
Steps = Annotated[int, Field(ge=1, le=100_000)]
"""A count of decision steps."""
Rounds = Annotated[int | None, Field(
    ge=1, le=1_000_000,
    description="Work budget: rounds of column generation / Lagrangian per window (null: the policy's default, 200).",
)]
"""The predictive policies' round budget (null: their default)."""
NodeLimit = Annotated[int | None, Field(
    ge=0, le=100_000_000,
    description="Work budget: branch-and-bound nodes per MIP solve (null: the policy's default, 2000; 0: no MIP).",
)]
"""The predictive policies' MIP node budget (null: their default)."""


class _Section(BaseModel):
    # allow_inf_nan=False: one rule for every float of every section (lists and nested models included).
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class OrbitRef(_Section):
    """One spacecraft: a catalog id alone, or an explicit start state with its family."""

    id: int = Field(ge=0, le=2**31 - 1, description="Catalog id (as in the paper's tables) or, with `state`, a free identifier.")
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
        return self


def _orbit_refs(value: Any) -> Any:
    if isinstance(value, list):
        return [{"id": v} if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


class ScenarioConfig(_Section):
    """Who observes whom, from when."""

    observers: list[OrbitRef] = Field(min_length=1, description="Observer spacecraft (known states).")
    targets: list[OrbitRef] = Field(min_length=1, description="Target spacecraft (estimated).")
    start_tu: float = Field(
        default=0.0, description="Scenario start time t0, TU (orbit phases refer to t = 0; bounded in sim.api)."
    )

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

    sigma_arcsec: SigmaArcsec = Field(description="Angle noise 1-sigma of this observer, arcsec.")


class _ExposureInTu:
    """``exposure_tu`` and ``buffer_tu`` of a section declaring the fields ``exposure_s`` and ``buffer_s`` (not
    annotated here: pydantic would order them ahead of the section's own fields)."""

    @property
    def exposure_tu(self) -> float:
        """Exposure dt, TU."""
        return s_to_tu(self.exposure_s)  # type: ignore[attr-defined]

    @property
    def buffer_tu(self) -> float:
        """Steering buffer eps, TU."""
        return s_to_tu(self.buffer_s)  # type: ignore[attr-defined]


class _WorkBudgetOptions:
    """The work budgets a section sets, as policy options, of a section declaring ``rounds`` and
    ``node_limit`` (not annotated here, as in :class:`_ExposureInTu`)."""

    def budget_options(self) -> dict[str, int]:
        """``rounds`` / ``node_limit`` where set (unset: the policy's default)."""
        budgets = (("rounds", self.rounds), ("node_limit", self.node_limit))  # type: ignore[attr-defined]
        return {name: value for name, value in budgets if value is not None}


class SensorConfig(_ExposureInTu, _Section):
    """Optical sensor shared by the observers (overrides per observer id)."""

    sigma_arcsec: SigmaArcsec = Field(default=2.0, description="Angle noise 1-sigma, arcsec.")
    exposure_s: Seconds = Field(default=300.0, gt=0, description="Exposure time dt, s (at least sim.api.MIN_EXPOSURE_S).")
    buffer_s: Seconds = Field(default=60.0, description="Steering buffer eps between exposures, s.")
    n_min: int = Field(default=2, ge=0, le=1000, description="Minimum looks per target in each window's executed steps.")
    noise: bool = Field(default=True, description="Add measurement noise (false: exact measurements).")
    observers: dict[int, ObserverSensor] = Field(default_factory=dict, description="Overrides by observer id.")

    def sigma_rad(self, observer_id: int) -> float:
        """Angle-noise 1-sigma of observer ``observer_id`` (its override, else the shared one), rad."""
        own = self.observers.get(observer_id)
        return (own.sigma_arcsec if own is not None else self.sigma_arcsec) * ARCSEC_RAD


class InitialUncertainty(_Section):
    """Initial estimate error: diagonal 1-sigmas or a full covariance."""

    pos_sigma_km: float = Field(
        default=10.0, ge=POS_SIGMA_KM_RANGE[0], le=POS_SIGMA_KM_RANGE[1], description="Initial 1-sigma per position axis, km."
    )
    vel_sigma_mps: float = Field(
        default=10.0, ge=VEL_SIGMA_MPS_RANGE[0], le=VEL_SIGMA_MPS_RANGE[1], description="Initial 1-sigma per velocity axis, m/s."
    )
    covariance: list[Annotated[list[float], Field(min_length=6, max_length=6)]] | None = Field(
        default=None,
        min_length=6,
        max_length=6,
        description="Full 6x6 covariance in km and m/s (km^2, km m/s, (m/s)^2); replaces the sigmas (its "
        "1-sigmas within the sigmas' ranges).",
    )
    draw_error: bool = Field(
        default=True,
        description="Start the truth at nominal + an error drawn from this covariance (false: a perfect initial estimate).",
    )

    def covariance_lu(self) -> np.ndarray:
        """The initial covariance ``(6, 6)`` in LU and LU/TU."""
        if self.covariance is not None:
            scale = np.array([1.0 / LU_KM] * 3 + [1.0 / (VU_KMS * 1000.0)] * 3)
            return np.asarray(self.covariance, dtype=float) * np.outer(scale, scale)
        return np.diag([km_to_lu(self.pos_sigma_km) ** 2] * 3 + [mps_to_vu(self.vel_sigma_mps) ** 2] * 3)


TUNED_PROCESS_NOISE_M2_S3: dict[str, float] = {"cr3bp": 1e-12, "bcr4bp": 1.5e-5}
"""The filters' white-acceleration PSD per truth model (``accel_psd_m2_s3: auto``), m^2/s^3, chosen by
``benchmarks/sweep_process_noise.py`` (the smallest PSD keeping the paper scenario's time-averaged NEES
in band over 2 days) and the 28-day truth-model campaign (see the README). cr3bp: only linearisation error
to cover; bcr4bp: the Sun's unmodelled tidal acceleration (~1.5e-5 m/s^2 near the Moon), 1.5e-5 rather than
the 2-day 1e-5 because targets looked at only a few times a block late in a 28-day mission need more,
and 2e-5 leaves the 2-day filters too conservative."""


def process_noise_lu(psd_m2_s3: float) -> ProcessNoise:
    """White acceleration noise in LU^2/TU^3 from a PSD in m^2/s^3."""
    return ProcessNoise(psd_m2_s3 * TU_S**3 / (LU_KM * 1000.0) ** 2)


class ProcessNoiseConfig(_Section):
    """White acceleration noise (SNC): the filters' model of what their CR3BP leaves out, or kicks on the truth."""

    accel_psd_m2_s3: float | Literal["auto"] = Field(
        description="Power spectral density per axis, m^2/s^3, >= 0; `auto` (filters only): the tuned value "
        "for the truth model, TUNED_PROCESS_NOISE_M2_S3."
    )

    @field_validator("accel_psd_m2_s3")
    @classmethod
    def _non_negative(cls, value: float | str) -> float | str:
        if value != "auto" and not (math.isfinite(value) and 0.0 <= value <= 1e-2):
            raise ValueError("must be a PSD in [0, 1e-2] m^2/s^3 (1e-2: ~30 m/s of velocity noise a day), or auto")
        return value


class EstimatorConfig(_Section):
    """Per-target estimator."""

    kind: Literal["ekf", "ekf-filterpy", "eif", "ukf", "ukf-filterpy"] = Field(
        default="ekf",
        description="Filter: ekf (all targets batched, filterpy's numbers), ekf-filterpy (one filterpy EKF per "
        "target), eif, ukf (all targets batched, filterpy's UKF equations, CR3BP sigma points) or ukf-filterpy "
        "(one filterpy UKF per target, its reference).",
    )
    initial: InitialUncertainty = Field(default_factory=InitialUncertainty)
    process_noise: ProcessNoiseConfig | None = Field(
        default=None, description="The filters' process noise (added to every prediction); off when absent."
    )


class TruthConfig(_Section):
    """How the true targets and the observers move."""

    dynamics: Literal["cr3bp", "bcr4bp"] = Field(
        default="cr3bp",
        description="cr3bp (the filters' own model, the paper's) or bcr4bp (Sun-perturbed; catalog orbits "
        "replaced by their periodic BCR4BP counterparts, the Sun as in the visibility model).",
    )
    process_noise: ProcessNoiseConfig | None = Field(
        default=None, description="Random acceleration kicks on the truth after each step; off when absent."
    )

    @property
    def process_noise_model(self) -> ProcessNoise | None:
        """The truth's kicks, nondimensional, or None when off."""
        pn = self.process_noise
        return None if pn is None else process_noise_lu(float(pn.accel_psd_m2_s3))


class PlannerConfig(_WorkBudgetOptions, _Section):
    """Receding-horizon planning."""

    policy: str = Field(default="predictive-maxmin", description="Policy id (see policies.base registry).")
    options: dict[str, Any] = Field(default_factory=dict, description="Policy options (see its class).")
    window_steps: Steps = Field(default=60, description="W: decision steps per planning window.")
    execute_steps: Steps = Field(default=20, description="E: steps executed before re-planning (E <= W).")
    evaluation: Literal["window_end", "mission_end"] = Field(
        default="window_end", description="Where the plan's information is evaluated."
    )
    time_limit_s: Seconds | None = Field(
        default=None, gt=0,
        description="Wall-clock safety net per window, s (null: none). Results are decided by the work budgets "
        "(rounds, node_limit), so a config and seed give the same schedule under any load; a window the cap "
        "stops has status time_limit in planner.csv and may differ between machines.",
    )
    mip_rel_gap: float = Field(default=1e-3, ge=0, lt=1, description="Relative MIP gap at which a solve stops.")
    rounds: Rounds = None
    node_limit: NodeLimit = None

    @model_validator(mode="after")
    def _execute_within_window(self) -> PlannerConfig:
        if self.execute_steps > self.window_steps:
            raise ValueError(
                f"execute_steps ({self.execute_steps}) must be <= window_steps ({self.window_steps})"
            )
        return self


class TargetOptics(_Section):
    """Per-target size and albedo (overrides of the visibility section's defaults)."""

    diameter_m: DiameterM | None = Field(default=None, description="Diameter of the diffuse sphere, m.")
    albedo: Albedo | None = Field(default=None, description="Diffuse (Lambert) albedo.")


class VisibilityConfig(_Section):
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
    max_range_km: float | None = Field(default=None, gt=0, le=1e7, description="Refuse targets farther than this, km.")
    limiting_magnitude: Magnitude | None = Field(
        default=None, description="Refuse targets fainter than this apparent visual magnitude."
    )
    target_diameter_m: DiameterM = Field(default=2.0, description="Target diameter (diffuse sphere), m.")
    target_albedo: Albedo = Field(default=0.2, description="Target diffuse (Lambert) albedo.")
    targets: dict[int, TargetOptics] = Field(default_factory=dict, description="Per-target optics by target id.")
    noise_ref_magnitude: Magnitude | None = Field(
        default=None, description="Brightness noise: sigma grows for targets fainter than this magnitude."
    )
    noise_background_ratio: float = Field(
        default=0.0, ge=0, le=1e6, description="Background / source signal at the reference magnitude (0: photon-limited)."
    )
    slew_rate_deg_s: float | None = Field(default=None, gt=0, le=360, description="Sensor slew rate, deg/s.")
    settle_s: Seconds = Field(default=0.0, description="Settling time after each retarget, s.")
    sun_angle0_deg: float = Field(
        default=0.0, ge=-360, le=360, description="Sun angle from +x in the rotating frame at t = 0, deg (0: new Moon)."
    )

    def model(self) -> VisibilityModel:
        """The kernel's nondimensional :class:`~sim.kernels.visibility.VisibilityModel` (default target optics):
        the one place these parameters change units."""

        def rad(deg: float | None) -> float | None:
            return None if deg is None else math.radians(deg)

        return VisibilityModel(
            sun_exclusion_rad=rad(self.sun_exclusion_deg),
            earth_limb_rad=rad(self.earth_limb_deg),
            moon_limb_rad=rad(self.moon_limb_deg),
            occlusion=self.occlusion,
            eclipse=self.eclipse,
            max_range_lu=None if self.max_range_km is None else km_to_lu(self.max_range_km),
            limiting_magnitude=self.limiting_magnitude,
            target_diameter_lu=km_to_lu(self.target_diameter_m / 1000.0),
            target_albedo=self.target_albedo,
            noise_ref_magnitude=self.noise_ref_magnitude,
            noise_background_ratio=self.noise_background_ratio,
            slew_rate_rad_tu=None if self.slew_rate_deg_s is None else math.radians(self.slew_rate_deg_s) * TU_S,
            settle_tu=s_to_tu(self.settle_s),
            sun_angle0_rad=math.radians(self.sun_angle0_deg),
        )

    def optics(self, target_ids: list[int]) -> tuple[list[float], list[float]]:
        """Diameters (LU) and albedos of the targets ``target_ids``, overrides applied."""
        diameters, albedos = [], []
        for tid in target_ids:
            own = self.targets.get(tid)
            diameter_m = own.diameter_m if own is not None and own.diameter_m is not None else self.target_diameter_m
            diameters.append(km_to_lu(diameter_m / 1000.0))
            albedos.append(own.albedo if own is not None and own.albedo is not None else self.target_albedo)
        return diameters, albedos


class RunSettings(_Section):
    """Seed, duration, output."""

    seed: int = Field(default=0, ge=0, le=2**63 - 1, description="Seed of the truth and measurement-noise draws.")
    duration_days: float | None = Field(default=None, gt=0, le=MAX_DURATION_DAYS, description="Mission duration, days.")
    duration_tu: float | None = Field(
        default=None, gt=0, le=days_to_tu(MAX_DURATION_DAYS), description="Mission duration, TU (instead of days)."
    )
    output_dir: str = Field(default="runs", description="Parent folder of the default run folder.")
    custody_threshold_km: float = Field(
        default=100.0, gt=0, le=1e6, description="Custody: 3-sigma position uncertainty below this, km."
    )
    recording: bool = Field(default=True, description="Write recording.rrd (rerun) into the run folder.")
    figures: bool = Field(default=True, description="Write the PNG figures into the run folder.")

    @model_validator(mode="after")
    def _one_duration(self) -> RunSettings:
        if (self.duration_days is None) == (self.duration_tu is None):
            raise ValueError("give exactly one of duration_days or duration_tu")
        return self

    @property
    def duration(self) -> float:
        """Mission duration, TU."""
        return self.duration_tu if self.duration_tu is not None else days_to_tu(self.duration_days or 0.0)


class RunConfig(_Section):
    """A complete closed-loop run."""

    scenario: ScenarioConfig
    sensor: SensorConfig = Field(default_factory=SensorConfig)
    estimator: EstimatorConfig = Field(default_factory=EstimatorConfig)
    truth: TruthConfig = Field(default_factory=TruthConfig)
    planner: PlannerConfig = Field(default_factory=PlannerConfig)
    run: RunSettings
    visibility: VisibilityConfig = Field(default_factory=VisibilityConfig)

    @property
    def filter_psd_m2_s3(self) -> float | None:
        """The filters' process-noise PSD, m^2/s^3 (``auto`` resolved for the truth model), or None when off."""
        pn = self.estimator.process_noise
        if pn is None:
            return None
        return TUNED_PROCESS_NOISE_M2_S3[self.truth.dynamics] if pn.accel_psd_m2_s3 == "auto" else float(pn.accel_psd_m2_s3)

    @property
    def filter_process_noise(self) -> ProcessNoise | None:
        """The filters' process noise, nondimensional (:attr:`filter_psd_m2_s3`), or None when off."""
        psd = self.filter_psd_m2_s3
        return None if psd is None else process_noise_lu(psd)

    @property
    def step_s(self) -> float:
        """Decision-step length dt + eps, s."""
        return self.sensor.exposure_s + self.sensor.buffer_s


class PaperTableParameters(_ExposureInTu, _WorkBudgetOptions, _Section):
    """The paper table's scenario and solver parameters (``configs/paper-table.yaml``), physical units;
    the properties give the nondimensional values the kernels take.

    Attributes:
        sigma_arcsec: angle-noise 1-sigma, arcsec.
        exposure_s: exposure dt, s.  buffer_s: steering buffer eps, s.
        steps: decision steps L.  t0_tu: window start, TU.  n_min: minimum looks per target.
        observers, targets: catalog ids.
        time_limit_s, mip_rel_gap, threads, rounds, node_limit: handed to the predictive policies (the
            work budgets decide the result, so it is the same under any load; the time limit is a safety net).
    """

    sigma_arcsec: float = Field(gt=0, allow_inf_nan=False, description="Angle-noise 1-sigma, arcsec.")
    exposure_s: float = Field(gt=0, allow_inf_nan=False, description="Exposure dt, s.")
    buffer_s: float = Field(ge=0, allow_inf_nan=False, description="Steering buffer eps, s.")
    steps: int = Field(ge=1, description="Decision steps L.")
    t0_tu: float = Field(default=0.0, allow_inf_nan=False, description="Window start, TU.")
    n_min: int = Field(default=2, ge=0, description="Minimum looks per target.")
    observers: tuple[int, ...] = Field(default=(1, 2, 3), min_length=1, description="Catalog observer ids.")
    targets: tuple[int, ...] = Field(default=(1, 2, 3, 4, 5, 6, 7), min_length=1, description="Catalog target ids.")
    time_limit_s: float | None = Field(
        default=None, gt=0, allow_inf_nan=False,
        description="Wall-clock safety net per policy, s (null: none; the work budgets decide the result).",
    )
    mip_rel_gap: float = Field(default=1e-4, ge=0, lt=1, allow_inf_nan=False, description="Relative MIP gap.")
    threads: int = Field(default=1, ge=1, description="HiGHS threads.")
    rounds: Rounds = None
    node_limit: NodeLimit = None

    @property
    def sigma_rad(self) -> float:
        """Angle noise, rad."""
        return self.sigma_arcsec * ARCSEC_RAD

    @property
    def t_l_tu(self) -> float:
        """Window end t_L = t0 + steps (dt + eps), TU."""
        return self.t0_tu + self.steps * (self.exposure_tu + self.buffer_tu)

    def to_json(self) -> dict[str, Any]:
        """Parameters with the derived t_L (TU and days)."""
        return {
            "sigma_arcsec": self.sigma_arcsec,
            "exposure_s": self.exposure_s,
            "buffer_s": self.buffer_s,
            "steps": self.steps,
            "t0_tu": self.t0_tu,
            "t_L_tu": self.t_l_tu,
            "horizon_days": (self.t_l_tu - self.t0_tu) * TU_S / 86400.0,
            "n_min": self.n_min,
            "observers": list(self.observers),
            "targets": list(self.targets),
            "time_limit_s": self.time_limit_s,
            "mip_rel_gap": self.mip_rel_gap,
            "rounds": self.rounds,
            "node_limit": self.node_limit,
        }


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
        mat = np.array(cov, dtype=float)
        if not np.allclose(mat, mat.T, rtol=1e-12, atol=0.0) or np.any(np.linalg.eigvalsh(0.5 * (mat + mat.T)) <= 0):
            raise UserError(
                f"{source}: estimator.initial.covariance: must be symmetric positive definite (km, m/s units)"
            )
        sigmas = np.sqrt(np.diag(mat))
        for axes, (low, high), unit in (((0, 3), POS_SIGMA_KM_RANGE, "km"), ((3, 6), VEL_SIGMA_MPS_RANGE, "m/s")):
            part = sigmas[axes[0]:axes[1]]
            if part.min() < low or part.max() > high:
                raise UserError(
                    f"{source}: estimator.initial.covariance: 1-sigmas {', '.join(f'{v:.3g}' for v in part)} {unit} "
                    f"outside [{low:g}, {high:g}] {unit}"
                )
