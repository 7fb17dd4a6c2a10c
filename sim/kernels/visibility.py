"""Observation feasibility: Sun, Earth and Moon constraints, target brightness, sensor slewing.

A pure, vectorized kernel in nondimensional units throughout (LU, TU, rad).
:class:`VisibilityModel` holds the parameters (each constraint off by default); the run config's
``visibility`` section declares them in physical units with their ranges and converts them into this
model once (:meth:`sim.config.schema.VisibilityConfig.model`). :func:`feasibility` turns observer and
target trajectories sampled on one time grid into an allowed-mask ``(M, N, L)``, the reason of each
refusal, the target's apparent magnitude and solar phase angle, an optional noise scale, and the
slew conflicts between consecutive steps.

Geometry, in the Earth-Moon rotating frame (barycentre at the origin, Earth at (-mu, 0, 0), Moon at
(1 - mu, 0, 0)):

- **Sun** (bicircular-style): in the xy-plane at a fixed distance of 1 AU from the barycentre,
  at angle ``theta(t) = theta0 + omega_sun * t`` from +x with ``omega_sun = -2 pi / SYNODIC_MONTH_TU``
  (clockwise). The rate is the observed synodic month (29.53 d), so the lunar phase advances in
  simulated days as it does in reality and as the orbits' synodic resonance assumes. (The textbook
  bicircular rate ``-(1 - n_sun)`` with ``n_sun = 2 pi TU_S / sidereal year = 0.07625`` gives
  0.92375 rad/TU, a 30.15 d month, because the paper's TU is not 1 / the true lunar mean motion.)
  ``theta0 = 0`` puts the Sun on +x: beyond the Moon, i.e. new Moon seen from Earth. The Sun's
  finite distance is used for every direction (its parallax over 1 LU is 1/384 rad = 0.15 deg, not
  negligible next to a few-degree limb margin, and exact costs nothing).
- **Look direction** of observer i at target j, step k: ``v = r_j - r_i``, range ``d = |v|``.
- **Sun exclusion**: the angle between ``v`` and the observer-to-Sun vector; refused if below
  ``sun_exclusion_rad``.
- **Occlusion**: the segment observer-target meets the sphere of Earth (EARTH_RADIUS_KM) or of the
  Moon (MOON_RADIUS_KM): the point of the segment closest to the body's centre is inside the sphere.
  A body beyond the target (or behind the observer) never occludes.
- **Limb exclusion**: ``limb = angle(v, body centre) - arcsin(radius / distance to centre)``, the
  angle between the look direction and the body's limb as the observer sees it (negative when the
  line of sight crosses the disk); refused if below ``earth_limb_rad`` / ``moon_limb_rad``. Applied
  whether the body is in front of or behind the target: a bright limb washes out either way.
- **Range**: refused if ``d`` exceeds ``max_range_lu``.
- **Eclipse**: the target is in the shadow of Earth or Moon: the segment target-Sun meets the body
  (point Sun, no penumbra; Earth's umbra is ~1.4e6 km long, so this is the umbra out to there).
- **Phase angle** ``alpha``: the angle Sun-target-observer (0 = fully lit face, pi = backlit).
- **Brightness** (diffuse Lambertian sphere of radius R, diffuse albedo a, geometric albedo
  ``p = 2 a / 3``)::

      m = M_SUN - 2.5 log10( (2/3) a  R^2 / d^2  Phi(alpha)  (AU / d_sun)^2 ),
      Phi(alpha) = ((pi - alpha) cos(alpha) + sin(alpha)) / pi,     Phi(0) = 1,

  with ``M_SUN = -26.74`` the Sun's apparent V magnitude at 1 AU, ``d`` the observer-target range
  and ``d_sun`` the target-Sun distance (R, d, d_sun in one length unit). Equivalently
  ``a p(alpha) A / (pi d^2)`` with ``A = pi R^2`` and ``p(alpha) = (2/(3 pi))((pi - alpha) cos alpha
  + sin alpha)``. Refused if ``m > limiting_magnitude``.
- **Noise growth** (optional, ``noise_ref_magnitude`` set): the measurement noise standard
  deviation is multiplied by ``sigma_scale = max(1, SNR(m_ref) / SNR(m))``. Centroiding precision
  of a point source scales as PSF width / SNR, and the CCD equation gives ``SNR = S / sqrt(S + B)``
  with ``S`` proportional to the flux ``f = 10^(-0.4 (m - m_ref))`` (1 at ``m_ref``) and
  ``b = B / S(m_ref)`` the sky-plus-detector background relative to the source at ``m_ref``
  (``noise_background_ratio``)::

      sigma_scale = max(1, sqrt(f + b) / (f sqrt(1 + b))).

  ``b = 0``: photon-limited, ``10^(0.2 (m - m_ref))``; ``b >> 1``: background-limited,
  ``10^(0.4 (m - m_ref))``. Never below 1: the configured sigma is the floor (systematics), reached
  by targets at or brighter than ``m_ref``.
- **Slewing** (``slew_rate_rad_tu`` set): retargeting from the look direction at target j in step k
  to target j' in step k+1 takes ``angle / slew_rate + settle``; the pair conflicts if that exceeds
  the steering buffer ``buffer_tu`` (the paper's epsilon_t). Staying on the same target (j' = j) is
  tracking, never a conflict. Only consecutive steps are constrained. See :class:`SlewConflicts`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim.kernels.constants import (
    EARTH_RADIUS_KM,
    LU_KM,
    MOON_RADIUS_KM,
    MU,
    SYNODIC_MONTH_TU,
)

AU_KM: float = 149597870.7
"""Astronomical unit, km."""

AU_LU: float = AU_KM / LU_KM
"""Sun distance from the Earth-Moon barycentre, LU (about 383.9)."""

SUN_RATE_TU: float = -2.0 * math.pi / SYNODIC_MONTH_TU
"""Angular rate of the Sun in the rotating frame, rad/TU (negative: clockwise)."""

SUN_MAGNITUDE: float = -26.74
"""Apparent visual magnitude of the Sun at 1 AU."""

EARTH_CENTRE: np.ndarray = np.array([-MU, 0.0, 0.0])
MOON_CENTRE: np.ndarray = np.array([1.0 - MU, 0.0, 0.0])
EARTH_RADIUS_LU: float = EARTH_RADIUS_KM / LU_KM
MOON_RADIUS_LU: float = MOON_RADIUS_KM / LU_KM

REASONS: tuple[str, ...] = (
    "sun",
    "earth_occluded",
    "moon_occluded",
    "earth_limb",
    "moon_limb",
    "range",
    "eclipsed",
    "faint",
)
"""Names of the refusal reasons, in the order of :attr:`Feasibility.reasons`."""

_R = {name: r for r, name in enumerate(REASONS)}

_CHUNK_ELEMENTS = 1 << 17
"""Observer-target-time triples per chunk of targets (bounds the (M, n, L, 3) temporaries)."""


@dataclass(frozen=True)
class VisibilityModel:
    """Feasibility parameters, nondimensional; every constraint is off by default.

    Angles in rad, lengths in LU, times in TU, rates in rad/TU; ``None`` switches the constraint off.
    ``eclipse`` requires the target to be sunlit, ``occlusion`` requires a line of sight clear of Earth
    and Moon. Target size and albedo enter the magnitude (always reported) and the
    ``limiting_magnitude`` and noise checks. Only what the formulas need is checked here (sizes and
    rates positive, everything finite); the physical ranges of each parameter are declared once, in
    the config schema.
    """

    sun_exclusion_rad: float | None = None
    earth_limb_rad: float | None = None
    moon_limb_rad: float | None = None
    occlusion: bool = False
    eclipse: bool = False
    max_range_lu: float | None = None
    limiting_magnitude: float | None = None
    target_diameter_lu: float = 2.0e-3 / LU_KM
    target_albedo: float = 0.2
    noise_ref_magnitude: float | None = None
    noise_background_ratio: float = 0.0
    slew_rate_rad_tu: float | None = None
    settle_tu: float = 0.0
    sun_angle0_rad: float = 0.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"VisibilityModel.{name}={value}: use a finite number")
        positive = ("max_range_lu", "target_diameter_lu", "target_albedo", "slew_rate_rad_tu")
        for name in positive:
            value = getattr(self, name)
            if value is not None and not value > 0.0:
                raise ValueError(f"VisibilityModel.{name}={value}: use a positive value")
        for name in ("noise_background_ratio", "settle_tu"):
            if not getattr(self, name) >= 0.0:
                raise ValueError(f"VisibilityModel.{name}={getattr(self, name)}: use a value >= 0")

    @property
    def any_mask_constraint(self) -> bool:
        """True if any constraint that can refuse a single look is on."""
        return (
            self.sun_exclusion_rad is not None
            or self.earth_limb_rad is not None
            or self.moon_limb_rad is not None
            or self.occlusion
            or self.eclipse
            or self.max_range_lu is not None
            or self.limiting_magnitude is not None
        )

    @property
    def active(self) -> bool:
        """Any constraint, slewing or the brightness noise is on (otherwise every look is allowed as is)."""
        return self.any_mask_constraint or self.slew_rate_rad_tu is not None or self.noise_ref_magnitude is not None


@dataclass(frozen=True, eq=False)
class SlewConflicts:
    """Slew conflicts between consecutive steps, kept compact as look directions.

    ``conflict(i, k, j, j') = angle(directions[i, j, k], directions[i, j', k+1]) > max_angle_rad``
    for ``j' != j``: after looking at j in step k, observer i cannot look at j' in step k+1. This
    feeds ``u_ijk + sum_{j' in conflict(i, k, j)} u_ij'(k+1) <= 1``.

    directions: unit look vectors ``(M, N, L, 3)``.
    max_angle_rad: largest slew that fits the buffer, ``slew_rate * (buffer - settle)``, rad
        (negative when the settle time alone exceeds the buffer: every retarget conflicts).
    """

    directions: np.ndarray
    max_angle_rad: float

    @property
    def num_steps(self) -> int:
        """Number of time steps L."""
        return self.directions.shape[2]

    def step(self, k: int) -> np.ndarray:
        """Conflicts from step k to step k+1, ``(M, N, N)`` bool indexed ``[i, j, j']``."""
        if not 0 <= k < self.num_steps - 1:
            raise IndexError(f"step k={k}: use 0 <= k < L-1 = {self.num_steps - 1}")
        u0 = self.directions[:, :, k, :]
        u1 = self.directions[:, :, k + 1, :]
        n = u0.shape[1]
        if self.max_angle_rad >= math.pi:
            out = np.zeros((u0.shape[0], n, n), dtype=bool)
        elif self.max_angle_rad < 0.0:
            out = np.ones((u0.shape[0], n, n), dtype=bool)
        else:
            out = np.matmul(u0, np.swapaxes(u1, 1, 2)) < math.cos(self.max_angle_rad)
        idx = np.arange(n)
        out[:, idx, idx] = False
        return out

    def dense(self) -> np.ndarray:
        """All conflicts, ``(M, L-1, N, N)`` bool indexed ``[i, k, j, j']`` (M N^2 L bytes)."""
        m, n, num_steps, _ = self.directions.shape
        out = np.empty((m, max(num_steps - 1, 0), n, n), dtype=bool)
        for k in range(num_steps - 1):
            out[:, k] = self.step(k)
        return out


@dataclass(frozen=True, eq=False)
class Feasibility:
    """Result of :func:`feasibility`.

    allowed: ``(M, N, L)`` bool, True where observer i may look at target j in step k.
    reasons: ``(R, M, N, L)`` bool, True where the reason refuses the look; rows follow
        :data:`REASONS` (a row of a constraint that is off is all False).
    magnitude: ``(M, N, L)`` apparent visual magnitude (inf when the target is fully backlit).
    phase_angle: ``(M, N, L)`` solar phase angle Sun-target-observer, rad.
    range_lu: ``(M, N, L)`` observer-target distance, LU.
    sigma_scale: ``(M, N, L)`` noise standard deviation multiplier (>= 1), or None when off.
    slew_conflicts: :class:`SlewConflicts`, or None when slewing is off.
    """

    allowed: np.ndarray
    reasons: np.ndarray
    magnitude: np.ndarray
    phase_angle: np.ndarray
    range_lu: np.ndarray
    sigma_scale: np.ndarray | None
    slew_conflicts: SlewConflicts | None

    def reason(self, name: str) -> np.ndarray:
        """The ``(M, N, L)`` refusal mask of one named reason."""
        if name not in REASONS:
            raise KeyError(f"reason {name!r}: use one of {', '.join(REASONS)}")
        return self.reasons[_R[name]]

    def why(self, i: int, j: int, k: int) -> tuple[str, ...]:
        """Names of the reasons refusing observer i's look at target j in step k (empty if allowed)."""
        return tuple(name for r, name in enumerate(REASONS) if self.reasons[r, i, j, k])


def sun_direction(times: np.ndarray, sun_angle0: float = 0.0) -> np.ndarray:
    """Unit vector from the barycentre to the Sun, ``(L, 3)``, at times ``(L,)`` TU; angle0 in rad."""
    theta = sun_angle0 + SUN_RATE_TU * np.asarray(times, dtype=float)
    return np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)


def sun_position(times: np.ndarray, sun_angle0: float = 0.0) -> np.ndarray:
    """Sun position in the rotating frame, ``(L, 3)`` LU, at times ``(L,)`` TU; angle0 in rad."""
    return AU_LU * sun_direction(times, sun_angle0)


def lambert_phase(alpha: np.ndarray) -> np.ndarray:
    """Normalised Lambert-sphere phase function Phi(alpha) = ((pi-a) cos a + sin a) / pi, Phi(0) = 1."""
    supplement = math.pi - np.asarray(alpha, dtype=float)
    return (np.sin(supplement) - supplement * np.cos(supplement)) / math.pi


def visual_magnitude(
    range_lu: np.ndarray,
    phase_angle: np.ndarray,
    diameter_lu: float,
    albedo: float,
    sun_distance_lu: np.ndarray | float = AU_LU,
) -> np.ndarray:
    """Apparent visual magnitude of a diffuse Lambertian sphere (module docstring), broadcast.

    range_lu: observer-target distance, LU; phase_angle: rad; diameter_lu: sphere diameter, LU;
    albedo: diffuse (Lambert) albedo; sun_distance_lu: target-Sun distance, LU.
    """
    radius_lu = 0.5 * diameter_lu
    ratio = (
        (2.0 / 3.0)
        * albedo
        * (radius_lu / np.asarray(range_lu, dtype=float)) ** 2
        * np.maximum(lambert_phase(phase_angle), 0.0)
        * (AU_LU / np.asarray(sun_distance_lu, dtype=float)) ** 2
    )
    with np.errstate(divide="ignore"):
        return SUN_MAGNITUDE - 2.5 * np.log10(ratio)


def noise_scale(magnitude: np.ndarray, ref_magnitude: float, background_ratio: float) -> np.ndarray:
    """Noise sigma multiplier ``max(1, sqrt(f + b) / (f sqrt(1 + b)))``, f = 10^(-0.4 (m - m_ref))."""
    flux = 10.0 ** (-0.4 * (np.asarray(magnitude, dtype=float) - ref_magnitude))
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.sqrt(flux + background_ratio) / (flux * math.sqrt(1.0 + background_ratio))
    return np.where(flux > 0.0, np.maximum(scale, 1.0), np.inf)


def _rowdot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis with broadcasting."""
    return np.einsum("...c,...c->...", a, b)


def _angle(cos_value: np.ndarray) -> np.ndarray:
    return np.arccos(np.clip(cos_value, -1.0, 1.0))


def _segment_hits_sphere(proj: np.ndarray, seg2: np.ndarray, centre2: np.ndarray, radius: float) -> np.ndarray:
    """Segment from p0 along s (|s|^2 = seg2) meets the sphere |x - c| < radius.

    proj = s . (c - p0), centre2 = |c - p0|^2; the closest point is p0 + t s, t = clip(proj/seg2, 0, 1),
    and its squared distance to c is centre2 - 2 t proj + t^2 seg2.
    """
    t = np.clip(proj / seg2, 0.0, 1.0)
    return centre2 - 2.0 * t * proj + t * t * seg2 < radius * radius


def _limb_refused(
    proj: np.ndarray, rng: np.ndarray, centre_dist: np.ndarray, radius: float, limit: float
) -> np.ndarray:
    """Limb angle = angle(look, centre) - arcsin(radius / centre_dist) below ``limit`` (rad)."""
    angular_radius = np.arcsin(np.minimum(radius / centre_dist, 1.0))
    return _angle(proj / (rng * centre_dist)) - angular_radius < limit


def _check_inputs(
    observer_states: np.ndarray, target_states: np.ndarray, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    obs = np.asarray(observer_states, dtype=float)
    tgt = np.asarray(target_states, dtype=float)
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"times: expected a non-empty (L,) array, got shape {t.shape}")
    num_steps = t.shape[0]
    if obs.ndim != 3 or obs.shape[1:] != (num_steps, 6):
        raise ValueError(f"observer_states: expected (M, {num_steps}, 6), got {obs.shape}")
    if tgt.ndim != 3 or tgt.shape[1:] != (num_steps, 6):
        raise ValueError(f"target_states: expected (N, {num_steps}, 6), got {tgt.shape}")
    return obs, tgt, t


def feasibility(
    model: VisibilityModel,
    observer_states: np.ndarray,
    target_states: np.ndarray,
    times: np.ndarray,
    buffer_tu: float,
) -> Feasibility:
    """Feasibility of every look of M observers at N targets over L steps.

    observer_states: ``(M, L, 6)``, target_states: ``(N, L, 6)`` in LU, LU/TU (only positions are
    used); times: ``(L,)`` TU (the Sun's angle); buffer_tu: steering buffer between consecutive
    steps, TU (used only when slewing is on). With every constraint off, ``allowed`` is all True,
    ``sigma_scale`` and ``slew_conflicts`` are None. Raises ValueError on bad shapes and when an
    observer coincides with a target (look direction undefined).
    """
    obs, tgt, t = _check_inputs(observer_states, target_states, times)
    num_obs, num_tgt, num_steps = obs.shape[0], tgt.shape[0], t.shape[0]
    if model.slew_rate_rad_tu is not None and not buffer_tu >= 0.0:
        raise ValueError(f"buffer_tu={buffer_tu}: use a steering buffer >= 0 TU")

    sun = sun_position(t, model.sun_angle0_rad)  # (L, 3)
    r_obs = obs[..., :3]  # (M, L, 3)
    r_tgt = tgt[..., :3]  # (N, L, 3)

    # Per-observer and per-target quantities, (M, L) / (N, L).
    obs_to_sun = sun - r_obs
    obs_sun_dist = np.linalg.norm(obs_to_sun, axis=-1)
    tgt_to_sun = sun - r_tgt
    tgt_sun_dist2 = _rowdot(tgt_to_sun, tgt_to_sun)
    # (centre, radius LU, occlusion reason, limb reason, limb limit rad or None) per body.
    bodies = (
        (EARTH_CENTRE, EARTH_RADIUS_LU, "earth_occluded", "earth_limb", model.earth_limb_rad),
        (MOON_CENTRE, MOON_RADIUS_LU, "moon_occluded", "moon_limb", model.moon_limb_rad),
    )
    obs_to_body = [centre - r_obs for centre, *_ in bodies]
    obs_body_dist2 = [_rowdot(w, w) for w in obs_to_body]

    shape = (num_obs, num_tgt, num_steps)
    reasons = np.zeros((len(REASONS),) + shape, dtype=bool)
    magnitude = np.empty(shape)
    phase = np.empty(shape)
    rng_all = np.empty(shape)
    directions = np.empty(shape + (3,)) if model.slew_rate_rad_tu is not None else None

    if model.eclipse:
        eclipsed = np.zeros((num_tgt, num_steps), dtype=bool)
        for centre, radius, *_ in bodies:
            tgt_to_body = centre - r_tgt
            eclipsed |= _segment_hits_sphere(
                _rowdot(tgt_to_sun, tgt_to_body), tgt_sun_dist2, _rowdot(tgt_to_body, tgt_to_body), radius
            )
        reasons[_R["eclipsed"]] = eclipsed[None]

    sun_cos_limit = None if model.sun_exclusion_rad is None else math.cos(model.sun_exclusion_rad)
    chunk = max(1, _CHUNK_ELEMENTS // max(1, num_obs * num_steps))
    for j0 in range(0, num_tgt, chunk):
        js = slice(j0, min(j0 + chunk, num_tgt))
        look = r_tgt[None, js] - r_obs[:, None]  # (M, n, L, 3)
        rng2 = _rowdot(look, look)
        rng = np.sqrt(rng2)
        if not np.all(rng > 0.0):
            raise ValueError("observer and target positions coincide: the look direction is undefined")
        rng_all[:, js] = rng
        if directions is not None:
            directions[:, js] = look / rng[..., None]

        cos_phase = -_rowdot(look, tgt_to_sun[None, js]) / (rng * np.sqrt(tgt_sun_dist2[None, js]))
        phase[:, js] = _angle(cos_phase)
        magnitude[:, js] = visual_magnitude(
            rng, phase[:, js], model.target_diameter_lu, model.target_albedo, np.sqrt(tgt_sun_dist2[None, js])
        )

        if sun_cos_limit is not None:
            cos_sun = _rowdot(look, obs_to_sun[:, None]) / (rng * obs_sun_dist[:, None])
            reasons[_R["sun"], :, js] = cos_sun > sun_cos_limit
        for b, (_, radius, occluded_reason, limb_reason, limb_rad) in enumerate(bodies):
            if not model.occlusion and limb_rad is None:
                continue
            proj = _rowdot(look, obs_to_body[b][:, None])
            centre2 = obs_body_dist2[b][:, None]
            if model.occlusion:
                reasons[_R[occluded_reason], :, js] = _segment_hits_sphere(proj, rng2, centre2, radius)
            if limb_rad is not None:
                reasons[_R[limb_reason], :, js] = _limb_refused(proj, rng, np.sqrt(centre2), radius, limb_rad)
        if model.max_range_lu is not None:
            reasons[_R["range"], :, js] = rng > model.max_range_lu

    if model.limiting_magnitude is not None:
        reasons[_R["faint"]] = ~(magnitude <= model.limiting_magnitude)
    allowed = ~np.any(reasons, axis=0)

    sigma_scale = None
    if model.noise_ref_magnitude is not None:
        sigma_scale = noise_scale(magnitude, model.noise_ref_magnitude, model.noise_background_ratio)

    slew = None
    if directions is not None:
        assert model.slew_rate_rad_tu is not None
        slew = SlewConflicts(directions, model.slew_rate_rad_tu * (buffer_tu - model.settle_tu))
    return Feasibility(allowed, reasons, magnitude, phase, rng_all, sigma_scale, slew)
