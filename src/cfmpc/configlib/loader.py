"""The loader: frozen dataclass sections built from plain mappings, every value checked
(:mod:`cfmpc.configlib` tells the rules), and dotted overrides."""

from __future__ import annotations

import dataclasses
import difflib
import enum
import math
import numbers
import re
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from functools import cache
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

import numpy as np

from cfmpc.configlib.serialize import to_dict
from cfmpc.errors import ConfigError

__all__ = [
    "FieldValueError",
    "Section",
    "check_fields",
    "require",
    "positive",
    "nonnegative",
    "from_mapping",
    "replace_dotted",
    "parse_overrides",
    "leaf_type",
    "INT_TOL",
]

T = TypeVar("T")

#: Relative tolerance for "is an integer" checks on float products (-).
INT_TOL = 1e-9


class FieldValueError(ConfigError, ValueError):
    """A value is out of range; ``field`` is the dotted name relative to the validated dataclass."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message


class Section:
    """Mixin: a frozen section validates itself on construction (``validate`` raises)."""

    __slots__ = ()

    def __post_init__(self) -> None:
        self.validate()

    def validate(self) -> None:
        """Raise :class:`FieldValueError` if a value is out of range; default: nothing to check."""


def require(ok: bool, field: str, message: str) -> None:
    if not ok:
        raise FieldValueError(field, message)


def positive(value: float, field: str) -> None:
    require(value > 0.0, field, f"must be > 0, got {value!r}")


def nonnegative(value: float, field: str) -> None:
    require(value >= 0.0, field, f"must be >= 0, got {value!r}")


# --------------------------------------------------------------------------------------------
# Generic loader
# --------------------------------------------------------------------------------------------


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix and name else prefix or name


def _err(where: str, path: str, message: str) -> ConfigError:
    if not where:  # check_fields: the caller adds the context
        return FieldValueError(path, message)
    return ConfigError(f"{where}: {path or '<top level>'}: {message}")


@cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _init_fields(cls: type) -> dict[str, dataclasses.Field[Any]]:
    return {f.name: f for f in dataclasses.fields(cls) if f.init}


def _describe(value: object) -> str:
    text = repr(value)
    if len(text) > 60:
        text = text[:57] + "..."
    return f"{type(value).__name__} {text}"


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return " | ".join(repr(a) for a in get_args(tp))
    if origin in (Union, types.UnionType):
        return " | ".join(_type_name(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"list of {_type_name(args[0])}"
        return f"list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if tp is type(None):
        return "None"
    if dataclasses.is_dataclass(tp):
        return f"table ({tp.__name__})"
    return getattr(tp, "__name__", repr(tp))


def _suggest(key: str, names: Iterable[str], prefix: str) -> str:
    close = difflib.get_close_matches(key, list(names), n=1, cutoff=0.6)
    return f" (did you mean '{_join(prefix, close[0])}'?)" if close else ""


def _convert(tp: Any, value: object, where: str, path: str) -> Any:
    """Check ``value`` against annotation ``tp`` and return it in its canonical (frozen) form."""
    origin = get_origin(tp)
    if tp is Any:
        return value
    if origin in (Union, types.UnionType):
        args = get_args(tp)
        if value is None:
            if type(None) in args:
                return None
            raise _err(where, path, f"expected {_type_name(tp)}, got None")
        options = [a for a in args if a is not type(None)]
        if len(options) == 1:
            return _convert(options[0], value, where, path)
        for option in options:
            try:
                return _convert(option, value, where, path)
            except ConfigError:
                continue
        raise _err(where, path, f"expected {_type_name(tp)}, got {_describe(value)}")
    if value is None:
        raise _err(where, path, f"expected {_type_name(tp)}, got None")
    if origin is Literal:
        for allowed in get_args(tp):
            if value == allowed and isinstance(value, bool) == isinstance(allowed, bool):
                return allowed
        raise _err(where, path, f"must be one of {_type_name(tp)}, got {value!r}")
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        if isinstance(value, tp):
            value = to_dict(value)
        if not isinstance(value, Mapping):
            raise _err(where, path, f"expected a table, got {_describe(value)}")
        return from_mapping(tp, value, where, prefix=path)
    if origin is tuple:
        if isinstance(value, np.ndarray):
            value = value.tolist()
        if not isinstance(value, list | tuple):
            raise _err(where, path, f"expected {_type_name(tp)}, got {_describe(value)}")
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                raise _err(where, path, f"expected {len(args)} entries, got {len(value)}")
            item_types = list(args)
        return tuple(
            _convert(t, v, where, f"{path}[{i}]")
            for i, (t, v) in enumerate(zip(item_types, value, strict=True))
        )
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        for member in tp:
            if value == member or value == member.value or value == member.name:
                return member
        allowed = ", ".join(repr(m.value) for m in tp)
        raise _err(where, path, f"must be one of {allowed}, got {value!r}")
    if tp is bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        raise _err(where, path, f"expected a boolean, got {_describe(value)}")
    if tp is int:
        if isinstance(value, numbers.Integral) and not isinstance(value, bool):
            return int(value)
        raise _err(where, path, f"expected an integer, got {_describe(value)}")
    if tp is float:
        if isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_):
            x = float(value)
            if not math.isfinite(x):
                raise _err(where, path, f"must be a finite number, got {x!r}")
            return x
        raise _err(where, path, f"expected a number, got {_describe(value)}")
    if tp is str:
        if isinstance(value, str):
            return value
        raise _err(where, path, f"expected a string, got {_describe(value)}")
    raise TypeError(f"{path}: unsupported field annotation {tp!r} for the config loader")


def _default_of(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _is_instance(obj: object) -> bool:
    return dataclasses.is_dataclass(obj) and not isinstance(obj, type)


def from_mapping(cls: type[T], mapping: Mapping[str, object], where: str, *, prefix: str = "") -> T:
    """Build the frozen dataclass ``cls`` from a (nested) mapping, checking every value.

    ``where`` names the source in error messages (a file path); ``prefix`` is the dotted name of
    ``cls`` inside it. Keys that are not init fields are errors; missing keys take the field
    default (a field without default is required), also inside a partial table whose field has
    a dataclass default. Supported annotations: bool, int, float
    (finite; ints accepted), str, Literal, Enum, ``tuple[X, ...]``, fixed ``tuple[X, Y]``,
    nested dataclasses and ``X | None``. After construction ``validate()`` is called if defined.
    """
    if not (dataclasses.is_dataclass(cls) and isinstance(cls, type)):
        raise TypeError(f"from_mapping needs a dataclass type, got {cls!r}")
    if not isinstance(mapping, Mapping):
        raise _err(where, prefix, f"expected a table, got {_describe(mapping)}")
    fields = _init_fields(cls)
    for key in mapping:
        if not isinstance(key, str) or key not in fields:
            known = ", ".join(fields)
            raise _err(
                where,
                _join(prefix, str(key)),
                f"unknown key{_suggest(str(key), fields, prefix)}; known keys here: {known}",
            )
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for name, f in fields.items():
        path = _join(prefix, name)
        if name in mapping:
            value = mapping[name]
            default = _default_of(f)
            if isinstance(value, Mapping) and _is_instance(default):
                merged = to_dict(default)  # a partial table keeps the field's default values
                _merge(merged, value)
                value = merged
            kwargs[name] = _convert(hints[name], value, where, path)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise _err(where, path, "missing required key")
    try:
        obj = cls(**kwargs)
        validate = getattr(obj, "validate", None)
        if callable(validate):
            validate()
    except FieldValueError as exc:
        raise _err(where, _join(prefix, exc.field), exc.message) from exc
    except (ConfigError, ValueError, TypeError) as exc:
        field, message = _field_of_message(cls, str(exc))
        raise _err(where, _join(prefix, field), message) from exc
    return obj


def check_fields(obj: object) -> None:
    """Check every init field of the dataclass instance ``obj`` against its annotation, as
    :func:`from_mapping` does (for sections built directly in code); raises
    :class:`FieldValueError` naming the field."""
    hints = _hints(type(obj))
    for name in _init_fields(type(obj)):
        _convert(hints[name], getattr(obj, name), "", name)


def _field_of_message(cls: type, message: str) -> tuple[str, str]:
    """Split ``"[ClassName.]field[.sub]: text"`` into (field, text) if ``field`` is a field."""
    pattern = r"^(?:" + re.escape(cls.__name__) + r"\.)?([A-Za-z_][\w.\[\]]*):\s*(.*)$"
    match = re.match(pattern, message, re.DOTALL)
    if match and re.split(r"[.\[]", match.group(1))[0] in _init_fields(cls):
        return match.group(1), match.group(2)
    return "", message


def leaf_type(cls: type, parts: list[str], where: str, key: str) -> Any:
    """The annotation at dotted path ``parts`` below dataclass ``cls``; unknown paths raise."""
    tp: Any = cls
    for i, part in enumerate(parts):
        options = [tp, *get_args(tp)] if get_origin(tp) in (Union, types.UnionType) else [tp]
        dc = next((o for o in options if dataclasses.is_dataclass(o)), None)
        here = ".".join(parts[:i])
        if dc is None:
            raise _err(where, key, f"'{here}' is a value, not a table")
        fields = _init_fields(dc)
        if part not in fields:
            raise _err(where, key, f"unknown key{_suggest(part, fields, here)}")
        tp = _hints(dc)[part]
    return tp


def _merge(base: dict[str, Any], update: Mapping[str, object]) -> None:
    for k, v in update.items():
        if isinstance(v, Mapping) and isinstance(base.get(k), dict):
            _merge(base[k], v)
        else:
            base[k] = v


def replace_dotted(obj: T, overrides: Mapping[str, object], where: str = "overrides") -> T:
    """A copy of dataclass ``obj`` with dotted-key overrides applied, re-validated as a whole.

    A mapping value at a table key updates that table's keys (the others keep their values).
    Unknown dotted keys raise :class:`ConfigError` naming ``where`` and the key.
    """
    data = to_dict(obj)
    for key, value in overrides.items():
        parts = key.split(".") if isinstance(key, str) else [""]
        if not all(parts):
            raise _err(where, str(key), "malformed dotted key")
        leaf_type(type(obj), parts, where, key)
        node = data
        for part in parts[:-1]:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        leaf = parts[-1]
        if isinstance(value, Mapping) and isinstance(node.get(leaf), dict):
            _merge(node[leaf], value)
        else:
            node[leaf] = value
    return from_mapping(type(obj), data, where)


def parse_overrides(items: Iterable[str], where: str = "command line") -> dict[str, object]:
    """Parse ``key=value`` strings (CLI flags); values are TOML literals, else plain strings."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, text = item.partition("=")
        key, text = key.strip(), text.strip()
        if not sep or not key:
            raise _err(where, key or item, f"expected key=value, got {item!r}")
        try:
            out[key] = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = text
    return out
