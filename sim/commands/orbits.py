"""``cislunar orbits``: list the shipped orbit catalog, or rebuild it and check it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sim.errors import UserError


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``orbits list`` and ``orbits build``."""
    parser = subparsers.add_parser("orbits", help="the paper's observer and target orbit catalog")
    sub = parser.add_subparsers(dest="orbits_command", required=True, metavar="ACTION")
    lister = sub.add_parser("list", help="print the catalog (table, or JSON with --json)")
    lister.add_argument("--json", action="store_true", help="print a JSON array, one object per orbit")
    lister.set_defaults(handler=list_orbits)
    builder = sub.add_parser(
        "build", help="recompute the catalog with the corrector and check it against the shipped file"
    )
    builder.add_argument(
        "--write", action="store_true", help="write the rebuilt catalog (to the shipped file unless --output)"
    )
    builder.add_argument("--output", type=Path, default=None, help="file to write with --write")
    builder.set_defaults(handler=build_orbits)
    resonant = sub.add_parser(
        "build-bcr4bp",
        help="correct the catalog orbits' periodic BCR4BP counterparts (minutes) and compare with the shipped file",
    )
    resonant.add_argument("--write", action="store_true", help="write them (to the shipped file unless --output)")
    resonant.add_argument("--output", type=Path, default=None, help="file to write with --write")
    resonant.set_defaults(handler=build_resonant_orbits)


def format_table(records: tuple) -> str:
    """Plain-text table of catalog records."""
    header = (
        f"{'role':<8} {'id':>2}  {'orbit':<19} {'family':<9} {'period_tu':>9} {'days':>7} "
        f"{'res':>5} {'stab_index':>11} {'jacobi':>10} {'phase':>7}"
    )
    lines = [header, "-" * len(header)]
    for r in records:
        res = f"{r.resonance[0]}:{r.resonance[1]}" if r.resonance else "-"
        lines.append(
            f"{r.role:<8} {r.id:>2}  {r.label:<19} {r.family:<9} {r.period_tu:>9.5f} {r.period_days:>7.3f} "
            f"{res:>5} {r.stability_index:>11.5g} {r.jacobi:>10.6f} {r.phase:>7.4f}"
        )
    return "\n".join(lines)


def list_orbits(args: argparse.Namespace) -> int:
    """Print the shipped catalog."""
    from sim.orbits.catalog import load_catalog

    records = load_catalog().records
    if args.json:
        print(json.dumps([r.to_json() for r in records], indent=2))
    else:
        print(format_table(records))
    return 0


def build_orbits(args: argparse.Namespace) -> int:
    """Rebuild the catalog; report differences from the shipped file; optionally write it."""
    from sim.orbits.catalog import build_catalog, catalog_path, compare_catalogs, read_catalog, write_catalog

    if args.output is not None and not args.write:
        raise UserError("orbits build: --output needs --write")
    rebuilt = build_catalog()
    print(format_table(rebuilt.records))
    shipped_path = catalog_path()
    status = 0
    if shipped_path.exists():
        problems = compare_catalogs(read_catalog(shipped_path), rebuilt)
        if problems:
            print(f"rebuilt catalog differs from {shipped_path}:")
            print("\n".join(f"  {p}" for p in problems))
            status = 1
        else:
            print(f"rebuilt catalog matches {shipped_path}")
    else:
        print(f"no shipped catalog at {shipped_path}")
        status = 1
    if args.write:
        target = args.output or shipped_path
        write_catalog(rebuilt, target)
        print(f"wrote {target}")
        status = 0
    return status


def build_resonant_orbits(args: argparse.Namespace) -> int:
    """Correct the BCR4BP counterparts (Sun at angle 0 at t = 0), one line per orbit; optionally write them."""
    import numpy as np

    from sim.kernels.bcr4bp import Sun
    from sim.orbits.bcr4bp import build_resonant_catalog, resonant_catalog_from_json, resonant_catalog_path, resonant_catalog_to_json
    from sim.orbits.catalog import load_catalog

    if args.output is not None and not args.write:
        raise UserError("orbits build-bcr4bp: --output needs --write")
    sun = Sun()
    rebuilt = build_resonant_catalog(load_catalog(), sun, log=print)
    shipped_path = resonant_catalog_path()
    status = 0
    if shipped_path.exists():
        shipped = resonant_catalog_from_json(json.loads(shipped_path.read_text()))
        problems = [f"{k[0]} {k[1]}: found in only one" for k in sorted(set(shipped.orbits) ^ set(rebuilt.orbits))]
        for key in sorted(set(shipped.orbits) & set(rebuilt.orbits)):
            a, b = shipped.orbits[key].patch_states, rebuilt.orbits[key].patch_states
            if a.shape != b.shape or not np.max(np.abs(a - b)) <= 1e-9:
                problems.append(f"{key[0]} {key[1]}: patch states differ")
        print("\n".join(problems) if problems else f"rebuilt counterparts match {shipped_path}")
        status = 1 if problems else 0
    if args.write:
        target = args.output or shipped_path
        target.write_text(json.dumps(resonant_catalog_to_json(rebuilt, sun), indent=2) + "\n")
        print(f"wrote {target}")
        status = 0
    return status
