"""What the subcommands share: argument types, flag groups and the one-line usage error."""

from __future__ import annotations

import argparse
import os
import sys

from cfmpc.errors import one_line

__all__ = ["add_config_flags", "add_engine_flags", "positive_int", "usage_error", "internal_error"]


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


def add_config_flags(p: argparse.ArgumentParser, set_help: str | None) -> None:
    """``--config FILE`` and, with a help text, ``--set KEY=VALUE`` (repeatable)."""
    p.add_argument("--config", metavar="FILE", help="TOML config (default: configs/paper.toml)")
    if set_help is not None:
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_help)


def add_engine_flags(
    p: argparse.ArgumentParser, *, jobs_default: str, walk_help: str, dry_run_help: str
) -> None:
    """The flags of a command that runs walks on the sweep engine (sweep, robustness): workers,
    Ray, the compiled-problem cache, a stand-in walk, kept logs, retries, a dry run."""
    p.add_argument("--jobs", type=int, help=f"parallel runs (default: {jobs_default})")
    p.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks there ('local': start one)")
    p.add_argument("--cache-dir", metavar="DIR",
                   help="compiled-problem cache (default: $CFMPC_CACHE_DIR or ~/.cache/cfmpc)")
    p.add_argument("--walk", metavar="MODULE:FUNC", help=walk_help)
    p.add_argument("--keep-logs", action="store_true",
                   help="keep every run's log in logs/ under --out")
    p.add_argument("--retry-errors", action="store_true", help="rerun runs recorded as errors")
    p.add_argument("--dry-run", action="store_true", help=dry_run_help)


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
