"""CR3BP kernels in the Earth-Moon rotating frame (nondimensional, vectorized).

Earth sits at (-mu, 0, 0), the Moon at (1 - mu, 0, 0). States are ``(..., 6)`` arrays
``[x, y, z, vx, vy, vz]`` in LU and LU/TU.
"""

from __future__ import annotations

import numpy as np

from sim.kernels.constants import MU

_OMEGA = np.array([[0.0, 2.0, 0.0], [-2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])


def _distances(r: np.ndarray, mu: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Offsets from Earth and Moon ``(..., 3)`` and their norms ``(...)``."""
    d1v = r.copy()
    d1v[..., 0] += mu
    d2v = r.copy()
    d2v[..., 0] -= 1.0 - mu
    return d1v, d2v, np.linalg.norm(d1v, axis=-1), np.linalg.norm(d2v, axis=-1)


def potential_gradient(r: np.ndarray, mu: float = MU) -> np.ndarray:
    """Gradient of the pseudo-potential U, ``(..., 3)``, at positions ``(..., 3)``."""
    r = np.asarray(r, dtype=float)
    d1v, d2v, d1, d2 = _distances(r, mu)
    grad = -(1.0 - mu) * d1v / d1[..., None] ** 3 - mu * d2v / d2[..., None] ** 3
    grad[..., 0] += r[..., 0]
    grad[..., 1] += r[..., 1]
    return grad


def potential_hessian(r: np.ndarray, mu: float = MU) -> np.ndarray:
    """Hessian of U, ``(..., 3, 3)``, at positions ``(..., 3)``."""
    r = np.asarray(r, dtype=float)
    d1v, d2v, d1, d2 = _distances(r, mu)
    eye = np.eye(3)
    hess = np.zeros(r.shape[:-1] + (3, 3))
    for coef, dv, d in ((1.0 - mu, d1v, d1), (mu, d2v, d2)):
        hess += coef * (
            3.0 * dv[..., :, None] * dv[..., None, :] / d[..., None, None] ** 5
            - eye / d[..., None, None] ** 3
        )
    hess[..., 0, 0] += 1.0
    hess[..., 1, 1] += 1.0
    return hess


def eom(state: np.ndarray, mu: float = MU) -> np.ndarray:
    """Time derivative of the state, ``(..., 6)``."""
    state = np.asarray(state, dtype=float)
    r, v = state[..., :3], state[..., 3:]
    acc = potential_gradient(r, mu)
    acc[..., 0] += 2.0 * v[..., 1]
    acc[..., 1] -= 2.0 * v[..., 0]
    return np.concatenate([v, acc], axis=-1)


def flow_jacobian(state: np.ndarray, mu: float = MU) -> np.ndarray:
    """Jacobian A = df/dx of the flow, ``(..., 6, 6)`` = [[0, I], [Hess U, Omega]]."""
    state = np.asarray(state, dtype=float)
    a = np.zeros(state.shape[:-1] + (6, 6))
    a[..., :3, 3:] = np.eye(3)
    a[..., 3:, :3] = potential_hessian(state[..., :3], mu)
    a[..., 3:, 3:] = _OMEGA
    return a


def eom_with_stm(y: np.ndarray, mu: float = MU) -> np.ndarray:
    """Right-hand side of the 42-state variational system.

    ``y`` is ``(42,)``: the state followed by the row-major STM Phi ``(6, 6)``;
    returns ``[f(x), (A(x) Phi).ravel()]``.
    """
    x = y[:6]
    phi = y[6:].reshape(6, 6)
    return np.concatenate([eom(x, mu), (flow_jacobian(x, mu) @ phi).ravel()])


def jacobi_constant(state: np.ndarray, mu: float = MU) -> np.ndarray:
    """Jacobi constant C = 2U - |v|^2, ``(...)``."""
    state = np.asarray(state, dtype=float)
    r, v = state[..., :3], state[..., 3:]
    _, _, d1, d2 = _distances(r, mu)
    u = 0.5 * (r[..., 0] ** 2 + r[..., 1] ** 2) + (1.0 - mu) / d1 + mu / d2
    return 2.0 * u - np.sum(v * v, axis=-1)


def libration_points(mu: float = MU) -> np.ndarray:
    """Positions of L1..L5, ``(5, 3)`` in LU (rows in order L1, L2, L3, L4, L5)."""
    from scipy.optimize import brentq  # only here: scipy.optimize costs ~0.5 CPU-s to import

    def dudx(x: float) -> float:
        return x - (1.0 - mu) * (x + mu) / abs(x + mu) ** 3 - mu * (x - 1.0 + mu) / abs(x - 1.0 + mu) ** 3

    eps = 1e-9
    x1 = brentq(dudx, -mu + eps, 1.0 - mu - eps, xtol=1e-15)
    x2 = brentq(dudx, 1.0 - mu + eps, 2.0, xtol=1e-15)
    x3 = brentq(dudx, -2.0, -mu - eps, xtol=1e-15)
    h = np.sqrt(3.0) / 2.0
    return np.array(
        [
            [x1, 0.0, 0.0],
            [x2, 0.0, 0.0],
            [x3, 0.0, 0.0],
            [0.5 - mu, h, 0.0],
            [0.5 - mu, -h, 0.0],
        ]
    )
