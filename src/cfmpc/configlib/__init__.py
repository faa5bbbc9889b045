"""The generic typed-config machinery: frozen dataclass sections loaded from plain mappings.

:func:`from_mapping` builds any (nested) frozen dataclass from a plain mapping by reading the
field annotations, so sections defined by any layer (gait, ocp, solver, ...) nest and load the
same way. Unknown keys, wrong types, non-finite numbers and out-of-range values raise
:class:`~cfmpc.errors.ConfigError` naming the source (file) and the dotted field at fault::

    configs/paper.toml: horizon.alpha: must be in (0, 1], got 1.5

A dataclass may define ``validate(self)``; the loader calls it after construction and re-raises
its ``ValueError`` / ``ConfigError`` with the file and field context. Raise
:class:`FieldValueError` from ``validate`` to point at a sub-field (relative dotted name); a
plain ``ValueError("[ClassName.]field: text")`` is mapped to that field too. This package
imports nothing of cfmpc but its errors (modules: loader.py, serialize.py,
toml_file.py: every TOML file is read by :func:`read_toml`, whose every failure is one line
naming the file);
:mod:`cfmpc.config` assembles the run configuration.
"""

from cfmpc.configlib.loader import (
    INT_TOL,
    FieldValueError,
    Section,
    check_fields,
    from_mapping,
    leaf_type,
    nonnegative,
    parse_overrides,
    positive,
    replace_dotted,
    require,
)
from cfmpc.configlib.serialize import config_hash, to_dict, to_toml
from cfmpc.configlib.toml_file import read_toml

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
    "read_toml",
    "leaf_type",
    "to_dict",
    "to_toml",
    "config_hash",
    "INT_TOL",
]
