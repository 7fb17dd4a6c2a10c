"""Options shared by the commands that read a config: ``--set PATH=VALUE`` and finding shipped configs."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

import yaml

from sim.errors import UserError

SHIPPED_CONFIGS: Path = Path(__file__).resolve().parents[2] / "configs"
"""The ``configs/`` folder of the source tree this package was installed from."""


def add_set_option(parser: argparse.ArgumentParser) -> None:
    """Add the repeatable ``--set PATH=VALUE`` option (destination ``sets``)."""
    parser.add_argument(
        "--set", dest="sets", action="append", default=[], metavar="PATH=VALUE",
        help="change one config value by its dotted path, e.g. --set run.duration_days=1 "
        "(VALUE is read as YAML: 1, 2.5, true, [1, 2], round-robin); repeatable",
    )


def parse_sets(items: list[str]) -> dict[str, Any]:
    """``["run.seed=3", "planner.policy=myopic"]`` -> ``{"run.seed": 3, "planner.policy": "myopic"}``.

    A UserError naming the item when it is not ``PATH=VALUE``, its value is not YAML, or a path repeats.
    """
    out: dict[str, Any] = {}
    for item in items:
        dotted, sep, text = item.partition("=")
        dotted = dotted.strip()
        if not sep or not dotted or any(not part for part in dotted.split(".")):
            raise UserError(f"--set {item}: expected PATH=VALUE with a dotted config path, e.g. run.duration_days=1")
        if dotted in out:
            raise UserError(f"--set {dotted}: given twice; set each path once")
        try:
            out[dotted] = yaml.safe_load(text) if text.strip() else ""
        except yaml.YAMLError as exc:
            raise UserError(f"--set {dotted}: the value {text!r} is not valid YAML ({getattr(exc, 'problem', exc)})") from None
    return out


def find_config(path: str | Path) -> Path:
    """``path`` if it exists; else, for a relative path, the shipped config of that name.

    ``configs/paper.yaml`` and ``paper.yaml`` both find the shipped ``configs/paper.yaml`` from any
    working directory. A UserError naming both places when it is in neither.
    """
    given = Path(path)
    if given.exists() or given.is_absolute():
        return given
    for candidate in (SHIPPED_CONFIGS.parent / given, SHIPPED_CONFIGS / given.name):
        if candidate.is_file():
            return candidate
    shipped = sorted(p.name for p in SHIPPED_CONFIGS.glob("*.yaml")) if SHIPPED_CONFIGS.is_dir() else []
    listed = f" ({', '.join(shipped)})" if shipped else " (not present in this installation)"
    raise UserError(f"{path}: no such file in {Path.cwd()} nor among the shipped configs in {SHIPPED_CONFIGS}{listed}")
