"""The ``cislunar`` command: one subcommand per module in :mod:`sim.commands`.

Each command module exposes ``register(subparsers)``, which adds its parser and sets
``handler`` (a function of the parsed arguments returning an exit status). Heavy imports
happen inside the handlers, so ``cislunar --help`` stays fast. A :class:`UserError`
becomes one line on stderr and exit status 2, never a traceback; so does any OSError (a full disk, a
read-only or missing folder), named by its path and reason. SIGTERM is handled like Ctrl-C (SIGINT):
the command stops at its next safe point, says so and exits 130 (:mod:`sim.commands.interrupts`).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from importlib import metadata

from sim.commands.interrupts import interruptible, received
from sim.errors import UserError

COMMAND_MODULES: tuple[str, ...] = ("sim.commands.orbits", "sim.commands.run", "sim.commands.analyze", "sim.commands.campaign", "sim.commands.compare", "sim.commands.view", "sim.commands.paper_table")


def _version() -> str:
    try:
        return metadata.version("cislunar-tasking")
    except metadata.PackageNotFoundError:
        return "unknown (not installed)"


def one_line(message: str) -> str:
    """``message`` with every character that would break or hide the line (newlines, controls) escaped."""
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every registered subcommand."""
    parser = argparse.ArgumentParser(
        prog="cislunar", description="Predictive sensor tasking for cislunar space domain awareness."
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def os_error_line(exc: OSError) -> str:
    """``PATH: reason`` of an OSError (both paths of a failed rename)."""
    reason = exc.strerror or str(exc)
    paths = [str(p) for p in (exc.filename, exc.filename2) if p is not None]
    return f"{' -> '.join(paths)}: {reason}" if paths else reason


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    with interruptible():
        try:
            return int(args.handler(args) or 0)
        except (KeyboardInterrupt, Exception) as exc:
            # after an interrupt, any error is what it left behind (e.g. of an extension module's initialisation)
            if isinstance(exc, KeyboardInterrupt) or received():
                print("cislunar: interrupted", file=sys.stderr)
                return 130
            if isinstance(exc, UserError):
                print(f"cislunar: error: {one_line(str(exc))}", file=sys.stderr)
                return 2
            if isinstance(exc, OSError):
                print(f"cislunar: error: {one_line(os_error_line(exc))}", file=sys.stderr)
                return 2
            raise


if __name__ == "__main__":
    sys.exit(main())
