"""Tests of the feasibility kernel against hand-computed geometry and an independent scalar loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

import sim.kernels.visibility as vis
from sim.kernels.constants import EARTH_RADIUS_KM, LU_KM, MOON_RADIUS_KM, MU, SYNODIC_MONTH_TU, TU_S
from sim.kernels.visibility import (
    AU_LU,
    REASONS,
    SUN_MAGNITUDE,
    VisibilityModel,
    feasibility,
    lambert_phase,
    noise_scale,
    sun_direction,
    sun_position,
    visual_magnitude,
)

EARTH = np.array([-MU, 0.0, 0.0])
MOON = np.array([1.0 - MU, 0.0, 0.0])
R_E = EARTH_RADIUS_KM / LU_KM
R_M = MOON_RADIUS_KM / LU_KM
SUN0 = np.array([AU_LU, 0.0, 0.0])  # Sun position at t = 0 with sun_angle0_rad = 0


def states(positions) -> np.ndarray:
    """Positions (K, L, 3) or (K, 3) -> states (K, L, 6) with zero velocity (L = 1 for (K, 3))."""
    pos = np.asarray(positions, dtype=float)
    if pos.ndim == 2:
        pos = pos[:, None, :]
    return np.concatenate([pos, np.zeros_like(pos)], axis=-1)


def run(model: VisibilityModel, observers, targets, times=(0.0,), buffer_tu: float = 0.0):
    return feasibility(model, states(observers), states(targets), np.asarray(times, dtype=float), buffer_tu)


def unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


# --- Sun -------------------------------------------------------------------------------------------


def test_sun_circles_clockwise_at_synodic_rate():
    quarter = SYNODIC_MONTH_TU / 4.0
    d = sun_direction(np.array([0.0, quarter, SYNODIC_MONTH_TU]), 0.0)
    np.testing.assert_allclose(d, [[1, 0, 0], [0, -1, 0], [1, 0, 0]], atol=1e-12)
    d = sun_direction(np.array([quarter]), math.pi / 2)
    np.testing.assert_allclose(d, [[1, 0, 0]], atol=1e-12)
    assert AU_LU == pytest.approx(149597870.7 / LU_KM)
    np.testing.assert_allclose(np.linalg.norm(sun_position(np.linspace(0, 3, 5), 0.3), axis=-1), AU_LU)


# --- Occlusion -------------------------------------------------------------------------------------


def test_target_exactly_behind_moon_is_occluded_and_one_beside_it_is_not():
    model = VisibilityModel(occlusion=True)
    observer = [[0.8, 0.0, 0.0]]
    targets = [
        [1.2, 0.0, 0.0],  # behind the Moon
        [1.2, 0.05, 0.0],  # beside it: the line passes ~9000 km from the Moon's centre
        [0.9, 0.0, 0.0],  # in front of the Moon: the Moon is beyond the target
    ]
    f = run(model, observer, targets)
    assert f.reason("moon_occluded")[0, :, 0].tolist() == [True, False, False]
    assert f.allowed[0, :, 0].tolist() == [False, True, True]
    assert not f.reason("earth_occluded").any()


def test_occlusion_at_the_moon_radius():
    # Line of sight parallel to x at height h above the Moon's centre: miss distance is exactly h.
    model = VisibilityModel(occlusion=True)
    for h, hit in ((0.99 * R_M, True), (1.01 * R_M, False)):
        f = run(model, [MOON + [-0.2, 0.0, h]], [MOON + [0.2, 0.0, h]])
        assert bool(f.reason("moon_occluded")[0, 0, 0]) is hit


def test_earth_occludes_between_observer_and_target():
    model = VisibilityModel(occlusion=True)
    f = run(model, [[0.5, 0.0, 0.0]], [[-0.5, 0.0, 0.0], [-0.5, 2.0 * R_E, 0.0]])
    assert f.reason("earth_occluded")[0, :, 0].tolist() == [True, False]
    assert f.why(0, 0, 0) == ("earth_occluded",)
    assert f.why(0, 1, 0) == ()


# --- Sun exclusion ---------------------------------------------------------------------------------


def test_target_along_sun_direction_is_excluded():
    observer = np.array([0.5, 0.3, 0.0])
    to_sun = unit(SUN0 - observer)
    perp = np.array([-to_sun[1], to_sun[0], 0.0])
    c20, s20 = math.cos(math.radians(20.0)), math.sin(math.radians(20.0))
    targets = [
        observer + 0.2 * to_sun,  # 0 deg from the Sun
        observer + 0.2 * (c20 * to_sun + s20 * perp),  # 20 deg
        observer + 0.2 * perp,  # 90 deg
    ]
    assert run(VisibilityModel(sun_exclusion_rad=math.radians(25.0)), [observer], targets).reason("sun")[0, :, 0].tolist() == [
        True,
        True,
        False,
    ]
    assert run(VisibilityModel(sun_exclusion_rad=math.radians(15.0)), [observer], targets).reason("sun")[0, :, 0].tolist() == [
        True,
        False,
        False,
    ]


def test_sun_exclusion_follows_the_sun_in_time():
    # Sun starts at +y (90 deg) and is at +x a quarter synodic month later.
    observer = np.array([0.0, 0.0, 0.0])
    target = observer + [0.1, 0.0, 0.0]
    model = VisibilityModel(sun_exclusion_rad=math.radians(10.0), sun_angle0_rad=math.radians(90.0))
    f = run(model, [[observer, observer]], [[target, target]], times=(0.0, SYNODIC_MONTH_TU / 4.0))
    assert f.reason("sun")[0, 0].tolist() == [False, True]


# --- Phase angle and brightness --------------------------------------------------------------------


def test_phase_angles_in_hand_geometry():
    observer = np.array([0.3, 0.2, 0.0])
    to_sun = unit(SUN0 - observer)
    targets = [
        observer + 0.1 * to_sun,  # between Sun and observer: backlit, 180 deg
        observer - 0.1 * to_sun,  # observer between Sun and target: 0 deg
    ]
    f = run(VisibilityModel(), [observer], targets)
    assert f.phase_angle[0, 0, 0] == pytest.approx(math.pi, abs=1e-7)
    assert f.phase_angle[0, 1, 0] == pytest.approx(0.0, abs=1e-7)
    # Target at the origin, Sun on +x, observer on +y: exactly 90 deg.
    f = run(VisibilityModel(), [[0.0, 0.1, 0.0]], [[0.0, 0.0, 0.0]])
    assert f.phase_angle[0, 0, 0] == pytest.approx(math.pi / 2, abs=1e-12)


def test_lambert_phase_values_and_bond_albedo():
    np.testing.assert_allclose(lambert_phase(np.array([0.0, math.pi / 2, math.pi])), [1.0, 1.0 / math.pi, 0.0], atol=1e-15)
    # Phase integral q = 2 int Phi sin(alpha) = 3/2, so Bond albedo p q = (2a/3)(3/2) = a.
    q = 2.0 * quad(lambda a: float(lambert_phase(a)) * math.sin(a), 0.0, math.pi)[0]
    assert q == pytest.approx(1.5, rel=1e-12)


def test_magnitude_matches_hand_computation():
    # R = 1 m = 1e-3 km, a = 0.2, d = 40000 km, alpha = 0, 1 AU from the Sun:
    # m = -26.74 - 2.5 log10((2/3) 0.2 1e-6 / 1.6e9) = -26.74 - 2.5 (-16.079181) = 13.457953
    # and alpha = 90 deg adds 2.5 log10(pi) = 1.242875: 14.700828.
    d_lu = 40000.0 / LU_KM
    m = visual_magnitude(np.array([d_lu, d_lu]), np.array([0.0, math.pi / 2]), 2.0e-3 / LU_KM, 0.2)
    np.testing.assert_allclose(m, [13.457953, 14.700828], atol=2e-6)
    # Same geometry through feasibility: target at the origin (1 AU from the Sun), observer on +y.
    model = VisibilityModel(target_diameter_lu=2.0 / 1000.0 / LU_KM, target_albedo=0.2)
    f = run(model, [[0.0, d_lu, 0.0]], [[0.0, 0.0, 0.0]])
    assert f.magnitude[0, 0, 0] == pytest.approx(14.700828, abs=2e-6)
    # A backlit target has no flux.
    assert np.isinf(visual_magnitude(d_lu, math.pi, 2.0e-3 / LU_KM, 0.2))


def test_magnitude_conserves_reflected_power():
    # The flux over a sphere of radius d around the target integrates to a pi R^2 times the solar flux.
    radius_lu, albedo, d_lu = 0.5e-3 / LU_KM, 0.3, 0.01

    def flux_ratio(alpha: float) -> float:
        return 10.0 ** (-0.4 * (float(visual_magnitude(d_lu, alpha, 2.0 * radius_lu, albedo)) - SUN_MAGNITUDE))

    power = 2.0 * math.pi * d_lu**2 * quad(lambda a: flux_ratio(a) * math.sin(a), 0.0, math.pi)[0]
    assert power == pytest.approx(albedo * math.pi * radius_lu**2, rel=1e-10)


def test_limiting_magnitude_refuses_faint_targets():
    d_lu = 40000.0 / LU_KM
    observer = [[0.0, d_lu, 0.0]]
    for limit, faint in ((14.6, True), (14.8, False)):
        f = run(VisibilityModel(limiting_magnitude=limit), observer, [[0.0, 0.0, 0.0]])
        assert bool(f.reason("faint")[0, 0, 0]) is faint


def test_noise_scale_model():
    np.testing.assert_allclose(noise_scale(np.array([10.0, 12.0, 17.0]), 12.0, 0.0), [1.0, 1.0, 10.0])
    assert float(noise_scale(17.0, 12.0, 1e8)) == pytest.approx(100.0, rel=1e-6)
    # b = 1, f = 1/2: sqrt(1.5) / (0.5 sqrt(2)) = sqrt(3).
    assert float(noise_scale(12.0 + 2.5 * math.log10(2.0), 12.0, 1.0)) == pytest.approx(math.sqrt(3.0))
    f = run(VisibilityModel(noise_ref_magnitude=13.0), [[0.0, 40000.0 / LU_KM, 0.0]], [[0.0, 0.0, 0.0]])
    assert f.sigma_scale[0, 0, 0] == pytest.approx(10.0 ** (0.2 * (14.700828 - 13.0)), rel=1e-5)


# --- Limb, range, eclipse --------------------------------------------------------------------------


def test_limb_angles_in_simple_geometry():
    # Observer 10 Earth radii from Earth's centre along +y, looking along +x:
    # angle to the centre 90 deg, angular radius asin(0.1) = 5.739 deg, limb angle 84.261 deg.
    observer = EARTH + [0.0, 10.0 * R_E, 0.0]
    side, beyond = observer + [0.3, 0.0, 0.0], EARTH - [0.0, 10.0 * R_E, 0.0]
    for limit, refused in ((84.2, False), (84.3, True)):
        assert bool(run(VisibilityModel(earth_limb_rad=math.radians(limit)), [observer], [side]).reason("earth_limb")[0, 0, 0]) is refused
    # Looking through Earth's centre: limb angle -5.739 deg.
    for limit, refused in ((-5.8, False), (-5.7, True)):
        assert bool(run(VisibilityModel(earth_limb_rad=math.radians(limit)), [observer], [beyond]).reason("earth_limb")[0, 0, 0]) is refused
    # Observer 5 Moon radii above the Moon looking straight away: 180 - asin(0.2) = 168.463 deg.
    observer = MOON + [0.0, 0.0, 5.0 * R_M]
    away = observer + [0.0, 0.0, 0.1]
    for limit, refused in ((168.4, False), (168.5, True)):
        f = run(VisibilityModel(moon_limb_rad=math.radians(limit)), [observer], [away])
        assert bool(f.reason("moon_limb")[0, 0, 0]) is refused
        assert not f.reason("earth_limb").any()


def test_max_range():
    model = VisibilityModel(max_range_lu=40000.0 / LU_KM)
    targets = [[0.0, 39999.0 / LU_KM, 0.0], [0.0, 40001.0 / LU_KM, 0.0]]
    assert run(model, [[0.0, 0.0, 0.0]], targets).reason("range")[0, :, 0].tolist() == [False, True]


def test_eclipse_in_earth_shadow():
    # Sun on +x: the shadow is behind Earth along -x.
    model = VisibilityModel(eclipse=True)
    targets = [EARTH + [-3 * R_E, 0.0, 0.0], EARTH + [-3 * R_E, 0.95 * R_E, 0.0], EARTH + [-3 * R_E, 1.05 * R_E, 0.0]]
    f = run(model, [[0.5, 0.5, 0.0]], targets)
    assert f.reason("eclipsed")[0, :, 0].tolist() == [True, True, False]


# --- Slewing ---------------------------------------------------------------------------------------


def test_slew_conflicts_in_hand_geometry():
    # Observer 0 at the origin sees targets at 0, 30 and 90 deg; observer 1 far away sees them within ~1 deg.
    # Rate 1 deg/s, settle 10 s, buffer 50 s: slews above 40 deg conflict.
    angles = np.radians([0.0, 30.0, 90.0])
    targets = [[[0.1 * math.cos(a), 0.1 * math.sin(a), 0.0]] * 3 for a in angles]
    observers = [[[0.0, 0.0, 0.0]] * 3, [[-10.0, 0.0, 0.0]] * 3]
    model = VisibilityModel(slew_rate_rad_tu=math.radians(1.0) * TU_S, settle_tu=10.0 / TU_S)
    f = run(model, observers, targets, times=(0.0, 1.0, 2.0), buffer_tu=50.0 / TU_S)
    expected = np.array([[False, False, True], [False, False, True], [True, True, False]])
    np.testing.assert_array_equal(f.slew_conflicts.step(0)[0], expected)
    assert not f.slew_conflicts.step(1)[1].any()
    dense = f.slew_conflicts.dense()
    assert dense.shape == (2, 2, 3, 3)
    np.testing.assert_array_equal(dense[0, 1], expected)
    with pytest.raises(IndexError):
        f.slew_conflicts.step(2)
    # Settling alone exceeds the buffer: every retarget conflicts, tracking never does.
    f = run(VisibilityModel(slew_rate_rad_tu=math.radians(1.0) * TU_S, settle_tu=60.0 / TU_S), observers, targets, (0.0, 1.0, 2.0), 50.0 / TU_S)
    np.testing.assert_array_equal(f.slew_conflicts.step(0), np.broadcast_to(~np.eye(3, dtype=bool), (2, 3, 3)))
    assert f.allowed.all()


# --- All off, scalar reference, shapes -------------------------------------------------------------


def random_scene(seed: int, m: int, n: int, num_steps: int):
    rng = np.random.default_rng(seed)
    times = np.sort(rng.uniform(0.0, 7.0, size=num_steps))
    obs = rng.uniform([-1.3, -1.0, -0.2], [1.3, 1.0, 0.2], size=(m, num_steps, 3))
    tgt = rng.uniform([-1.3, -1.0, -0.2], [1.3, 1.0, 0.2], size=(n, num_steps, 3))
    # Put some targets behind the Moon and Earth as seen by observer 0, and near the bodies.
    tgt[0] = 2.0 * MOON - obs[0] + rng.normal(scale=0.2 * R_M, size=(num_steps, 3))
    tgt[1] = 2.0 * EARTH - obs[0] + rng.normal(scale=0.3 * R_E, size=(num_steps, 3))
    tgt[2] = MOON + rng.normal(scale=5 * R_M, size=(num_steps, 3))
    # And one in Earth's shadow (Sun angle0 = 40 deg).
    tgt[3] = EARTH - 3 * R_E * sun_direction(times, math.radians(40.0)) + rng.normal(scale=0.1 * R_E, size=(num_steps, 3))
    return obs, tgt, times


def test_all_off_allows_everything():
    obs, tgt, times = random_scene(1, 3, 6, 5)
    f = feasibility(VisibilityModel(), states(obs), states(tgt), times, 0.01)
    assert f.allowed.all() and f.allowed.dtype == bool
    assert not f.reasons.any()
    assert f.sigma_scale is None and f.slew_conflicts is None
    assert not VisibilityModel().any_mask_constraint


def _angle(a, b) -> float:
    return math.acos(max(-1.0, min(1.0, float(np.dot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))))


def _hits(p0, p1, centre, radius) -> bool:
    """Segment p0-p1 meets the open ball, by the roots of |p0 + t (p1 - p0) - c|^2 = r^2."""
    s, w = p1 - p0, p0 - centre
    a, b, c = float(s @ s), 2.0 * float(s @ w), float(w @ w) - radius**2
    if c < 0.0 or float((p1 - centre) @ (p1 - centre)) < radius**2:
        return True
    disc = b * b - 4 * a * c
    if disc <= 0.0:
        return False
    t1, t2 = (-b - math.sqrt(disc)) / (2 * a), (-b + math.sqrt(disc)) / (2 * a)
    return t1 < 1.0 and t2 > 0.0


def test_vectorized_equals_scalar_loop(monkeypatch):
    obs, tgt, times = random_scene(7, 3, 6, 4)
    model = VisibilityModel(
        sun_exclusion_rad=math.radians(60.0),
        earth_limb_rad=math.radians(20.0),
        moon_limb_rad=math.radians(15.0),
        occlusion=True,
        eclipse=True,
        max_range_lu=1.2 * LU_KM / LU_KM,
        limiting_magnitude=18.0,
        target_diameter_lu=3.0 / 1000.0 / LU_KM,
        target_albedo=0.25,
        noise_ref_magnitude=15.0,
        noise_background_ratio=2.0,
        slew_rate_rad_tu=math.radians(0.01) * TU_S,
        settle_tu=30.0 / TU_S,
        sun_angle0_rad=math.radians(40.0),
    )
    buffer_tu = 3000.0 / TU_S
    f = feasibility(model, states(obs), states(tgt), times, buffer_tu)
    sun = sun_position(times, math.radians(40.0))
    expected = np.zeros_like(f.reasons)
    mag = np.zeros(f.magnitude.shape)
    phase = np.zeros(f.phase_angle.shape)
    for i in range(obs.shape[0]):
        for j in range(tgt.shape[0]):
            for k in range(times.size):
                o, p, s = obs[i, k], tgt[j, k], sun[k]
                look = p - o
                d = float(np.linalg.norm(look))
                phase[i, j, k] = _angle(s - p, o - p)
                phi = ((math.pi - phase[i, j, k]) * math.cos(phase[i, j, k]) + math.sin(phase[i, j, k])) / math.pi
                radius = 1.5e-3 / LU_KM
                dsun = float(np.linalg.norm(s - p))
                mag[i, j, k] = SUN_MAGNITUDE - 2.5 * math.log10(
                    (2 / 3) * 0.25 * radius**2 / d**2 * phi * (AU_LU / dsun) ** 2
                )
                row = {
                    "sun": math.degrees(_angle(look, s - o)) < 60.0,
                    "earth_occluded": _hits(o, p, EARTH, R_E),
                    "moon_occluded": _hits(o, p, MOON, R_M),
                    "earth_limb": math.degrees(_angle(look, EARTH - o) - math.asin(R_E / np.linalg.norm(EARTH - o)))
                    < 20.0,
                    "moon_limb": math.degrees(_angle(look, MOON - o) - math.asin(R_M / np.linalg.norm(MOON - o)))
                    < 15.0,
                    "range": d * LU_KM > 1.2 * LU_KM,
                    "eclipsed": _hits(p, s, EARTH, R_E) or _hits(p, s, MOON, R_M),
                    "faint": mag[i, j, k] > 18.0,
                }
                expected[:, i, j, k] = [row[name] for name in REASONS]
    np.testing.assert_allclose(f.phase_angle, phase, atol=1e-9)
    np.testing.assert_allclose(f.magnitude, mag, atol=1e-9)
    np.testing.assert_array_equal(f.reasons, expected)
    np.testing.assert_array_equal(f.allowed, ~expected.any(axis=0))
    assert f.reasons.any(axis=(1, 2, 3)).all(), "every reason should refuse something in this scene"
    assert f.allowed.any()

    # Slew: angle / rate + settle > buffer, rate in rad/s.
    rate = math.radians(0.01)
    conflicts = f.slew_conflicts.dense()
    for i in range(obs.shape[0]):
        for k in range(times.size - 1):
            for j in range(tgt.shape[0]):
                for jj in range(tgt.shape[0]):
                    need = _angle(tgt[j, k] - obs[i, k], tgt[jj, k + 1] - obs[i, k + 1]) / rate + 30.0
                    assert conflicts[i, k, j, jj] == (jj != j and need > 3000.0)
    assert conflicts.any() and not conflicts.all()

    # Chunking over targets does not change anything.
    monkeypatch.setattr(vis, "_CHUNK_ELEMENTS", 1)
    g = feasibility(model, states(obs), states(tgt), times, buffer_tu)
    for name in ("allowed", "reasons", "magnitude", "phase_angle", "range_lu", "sigma_scale"):
        np.testing.assert_array_equal(getattr(g, name), getattr(f, name))
    np.testing.assert_array_equal(g.slew_conflicts.directions, f.slew_conflicts.directions)


def test_shapes_and_errors():
    obs, tgt, times = random_scene(3, 2, 4, 5)
    f = feasibility(VisibilityModel(noise_ref_magnitude=14.0, slew_rate_rad_tu=math.radians(1.0) * TU_S), states(obs), states(tgt), times, 0.0)
    assert f.allowed.shape == f.magnitude.shape == f.phase_angle.shape == f.range_lu.shape == (2, 4, 5)
    assert f.reasons.shape == (len(REASONS), 2, 4, 5) and f.sigma_scale.shape == (2, 4, 5)
    assert f.slew_conflicts.directions.shape == (2, 4, 5, 3)
    np.testing.assert_allclose(f.range_lu, np.linalg.norm(tgt[None] - obs[:, None], axis=-1))
    with pytest.raises(ValueError, match="target_states"):
        feasibility(VisibilityModel(), states(obs), states(tgt)[:, :3], times, 0.0)
    with pytest.raises(ValueError, match="times"):
        feasibility(VisibilityModel(), states(obs), states(tgt), times[:, None], 0.0)
    with pytest.raises(ValueError, match="coincide"):
        feasibility(VisibilityModel(), states(obs), states(obs), times, 0.0)
    with pytest.raises(KeyError, match="sun"):
        f.reason("cloudy")
    for bad in (
        {"max_range_lu": 0.0},
        {"target_diameter_lu": -1e-9},
        {"target_albedo": 0.0},
        {"slew_rate_rad_tu": -1.0},
        {"settle_tu": -1.0},
        {"noise_background_ratio": -1.0},
        {"limiting_magnitude": float("nan")},
        {"sun_exclusion_rad": float("inf")},
    ):
        with pytest.raises(ValueError, match=f"VisibilityModel.{next(iter(bad))}"):
            VisibilityModel(**bad)
