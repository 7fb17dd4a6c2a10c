"""Max-min local search that rewrites whole pieces of a schedule with slew conflicts.

With slew conflicts one look rarely moves alone: the looks before and after it may conflict with the
new target, so the one-look moves of :func:`policies.maxmin.local_search` stall well short of the
optimum. A move here rewrites a piece of the schedule in every slew-feasible way at once:

- a run of ``T`` consecutive steps of one observer (``(N + 1)^T`` assignments, idle included);
- one step of every observer (``(N + 1)^M`` assignments), which trades looks between observers.

Every piece of a family and its assignments are enumerated once, with the looks' allowance and the
conflicts inside the piece checked then (:func:`piece_families`); a move checks the piece's edges
against the schedule around it, scores every candidate at once and takes the best improving one.
Two rules of improvement (:func:`piece_search`):

- lexicographic: the sorted vector of target values rises lexicographically (the poorest first), so
  the search climbs the max-min objective and terminates;
- deficit below a level ``tau``: the total shortfall ``sum_j max(0, tau - v_j)`` falls. Targets above
  ``tau`` may give looks away, so value flows between targets over several moves where each move of
  such a chain alone would lower some target before the poorest rises, which the first rule refuses.

Counted looks of a target never fall below ``need`` where they were at or above it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from policies.slots import SlotData

RUN_CANDIDATES = 64
"""Most assignments of one run: runs are as long as (N + 1)^T stays within it."""

STEP_CANDIDATES = 512
"""Most assignments of one step of every observer: the step family is used only where (N + 1)^M is."""

MAX_LOOKS = 20_000
"""Largest S * N searched: the candidates' dense ``(P, N)`` tables grow as S * N^2 (~2 MB at 3 x 7 x 60)."""


@dataclass(frozen=True)
class PieceFamily:
    """All pieces of one shape and their admissible assignments.

    Attributes:
        slots: slot indices ``(Q, T)`` of each piece (slot = observer * L + step).
        prev_in: ``(T,)`` position in the piece of the same observer's previous step, -1 when outside.
        next_in: ``(T,)`` likewise for the next step.
        piece: ``(P,)`` piece of each candidate assignment, nondecreasing.
        first: ``(Q + 1,)`` candidates of piece q are ``first[q]:first[q + 1]``.
        targets: ``(P, T)`` targets of each candidate (-1 idle).
        gain: ``(P, N)`` scaled value each candidate gives each target.
        looks: ``(P, N)`` counted looks each candidate gives each target.
        near: ``(S,)`` list of pieces that hold the slot or its same-observer neighbours (whose
            candidates change when that slot changes).
    """

    slots: np.ndarray
    prev_in: np.ndarray
    next_in: np.ndarray
    piece: np.ndarray
    first: np.ndarray
    targets: np.ndarray
    gain: np.ndarray
    looks: np.ndarray
    near: list[np.ndarray]


def _family(data: SlotData, conf: np.ndarray, slots: np.ndarray, prev_in: np.ndarray, next_in: np.ndarray) -> PieceFamily:
    """Enumerate the assignments of pieces ``slots`` ``(Q, T)`` that are allowed and conflict-free inside."""
    _, n, l_steps = data.shape
    q_count, t_len = slots.shape
    combos = np.stack(np.meshgrid(*[np.arange(-1, n)] * t_len, indexing="ij"), axis=-1).reshape(-1, t_len)
    keep = np.ones((q_count, combos.shape[0]), bool)
    obs, step = slots // l_steps, slots % l_steps
    for t in range(t_len):
        tg = combos[:, t]
        keep &= (tg < 0)[None, :] | data.allowed[slots[:, t][:, None], np.maximum(tg, 0)[None, :]]
        nxt = next_in[t]
        if nxt >= 0:
            tn = combos[:, nxt]
            both = (tg >= 0) & (tn >= 0)
            clash = conf[obs[:, t][:, None], step[:, t][:, None], np.maximum(tg, 0)[None, :], np.maximum(tn, 0)[None, :]]
            keep &= ~(both[None, :] & clash)
    piece, which = np.nonzero(keep)  # row-major: sorted by piece
    first = np.searchsorted(piece, np.arange(q_count + 1))
    targets = combos[which]
    gain = np.zeros((piece.size, n))
    looks = np.zeros((piece.size, n), np.int64)
    rows = np.arange(piece.size)
    for t in range(t_len):
        tg = targets[:, t]
        busy = tg >= 0
        s = slots[piece[busy], t]
        np.add.at(gain, (rows[busy], tg[busy]), data.c[s, tg[busy]])
        np.add.at(looks, (rows[busy], tg[busy]), data.counted[s].astype(np.int64))
    # a piece's candidates depend on its own slots and on the slots just outside it
    touched = np.concatenate([slots, np.where(step > 0, slots - 1, slots), np.where(step + 1 < l_steps, slots + 1, slots)], axis=1)
    holder = np.repeat(np.arange(q_count), touched.shape[1])
    order = np.argsort(touched.reshape(-1), kind="stable")
    flat, holder = touched.reshape(-1)[order], holder[order]
    bounds = np.searchsorted(flat, np.arange(data.c.shape[0] + 1))
    near = [np.unique(holder[bounds[s]:bounds[s + 1]]) for s in range(data.c.shape[0])]
    return PieceFamily(slots, prev_in, next_in, piece, first, targets, gain, looks, near)


def piece_families(data: SlotData, conf: np.ndarray) -> list[PieceFamily]:
    """The run family (longest ``T`` with ``(N + 1)^T <= RUN_CANDIDATES``, at least 1) and, where
    ``(N + 1)^M <= STEP_CANDIDATES`` and M > 1, the one-step-of-every-observer family; none beyond
    ``MAX_LOOKS``."""
    m, n, l_steps = data.shape
    if data.c.size > MAX_LOOKS:
        return []
    t_len = 1
    while (n + 1) ** (t_len + 1) <= RUN_CANDIDATES and t_len + 1 <= l_steps:
        t_len += 1
    starts = (np.arange(m)[:, None] * l_steps + np.arange(l_steps - t_len + 1)[None, :]).reshape(-1)
    runs = starts[:, None] + np.arange(t_len)[None, :]
    inner = np.arange(t_len)
    families = [_family(data, conf, runs, np.where(inner > 0, inner - 1, -1), np.where(inner < t_len - 1, inner + 1, -1))]
    if m > 1 and (n + 1) ** m <= STEP_CANDIDATES:
        steps = np.arange(m)[None, :] * l_steps + np.arange(l_steps)[:, None]
        outside = np.full(m, -1)
        families.append(_family(data, conf, steps, outside, outside))
    return families


class _FamilyState:
    """Each candidate's change of the target values and counted looks against the current schedule,
    and whether its piece's edges fit the schedule around it; refreshed only near changed slots."""

    def __init__(self, fam: PieceFamily, data: SlotData, conf: np.ndarray, assign: np.ndarray) -> None:
        self.fam, self.data, self.conf = fam, data, conf
        self.delta = np.empty(fam.gain.shape)
        self.dlooks = np.empty(fam.looks.shape, np.int64)
        self.edge_ok = np.empty(fam.piece.size, bool)
        self.refresh(np.arange(fam.slots.shape[0]), assign)

    def refresh(self, pieces: np.ndarray, assign: np.ndarray) -> None:
        """Recompute the candidates of ``pieces`` ``(q,)`` against ``assign``."""
        fam, data = self.fam, self.data
        _, n, l_steps = data.shape
        counts = fam.first[pieces + 1] - fam.first[pieces]
        idx = np.repeat(fam.first[pieces + 1] - counts.cumsum(), counts) + np.arange(int(counts.sum()))
        local = np.repeat(np.arange(pieces.size), counts)
        value = np.zeros((pieces.size, n))
        looks = np.zeros((pieces.size, n), np.int64)
        rows = np.arange(pieces.size)
        for t in range(fam.slots.shape[1]):
            s = fam.slots[pieces, t]
            tg = assign[s]
            busy = tg >= 0
            np.add.at(value, (rows[busy], tg[busy]), data.c[s[busy], tg[busy]])
            np.add.at(looks, (rows[busy], tg[busy]), data.counted[s[busy]].astype(np.int64))
        self.delta[idx] = fam.gain[idx] - value[local]
        self.dlooks[idx] = fam.looks[idx] - looks[local]
        ok = np.ones(idx.size, bool)
        for t in range(fam.slots.shape[1]):
            s = fam.slots[fam.piece[idx], t]
            tg = fam.targets[idx, t]
            obs, step = s // l_steps, s % l_steps
            if fam.prev_in[t] < 0:
                prev = np.where(step > 0, assign[np.maximum(s - 1, 0)], -1)
                chk = (prev >= 0) & (tg >= 0)
                ok[chk] &= ~self.conf[obs[chk], step[chk] - 1, prev[chk], tg[chk]]
            if fam.next_in[t] < 0:
                nxt = np.where(step + 1 < l_steps, assign[np.minimum(s + 1, assign.size - 1)], -1)
                chk = (nxt >= 0) & (tg >= 0)
                ok[chk] &= ~self.conf[obs[chk], step[chk], tg[chk], nxt[chk]]
        self.edge_ok[idx] = ok

    def changed(self, slots: np.ndarray, assign: np.ndarray) -> None:
        """``assign`` changed in ``slots``: refresh the pieces near them."""
        self.refresh(np.unique(np.concatenate([self.fam.near[s] for s in slots])), assign)


def target_values(data: SlotData, assign: np.ndarray) -> np.ndarray:
    """Scaled value of each target, prior included, ``(N,)``."""
    busy = assign >= 0
    idx = np.nonzero(busy)[0]
    return data.prior + np.bincount(assign[busy], weights=data.c[idx, assign[busy]], minlength=data.shape[1])


def _looks(data: SlotData, assign: np.ndarray) -> np.ndarray:
    sel = (assign >= 0) & data.counted
    return np.bincount(assign[sel], minlength=data.shape[1])


def _best_move(states: list[_FamilyState], v: np.ndarray, looks: np.ndarray, need: np.ndarray, tau: float | None) -> tuple[int, int] | None:
    """The best improving candidate (family index, candidate index) under the rule of ``tau`` (None:
    lexicographic), for target values ``v`` and counted looks ``looks``."""
    tol = 1e-12 * max(float(np.abs(v).max()), 1e-300)
    current_sorted = np.sort(v)
    floor = np.minimum(need - looks, 0)  # a target at or above its need stays there; one below may not lose looks
    deficit0 = float(np.maximum(tau - v, 0.0).sum()) if tau is not None else 0.0
    best: tuple[tuple, int, int] | None = None
    for f, st in enumerate(states):
        ok = st.edge_ok & (st.dlooks >= floor[None, :]).all(axis=1)
        nv = st.delta + v[None, :]
        if tau is not None:
            deficit = np.where(ok, np.maximum(tau - nv, 0.0).sum(axis=1), np.inf)
            b = int(deficit.argmin())
            if deficit[b] < deficit0 - tol * v.size and (best is None or deficit[b] < best[0][0]):
                best = ((float(deficit[b]),), f, b)
            continue
        idx = np.nonzero(ok & (nv.min(axis=1) >= current_sorted[0] - tol))[0]
        if idx.size == 0:
            continue
        srt = np.sort(nv[idx], axis=1)
        diff = srt - current_sorted[None, :]
        moved = np.abs(diff) > tol
        first = moved.argmax(axis=1)
        up = moved.any(axis=1) & (diff[np.arange(idx.size), first] > 0)
        if not up.any():
            continue
        top = int(idx[up][np.lexsort(srt[up].T[::-1])[-1]])
        key = tuple(np.sort(nv[top]))
        if best is None or key > best[0]:
            best = (key, f, top)
    return None if best is None else (best[1], best[2])


def piece_search(
    data: SlotData, assign: np.ndarray, conf: np.ndarray, need: np.ndarray, families: list[PieceFamily],
    tau: float | None = None, moves: int | None = None, stop_value: float = np.inf,
) -> np.ndarray:
    """Improve slot assignment ``assign`` ``(S,)`` (-1 idle, slew-feasible) by piece moves.

    ``tau`` None: lexicographic rule, until no move improves. ``tau`` a scaled level: deficit rule,
    until every target reaches ``tau`` or no move lowers the deficit; returns the schedule of the
    largest minimum met on the way. ``moves``: most moves (default: the slot count), the work budget;
    either rule stops once the poorest target reaches ``stop_value`` (scaled).
    """
    assign = assign.copy()
    states = [_FamilyState(fam, data, conf, assign) for fam in families]
    v, looks = target_values(data, assign), _looks(data, assign)
    best, best_min = assign.copy(), float(v.min())
    stop = min(stop_value, np.inf if tau is None else tau)
    for _ in range(assign.size if moves is None else int(moves)):
        if best_min >= stop:
            break
        found = _best_move(states, v, looks, need, tau)
        if found is None:
            break
        f, b = found
        fam = families[f]
        slots = fam.slots[fam.piece[b]]
        v = v + states[f].delta[b]
        looks = looks + states[f].dlooks[b]
        assign[slots] = fam.targets[b]
        for st in states:
            st.changed(slots, assign)
        if float(v.min()) > best_min:
            best, best_min = assign.copy(), float(v.min())
    return assign if tau is None else best
