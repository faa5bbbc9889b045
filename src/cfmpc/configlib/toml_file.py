"""Reading a TOML file: every way it can fail is one line naming the file."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

from cfmpc.errors import CfmpcError, ConfigError, one_line

__all__ = ["read_toml"]


def read_toml(path: str | Path, error: type[CfmpcError] = ConfigError) -> dict[str, Any]:
    """The table of the TOML file ``path``; every way it can fail is one ``error`` line naming
    the file: ``<path>: file not found``, ``<path>: cannot read: <reason>``, ``<path>: not
    UTF-8 text (...)`` (a binary file) or ``<path>: invalid TOML: <parser message>``.

    Every TOML file cfmpc reads (config files, robot.toml) is read here.
    """
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except FileNotFoundError:
        raise error(f"{path}: file not found") from None
    except OSError as exc:
        raise error(f"{path}: cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8-sig")  # a leading byte-order mark is allowed
    except UnicodeDecodeError as exc:
        byte = raw[exc.start]
        raise error(
            f"{path}: not UTF-8 text (byte 0x{byte:02x} at offset {exc.start}); a TOML file is "
            "UTF-8 text"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: invalid TOML: {one_line(exc)}") from None
