"""What every subcommand shares: argument types and the one-line usage error."""

from __future__ import annotations

import argparse
import os
import sys

from cfmpc.errors import one_line

__all__ = ["positive_int", "usage_error", "internal_error"]


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def usage_error(prog: str, exc: object) -> int:
    """Print ``<prog>: error: <message on one line>`` to stderr; the exit code 2."""
    print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
    return 2


def internal_error(prog: str, exc: Exception, subject: str = "", hint: str = "") -> int:
    """An unexpected exception as one usage-error line (exit 2) naming its type, after
    ``subject`` (the file at hand) and with ``hint`` (e.g. where the log is) in parentheses;
    re-raised with its traceback when the environment variable CFMPC_TRACEBACK is set."""
    if os.environ.get("CFMPC_TRACEBACK"):
        raise exc
    head = f"{subject}: " if subject else ""
    tail = f"{hint}; " if hint else ""
    return usage_error(prog, f"{head}internal error: {type(exc).__name__}: {exc} ({tail}set "
                             "CFMPC_TRACEBACK=1 for the traceback)")
