"""Config dataclasses as plain dicts, TOML text and a hash (what :mod:`cfmpc.configlib`'s
loader reads back)."""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import json
from typing import Any

import numpy as np

__all__ = ["to_dict", "to_toml", "config_hash"]


def _plain(value: Any) -> Any:
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: _plain(getattr(value, f.name)) for f in dataclasses.fields(value) if f.init}
    if isinstance(value, tuple | list):
        return [_plain(v) for v in value]
    if isinstance(value, enum.Enum):
        return _plain(value.value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def to_dict(obj: object) -> dict[str, Any]:
    """Nested plain dict (lists for tuples, None kept) of a config dataclass; deterministic."""
    if not (dataclasses.is_dataclass(obj) and not isinstance(obj, type)):
        raise TypeError(f"to_dict needs a dataclass instance, got {type(obj).__name__}")
    return _plain(obj)


def config_hash(*objs: object) -> str:
    """SHA-256 hex digest of one or more config dataclasses (type names + values)."""
    payload = [[type(o).__qualname__, to_dict(o)] for o in objs]
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        inner = ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items() if v is not None)
        return "{ " + inner + " }" if inner else "{}"
    raise TypeError(f"cannot write {type(value).__name__} to TOML")


def to_toml(obj: object) -> str:
    """TOML text of a config dataclass that :func:`load_config` reads back (None fields omitted)."""
    lines: list[str] = []

    def table(name: str, data: dict[str, Any]) -> None:
        scalars = {k: v for k, v in data.items() if not isinstance(v, dict)}
        nested = {k: v for k, v in data.items() if isinstance(v, dict)}
        if scalars or not nested:
            if name:
                lines.append(f"[{name}]")
            lines.extend(f"{k} = {_toml_value(v)}" for k, v in scalars.items() if v is not None)
            lines.append("")
        for k, v in nested.items():
            table(f"{name}.{k}" if name else k, v)

    table("", to_dict(obj))
    return "\n".join(lines).strip() + "\n"
