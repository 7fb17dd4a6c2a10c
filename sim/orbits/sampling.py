"""Larger scenarios from the catalog: its orbits taken in turn, each at a random phase of its period.

Used to scale the paper's 3 x 7 scenario up (benchmarks, determinism tests): the k-th spacecraft of a
role flies the catalog orbit ``k mod (orbits of that role)`` from a phase drawn uniformly in [0, 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.orbits.catalog import Catalog
from sim.kernels.propagate import propagate_state


@dataclass(frozen=True)
class PhasedOrbit:
    """One sampled spacecraft: its catalog orbit, the phase (fraction of the period) and its state at t = 0."""

    role: str
    catalog_id: int
    family: str
    label: str
    phase: float
    state: np.ndarray

    def config_ref(self, spacecraft_id: int) -> dict[str, Any]:
        """The scenario entry (``scenario.observers`` / ``scenario.targets``) flying this orbit."""
        return {"id": int(spacecraft_id), "state": [float(v) for v in self.state], "family": self.family,
                "label": f"{self.label} @ phase {self.phase:.3f}"}


def catalog_at_random_phases(catalog: Catalog, role: str, count: int, rng: np.random.Generator) -> list[PhasedOrbit]:
    """``count`` spacecraft of ``role`` ('observer' or 'target') on the catalog's orbits in turn, at phases from ``rng``."""
    records = [rec for rec in catalog.records if rec.role == role]
    if not records:
        raise ValueError(f"the catalog has no {role!r} orbits (roles: observer, target)")
    out = []
    for k in range(int(count)):
        rec = records[k % len(records)]
        phase = float(rng.uniform(0.0, 1.0))
        state, _ = propagate_state(rec.state0, phase * rec.period_tu, 0.0, stm=False)
        out.append(PhasedOrbit(role, rec.id, rec.family, rec.label, phase, state))
    return out


def scenario_section(catalog: Catalog, observers: int, targets: int, seed: int) -> dict[str, Any]:
    """A config ``scenario`` mapping of ``observers`` x ``targets`` spacecraft at phases seeded by ``seed``
    (ids 1..M and 1..N, start time 0)."""
    rng = np.random.default_rng(seed)
    obs = catalog_at_random_phases(catalog, "observer", observers, rng)
    tgt = catalog_at_random_phases(catalog, "target", targets, rng)
    return {"observers": [o.config_ref(k + 1) for k, o in enumerate(obs)],
            "targets": [t.config_ref(k + 1) for k, t in enumerate(tgt)], "start_tu": 0.0}
