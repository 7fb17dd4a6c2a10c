"""Periodic orbits: the shipped catalog against the paper's tables, the phase-0 convention,
the correctors and continuation, member selection, errors, and the ``orbits`` CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sim.cli import main
from sim.kernels.constants import MU, SYNODIC_MONTH_TU
from sim.kernels.dynamics import jacobi_constant
from sim.orbits import families
from sim.orbits.catalog import CATALOG_SPEC, CatalogSpec, build_catalog, compare_catalogs, load_catalog
from sim.orbits.continuation import continue_family
from sim.orbits.correction import CorrectionError, FullState, SymmetricPlanar, SymmetricSpatial, correct
from sim.orbits.properties import synodic_resonance
from sim.kernels.propagate import propagate, propagate_state

CATALOG = load_catalog()
SPEC_IDS = [f"{s.role}{s.id}" for s in CATALOG_SPEC]


def _record(spec: CatalogSpec):
    return CATALOG.get(spec.role, spec.id)


def test_catalog_has_the_papers_three_observers_and_seven_targets() -> None:
    assert [r.id for r in CATALOG.observers] == [1, 2, 3]
    assert [r.id for r in CATALOG.targets] == [1, 2, 3, 4, 5, 6, 7]
    labels = [r.label for r in CATALOG.records]
    assert labels[:4] == ["L2 Halo Southern", "L1 Halo Northern", "DRO", "L2 Halo Southern"]
    assert CATALOG.get("target", 7).label == "Dragonfly Northern"
    assert CATALOG.get("target", 6).branch is None  # the table's "DRO Northern" is the planar DRO


@pytest.mark.parametrize("spec", CATALOG_SPEC, ids=SPEC_IDS)
def test_period_matches_table_to_0_01_tu(spec: CatalogSpec) -> None:
    assert abs(_record(spec).period_tu - spec.table_period_tu) < 0.01


@pytest.mark.parametrize("spec", CATALOG_SPEC, ids=SPEC_IDS)
def test_stability_index_matches_table_within_5_percent(spec: CatalogSpec) -> None:
    """Every row's table value lies in 1.00..300, so every row is checked.

    Measured: 7.026 (7.00), 2.084 (2.08), 1.000 (1.00), 290.9 (291), 1.256 (1.26),
    1.000 (1.00), 2.128 (2.14), 2.746 (2.74), 1.000 (1.00), 233.5 (225; +3.8%).
    """
    assert 1.0 <= spec.table_stability_index <= 300.0
    nu = _record(spec).stability_index
    assert abs(nu - spec.table_stability_index) <= 0.05 * spec.table_stability_index


@pytest.mark.parametrize("spec", CATALOG_SPEC, ids=SPEC_IDS)
def test_resonance_gives_exact_period(spec: CatalogSpec) -> None:
    rec = _record(spec)
    p, q = rec.resonance
    if spec.family == "dragonfly":
        # the table's 1:1 does not fit 5.55 TU; the nearest small ratio is 6:5
        assert rec.period_tu == 5.55 and (p, q) == (6, 5)
    else:
        assert (p, q) == spec.table_resonance
        assert p * rec.period_tu == pytest.approx(q * SYNODIC_MONTH_TU, rel=1e-14)


@pytest.mark.parametrize("spec", CATALOG_SPEC, ids=SPEC_IDS)
def test_every_catalog_orbit_closes_after_one_period(spec: CatalogSpec) -> None:
    rec = _record(spec)
    final, _ = propagate_state(rec.state0, rec.period_tu, stm=False)
    assert np.max(np.abs(final - rec.state0)) < 1e-9


@pytest.mark.parametrize("spec", CATALOG_SPEC, ids=SPEC_IDS)
def test_phase_zero_convention(spec: CatalogSpec) -> None:
    rec = _record(spec)
    s = rec.state0
    if rec.family in ("halo", "dro"):
        assert s[1] == 0.0 and s[3] == 0.0 and s[5] == 0.0
        half, _ = propagate_state(s, rec.period_tu / 2.0, stm=False)
        np.testing.assert_allclose(half[[1, 3, 5]], 0.0, atol=1e-9)  # the other perpendicular crossing
    if rec.family == "halo":
        assert abs(s[2]) > abs(half[2])
        assert np.sign(s[2]) == (1.0 if rec.branch == "N" else -1.0)
    elif rec.family == "dro":
        assert s[2] == 0.0 and s[0] < 1.0 - MU < half[0]
    else:
        seed = np.array(families.DRAGONFLY_SEED)
        states = propagate(s, np.linspace(0.0, rec.period_tu, 2001), stm=False).states
        assert np.linalg.norm(s - seed) <= np.min(np.linalg.norm(states - seed, axis=1)) + 1e-12
        assert np.linalg.norm(s - seed) < 0.01


def test_start_state_is_state0_propagated_by_phase() -> None:
    rec = CATALOG.get("target", 4)
    assert rec.phase == pytest.approx(0.891)
    expected, _ = propagate_state(rec.state0, rec.phase * rec.period_tu + 0.25, stm=False)
    np.testing.assert_allclose(rec.start_state(0.25), expected, atol=1e-13)
    np.testing.assert_array_equal(CATALOG.get("observer", 1).start_state(), CATALOG.get("observer", 1).state0)


def test_catalog_get_names_valid_ids_and_roles() -> None:
    with pytest.raises(KeyError, match=r"valid ids: \[1, 2, 3\]"):
        CATALOG.get("observer", 4)
    with pytest.raises(ValueError, match="unknown role 'satellite'"):
        CATALOG.get("satellite", 1)


def test_rebuild_reproduces_the_shipped_file() -> None:
    assert compare_catalogs(CATALOG, build_catalog()) == []


def test_l1_halo_period_is_not_monotonic_and_the_hint_picks_the_member() -> None:
    with pytest.raises(ValueError, match="L1 Halo Northern: period 1.9034.* occurs 2 times"):
        families.halo("L1", "N", 2 * SYNODIC_MONTH_TU / 7)
    low = families.halo("L1", "N", 2 * SYNODIC_MONTH_TU / 7, stability_index_hint=2.08)
    high = families.halo("L1", "N", 2 * SYNODIC_MONTH_TU / 7, stability_index_hint=3.0)
    assert low.stability_index == pytest.approx(2.084, abs=1e-3)
    assert high.stability_index == pytest.approx(2.864, abs=1e-3)
    assert families.halo_curve("L1").periods.min() == pytest.approx(1.80, abs=0.02)


def test_southern_branch_is_the_mirror_of_the_northern() -> None:
    period = 2 * SYNODIC_MONTH_TU / 9
    north = families.halo("L2", "N", period, stability_index_hint=1.26)
    south = families.halo("L2", "S", period, stability_index_hint=1.26)
    np.testing.assert_allclose(south.state0, north.state0 * [1, 1, -1, 1, 1, -1], atol=1e-14)
    assert south.jacobi == pytest.approx(north.jacobi, abs=1e-14)


def test_full_state_corrector_recovers_an_orbit_without_using_symmetry() -> None:
    rec = CATALOG.get("observer", 2)
    rng = np.random.default_rng(7)
    guess = rec.state0 + rng.normal(scale=1e-5, size=6)
    problem = FullState(phase_ref=guess, label="perturbed L1 halo")
    x = correct(problem, np.concatenate([guess, [rec.period_tu]]), ("period",)).x
    final, _ = propagate_state(x[:6], rec.period_tu, stm=False)
    assert np.max(np.abs(final - x[:6])) < 1e-10
    # the same orbit: the corrected state lies on the catalog orbit
    states = propagate(rec.state0, np.linspace(0.0, rec.period_tu, 4001), stm=False).states
    assert np.min(np.linalg.norm(states - x[:6], axis=1)) < 1e-4
    assert abs(rec.jacobi - float(jacobi_constant(x[:6]))) < 1e-9


def test_pseudo_arclength_steps_stay_on_the_family() -> None:
    problem = SymmetricPlanar(label="DRO test")
    start = correct(problem, np.array(families.DRO_SEED), ("x0",)).x
    curve = continue_family(problem, start, np.array([-1.0, 0.0, 0.0]), max_steps=4, ds=0.02, ds_max=0.02)
    assert curve.members.shape == (5, 3)
    for member in curve.members:
        res, _ = problem.residual(member)
        assert np.max(np.abs(res)) < 1e-12
    steps = np.linalg.norm(np.diff(curve.members, axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.02, rtol=1e-3)
    assert np.all(np.diff(curve.members[:, 0]) < 0.0)  # walked the requested way


def test_synodic_resonance() -> None:
    assert synodic_resonance(2 * SYNODIC_MONTH_TU / 5) == (5, 2)
    assert synodic_resonance(3 * SYNODIC_MONTH_TU / 10) == (10, 3)
    assert synodic_resonance(5.55) == (6, 5)
    with pytest.raises(ValueError, match="period_tu must be positive"):
        synodic_resonance(0.0)


def test_bad_inputs_name_the_orbit_and_the_reason() -> None:
    with pytest.raises(ValueError, match="unknown family 'lyapunov'"):
        families.orbit("lyapunov", 2.0)
    with pytest.raises(ValueError, match="unknown libration_point 'L3'"):
        families.halo("L3", "N", 2.0)
    with pytest.raises(ValueError, match="L2 halo: unknown branch 'X'"):
        families.halo("L2", "X", 2.0)
    with pytest.raises(ValueError, match=r"L2 Halo Northern: period 5 TU is outside the family's range \[1\.\d+, 3\.\d+\]"):
        families.halo("L2", "N", 5.0)
    with pytest.raises(ValueError, match="DRO: period 0.1 TU is outside the family's range"):
        families.dro(0.1)
    with pytest.raises(ValueError, match="Dragonfly Northern: period 4 TU is outside"):
        families.dragonfly(4.0)
    with pytest.raises(CorrectionError, match="my halo: differential correction did not converge in 2 iterations"):
        correct(SymmetricSpatial(label="my halo"), np.array([0.9, 0.3, 0.0, 1.0]), ("z0",), max_iter=2)
    with pytest.raises(ValueError, match="unknown variable"):
        correct(SymmetricSpatial(), np.array([0.9, 0.3, 0.0, 1.0]), ("period",))


def test_cli_list_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["orbits", "list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 10
    required = {"role", "id", "family", "libration_point", "branch", "period_tu", "period_days",
                "resonance", "stability_index", "jacobi", "phase", "state0"}
    for row in rows:
        assert required <= set(row)
        assert row["role"] in ("observer", "target") and isinstance(row["id"], int)
        assert row["family"] in ("halo", "dro", "dragonfly")
        assert row["libration_point"] in ("L1", "L2", None) and row["branch"] in ("N", "S", None)
        assert len(row["state0"]) == 6
    assert {(r["role"], r["id"]) for r in rows} == {(s.role, s.id) for s in CATALOG_SPEC}
    t1 = next(r for r in rows if (r["role"], r["id"]) == ("target", 1))
    assert (t1["family"], t1["libration_point"], t1["branch"]) == ("halo", "L2", "S")
    assert rows[2]["libration_point"] is None and rows[2]["branch"] is None


def test_cli_list_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["orbits", "list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 12
    assert "period_tu" in lines[0] and "jacobi" in lines[0] and "res" in lines[0]
    assert lines[5].split()[:5] == ["target", "1", "L2", "Halo", "Southern"]
    assert "2:1" in lines[5] and "290.8" in lines[5]


def test_cli_build_output_requires_write(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["orbits", "build", "--output", "x.json"]) == 2
    assert "--output needs --write" in capsys.readouterr().err
