"""Families of periodic orbits and selection of a member by period.

Each family is traced once per process by pseudo-arclength continuation from a seed
corrected by the project's own differential corrector (cached), then a member is picked
by period: every bracket of the requested period along the curve is refined by a
fixed-period correction, and when the period occurs more than once (the halo families
are not monotonic in period) the stability index hint picks the member.

Families and their seeds (nondimensional; the seeds are rough guesses, corrected here):

- Halo (L1, L2): xz-symmetric spatial orbits, :class:`SymmetricSpatial`. Traced from a
  small halo near the bifurcation from the planar Lyapunov family towards the Moon while
  the period stays inside ``HALO_PERIOD_BOUNDS``. The southern branch is the mirror
  image ``z -> -z`` of the northern one. Phase 0 is the perpendicular xz-plane crossing
  with the largest ``|z|`` (the apolune of an NRHO); the sign of its ``z`` is the branch.
- DRO: planar, :class:`SymmetricPlanar`, traced from a small DRO around the Moon in both
  directions while the period stays inside ``DRO_PERIOD_BOUNDS``. Phase 0 is the
  perpendicular x-axis crossing on the Earth side (``x < 1 - mu``).
- Dragonfly: not xz-symmetric, :class:`FullState`. Seed: the published JPL
  three-body-catalog northern member ``DRAGONFLY_SEED`` (T ~ 5.561 TU), traced a few
  steps both ways. Phase 0 is the corrected member's state nearest the seed (6-D
  Euclidean distance).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from sim.kernels.constants import MU
from sim.orbits.continuation import FamilyCurve, continue_family
from sim.orbits.correction import (
    CorrectionError,
    FullState,
    ShootingProblem,
    SymmetricPlanar,
    SymmetricSpatial,
    correct,
)
from sim.orbits.properties import PeriodicOrbit, make_orbit, orbit_label
from sim.kernels.propagate import propagate, propagate_state

FAMILIES: tuple[str, ...] = ("halo", "dro", "dragonfly")
LIBRATION_POINTS: tuple[str, ...] = ("L1", "L2")
BRANCHES: tuple[str, ...] = ("N", "S")

HALO_SEEDS: dict[str, tuple[float, float, float, float]] = {
    "L1": (0.8234, 0.0224, 0.1343, 1.37),
    "L2": (1.18, 0.02, -0.16, 1.7),
}
"""Rough ``[x0, z0, vy0, T/2]`` of a small halo near each bifurcation (z0 held while correcting)."""

HALO_PERIOD_BOUNDS: dict[str, tuple[float, float]] = {"L1": (1.5, 2.8), "L2": (1.3, 3.45)}
"""Continuation stops when the period leaves these bounds, TU."""

DRO_SEED: tuple[float, float, float] = (1.0 - MU - 0.1, 0.6, 1.0)
"""Rough ``[x0, vy0, T/2]`` of a DRO 0.1 LU from the Moon (x0 held while correcting)."""

DRO_PERIOD_BOUNDS: tuple[float, float] = (1.0, 4.5)

DRAGONFLY_SEED: tuple[float, ...] = (
    1.1115598114212446,
    0.0,
    0.18773782353883817,
    -0.007424123344268251,
    -0.22979620037171375,
    0.07084291638485501,
)
"""Published JPL three-body periodic-orbit catalog Dragonfly (northern) state, T ~ 5.561 TU."""

DRAGONFLY_SEED_PERIOD: float = 5.561
DRAGONFLY_STEPS: int = 6
"""Continuation steps on each side of the Dragonfly seed."""

_CLOSURE_TOL: float = 1e-9
_DEDUPE_TOL: float = 1e-7


@lru_cache(maxsize=4)
def halo_curve(libration_point: str) -> FamilyCurve:
    """The traced halo family of ``"L1"`` or ``"L2"`` (members ``[x0, z0, vy0, T/2]``)."""
    _check_choice("libration_point", libration_point, LIBRATION_POINTS, f"halo family at {libration_point}")
    problem = SymmetricSpatial(label=f"{libration_point} halo seed")
    start = correct(problem, np.array(HALO_SEEDS[libration_point]), ("z0",)).x
    low, high = HALO_PERIOD_BOUNDS[libration_point]
    return continue_family(
        problem,
        start,
        np.array([0.0, np.sign(start[1]), 0.0, 0.0]),
        max_steps=400,
        ds=0.01,
        ds_max=0.03,
        stop=lambda x: not low <= 2.0 * x[3] <= high,
    )


@lru_cache(maxsize=1)
def dro_curve() -> FamilyCurve:
    """The traced DRO family, small to large (members ``[x0, vy0, T/2]``)."""
    problem = SymmetricPlanar(label="DRO seed")
    start = correct(problem, np.array(DRO_SEED), ("x0",)).x
    low, high = DRO_PERIOD_BOUNDS

    def stop(x: np.ndarray) -> bool:
        return not low <= 2.0 * x[2] <= high

    kwargs = dict(max_steps=300, ds=0.01, ds_max=0.05, stop=stop)
    inner = continue_family(problem, start, np.array([1.0, 0.0, 0.0]), **kwargs)
    outer = continue_family(problem, start, np.array([-1.0, 0.0, 0.0]), **kwargs)
    members = np.vstack([inner.members[::-1], outer.members[1:]])
    return FamilyCurve(members=members, periods=np.concatenate([inner.periods[::-1], outer.periods[1:]]))


def _dragonfly_problem(phase_ref: np.ndarray) -> FullState:
    return FullState(phase_ref=np.asarray(phase_ref, dtype=float), label="Dragonfly Northern")


@lru_cache(maxsize=1)
def dragonfly_curve() -> FamilyCurve:
    """The traced Dragonfly family near the seed (members ``[x0 (6), T]``)."""
    seed = np.array(DRAGONFLY_SEED)
    problem = _dragonfly_problem(seed)
    start = correct(problem, np.concatenate([seed, [DRAGONFLY_SEED_PERIOD]])).x
    kwargs = dict(max_steps=DRAGONFLY_STEPS, ds=0.01, ds_max=0.02)
    down = continue_family(problem, start, np.r_[np.zeros(6), -1.0], **kwargs)
    up = continue_family(problem, start, np.r_[np.zeros(6), 1.0], **kwargs)
    members = np.vstack([down.members[::-1], up.members[1:]])
    return FamilyCurve(members=members, periods=np.concatenate([down.periods[::-1], up.periods[1:]]))


def _check_choice(field: str, value: object, valid: tuple[str, ...], what: str) -> None:
    if value not in valid:
        raise ValueError(f"{what}: unknown {field} {value!r}; valid: {list(valid)}")


def _candidates(
    problem: ShootingProblem, curve: FamilyCurve, period_tu: float, period_name: str, period_scale: float, label: str
) -> list[np.ndarray]:
    """Fixed-period corrections at every bracket of ``period_tu`` along the curve."""
    lo, hi = float(curve.periods.min()), float(curve.periods.max())
    if not lo <= period_tu <= hi:
        raise ValueError(
            f"{label}: period {period_tu:.6g} TU is outside the family's range [{lo:.4f}, {hi:.4f}] TU"
        )
    idx = problem.names.index(period_name)
    diff = curve.periods - period_tu
    found: list[np.ndarray] = []
    for k in np.flatnonzero(diff[:-1] * diff[1:] <= 0.0):
        w = diff[k] / (diff[k] - diff[k + 1]) if diff[k] != diff[k + 1] else 0.0
        guess = (1.0 - w) * curve.members[k] + w * curve.members[k + 1]
        guess[idx] = period_tu * period_scale
        try:
            x = correct(problem, guess, (period_name,)).x
        except CorrectionError as exc:
            raise CorrectionError(f"{label} at period {period_tu:.6g} TU: {exc}") from exc
        if all(np.max(np.abs(x - other)) > _DEDUPE_TOL for other in found):
            found.append(x)
    return found


def _pick(orbits: list[PeriodicOrbit], hint: float | None, label: str, period_tu: float) -> PeriodicOrbit:
    if len(orbits) == 1:
        return orbits[0]
    if hint is None:
        listing = ", ".join(f"nu={o.stability_index:.4g}" for o in orbits)
        raise ValueError(
            f"{label}: period {period_tu:.6g} TU occurs {len(orbits)} times in the family ({listing}); "
            "pass stability_index_hint to choose"
        )
    return min(orbits, key=lambda o: abs(np.log(o.stability_index / hint)))


def _check_closure(orbit: PeriodicOrbit, label: str) -> PeriodicOrbit:
    if not orbit.closure < _CLOSURE_TOL:
        raise CorrectionError(
            f"{label}: corrected orbit does not close (|x(T) - x(0)| = {orbit.closure:.2e} > {_CLOSURE_TOL:.0e})"
        )
    return orbit


def halo(
    libration_point: str, branch: str, period_tu: float, stability_index_hint: float | None = None
) -> PeriodicOrbit:
    """The halo orbit of period ``period_tu`` (TU) about ``"L1"``/``"L2"``, branch ``"N"``/``"S"``.

    ``stability_index_hint`` chooses among members sharing the period (nearest in log nu).
    """
    _check_choice("libration_point", libration_point, LIBRATION_POINTS, "halo")
    _check_choice("branch", branch, BRANCHES, f"{libration_point} halo")
    label = orbit_label("halo", libration_point, branch)
    problem = SymmetricSpatial(label=label)
    orbits = []
    for x in _candidates(problem, halo_curve(libration_point), period_tu, "half_period", 0.5, label):
        half_state, _ = propagate_state(problem.state0(x), x[3], stm=False)
        if abs(half_state[2]) > abs(x[1]):
            x = correct(problem, np.array([half_state[0], half_state[2], half_state[4], x[3]]), ("half_period",)).x
        state0 = problem.state0(x)
        if (state0[2] > 0.0) != (branch == "N"):
            state0 = state0 * np.array([1.0, 1.0, -1.0, 1.0, 1.0, -1.0]) + 0.0
        orbits.append(make_orbit("halo", libration_point, branch, state0, period_tu))
    return _check_closure(_pick(orbits, stability_index_hint, label, period_tu), label)


def dro(period_tu: float) -> PeriodicOrbit:
    """The distant retrograde orbit of period ``period_tu`` (TU)."""
    label = orbit_label("dro", None, None)
    problem = SymmetricPlanar(label=label)
    orbits = []
    for x in _candidates(problem, dro_curve(), period_tu, "half_period", 0.5, label):
        if x[0] > 1.0 - MU:
            half_state, _ = propagate_state(problem.state0(x), x[2], stm=False)
            x = correct(problem, np.array([half_state[0], half_state[4], x[2]]), ("half_period",)).x
        orbits.append(make_orbit("dro", None, None, problem.state0(x), period_tu))
    return _check_closure(_pick(orbits, None, label, period_tu), label)


def _nearest_on_orbit(state0: np.ndarray, period_tu: float, target: np.ndarray) -> np.ndarray:
    """State ``(6,)`` of the orbit through ``state0`` nearest ``target`` (6-D distance).

    A 720-step scan of one period, then a bounded 1-D minimisation around the best sample.
    """
    from scipy.optimize import minimize_scalar  # only when a catalog row is computed (slow import)

    grid = np.linspace(0.0, period_tu, 721)
    states = propagate(state0, grid, stm=False).states
    k = int(np.argmin(np.linalg.norm(states - target, axis=1)))

    def distance(t: float) -> float:
        return float(np.linalg.norm(propagate(state0, np.array([t]), stm=False).states[0] - target))

    bounds = (grid[k] - grid[1], grid[k] + grid[1])
    t_best = minimize_scalar(distance, bounds=bounds, method="bounded", options={"xatol": 1e-10}).x
    return propagate(state0, np.array([t_best]), stm=False).states[0]


def dragonfly(period_tu: float) -> PeriodicOrbit:
    """The (northern) Dragonfly orbit of period ``period_tu`` (TU); phase 0 nearest the JPL seed."""
    label = orbit_label("dragonfly", None, "N")
    seed = np.array(DRAGONFLY_SEED)
    candidates = _candidates(_dragonfly_problem(seed), dragonfly_curve(), period_tu, "period", 1.0, label)
    orbits = []
    for x in candidates:
        nearest = _nearest_on_orbit(x[:6], period_tu, seed)
        x = correct(_dragonfly_problem(nearest), np.concatenate([nearest, [period_tu]]), ("period",)).x
        orbits.append(make_orbit("dragonfly", None, "N", x[:6], period_tu))
    return _check_closure(_pick(orbits, None, label, period_tu), label)


def orbit(
    family: str,
    period_tu: float,
    libration_point: str | None = None,
    branch: str | None = None,
    stability_index_hint: float | None = None,
) -> PeriodicOrbit:
    """Any supported family member by name: ``"halo"`` (needs point and branch), ``"dro"``, ``"dragonfly"``."""
    _check_choice("family", family, FAMILIES, "orbit")
    if family == "halo":
        if libration_point is None or branch is None:
            raise ValueError("halo: libration_point ('L1'/'L2') and branch ('N'/'S') are required")
        return halo(libration_point, branch, period_tu, stability_index_hint)
    if family == "dro":
        return dro(period_tu)
    return dragonfly(period_tu)
