"""The paper's orbit catalog: 3 observers and 7 targets, built by the project's corrector.

The rows of the paper's tables "Observer Libration Point Orbits" and "Target Libration
Point Orbits" are :data:`CATALOG_SPEC`. Periods: the tables round them, so for the halo
and DRO rows the exact period comes from the synodic-resonance column, p:q meaning
``p T = q T_syn`` with ``T_syn`` = 29.530589 days; the Dragonfly row's "1:1" does not fit
its 5.55 TU (1:1 would be 6.66 TU), so its period is 5.55 TU as tabulated (its nearest
small ratio is 6:5). The target table calls target 6 "DRO Northern"; a DRO is planar, so
it is the planar DRO with the 3:1 period and branch None.

:func:`build_catalog` computes every row with :mod:`sim.orbits.families`; the result is
shipped as ``sim/orbits/data/catalog.json`` and read back by :func:`load_catalog`.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sim.kernels.constants import MU, SYNODIC_MONTH_DAYS, SYNODIC_MONTH_TU, tu_to_days
from sim.orbits import families
from sim.orbits.properties import PeriodicOrbit, orbit_label
from sim.kernels.propagate import propagate_state

ROLES: tuple[str, ...] = ("observer", "target")

PHASE0_CONVENTION: dict[str, str] = {
    "halo": "the perpendicular xz-plane crossing with the largest |z| (the apolune of an NRHO); "
    "the sign of its z is the branch (N: z > 0, S: z < 0)",
    "dro": "the perpendicular x-axis crossing on the Earth side (x < 1 - mu)",
    "dragonfly": "the corrected member's state nearest (6-D Euclidean distance) the published JPL seed "
    + str(list(families.DRAGONFLY_SEED)),
    "start_state": "the scenario's start state of an orbit is its phase-0 state propagated by phase * period_tu",
}

PERIOD_RULE: str = (
    "halo and DRO rows: period_tu = q * T_syn / p from the paper's synodic resonance p:q "
    f"(T_syn = {SYNODIC_MONTH_DAYS} days); Dragonfly row: 5.55 TU as tabulated, because the paper's "
    "'1:1' does not fit it (its nearest small ratio is 6:5)"
)


@dataclass(frozen=True)
class CatalogSpec:
    """One row of the paper's tables (period, resonance, stability index as printed)."""

    role: str
    id: int
    family: str
    libration_point: str | None
    branch: str | None
    table_period_tu: float
    table_resonance: tuple[int, int]
    table_stability_index: float
    phase: float

    @property
    def period_tu(self) -> float:
        """Exact period used for the catalog, TU (see :data:`PERIOD_RULE`)."""
        if self.family == "dragonfly":
            return self.table_period_tu
        p, q = self.table_resonance
        return q * SYNODIC_MONTH_TU / p


CATALOG_SPEC: tuple[CatalogSpec, ...] = (
    CatalogSpec("observer", 1, "halo", "L2", "S", 2.66, (5, 2), 7.00, 0.0),
    CatalogSpec("observer", 2, "halo", "L1", "N", 1.90, (7, 2), 2.08, 0.0),
    CatalogSpec("observer", 3, "dro", None, None, 3.33, (2, 1), 1.00, 0.0),
    CatalogSpec("target", 1, "halo", "L2", "S", 3.33, (2, 1), 291.0, 3.38e-2),
    CatalogSpec("target", 2, "halo", "L2", "S", 1.48, (9, 2), 1.26, 6.45e-2),
    CatalogSpec("target", 3, "halo", "L2", "N", 2.22, (3, 1), 1.00, 4.03e-1),
    CatalogSpec("target", 4, "halo", "L1", "N", 2.22, (3, 1), 2.14, 8.91e-1),
    CatalogSpec("target", 5, "halo", "L1", "S", 2.00, (10, 3), 2.74, 5.11e-1),
    CatalogSpec("target", 6, "dro", None, None, 2.22, (3, 1), 1.00, 9.57e-1),
    CatalogSpec("target", 7, "dragonfly", None, "N", 5.55, (1, 1), 225.0, 1.92e-1),
)
"""The paper's observer and target tables, row by row."""


@dataclass(frozen=True)
class OrbitRecord:
    """One catalog orbit.

    Attributes:
        role: ``"observer"`` or ``"target"``; id: as in the paper's table (unique per role).
        family, libration_point, branch: e.g. ``"halo"``, ``"L2"``, ``"S"``.
        state0: ``(6,)`` phase-0 state (LU, LU/TU).
        period_tu: TU; jacobi: Jacobi constant; stability_index: nu of the monodromy.
        resonance: synodic resonance ``(p, q)`` with p T ~ q T_syn.
        phase: fraction of the period at scenario time 0.
        label: human name, e.g. ``"L2 Halo Southern"``.
    """

    role: str
    id: int
    family: str
    libration_point: str | None
    branch: str | None
    state0: np.ndarray
    period_tu: float
    jacobi: float
    stability_index: float
    resonance: tuple[int, int] | None
    phase: float
    label: str

    @property
    def period_days(self) -> float:
        """Period in days."""
        return tu_to_days(self.period_tu)

    def start_state(self, t0_tu: float = 0.0) -> np.ndarray:
        """State ``(6,)`` at scenario time ``t0_tu``: state0 propagated by phase * T + t0_tu."""
        dt = self.phase * self.period_tu + t0_tu
        if dt == 0.0:
            return self.state0.copy()
        state, _ = propagate_state(self.state0, dt, 0.0, stm=False)
        return state

    def to_json(self) -> dict[str, Any]:
        """JSON object with the keys of ``cislunar orbits list --json``."""
        return {
            "role": self.role,
            "id": self.id,
            "label": self.label,
            "family": self.family,
            "libration_point": self.libration_point,
            "branch": self.branch,
            "period_tu": self.period_tu,
            "period_days": self.period_days,
            "resonance": list(self.resonance) if self.resonance else None,
            "stability_index": self.stability_index,
            "jacobi": self.jacobi,
            "phase": self.phase,
            "state0": [float(v) for v in self.state0],
        }


@dataclass(frozen=True)
class Catalog:
    """The observers and targets of the paper, in table order."""

    observers: tuple[OrbitRecord, ...]
    targets: tuple[OrbitRecord, ...]

    @property
    def records(self) -> tuple[OrbitRecord, ...]:
        """Observers then targets."""
        return self.observers + self.targets

    def get(self, role: str, id: int) -> OrbitRecord:
        """The record of ``role`` (``"observer"``/``"target"``) with table ``id``."""
        if role not in ROLES:
            raise ValueError(f"catalog: unknown role {role!r}; valid: {list(ROLES)}")
        rows = self.observers if role == "observer" else self.targets
        for rec in rows:
            if rec.id == id:
                return rec
        raise KeyError(f"catalog: no {role} with id {id!r}; valid ids: {[r.id for r in rows]}")


def record_from_orbit(spec: CatalogSpec, orbit: PeriodicOrbit) -> OrbitRecord:
    """Catalog record of a computed orbit for a table row."""
    return OrbitRecord(
        role=spec.role,
        id=spec.id,
        family=orbit.family,
        libration_point=orbit.libration_point,
        branch=orbit.branch,
        state0=orbit.state0.copy(),
        period_tu=orbit.period_tu,
        jacobi=orbit.jacobi,
        stability_index=orbit.stability_index,
        resonance=orbit.resonance,
        phase=spec.phase,
        label=orbit_label(orbit.family, orbit.libration_point, orbit.branch),
    )


def compute_orbit(spec: CatalogSpec) -> PeriodicOrbit:
    """Correct the table row's orbit (the stability index column disambiguates halo periods)."""
    if spec.family == "halo":
        assert spec.libration_point is not None and spec.branch is not None
        return families.halo(spec.libration_point, spec.branch, spec.period_tu, spec.table_stability_index)
    if spec.family == "dro":
        return families.dro(spec.period_tu)
    return families.dragonfly(spec.period_tu)


def build_catalog() -> Catalog:
    """Compute every row of :data:`CATALOG_SPEC` (a few seconds)."""
    records = [record_from_orbit(spec, compute_orbit(spec)) for spec in CATALOG_SPEC]
    return Catalog(
        observers=tuple(r for r in records if r.role == "observer"),
        targets=tuple(r for r in records if r.role == "target"),
    )


def catalog_to_json(catalog: Catalog) -> dict[str, Any]:
    """The data-file document of a catalog."""
    return {
        "description": "Observer and target periodic orbits of the paper's tables, computed by "
        "sim.orbits (differential correction and pseudo-arclength continuation); rebuild with "
        "`cislunar orbits build`.",
        "units": "nondimensional Earth-Moon CR3BP rotating frame: LU, TU, LU/TU; Earth at (-mu, 0, 0)",
        "mu": MU,
        "synodic_month_days": SYNODIC_MONTH_DAYS,
        "period_rule": PERIOD_RULE,
        "phase0_convention": PHASE0_CONVENTION,
        "orbits": [rec.to_json() for rec in catalog.records],
    }


def catalog_from_json(doc: dict[str, Any]) -> Catalog:
    """Parse a data-file document."""
    records = []
    for row in doc["orbits"]:
        records.append(
            OrbitRecord(
                role=row["role"],
                id=int(row["id"]),
                family=row["family"],
                libration_point=row["libration_point"],
                branch=row["branch"],
                state0=np.array(row["state0"], dtype=float),
                period_tu=float(row["period_tu"]),
                jacobi=float(row["jacobi"]),
                stability_index=float(row["stability_index"]),
                resonance=tuple(row["resonance"]) if row["resonance"] else None,
                phase=float(row["phase"]),
                label=row["label"],
            )
        )
    return Catalog(
        observers=tuple(r for r in records if r.role == "observer"),
        targets=tuple(r for r in records if r.role == "target"),
    )


def catalog_path() -> Path:
    """Path of the shipped data file."""
    return Path(str(resources.files("sim.orbits") / "data" / "catalog.json"))


def write_catalog(catalog: Catalog, path: Path) -> None:
    """Write the data file (indented JSON, full float precision)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(catalog_to_json(catalog), indent=2) + "\n")


def read_catalog(path: Path) -> Catalog:
    """Read a data file."""
    return catalog_from_json(json.loads(Path(path).read_text()))


@lru_cache(maxsize=1)
def load_catalog() -> Catalog:
    """The shipped catalog (cached)."""
    return read_catalog(catalog_path())


CHECK_TOLERANCES: dict[str, float] = {"state0": 1e-9, "period_tu": 1e-12, "jacobi": 1e-10, "stability_index": 1e-6}
"""Absolute tolerances (relative for the stability index) of :func:`compare_catalogs`."""


def compare_catalogs(reference: Catalog, other: Catalog) -> list[str]:
    """Differences beyond :data:`CHECK_TOLERANCES`, one line each (empty when they agree)."""
    problems = []
    ref = {(r.role, r.id): r for r in reference.records}
    new = {(r.role, r.id): r for r in other.records}
    for key in sorted(set(ref) ^ set(new)):
        problems.append(f"{key[0]} {key[1]}: present in only one catalog")
    for key in sorted(set(ref) & set(new)):
        a, b = ref[key], new[key]
        name = f"{key[0]} {key[1]} ({a.label})"
        for field in ("family", "libration_point", "branch", "resonance", "phase", "label"):
            if getattr(a, field) != getattr(b, field):
                problems.append(f"{name}: {field} {getattr(a, field)!r} != {getattr(b, field)!r}")
        diffs = {
            "state0": float(np.max(np.abs(a.state0 - b.state0))),
            "period_tu": abs(a.period_tu - b.period_tu),
            "jacobi": abs(a.jacobi - b.jacobi),
            "stability_index": abs(a.stability_index - b.stability_index) / a.stability_index,
        }
        for field, diff in diffs.items():
            if not diff <= CHECK_TOLERANCES[field]:
                problems.append(f"{name}: {field} differs by {diff:.3e} (tolerance {CHECK_TOLERANCES[field]:.0e})")
    return problems
