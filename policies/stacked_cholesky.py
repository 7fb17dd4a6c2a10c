"""Cholesky factors, triangular solves and position traces of many small SPD matrices at once.

``numpy.linalg`` on a stack ``(B, n, n)`` calls LAPACK once per matrix (about a microsecond each for
6 x 6, plus the copies of the stack): for thousands of 6 x 6 matrices that, not the arithmetic, is the
cost. Here the stack is held as ``(n, n, B)`` (each entry one contiguous length-B vector) and the
factorisation runs column by column over all B matrices at once: about 3 n numpy operations on
vectors, whatever B is. Same algorithm as LAPACK's unblocked Cholesky (no pivoting), so the values
agree with ``numpy.linalg`` to rounding.
"""

from __future__ import annotations

import numpy as np


def cholesky(a: np.ndarray) -> np.ndarray:
    """Lower Cholesky factors ``(n, n, B)`` of SPD matrices ``a`` ``(n, n, B)`` (the upper triangle of
    ``a`` is not read); ``numpy.linalg.LinAlgError`` when one is not positive definite."""
    n = a.shape[0]
    low = np.empty(a.shape)  # the upper triangle is never written nor read
    for j in range(n):
        row = low[j, :j]
        d = a[j, j] - np.einsum("kb,kb->b", row, row)
        if not np.all(d > 0):
            raise np.linalg.LinAlgError("Matrix is not positive definite")
        low[j, j] = np.sqrt(d)
        if j + 1 < n:
            low[j + 1:, j] = (a[j + 1:, j] - np.einsum("ikb,kb->ib", low[j + 1:, :j], row)) / low[j, j]
    return low


def solve_lower(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``X = L^-1 b`` ``(n, p, B)`` for lower factors ``low`` ``(n, n, B)`` and right sides ``b`` ``(n, p, B)``."""
    n = low.shape[0]
    x = np.empty(np.broadcast_shapes(b.shape, (n, 1, low.shape[-1])))
    for i in range(n):
        x[i] = (b[i] - np.einsum("kb,kpb->pb", low[i, :i], x[:i])) / low[i, i]
    return x


def solve_upper(low: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``Y = L^-T b`` ``(n, p, B)`` for lower factors ``low`` ``(n, n, B)`` and right sides ``b`` ``(n, p, B)``."""
    n = low.shape[0]
    y = np.empty(np.broadcast_shapes(b.shape, (n, 1, low.shape[-1])))
    for i in range(n - 1, -1, -1):
        y[i] = (b[i] - np.einsum("kb,kpb->pb", low[i + 1:, i], y[i + 1:])) / low[i, i]
    return y


def stacked_position_traces(lam: np.ndarray, maps_t: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``-tr(A Lambda^-1 A^T)`` ``(B,)`` of stacked information matrices ``lam`` ``(6, 6, B)`` with
    transposed maps ``A^T`` ``(6, 3, B)`` (None: the position rows), by ``Lambda = L L^T``:
    ``tr = ||L^-1 A^T||^2``. Also returns ``L`` and ``X = L^-1 A^T`` ``(6, 3, B)``."""
    low = cholesky(lam)
    rhs = np.eye(lam.shape[0], 3)[:, :, None] if maps_t is None else maps_t
    x = solve_lower(low, rhs)
    return -np.einsum("apb,apb->b", x, x), low, x


def position_traces(lam: np.ndarray, maps: np.ndarray | None, gradient: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """``-tr(A Lambda^-1 A^T)`` ``(...)`` and, if asked, its gradient ``P A^T A P`` ``(..., 6, 6)``
    (``P = Lambda^-1``) for information matrices ``lam`` ``(..., 6, 6)`` and maps ``A`` ``(..., 3, 6)``
    (None: the position rows); ``P A^T = L^-T L^-1 A^T``."""
    batch = lam.shape[:-2]
    n = lam.shape[-1]
    a = np.moveaxis(lam.reshape(-1, n, n), 0, -1)  # (n, n, B)
    maps_t = None
    if maps is not None:
        maps_t = np.moveaxis(np.broadcast_to(maps, batch + maps.shape[-2:]).reshape(-1, 3, n), 0, -1).swapaxes(0, 1)
    h, low, x = stacked_position_traces(a, maps_t)
    if not gradient:
        return h.reshape(batch), None
    y = solve_upper(low, x)  # P A^T (n, 3, B)
    return h.reshape(batch), np.einsum("apb,cpb->bac", y, y).reshape(batch + (n, n))
