"""What every subcommand shares: argument types and the one-line usage error."""

from __future__ import annotations

import argparse
import sys

from cfmpc.errors import one_line

__all__ = ["positive_int", "usage_error"]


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
