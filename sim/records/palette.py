"""One colour and one short label per spacecraft, shared by the rerun recording and every figure.

A target's colour depends only on its id (the Tableau-10 colours, in order, from target 1), so target 3
has the same colour in every panel, figure and run. Ten targets get ten distinct colours; from the
eleventh the palette cycles, and the short labels (``T11``) tell the two apart. Observers are drawn in
light grey in the viewer (dark background) and black in the figures (white background), told apart by
label and, in the figures, by line style.
"""

from __future__ import annotations

TARGET_COLOURS: tuple[str, ...] = (
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd",
    "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf",
)
"""Tableau-10: distinct for up to ten targets."""
OBSERVER_COLOUR: str = "black"
OBSERVER_VIEWER_RGB: tuple[int, int, int] = (225, 225, 225)
OBSERVER_LINESTYLES: tuple[str, ...] = ("-", "--", ":", "-.")


def target_colour(target_id: int) -> str:
    """The hex colour of target ``target_id`` (1-based catalog id; cycles after ten)."""
    return TARGET_COLOURS[(int(target_id) - 1) % len(TARGET_COLOURS)]


def target_rgb(target_id: int) -> tuple[int, int, int]:
    """:func:`target_colour` as 0-255 RGB."""
    hex_colour = target_colour(target_id).lstrip("#")
    return tuple(int(hex_colour[k : k + 2], 16) for k in (0, 2, 4))  # type: ignore[return-value]


def observer_linestyle(index: int) -> str:
    """Line style of the ``index``-th observer (0-based) in the figures."""
    return OBSERVER_LINESTYLES[index % len(OBSERVER_LINESTYLES)]


def short_label(role: str, craft_id: int) -> str:
    """``O2`` for observer 2, ``T3`` for target 3."""
    return f"{'O' if role == 'observer' else 'T'}{int(craft_id)}"
