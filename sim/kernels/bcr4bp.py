"""Bicircular restricted four-body problem (BCR4BP) in the Earth-Moon rotating frame (nondimensional).

The CR3BP of :mod:`sim.kernels.dynamics` plus the Sun, a point mass ``m_s`` (Earth-Moon masses) on a circle
of radius ``a_s`` about the Earth-Moon barycentre in the xy-plane, at angle
``theta(t) = theta0 + omega_s t`` from +x. Its acceleration on the spacecraft, relative to the
barycentre (which the Sun accelerates too: the indirect term), is

    a_sun = -m_s [ (r - r_s) / |r - r_s|^3 + r_s / a_s^3 ],   r_s = a_s (cos theta, sin theta, 0),

the gradient of the usual BCR4BP potential ``m_s / |r - r_s| - m_s (x cos theta + y sin theta) / a_s^2``
(Boudad, Howell & Scheeres 2020, "Dynamics of synodic resonant near rectilinear halo orbits in the
bicircular four-body problem", Adv. Space Res. 66(9); Simo et al. 1995). Both terms are ~m_s / a_s^2
= 2.2 LU/TU^2 and cancel to the ~6e-3 r tidal part, so it is evaluated in the cancellation-free form
``r / d^3 + r_s (d^3 - a_s^3) / (a_s^3 d^3)`` with ``d^2 - a_s^2 = |r|^2 - 2 r.r_s`` exact.

Constants. The standard set of that literature is m_s = 328900.54, a_s = 388.81114 LU,
omega_s = -0.925195985520347 rad/TU (Boudad et al. 2020, Table 1), in units where
LU = 384400 km-ish and omega_s = -(1 - n_s) is Kepler-consistent (n_s^2 a_s^3 = 1 + m_s). This
project's LU (389703.26 km) and TU (382981.29 s) are the paper's, so the same physics reads:

- ``SUN_MASS`` = 328900.54 (a pure mass ratio, unit-free: GM_sun / GM_(Earth+Moon));
- ``a_s`` = 1 AU / LU = 383.87 LU (:data:`sim.kernels.visibility.AU_LU`; the 388.8 above is the AU in the
  shorter LU of that paper);
- ``omega_s`` = -2 pi / T_syn = -0.94314 rad/TU (:data:`sim.kernels.visibility.SUN_RATE_TU`), the observed
  29.530589-day synodic month, not the Kepler-consistent -0.92375 (30.15 d). This is the Sun of the
  visibility model (same position at every time, same ``theta0`` convention: theta0 = 0 puts the Sun
  on +x, new Moon), and the rate on which the catalog's synodic resonances p T = q T_syn are built,
  so the resonant orbits have periodic BCR4BP counterparts over q T_syn.

With ``m_s = 0`` the equations are the CR3BP's exactly. States ``(..., 6)`` in LU, LU/TU; times in TU
(scenario time: the Sun angle depends on absolute time, so every function takes ``t``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sim.kernels.constants import MU
from sim.kernels.dynamics import eom as cr3bp_eom
from sim.kernels.dynamics import flow_jacobian as cr3bp_jacobian
from sim.kernels.propagate import Backend, Model, Trajectory, cr3bp_equations, propagate_model, with_variational
from sim.kernels.visibility import AU_LU, SUN_RATE_TU

SUN_MASS: float = 328900.54
"""Sun mass in Earth-Moon masses (GM_sun / GM_(Earth+Moon), Boudad et al. 2020)."""


@dataclass(frozen=True)
class Sun:
    """The Sun of the BCR4BP: mass (Earth-Moon masses), orbit radius (LU), rate (rad/TU), angle at t = 0 (rad)."""

    mass: float = SUN_MASS
    distance: float = AU_LU
    rate: float = SUN_RATE_TU
    angle0: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass) and self.mass >= 0.0):
            raise ValueError(f"Sun mass must be finite and >= 0, got {self.mass}")
        if not (np.isfinite(self.distance) and self.distance > 0.0):
            raise ValueError(f"Sun distance must be finite and > 0 LU, got {self.distance}")
        if not (np.isfinite(self.rate) and np.isfinite(self.angle0)):
            raise ValueError(f"Sun rate and angle0 must be finite, got {self.rate}, {self.angle0}")

    @property
    def period_tu(self) -> float:
        """Period of the Sun's angle in the rotating frame (the synodic month), TU."""
        return float(2.0 * np.pi / abs(self.rate))

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Sun position ``(..., 3)`` LU at times ``t`` ``(...)`` TU."""
        theta = self.angle0 + self.rate * np.asarray(t, dtype=float)
        return self.distance * np.stack([np.cos(theta), np.sin(theta), np.zeros_like(theta)], axis=-1)


def sun_acceleration(t: np.ndarray | float, r: np.ndarray, sun: Sun) -> np.ndarray:
    """Sun's direct-minus-indirect acceleration ``(..., 3)`` at positions ``(..., 3)`` and times ``t`` (broadcast)."""
    r = np.asarray(r, dtype=float)
    rs = sun.position(t)
    a = sun.distance
    dv = r - rs
    d = np.linalg.norm(dv, axis=-1)
    d2_minus_a2 = np.sum(r * r, axis=-1) - 2.0 * np.sum(r * rs, axis=-1)
    d3_minus_a3 = d2_minus_a2 / (d + a) * (d * d + d * a + a * a)
    coef = d3_minus_a3 / (a**3 * d**3)
    return -sun.mass * (r / d[..., None] ** 3 + rs * coef[..., None])


def sun_gradient(t: np.ndarray | float, r: np.ndarray, sun: Sun) -> np.ndarray:
    """d a_sun / d r ``(..., 3, 3)`` = m_s (3 d d^T / |d|^5 - I / |d|^3), d = r - r_s."""
    dv = np.asarray(r, dtype=float) - sun.position(t)
    d = np.linalg.norm(dv, axis=-1)[..., None, None]
    return sun.mass * (3.0 * dv[..., :, None] * dv[..., None, :] / d**5 - np.eye(3) / d**3)


def eom(t: np.ndarray | float, state: np.ndarray, mu: float = MU, sun: Sun = Sun()) -> np.ndarray:
    """Time derivative ``(..., 6)`` of states ``(..., 6)`` at times ``t`` TU."""
    state = np.asarray(state, dtype=float)
    out = cr3bp_eom(state, mu)
    out[..., 3:] += sun_acceleration(t, state[..., :3], sun)
    return out


def flow_jacobian(t: np.ndarray | float, state: np.ndarray, mu: float = MU, sun: Sun = Sun()) -> np.ndarray:
    """Jacobian df/dx ``(..., 6, 6)``: the CR3BP's plus the Sun's tidal gradient in the velocity rows."""
    state = np.asarray(state, dtype=float)
    a = cr3bp_jacobian(state, mu)
    a[..., 3:, :3] += sun_gradient(t, state[..., :3], sun)
    return a


def eom_with_stm(t: float, y: np.ndarray, mu: float = MU, sun: Sun = Sun()) -> np.ndarray:
    """Right-hand side of the 42-state variational system, ``y = [x (6,), Phi (6, 6) row-major]``."""
    x = y[:6]
    phi = y[6:].reshape(6, 6)
    return np.concatenate([eom(t, x, mu, sun), (flow_jacobian(t, x, mu, sun) @ phi).ravel()])


@lru_cache(maxsize=8)
def _heyoka_integrator(mu: float, with_stm: bool):  # noqa: ANN202 - heyoka type
    """Compiled integrator: the CR3BP's equations plus the Sun's, whose mass, distance, rate and angle0 are
    the runtime parameters par[0..3]."""
    import heyoka as hy

    (x, y, z, *_), sys = cr3bp_equations(mu)
    m_s, a_s, rate, angle0 = hy.par[0], hy.par[1], hy.par[2], hy.par[3]
    theta = angle0 + rate * hy.time
    xs, ys = a_s * hy.cos(theta), a_s * hy.sin(theta)
    d = hy.sqrt((x - xs) ** 2 + (y - ys) ** 2 + z**2)
    d2_minus_a2 = x**2 + y**2 + z**2 - 2.0 * (x * xs + y * ys)
    coef = d2_minus_a2 / (d + a_s) * (d**2 + d * a_s + a_s**2) / (a_s**3 * d**3)
    ks = m_s / d**3
    (vx, ax), (vy, ay), (vz, az) = sys[3:]
    sys = sys[:3] + [(vx, ax - ks * x - m_s * coef * xs), (vy, ay - ks * y - m_s * coef * ys), (vz, az - ks * z)]
    return hy.taylor_adaptive(with_variational(sys, with_stm), [1.0, 0.0, 0.0, 0.0, 0.5, 0.0],
                              pars=[SUN_MASS, AU_LU, SUN_RATE_TU, 0.0], compact_mode=True)


def bcr4bp_model(mu: float = MU, sun: Sun = Sun()) -> Model:
    """The BCR4BP with ``sun`` for :func:`sim.kernels.propagate.propagate_model`."""

    def integrator(with_stm: bool):  # noqa: ANN202 - heyoka type
        ta = _heyoka_integrator(mu, with_stm)
        ta.pars[:] = [sun.mass, sun.distance, sun.rate, sun.angle0]
        return ta

    return Model("BCR4BP", integrator, lambda t, y: eom(t, y, mu, sun), lambda t, y: eom_with_stm(t, y, mu, sun))


def propagate(
    state0: np.ndarray,
    times: np.ndarray,
    t0: float = 0.0,
    *,
    stm: bool = True,
    backend: Backend = "heyoka",
    mu: float = MU,
    sun: Sun = Sun(),
) -> Trajectory:
    """Propagate one state from epoch ``t0`` to every time of ``times`` ``(L,)`` TU (any order, either side).

    Same contract as :func:`sim.kernels.propagate.propagate`, in the BCR4BP with ``sun``.
    """
    return propagate_model(bcr4bp_model(mu, sun), state0, times, float(t0), stm=stm, backend=backend)


def propagate_state(
    state0: np.ndarray, tf: float, t0: float = 0.0, *, stm: bool = True, backend: Backend = "heyoka",
    mu: float = MU, sun: Sun = Sun(),
) -> tuple[np.ndarray, np.ndarray | None]:
    """State ``(6,)`` at ``tf`` and Phi(tf, t0) ``(6, 6)`` (None if ``stm`` is False)."""
    traj = propagate(state0, np.array([tf]), t0, stm=stm, backend=backend, mu=mu, sun=sun)
    return traj.states[0], (traj.stms[0] if traj.stms is not None else None)
