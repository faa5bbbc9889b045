"""The `cfmpc` command line: an argparse dispatcher, one module per group of subcommands.

To add a subcommand, write `add_<name>(subparsers)` (which registers the parser and sets
`func`) and `cmd_<name>(args) -> int` in the module of its group, and list `add_<name>` in
`_SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable

from cfmpc import __version__
from cfmpc.cli.experiments import (
    add_bench,
    add_plot,
    add_robustness,
    add_sweep,
    cmd_bench,
    cmd_plot,
    cmd_robustness,
    cmd_sweep,
)
from cfmpc.cli.robot import (
    add_check_robot,
    add_import_urdf,
    add_robots,
    cmd_check_robot,
    cmd_import_urdf,
    cmd_robots,
)
from cfmpc.cli.walk import WALK_OVERRIDES, add_replay, add_walk, cmd_replay, cmd_walk

__all__ = [
    "main",
    "build_parser",
    "cmd_check_robot",
    "cmd_robots",
    "cmd_import_urdf",
    "cmd_walk",
    "cmd_replay",
    "WALK_OVERRIDES",
    "cmd_sweep",
    "cmd_robustness",
    "cmd_plot",
    "cmd_bench",
]

_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    add_check_robot,
    add_robots,
    add_import_urdf,
    add_walk,
    add_replay,
    add_sweep,
    add_robustness,
    add_plot,
    add_bench,
)


def build_parser() -> argparse.ArgumentParser:
    """The `cfmpc` parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="cfmpc", description="Real-time cascaded-fidelity whole-body MPC for bipeds."
    )
    parser.add_argument("--version", action="version", version=f"cfmpc {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


#: MUJOCO_GL values that `import mujoco` accepts on Linux (any other makes it raise).
_MUJOCO_GL_OK = ("", "disable", "disabled", "off", "false", "0", "enable", "enabled", "on",
                 "true", "1", "glfw", "glx", "egl", "osmesa")


def main(argv: list[str] | None = None) -> int:
    """Entry point of `cfmpc`; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    gl = os.environ.get("MUJOCO_GL", "").lower().strip()
    if sys.platform.startswith("linux") and gl not in _MUJOCO_GL_OK:
        print(f"cfmpc {args.command}: error: MUJOCO_GL={gl}: not a MuJoCo OpenGL backend "
              "(egl, osmesa, glfw)", file=sys.stderr)
        return 2
    return int(args.func(args))
