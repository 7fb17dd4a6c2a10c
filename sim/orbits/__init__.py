"""Periodic orbits of the CR3BP: differential correction, continuation, families, the catalog.

- :mod:`sim.orbits.correction`: shooting problems and the Newton corrector.
- :mod:`sim.orbits.continuation`: pseudo-arclength continuation of a family.
- :mod:`sim.orbits.families`: halo (L1/L2, N/S), DRO and Dragonfly families; member by period.
- :mod:`sim.orbits.properties`: the :class:`PeriodicOrbit` value, stability index, resonance.
- :mod:`sim.orbits.catalog`: the paper's observers and targets (shipped data file).
"""

from sim.orbits.catalog import Catalog, OrbitRecord, load_catalog
from sim.orbits.continuation import FamilyCurve, continue_family
from sim.orbits.correction import CorrectionError, FullState, SymmetricPlanar, SymmetricSpatial, correct
from sim.orbits.families import dragonfly, dro, halo, orbit
from sim.orbits.properties import PeriodicOrbit, stability_index, synodic_resonance

__all__ = [
    "Catalog",
    "CorrectionError",
    "FamilyCurve",
    "FullState",
    "OrbitRecord",
    "PeriodicOrbit",
    "SymmetricPlanar",
    "SymmetricSpatial",
    "continue_family",
    "correct",
    "dragonfly",
    "dro",
    "halo",
    "load_catalog",
    "orbit",
    "stability_index",
    "synodic_resonance",
]
