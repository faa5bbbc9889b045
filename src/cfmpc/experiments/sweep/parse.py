"""A sweep's definition from the command line: ``--grid``, ``--link``, ``--derive`` and
``--require`` items parsed and checked against the config schema, on top of a preset
(:func:`build_spec`)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

from cfmpc.config import Config, parse_overrides
from cfmpc.configlib import leaf_type
from cfmpc.errors import ConfigError
from cfmpc.experiments.sweep.expr import parse_expr
from cfmpc.experiments.sweep.presets import PRESETS
from cfmpc.experiments.sweep.spec import (
    Axis,
    Derived,
    Link,
    Require,
    SweepSpec,
    frange,
    is_variable,
    round_value,
)

__all__ = ["parse_grid", "parse_link", "parse_derived", "build_spec"]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _parse_value(text: str, where: str) -> Any:
    value = parse_overrides([f"v={text}"], where)["v"]
    return round_value(value)


def parse_grid(item: str) -> Axis:
    """An axis from ``KEY=V1,V2,...`` or ``KEY=START:STOP:STEP`` (stop included).

    Values are TOML literals (``1`` int, ``0.1`` float, ``"SQP"`` or bare words strings).
    """
    where = f"--grid {item}"
    key, sep, text = item.partition("=")
    key, text = key.strip(), text.strip()
    if not sep or not key or not text:
        raise ConfigError(f"{where}: expected KEY=V1,V2,... or KEY=START:STOP:STEP")
    if ":" in text and "," not in text and not text.startswith(("'", '"')):
        parts = text.split(":")
        if len(parts) != 3:
            raise ConfigError(f"{where}: {key}: a range is START:STOP:STEP")
        nums = [_parse_value(p, where) for p in parts]
        if not all(_is_number(v) for v in nums):
            raise ConfigError(f"{where}: {key}: START:STOP:STEP must be numbers")
        start, stop, step = nums
        if step <= 0 or stop < start:
            raise ConfigError(f"{where}: {key}: need STEP > 0 and STOP >= START")
        if all(isinstance(v, int) for v in nums):
            values: list[Any] = list(range(start, stop + 1, step))
        else:
            values = frange(float(start), float(stop), float(step))
    else:
        values = [_parse_value(v.strip(), where) for v in text.split(",") if v.strip()]
    if not values:
        raise ConfigError(f"{where}: {key}: no values")
    if len(set(map(repr, values))) != len(values):
        raise ConfigError(f"{where}: {key}: repeated values")
    return Axis(key, tuple(values))


def parse_link(item: str) -> Link:
    """A link from ``KEY=FACTOR*SOURCE`` (e.g. ``horizon.dt_srb=5*horizon.dt_wb``)."""
    where = f"--link {item}"
    key, sep, text = item.partition("=")
    factor_text, star, source = text.partition("*")
    key, source = key.strip(), source.strip()
    if not (sep and star and key and source):
        raise ConfigError(f"{where}: expected KEY=FACTOR*SOURCE_KEY")
    try:
        factor = float(factor_text)
    except ValueError:
        bad = factor_text.strip()
        raise ConfigError(f"{where}: {key}: FACTOR {bad!r} is not a number") from None
    if not math.isfinite(factor):
        raise ConfigError(f"{where}: {key}: FACTOR must be finite")
    return Link(key, factor, source)


def parse_derived(item: str) -> Derived:
    """A derived value from ``KEY=EXPR`` (``--derive``), e.g.
    ``horizon.dt_srb=(T - N_wb*horizon.dt_wb) / N_srb``."""
    where = f"--derive {item}"
    key, sep, text = item.partition("=")
    key = key.strip()
    if not sep or not key or not text.strip():
        raise ConfigError(f"{where}: expected KEY=EXPRESSION")
    return Derived(key, parse_expr(text, f"--derive {key}"))


def build_spec(
    preset: str | None = None,
    grids: Sequence[str | Axis] = (),
    links: Sequence[str | Link] = (),
    derived: Sequence[str | Derived] = (),
    requires: Sequence[str | Require] = (),
) -> SweepSpec:
    """A preset, extended or changed by ``--grid`` axes, ``--link`` links, ``--derive`` values
    and ``--require`` conditions.

    A grid on a key the preset already sweeps replaces its values (links are kept); a grid on
    a key (or sweep variable) the preset fixes replaces the fixed value; other grids add axes
    (cartesian product). A ``--derive`` of a key the preset derives replaces its expression;
    others are appended (evaluated after the preset's). Keys are checked against the config
    schema and names in expressions must be known; errors name the flag and key.
    """
    if preset is not None and preset not in PRESETS:
        known = ", ".join(PRESETS)
        raise ConfigError(f"sweep: unknown preset {preset!r}; known presets: {known}")
    base = PRESETS[preset] if preset else SweepSpec("", ())
    axes = list(base.axes)
    fixed = dict(base.fixed)
    variables = dict(base.variables)
    derives = list(base.derived)
    extra: list[str] = []
    seen: set[str] = set()
    for item in grids:
        axis = item if isinstance(item, Axis) else parse_grid(item)
        if not is_variable(axis.key):
            _check_key(axis.key, "--grid")
        elif not axis.key.isidentifier():
            raise ConfigError(f"--grid {axis.key}: not a config key nor a variable name")
        if axis.key in seen:
            raise ConfigError(f"--grid {axis.key}: key given twice")
        seen.add(axis.key)
        linked = {lk.key: a.key for a in axes for lk in a.links}
        if axis.key in linked:
            raise ConfigError(
                f"--grid {axis.key}: linked to {linked[axis.key]} by the sweep; sweep the source"
            )
        made = {d.key: d.expr.text for d in derives}
        if axis.key in made:
            raise ConfigError(
                f"--grid {axis.key}: derived by the sweep ({axis.key} = {made[axis.key]})"
            )
        index = next((i for i, a in enumerate(axes) if a.key == axis.key), None)
        if index is not None:
            axes[index] = dataclasses.replace(axes[index], values=axis.values)
        else:
            fixed.pop(axis.key, None)
            variables.pop(axis.key, None)
            axes.append(Axis(axis.key, axis.values, axis.links))
            extra.append(axis.key)
    for item in links:
        link = item if isinstance(item, Link) else parse_link(item)
        _check_key(link.key, "--link")
        index = next((i for i, a in enumerate(axes) if a.key == link.source), None)
        if index is None:
            raise ConfigError(f"--link {link.key}: source {link.source} is not a swept key")
        if (
            link.key in {a.key for a in axes}
            or link.key in {lk.key for a in axes for lk in a.links}
            or link.key in {d.key for d in derives}
        ):
            raise ConfigError(f"--link {link.key}: key is already swept, linked or derived")
        if not all(_is_number(v) for v in axes[index].values):
            raise ConfigError(f"--link {link.key}: source {link.source} has non-numeric values")
        axes[index] = dataclasses.replace(axes[index], links=(*axes[index].links, link))
        fixed.pop(link.key, None)
    for item in derived:
        d = item if isinstance(item, Derived) else parse_derived(item)
        where = f"--derive {d.key}"
        if is_variable(d.key):
            if not d.key.isidentifier():
                raise ConfigError(f"{where}: not a config key nor a variable name")
        else:
            _check_key(d.key, "--derive")
        if d.key in {a.key for a in axes} or d.key in {lk.key for a in axes for lk in a.links}:
            raise ConfigError(f"{where}: key is already swept or linked")
        if d.key in variables:
            raise ConfigError(f"{where}: {d.key} is a fixed sweep variable; sweep it or drop it")
        index = next((i for i, old in enumerate(derives) if old.key == d.key), None)
        if index is not None:
            derives[index] = d
        else:
            derives.append(d)
        fixed.pop(d.key, None)
    reqs = list(base.requires) + [
        r if isinstance(r, Require) else Require(parse_expr(r, f"--require {r}")) for r in requires
    ]
    if not axes:
        raise ConfigError(
            f"sweep: nothing to sweep: give a preset ({', '.join(PRESETS)}) or --grid KEY=VALUES"
        )
    _check_names(axes, variables, derives, reqs)
    name = "+".join(([base.name] if base.name else []) + extra) or "+".join(a.key for a in axes)
    return SweepSpec(
        name, tuple(axes), fixed, base.description, variables, tuple(derives), tuple(reqs)
    )


def _check_names(
    axes: Sequence[Axis],
    variables: Mapping[str, Any],
    derives: Sequence[Derived],
    requires: Sequence[Require],
) -> None:
    """Every name an expression reads is known when it is read; every variable is used."""
    known = {a.key for a in axes} | {lk.key for a in axes for lk in a.links} | set(variables)
    later = {d.key for d in derives}
    used: set[str] = set()
    steps = [(f"--derive {d.key}", d.expr, d.key) for d in derives]
    steps += [(f"--require {r.expr.text}", r.expr, None) for r in requires]
    for where, expr, key in steps:
        for name in expr.names:
            used.add(name)
            if name in known:
                continue
            if name in later:
                raise ConfigError(f"{where}: reads {name}, which is derived after it")
            if is_variable(name):
                names = sorted(n for n in known if is_variable(n))
                hint = f" (known: {', '.join(names)})" if names else ""
                raise ConfigError(f"{where}: unknown sweep variable {name!r}{hint}")
            _check_key(name, where)
        if key is not None:
            known.add(key)
            later.discard(key)
    for name in [a.key for a in axes] + list(variables):
        if is_variable(name) and name not in used:
            raise ConfigError(
                f"--grid {name}: not a config key (no dot) and no derived value or condition "
                "reads it"
            )


def _check_key(key: str, where: str) -> None:
    """Raise ConfigError (``where: key: ...``) unless ``key`` is a dotted config leaf."""
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"{where}: {key}: malformed dotted key")
    if dataclasses.is_dataclass(leaf_type(Config, parts, where, key)):
        raise ConfigError(f"{where}: {key}: is a table, not a value")
