"""BCR4BP counterparts of the catalog orbits: periodic over their synodic resonance cycle.

A catalog orbit with resonance p:q (p T = q T_syn) repeats its geometry relative to the Sun every
``q T_syn``, so the Sun-perturbed problem (:mod:`sim.kernels.bcr4bp`), which is periodic in time with
period T_syn, can have a periodic solution of period ``q T_syn`` near it. It is found by multiple
shooting over the whole cycle, in scenario time (t = 0 at the mission start, the Sun at its angle
``angle0`` then): ``n = p * patches_per_rev`` patch states ``X_i`` at fixed epochs
``tau_i = i q T_syn / n``, defects ``F_i = phi(tau_{i+1}; X_i, tau_i) - X_{i+1}`` with
``X_n = X_0`` (periodicity), solved by Levenberg-Marquardt (square system ``(6n, 6n)``, Jacobian
block-bidiagonal ``[Phi_i, -I]``).

A nonautonomous periodic orbit is isolated: with the Sun's phase fixed, the Sun selects where along
the CR3BP orbit the spacecraft must be at t = 0, and the CR3BP orbit from the catalog's start phase
is in general not near a solution (the multiple-shooting Jacobian's weakest direction is a slide
along the orbit, where Newton overshoots and Levenberg-Marquardt crawls). Levenberg-Marquardt from
the catalog's phase is tried first (it sometimes slides far enough by itself). Failing that, the
counterpart is continued in the Sun's mass: at mass 0 the CR3BP orbit repeated over the cycle solves
the problem at every start phase; a weak Sun (1% of its mass) keeps only the start phases where the
defect left along the orbit (:func:`phase_residual`, a Lyapunov-Schmidt-style reduction) changes
sign, found by a scan outward from the catalog's phase and bisection; each is followed to the full
Sun by pseudo-arclength continuation in (patches, mass), which passes folds in the mass. The
counterpart kept is the first whose patches close to :data:`ACCEPT_DEFECT` and stay within
:data:`MAX_DEVIATION_LU` of its CR3BP guess (a counterpart, not a far-away orbit); its start phase
shift is recorded. Orbits passing close to the Moon (the NRHO) get more patches per revolution.

The Dragonfly row has no tabulated resonance that fits (its period 5.55 TU); its nearest small ratio
6:5 (6 x 5.55 = 33.30 TU, 5 T_syn = 33.31 TU) is tried.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sim.kernels.constants import LU_KM, MU, SYNODIC_MONTH_TU
from sim.kernels.bcr4bp import Sun, propagate, propagate_state
from sim.kernels.dynamics import eom as cr3bp_eom
from sim.orbits.catalog import Catalog, OrbitRecord
from sim.kernels.propagate import PropagationError
from sim.kernels.propagate import propagate as cr3bp_propagate

PATCHES_PER_REV: int = 4
"""Patch points per revolution of the CR3BP orbit."""

CLOSE_PATCHES_PER_REV: int = 8
CLOSE_PASS_KM: float = 10000.0
"""Patch points per revolution of an orbit passing within this distance of the Moon's centre."""

DEFECT_TOLERANCE: float = 1e-11
"""The correction stops when every patch defect (max abs, LU and LU/TU) is below this."""

ACCEPT_DEFECT: float = 1e-10
"""A start phase is accepted when its corrected patches' largest defect is below this."""

MAX_DEVIATION_LU: float = 0.1
"""A converged orbit farther than this from its CR3BP guess (39,000 km) is not taken as its counterpart."""

MAX_STEP_LU: float = 0.02
"""Largest patch change (max abs) of one step of :func:`phase_residual`."""

MAX_ITERATIONS: int = 200
"""Levenberg-Marquardt iterations of :func:`correct_patches` by default."""

DIRECT_ITERATIONS: int = 120
"""Levenberg-Marquardt iterations from the catalog's own start phase, tried before the continuation (the
counterparts found that way converge within 100; the others only crawl)."""

SCAN_STEP_REV: float = 1.0 / 16.0
"""Spacing of the start phases scanned with a small Sun, revolutions."""

BISECTIONS: int = 10
"""Bisections of a bracketing pair of start phases before the continuation."""

CONTINUATION_START: float = 1e-2
"""Sun mass fraction where the continuation starts (the phase roots are found there)."""

MASS_STEP: float = 1e-4
"""Central-difference step in the Sun mass fraction."""

CONTINUATION_STEP: float = 0.02
MIN_CONTINUATION_STEP: float = 1e-5
MAX_CONTINUATION_STEP: float = 0.3
"""Pseudo-arclength steps in the unknowns ``[patches (LU, LU/TU), Sun mass fraction]``: first, smallest, largest."""

CONTINUATION_STEPS: int = 300
CORRECTOR_ITERATIONS: int = 6
CONTINUATION_DEFECT: float = 1e-9
"""Continuation budget: steps, Newton iterations per step, defect (max abs) a step must reach."""

MAX_BRANCHES: int = 4
"""Phase roots followed per orbit before giving up."""

TRANSVERSE_ITERATIONS: int = 5
"""Truncated-SVD Newton steps of :func:`phase_residual`."""

TRANSVERSE_TOLERANCE: float = 1e-6
"""A start phase's residual counts only when the rest of its defects are below this."""

DRAGONFLY_RESONANCE: tuple[int, int] = (6, 5)
"""Resonance tried for the Dragonfly row (its nearest small ratio)."""


@dataclass(frozen=True)
class ResonantOrbit:
    """The BCR4BP counterpart of one catalog orbit, periodic over ``cycle_tu``.

    Attributes:
        role, id, label: as in the catalog.
        resonance: ``(p, q)``: p revolutions in q synodic months.
        cycle_tu: q T_syn, TU; sun_angle0: the Sun's angle at t = 0, rad.
        patch_times: ``(n,)`` TU in [0, cycle_tu); patch_states: ``(n, 6)``.
        max_defect: largest patch defect (max abs) of the stored patches over the full cycle.
        phase_shift: start phase of the CR3BP guess that converged minus the catalog phase, revolutions.
        max_deviation_km: largest distance of a patch from that CR3BP guess, km.
    """

    role: str
    id: int
    label: str
    resonance: tuple[int, int]
    cycle_tu: float
    sun_angle0: float
    patch_times: np.ndarray
    patch_states: np.ndarray
    max_defect: float
    phase_shift: float
    max_deviation_km: float

    @property
    def start_state(self) -> np.ndarray:
        """State ``(6,)`` at t = 0."""
        return self.patch_states[0].copy()

    def states(self, times: np.ndarray, sun: Sun) -> np.ndarray:
        """States ``(L, 6)`` at times ``(L,)`` TU (>= 0), each integrated from the patch at or before it.

        Restarting at every patch keeps an unstable orbit on its periodic solution (to the patch
        defects) however long the mission, instead of amplifying rounding over many cycles.
        """
        times = np.atleast_1d(np.asarray(times, dtype=float))
        if np.any(times < 0.0):
            raise ValueError("ResonantOrbit.states: times must be >= 0 TU (the orbit starts at t = 0)")
        cycles, local = np.divmod(times, self.cycle_tu)
        idx = np.clip(np.searchsorted(self.patch_times, local, side="right") - 1, 0, self.patch_times.size - 1)
        out = np.empty((times.size, 6))
        for i in np.unique(idx):
            sel = idx == i
            out[sel] = propagate(self.patch_states[i], local[sel], float(self.patch_times[i]), stm=False, sun=sun).states
        return out

    def to_json(self) -> dict[str, Any]:
        """JSON object of the data file."""
        return {
            "role": self.role,
            "id": self.id,
            "label": self.label,
            "resonance": list(self.resonance),
            "cycle_tu": self.cycle_tu,
            "sun_angle0": self.sun_angle0,
            "max_defect": self.max_defect,
            "phase_shift": self.phase_shift,
            "max_deviation_km": self.max_deviation_km,
            "patch_times": [float(t) for t in self.patch_times],
            "patch_states": [[float(v) for v in row] for row in self.patch_states],
        }

    @classmethod
    def from_json(cls, row: dict[str, Any]) -> ResonantOrbit:
        return cls(
            role=row["role"],
            id=int(row["id"]),
            label=row["label"],
            resonance=(int(row["resonance"][0]), int(row["resonance"][1])),
            cycle_tu=float(row["cycle_tu"]),
            sun_angle0=float(row["sun_angle0"]),
            patch_times=np.array(row["patch_times"], dtype=float),
            patch_states=np.array(row["patch_states"], dtype=float),
            max_defect=float(row["max_defect"]),
            phase_shift=float(row["phase_shift"]),
            max_deviation_km=float(row["max_deviation_km"]),
        )


def patch_defects(
    states: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun, *, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Defects ``(n, 6)`` of patches ``(n, 6)`` at ``times`` ``(n,)`` over a closed cycle, and the ``(6n, 6n)`` Jacobian."""
    n = states.shape[0]
    defects = np.empty((n, 6))
    jac = np.zeros((6 * n, 6 * n)) if jacobian else None
    for i in range(n):
        nxt = (i + 1) % n
        tf = float(times[i + 1]) if i + 1 < n else cycle_tu
        xf, phi = propagate_state(states[i], tf, float(times[i]), stm=jacobian, sun=sun)
        defects[i] = xf - states[nxt]
        if jac is not None:
            jac[6 * i : 6 * i + 6, 6 * i : 6 * i + 6] = phi
            jac[6 * i : 6 * i + 6, 6 * nxt : 6 * nxt + 6] -= np.eye(6)
    return defects, jac


def correct_patches(
    guess: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun, *, max_iterations: int = MAX_ITERATIONS
) -> tuple[np.ndarray, float]:
    """Levenberg-Marquardt on the patch defects: the corrected patches ``(n, 6)`` and their largest defect.

    At the CR3BP guess the Jacobian is nearly singular (cond ~1e7: the CR3BP orbit's phase is free,
    the BCR4BP's is not), so plain Newton's first step flies off along that direction; the damped
    step ``(J^T J + lambda I) dx = -J^T F`` slides along it instead (lambda / 5 on success, x 4 on
    failure) and becomes Newton's step near the solution. Stops at :data:`DEFECT_TOLERANCE`, after
    ``max_iterations``, or when no damping lowers the defects.
    """
    x = np.array(guess, dtype=float)
    try:
        f, jac = patch_defects(x, times, cycle_tu, sun)
    except PropagationError:
        return x, np.inf
    cost, lam = float(np.sum(f * f)), 1e-2
    for _ in range(max_iterations):
        if float(np.max(np.abs(f))) < DEFECT_TOLERANCE:
            break
        assert jac is not None
        normal, grad = jac.T @ jac, jac.T @ f.ravel()
        while lam < 1e12:
            trial = x + np.linalg.solve(normal + lam * np.eye(normal.shape[0]), -grad).reshape(x.shape)
            try:
                f_trial, _ = patch_defects(trial, times, cycle_tu, sun, jacobian=False)
                cost_trial = float(np.sum(f_trial * f_trial))
            except PropagationError:
                cost_trial = np.inf
            if cost_trial < cost:
                break
            lam *= 4.0
        else:
            break
        x, lam = trial, max(lam / 5.0, 1e-12)
        f, jac = patch_defects(x, times, cycle_tu, sun)
        cost = float(np.sum(f * f))
    return x, float(np.max(np.abs(f)))


def newton_patches(
    guess: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun, *, iterations: int
) -> tuple[np.ndarray, float]:
    """Newton on the patch defects with minimum-norm steps (least squares: no step along a direction the
    Jacobian hardly sees, such as the phase of an orbit a weak Sun barely selects), halved until the
    largest defect drops: the patches ``(n, 6)`` and their largest defect."""
    x = np.array(guess, dtype=float)
    f, jac = patch_defects(x, times, cycle_tu, sun)
    err = float(np.max(np.abs(f)))
    for _ in range(iterations):
        if err < DEFECT_TOLERANCE:
            break
        assert jac is not None
        step = np.linalg.lstsq(jac, -f.ravel(), rcond=None)[0].reshape(x.shape)
        for scale in 0.5 ** np.arange(8):
            try:
                f_trial, jac_trial = patch_defects(x + scale * step, times, cycle_tu, sun)
            except PropagationError:
                continue
            if float(np.max(np.abs(f_trial))) < err:
                x, f, jac = x + scale * step, f_trial, jac_trial
                err = float(np.max(np.abs(f)))
                break
        else:
            break
    return x, err


def record_patches_per_rev(record: OrbitRecord) -> int:
    """Patches per revolution: :data:`PATCHES_PER_REV`, :data:`CLOSE_PATCHES_PER_REV` for an orbit passing
    within :data:`CLOSE_PASS_KM` of the Moon (an NRHO: its perilune arcs are the most sensitive)."""
    t = np.linspace(0.0, record.period_tu, 400)
    r = cr3bp_propagate(record.state0, t, 0.0, stm=False).states[:, :3] - np.array([1.0 - MU, 0.0, 0.0])
    close = float(np.min(np.linalg.norm(r, axis=1))) * LU_KM < CLOSE_PASS_KM
    return CLOSE_PATCHES_PER_REV if close else PATCHES_PER_REV


def orbit_resonance(record: OrbitRecord) -> tuple[int, int]:
    """The resonance ``(p, q)`` whose cycle is corrected (the Dragonfly's is :data:`DRAGONFLY_RESONANCE`)."""
    if record.family == "dragonfly" or record.resonance is None:
        return DRAGONFLY_RESONANCE
    return (int(record.resonance[0]), int(record.resonance[1]))


def cr3bp_guess(record: OrbitRecord, shift: float, times: np.ndarray) -> np.ndarray:
    """The CR3BP orbit's states ``(n, 6)`` at ``times`` when it starts ``shift`` revolutions past its catalog phase."""
    start = cr3bp_propagate(record.state0, np.array([(record.phase + shift) * record.period_tu]), 0.0, stm=False)
    return cr3bp_propagate(start.states[0], times, 0.0, stm=False).states


def phase_residual(
    guess: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun, *, iterations: int = TRANSVERSE_ITERATIONS
) -> tuple[float, float]:
    """The defect left along the orbit once the rest is corrected: ``(g, transverse defect)``.

    Newton steps restricted to all but the Jacobian's weakest direction (truncated SVD; that
    direction is, near the CR3BP orbit, a slide along the orbit: its phase) keep the start phase
    while correcting everything else; ``g`` is the remaining defect along that direction, oriented
    by the flow's tangent, so a sign change of ``g`` between two start phases brackets a counterpart.
    """
    x = np.array(guess, dtype=float)
    g, transverse = np.inf, np.inf
    for _ in range(iterations):
        f, jac = patch_defects(x, times, cycle_tu, sun)
        assert jac is not None
        u, sv, vt = np.linalg.svd(jac)
        weak = vt[-1] if vt[-1] @ cr3bp_eom(x).ravel() >= 0.0 else -vt[-1]
        along = jac @ weak / sv[-1]
        g = float(along @ f.ravel())
        transverse = float(np.max(np.abs(f.ravel() - g * along)))
        step = (vt[:-1].T @ ((u[:, :-1].T @ f.ravel()) / sv[:-1])).reshape(x.shape)
        x = x - step * min(1.0, MAX_STEP_LU / max(float(np.max(np.abs(step))), 1e-300))
    return g, transverse


def sun_mass_residual(
    z: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun, *, jacobian: bool = True
) -> tuple[np.ndarray, np.ndarray | None]:
    """Patch defects ``(6n,)`` of ``z = [patches (6n,), s]`` with the Sun's mass scaled by ``s``, and their
    Jacobian ``(6n, 6n + 1)``: the patches' block and d/ds by central differences (step :data:`MASS_STEP`)."""
    n = times.size
    x, frac = z[:-1].reshape(n, 6), float(z[-1])
    f, jac = patch_defects(x, times, cycle_tu, replace(sun, mass=sun.mass * frac), jacobian=jacobian)
    if jac is None:
        return f.ravel(), None
    up, _ = patch_defects(x, times, cycle_tu, replace(sun, mass=sun.mass * (frac + MASS_STEP)), jacobian=False)
    down, _ = patch_defects(x, times, cycle_tu, replace(sun, mass=sun.mass * (frac - MASS_STEP)), jacobian=False)
    return f.ravel(), np.hstack([jac, ((up - down) / (2.0 * MASS_STEP)).reshape(-1, 1)])


def _tangent(jac: np.ndarray, previous: np.ndarray | None) -> np.ndarray:
    """Unit null vector of the ``(6n, 6n + 1)`` Jacobian, oriented along ``previous`` (or towards more Sun)."""
    t = np.linalg.svd(jac)[2][-1]
    sign = (t @ previous) if previous is not None else t[-1]
    return t if sign >= 0.0 else -t


def follow_sun_mass(
    start: np.ndarray, times: np.ndarray, cycle_tu: float, sun: Sun
) -> tuple[np.ndarray | None, str]:
    """Pseudo-arclength continuation of patches ``(n, 6)`` solving the problem at Sun mass fraction
    :data:`CONTINUATION_START` to the full Sun: the patches there ``(n, 6)`` (None if not reached) and
    what happened.

    Unknowns ``z = [patches, s]``; each step predicts along the tangent of the solution curve and
    corrects by Newton on the defects plus the arclength condition, so folds in ``s`` are passed
    (natural continuation in ``s`` stalls at them); the step grows after quick corrections and
    halves after failed ones. Where the curve crosses s = 1 the patches are corrected at s = 1.
    """
    z = np.concatenate([np.asarray(start, dtype=float).ravel(), [CONTINUATION_START]])
    f, jac = sun_mass_residual(z, times, cycle_tu, sun)
    assert jac is not None
    t, h, s_max = _tangent(jac, None), CONTINUATION_STEP, float(z[-1])
    for _ in range(CONTINUATION_STEPS):
        predicted = z + h * t
        if predicted[-1] < MASS_STEP and t[-1] < 0.0:
            return None, f"the solution curve turned back to the CR3BP (largest Sun mass fraction {s_max:.3f})"
        trial, ok = predicted.copy(), False
        try:
            for _ in range(CORRECTOR_ITERATIONS):
                f, jac = sun_mass_residual(trial, times, cycle_tu, sun)
                if float(np.max(np.abs(f))) < CONTINUATION_DEFECT:
                    ok = True
                    break
                assert jac is not None
                rhs = -np.concatenate([f, [t @ (trial - predicted)]])
                trial = trial + np.linalg.solve(np.vstack([jac, t]), rhs)
        except (PropagationError, np.linalg.LinAlgError, ValueError):  # ValueError: a corrector step to mass < 0
            ok = False
        if not ok:
            h *= 0.5
            if h < MIN_CONTINUATION_STEP:
                return None, f"continuation stalled at Sun mass fraction {z[-1]:.3f} (step below {MIN_CONTINUATION_STEP})"
            continue
        assert jac is not None
        previous, z, t = z, trial, _tangent(jac, t)
        s_max = max(s_max, float(z[-1]))
        if z[-1] >= 1.0:
            w = (1.0 - previous[-1]) / (z[-1] - previous[-1])
            at_one = (previous[:-1] + w * (z[:-1] - previous[:-1])).reshape(-1, 6)
            patches, err = newton_patches(at_one, times, cycle_tu, sun, iterations=CORRECTOR_ITERATIONS)
            return patches, f"continued to the full Sun (defect {err:.1e})"
        h = min(h * 1.5, MAX_CONTINUATION_STEP)
    return None, f"{CONTINUATION_STEPS} continuation steps reached Sun mass fraction {s_max:.3f} only"


def continue_orbit(
    record: OrbitRecord, sun: Sun, *, patches_per_rev: int | None = None, scan_step: float = SCAN_STEP_REV
) -> tuple[ResonantOrbit | None, str]:
    """The BCR4BP counterpart of a catalog orbit, or None, and a line saying how it was found or why not.

    First the whole problem is corrected by Levenberg-Marquardt from the catalog's start phase
    (:data:`DIRECT_ITERATIONS`). Failing that, continuation in the Sun's mass: at mass 0 the CR3BP
    orbit repeated over the cycle solves the problem at every start phase; a small Sun
    (:data:`CONTINUATION_START` of its mass) selects the phases where :func:`phase_residual` changes
    sign, scanned outward from the catalog's, ``scan_step`` revolutions apart, over half a Sun period
    each way (p / (2 q) revolutions); each bracket is bisected :data:`BISECTIONS` times, corrected and
    followed to the full Sun (:func:`follow_sun_mass`), nearest first.
    """
    p, q = orbit_resonance(record)
    cycle = q * SYNODIC_MONTH_TU
    n = p * (patches_per_rev or record_patches_per_rev(record))
    times = np.arange(n) * (cycle / n)
    half = p / (2.0 * q)
    small = replace(sun, mass=sun.mass * CONTINUATION_START)

    def accepted(shift: float, patches: np.ndarray, err: float) -> ResonantOrbit | None:
        guess = cr3bp_guess(record, shift, times)
        deviation = float(np.max(np.linalg.norm(patches[:, :3] - guess[:, :3], axis=1)))
        if not (err < ACCEPT_DEFECT and deviation < MAX_DEVIATION_LU):
            return None
        final, _ = patch_defects(patches, times, cycle, sun, jacobian=False)
        return ResonantOrbit(
            role=record.role, id=record.id, label=record.label, resonance=(p, q), cycle_tu=float(cycle),
            sun_angle0=float(sun.angle0), patch_times=times, patch_states=patches,
            max_defect=float(np.max(np.abs(final))), phase_shift=float(shift), max_deviation_km=deviation * LU_KM,
        )

    patches, err = correct_patches(cr3bp_guess(record, 0.0, times), times, cycle, sun, max_iterations=DIRECT_ITERATIONS)
    direct = accepted(0.0, patches, err)
    if direct is not None:
        return direct, "Levenberg-Marquardt from the catalog's start phase"
    outcomes: list[str] = []

    def residual(shift: float) -> float | None:
        try:
            g, transverse = phase_residual(cr3bp_guess(record, shift, times), times, cycle, small)
        except (PropagationError, np.linalg.LinAlgError):
            return None
        return g if transverse < TRANSVERSE_TOLERANCE else None

    def attempt(lo: float, g_lo: float, hi: float) -> ResonantOrbit | None:
        """Bisect [lo, hi] (residual g_lo at lo, of the other sign at hi), then follow the root to the full Sun."""
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            g_mid = residual(mid)
            if g_mid is None:
                break
            if np.sign(g_mid) == np.sign(g_lo):
                lo, g_lo = mid, g_mid
            else:
                hi = mid
        shift = 0.5 * (lo + hi)
        start, _ = newton_patches(cr3bp_guess(record, shift, times), times, cycle, small,
                                  iterations=CORRECTOR_ITERATIONS)
        patches, what = follow_sun_mass(start, times, cycle, sun)
        found = None
        if patches is not None:
            final, _ = patch_defects(patches, times, cycle, sun, jacobian=False)
            found = accepted(shift, patches, float(np.max(np.abs(final))))
            if found is None:
                what += ", rejected: defect or distance from the CR3BP orbit too large"
        outcomes.append(f"phase {shift:+.3f} rev: {what}")
        return found

    g0 = residual(0.0)
    last = {1: (0.0, g0), -1: (0.0, g0)}
    for k in range(1, int(np.floor(half / scan_step)) + 1):
        for side in (1, -1):
            shift = side * k * scan_step
            g = residual(shift)
            if g is None:
                continue
            prev_shift, prev_g = last[side]
            if prev_g is not None and np.sign(g) != np.sign(prev_g):
                found = attempt(prev_shift, prev_g, shift) if side > 0 else attempt(shift, g, prev_shift)
                if found is not None:
                    return found, f"continuation in the Sun's mass from start phase {found.phase_shift:+.3f} rev"
                if len(outcomes) >= MAX_BRANCHES:
                    return None, "; ".join(outcomes)
            last[side] = (shift, g)
    return None, "; ".join(outcomes) or "no start phase where a small Sun's residual changes sign"


@dataclass(frozen=True)
class ResonantCatalog:
    """BCR4BP counterparts by (role, id) for one Sun angle at t = 0; ``missing`` explains each orbit without one."""

    sun_angle0: float
    orbits: dict[tuple[str, int], ResonantOrbit]
    missing: dict[tuple[str, int], str]

    def get(self, role: str, id: int) -> ResonantOrbit:
        """The counterpart of ``role`` ``id``; KeyError with the reason when there is none."""
        key = (role, int(id))
        if key in self.orbits:
            return self.orbits[key]
        raise KeyError(f"no BCR4BP counterpart of {role} {id}: {self.missing.get(key, 'not in the BCR4BP catalog')}")


def missing_reason(record: OrbitRecord, how: str) -> str:
    """The data file's reason for an orbit without a counterpart, from :func:`continue_orbit`'s line."""
    p, q = orbit_resonance(record)
    return (
        f"not found over its {p}:{q} cycle: Levenberg-Marquardt from the catalog's start phase did not converge "
        f"to patch defects < {ACCEPT_DEFECT:.0e} within {MAX_DEVIATION_LU} LU of the CR3BP orbit, nor did "
        f"continuation in the Sun's mass: {how}"
    )


def build_resonant_catalog(
    catalog: Catalog, sun: Sun, *, log: Callable[[str], None] | None = None
) -> ResonantCatalog:
    """Correct every catalog orbit's counterpart (minutes); ``log`` receives one line per orbit."""
    found: dict[tuple[str, int], ResonantOrbit] = {}
    missing: dict[tuple[str, int], str] = {}
    for rec in catalog.records:
        tic = time.perf_counter()
        orbit, how = continue_orbit(rec, sun)
        key = (rec.role, rec.id)
        p, q = orbit_resonance(rec)
        if orbit is None:
            missing[key] = missing_reason(rec, how)
        else:
            found[key] = orbit
        if log is not None:
            what = missing.get(key) or (
                f"{how}: defect {orbit.max_defect:.1e}, phase shift {orbit.phase_shift:+.3f} rev, "
                f"max deviation {orbit.max_deviation_km:.0f} km"
            )
            log(f"{rec.role} {rec.id} {rec.label} {p}:{q}: {what} ({time.perf_counter() - tic:.0f} s)")
    return ResonantCatalog(float(sun.angle0), found, missing)


def resonant_catalog_to_json(cat: ResonantCatalog, sun: Sun) -> dict[str, Any]:
    """The data-file document."""
    return {
        "description": "BCR4BP counterparts of the catalog orbits, periodic over their synodic resonance cycle, "
        "corrected by multiple shooting (sim.orbits.bcr4bp); rebuild with `cislunar orbits build-bcr4bp`.",
        "units": "nondimensional Earth-Moon rotating frame: LU, TU, LU/TU; t = 0 at the mission start",
        "mu": MU,
        "sun": {"mass": sun.mass, "distance_lu": sun.distance, "rate_rad_tu": sun.rate, "angle0_rad": sun.angle0},
        "patches_per_rev": PATCHES_PER_REV,
        "close_patches_per_rev": {"patches_per_rev": CLOSE_PATCHES_PER_REV, "within_km_of_moon": CLOSE_PASS_KM},
        "orbits": [o.to_json() for o in cat.orbits.values()],
        "missing": [{"role": k[0], "id": k[1], "reason": v} for k, v in cat.missing.items()],
    }


def resonant_catalog_from_json(doc: dict[str, Any]) -> ResonantCatalog:
    """Parse a data-file document."""
    orbits = {(row["role"], int(row["id"])): ResonantOrbit.from_json(row) for row in doc["orbits"]}
    missing = {(row["role"], int(row["id"])): row["reason"] for row in doc["missing"]}
    return ResonantCatalog(float(doc["sun"]["angle0_rad"]), orbits, missing)


def resonant_catalog_path() -> Path:
    """Path of the shipped data file."""
    return Path(str(resources.files("sim.orbits") / "data" / "catalog_bcr4bp.json"))


@lru_cache(maxsize=1)
def load_resonant_catalog() -> ResonantCatalog:
    """The shipped BCR4BP counterparts (cached)."""
    return resonant_catalog_from_json(json.loads(resonant_catalog_path().read_text()))
