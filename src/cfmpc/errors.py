"""The one exception hierarchy of cfmpc: every error names the file, field or item at fault."""

__all__ = ["CfmpcError", "ConfigError", "RobotError", "ProblemError", "SolverError", "one_line"]


class CfmpcError(Exception):
    """Base of every error cfmpc raises on purpose."""


class ConfigError(CfmpcError):
    """A configuration file or value is malformed, unknown or out of range."""


class RobotError(CfmpcError):
    """A robot folder (robot.xml / robot.toml) is malformed or incomplete."""


class ProblemError(CfmpcError):
    """An optimal-control problem description is inconsistent (sizes, names, phases)."""


class SolverError(CfmpcError):
    """The compiled solver was given bad input or could not be built or loaded."""


def one_line(text: object, limit: int | None = None, sep: str = " ") -> str:
    """``str(text)`` on one line for an error message: its non-empty lines stripped, whitespace
    runs collapsed, joined by ``sep``; cut to ``limit`` characters (ending in "...")."""
    lines = [" ".join(line.split()) for line in str(text).splitlines()]
    out = sep.join(line for line in lines if line)
    if limit is not None and len(out) > limit:
        out = out[: max(limit - 3, 0)] + "..."
    return out
