"""Ctrl-C and SIGTERM for a command: both raise KeyboardInterrupt at the next safe point, and the command
remembers that one arrived.

An interrupt that lands while an extension module initialises (heyoka's and highspy's compiled modules
import Python modules as they load) reaches the command as ``ImportError: initialization failed``, the
KeyboardInterrupt only printed; :func:`received` lets the command read such an error as the interrupt it
is. The handlers also undo CPython's mark of an "unhandled" interrupt once the command has handled it
(:func:`forget_handled_interrupt`).
"""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

INTERRUPT_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)

_received = False


def _interrupt(signum: int, frame: object) -> None:
    global _received
    _received = True
    raise KeyboardInterrupt(signal.Signals(signum).name)


def received() -> bool:
    """Whether SIGINT or SIGTERM arrived inside the current :func:`interruptible` block."""
    return _received


def forget_handled_interrupt() -> None:
    """Clear CPython's "unhandled KeyboardInterrupt" mark once the command has handled the interrupt.

    CPython (3.11 here) sets that mark whenever code compiled from a string (``exec``/``eval`` of
    source, as ``dataclasses`` and ``namedtuple`` do when a lazily imported module defines classes)
    ends in KeyboardInterrupt, even when a caller catches it; under ``python -m`` the process then
    ends by SIGINT (status -2) instead of the status the command returned. Every evaluation of a
    string clears the mark first, so evaluating a trivial one clears it.
    """
    eval("None")


@contextmanager
def interruptible() -> Iterator[None]:
    """For the block, SIGINT and SIGTERM raise KeyboardInterrupt and are remembered (:func:`received`);
    the previous handlers are restored after it, and a handled interrupt is forgotten."""
    global _received
    _received = False
    previous = {sig: signal.signal(sig, _interrupt) for sig in INTERRUPT_SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        forget_handled_interrupt()
