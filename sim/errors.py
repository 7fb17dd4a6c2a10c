"""Errors meant for the user: the CLI prints them as one line and exits with status 2."""

from __future__ import annotations


class UserError(Exception):
    """Bad input that the user can fix; the message names the field (or file) and what is valid."""
