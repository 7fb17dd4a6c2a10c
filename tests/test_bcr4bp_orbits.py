"""BCR4BP counterparts of the catalog orbits (sim/orbits/data/catalog_bcr4bp.json): patch defects over the
full resonance cycle re-measured with both integrators, the data file's Sun = the kernel's, sampling,
and the corrector reproducing a stored orbit."""

from __future__ import annotations

import numpy as np
import pytest

from sim.kernels.bcr4bp import Sun
from sim.kernels.constants import SYNODIC_MONTH_TU
from sim.orbits.bcr4bp import continue_orbit, load_resonant_catalog, patch_defects, resonant_catalog_path
from sim.orbits.catalog import load_catalog

CATALOG = load_resonant_catalog()
KEYS = sorted(CATALOG.orbits)


def test_every_catalog_orbit_has_a_counterpart_or_a_reason() -> None:
    for rec in load_catalog().records:
        key = (rec.role, rec.id)
        assert (key in CATALOG.orbits) != (key in CATALOG.missing)
        if key in CATALOG.missing:
            assert CATALOG.missing[key].startswith("not found") and "continuation in the sun's mass" in CATALOG.missing[key].lower()
            with pytest.raises(KeyError, match="no BCR4BP counterpart"):
                CATALOG.get(*key)


def test_data_file_sun_is_the_kernels() -> None:
    import json

    sun = json.loads(resonant_catalog_path().read_text())["sun"]
    ref = Sun()
    assert (sun["mass"], sun["distance_lu"], sun["rate_rad_tu"], sun["angle0_rad"]) == (ref.mass, ref.distance, ref.rate, 0.0)
    assert CATALOG.sun_angle0 == 0.0


@pytest.mark.parametrize("key", KEYS, ids=[f"{r}{i}" for r, i in KEYS])
def test_patch_defects_below_1e_9_over_the_full_cycle(key: tuple[str, int]) -> None:
    orbit = CATALOG.orbits[key]
    p, q = orbit.resonance
    assert orbit.cycle_tu == pytest.approx(q * SYNODIC_MONTH_TU, rel=1e-14)
    assert orbit.patch_times[0] == 0.0 and orbit.patch_times.size % p == 0
    defects, _ = patch_defects(orbit.patch_states, orbit.patch_times, orbit.cycle_tu, Sun(), jacobian=False)
    assert np.max(np.abs(defects)) < 1e-9
    assert orbit.max_defect < 1e-9


def test_defects_hold_with_the_scipy_integrator_too() -> None:
    # the cheapest stored orbit, re-integrated by DOP853 (tol 1e-12): an independent check of the closure
    key = min(KEYS, key=lambda k: CATALOG.orbits[k].patch_times.size)
    orbit = CATALOG.orbits[key]
    from sim.kernels.bcr4bp import propagate_state

    n = orbit.patch_times.size
    worst = 0.0
    for i in range(n):
        tf = orbit.patch_times[i + 1] if i + 1 < n else orbit.cycle_tu
        xf, _ = propagate_state(orbit.patch_states[i], tf, orbit.patch_times[i], stm=False, backend="scipy")
        worst = max(worst, float(np.max(np.abs(xf - orbit.patch_states[(i + 1) % n]))))
    assert worst < 1e-9


def test_states_follow_the_patches_and_repeat_every_cycle() -> None:
    orbit = CATALOG.orbits[KEYS[0]]
    sun = Sun()
    at_patches = orbit.states(orbit.patch_times, sun)
    np.testing.assert_allclose(at_patches, orbit.patch_states, atol=0, rtol=0)
    t = np.array([0.3 * orbit.cycle_tu, 0.71 * orbit.cycle_tu])
    np.testing.assert_allclose(orbit.states(t + orbit.cycle_tu, sun), orbit.states(t, sun), atol=1e-12)
    # just before a patch, integrating from the previous one lands on it (continuity to the defect)
    eps = 1e-9
    before = orbit.states(np.array([orbit.patch_times[1] - eps]), sun)[0]
    assert np.max(np.abs(before[:3] - orbit.patch_states[1, :3])) < 1e-8


def test_the_corrector_reproduces_the_stored_dro() -> None:
    rec = load_catalog().get("observer", 3)
    stored = CATALOG.get("observer", 3)
    again, _ = continue_orbit(rec, Sun())
    assert again is not None
    np.testing.assert_allclose(again.patch_states, stored.patch_states, atol=1e-9)
    assert again.max_deviation_km > 100.0  # the Sun moves the DRO by ~1,400 km: a real correction


def _dro_problem() -> tuple[np.ndarray, np.ndarray, float]:
    stored = CATALOG.get("observer", 3)
    return stored.patch_states, stored.patch_times, stored.cycle_tu


def test_at_zero_sun_mass_the_repeated_cr3bp_orbit_closes_at_every_start_phase() -> None:
    from sim.orbits.bcr4bp import cr3bp_guess, sun_mass_residual

    rec = load_catalog().get("observer", 3)
    _, times, cycle = _dro_problem()
    for shift in (0.0, 0.3):
        z = np.concatenate([cr3bp_guess(rec, shift, times).ravel(), [0.0]])
        f, _ = sun_mass_residual(z, times, cycle, Sun(), jacobian=False)
        assert np.max(np.abs(f)) < 1e-9


def test_the_sun_mass_column_of_the_continuation_jacobian_matches_a_wider_difference() -> None:
    from sim.orbits.bcr4bp import sun_mass_residual

    patches, times, cycle = _dro_problem()
    z = np.concatenate([patches.ravel(), [0.5]])
    _, jac = sun_mass_residual(z, times, cycle, Sun())
    h = 1e-3
    up, _ = sun_mass_residual(z + np.eye(z.size)[-1] * h, times, cycle, Sun(), jacobian=False)
    down, _ = sun_mass_residual(z - np.eye(z.size)[-1] * h, times, cycle, Sun(), jacobian=False)
    np.testing.assert_allclose(jac[:, -1], (up - down) / (2 * h), rtol=1e-4, atol=1e-9)
    # and the patch block is patch_defects' Jacobian at the scaled Sun
    from dataclasses import replace

    _, block = patch_defects(patches, times, cycle, replace(Sun(), mass=0.5 * Sun().mass))
    np.testing.assert_array_equal(jac[:, :-1], block)


def test_minimum_norm_newton_returns_to_a_stored_counterpart() -> None:
    from sim.orbits.bcr4bp import newton_patches

    patches, times, cycle = _dro_problem()
    rng = np.random.default_rng(3)
    again, err = newton_patches(patches + 1e-7 * rng.standard_normal(patches.shape), times, cycle, Sun(), iterations=6)
    assert err < 1e-10
    np.testing.assert_allclose(again, patches, atol=1e-9)


def test_orbits_passing_close_to_the_moon_get_more_patches() -> None:
    from sim.orbits.bcr4bp import CLOSE_PATCHES_PER_REV, PATCHES_PER_REV, record_patches_per_rev

    cat = load_catalog()
    assert record_patches_per_rev(cat.get("target", 2)) == CLOSE_PATCHES_PER_REV  # the NRHO
    assert record_patches_per_rev(cat.get("observer", 3)) == PATCHES_PER_REV
