"""A sweep's definition: axes, links, derived values, conditions, and the points they give.

A :class:`SweepSpec` has axes (a config key and its values, plus keys *linked* to it, e.g.
``horizon.dt_srb = 5 * horizon.dt_wb``) whose cartesian product gives the points, and fixed
overrides. Derived values (:class:`Derived`) are expressions (:mod:`cfmpc.experiments.sweep.expr`)
of swept values, sweep variables, earlier derived values and the base config, evaluated at every
point in order, e.g. ``horizon.dt_srb = (T - N_wb*horizon.dt_wb) / N_srb``. A dotted key is a
config key set in the run config; a name without a dot is a *sweep variable* (``T``, ``N_wb``),
only recorded in the row's ``params``: an axis over a variable sweeps something that is not a
config key. Conditions (:class:`Require`) leave a point out when they fail or when a derived
value has no finite value there (alpha = 1: division by zero); a left-out point
(:class:`LeftOut`) is never run.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Iterator, Mapping
from typing import Any

from cfmpc.config import Config
from cfmpc.experiments.sweep.expr import EvaluationError, Expr

__all__ = [
    "Link",
    "Axis",
    "Derived",
    "Require",
    "LeftOut",
    "SweepSpec",
    "is_variable",
    "round_value",
    "frange",
]

_ROUND = 12  # decimals kept of generated float values (so 0.1 * 3 is written as 0.3)


@dataclasses.dataclass(frozen=True)
class Link:
    """A derived key: ``key = factor * value of source`` at every point (units of ``key``)."""

    key: str
    factor: float
    source: str

    def value(self, source_value: Any) -> Any:
        """The linked value for a source value (rounded to 12 decimals)."""
        return round_value(self.factor * float(source_value))


@dataclasses.dataclass(frozen=True)
class Axis:
    """One swept config key, its values and the keys linked to it."""

    key: str
    values: tuple[Any, ...]
    links: tuple[Link, ...] = ()


@dataclasses.dataclass(frozen=True)
class Derived:
    """A value derived at every point: ``key = expr`` (units of ``key``).

    A dotted ``key`` is a config key set in the run config; a name without a dot is a sweep
    variable, only recorded in the row's ``params`` (e.g. the horizon length ``T``, s).
    """

    key: str
    expr: Expr


@dataclasses.dataclass(frozen=True)
class Require:
    """A condition every point must meet; a point that fails it is left out with ``reason``."""

    expr: Expr
    reason: str = ""


@dataclasses.dataclass(frozen=True)
class LeftOut:
    """A point the sweep does not run: its values (as far as they could be derived) and why."""

    params: Mapping[str, Any]
    reason: str
    axes: tuple[str, ...] = ()

    def label(self) -> str:
        """Short text: ``key=value ...`` of the swept values (of every value without axes)."""
        keys = self.axes or tuple(self.params)
        return " ".join(f"{k.split('.')[-1]}={self.params.get(k)}" for k in keys)


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """Axes (cartesian product) plus fixed dotted overrides; ``name`` labels rows and folders.

    ``variables``: sweep variables with a fixed value (names without a dot, e.g. ``T`` in s),
    recorded in ``params`` and read by ``derived``; ``derived``: values computed in order at
    every point; ``requires``: conditions that leave a point out when they fail.
    """

    name: str
    axes: tuple[Axis, ...]
    fixed: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    description: str = ""
    variables: Mapping[str, Any] = dataclasses.field(default_factory=dict)
    derived: tuple[Derived, ...] = ()
    requires: tuple[Require, ...] = ()

    @property
    def keys(self) -> tuple[str, ...]:
        """The swept keys, in axis order."""
        return tuple(a.key for a in self.axes)

    @property
    def linked_keys(self) -> tuple[str, ...]:
        """The keys set through links and derived values."""
        links = tuple(link.key for a in self.axes for link in a.links)
        return links + tuple(d.key for d in self.derived)

    def points(self, base: Config | None = None) -> list[dict[str, Any]]:
        """Every point to run: swept, variable, linked and derived values (see
        :meth:`split_points`)."""
        return self.split_points(base)[0]

    def split_points(
        self, base: Config | None = None
    ) -> tuple[list[dict[str, Any]], list[LeftOut]]:
        """(points to run, points left out). Expressions read config keys that no point sets
        from ``base`` (default: the built-in config with :attr:`fixed` applied)."""
        cfg = base if base is not None else _default_base(self.fixed)
        run: list[dict[str, Any]] = []
        left: list[LeftOut] = []
        for combo in itertools.product(*(a.values for a in self.axes)):
            point: dict[str, Any] = {}
            for axis, value in zip(self.axes, combo, strict=True):
                point[axis.key] = value
                for link in axis.links:
                    point[link.key] = link.value(value)
            point.update(self.variables)
            reason = self._derive(point, cfg)
            if reason is None:
                run.append(point)
            else:
                left.append(LeftOut(point, reason, self.keys))
        return run, left

    def _derive(self, point: dict[str, Any], cfg: Config) -> str | None:
        """Fill the derived values into ``point``; the reason to leave it out, or None."""
        env = _Env(point, cfg)
        failed: dict[str, str] = {}
        for d in self.derived:
            bad = next((failed[n] for n in d.expr.names if n in failed), None)
            if bad is not None:
                failed[d.key] = bad
                continue
            try:
                point[d.key] = _derived_value(d.key, d.expr.evaluate(env))
            except EvaluationError as exc:
                failed[d.key] = f"{d.key} = {exc}"
        for req in self.requires:
            if any(n in failed for n in req.expr.names):
                continue
            try:
                ok = req.expr.evaluate(env)
            except EvaluationError as exc:
                return f"condition {exc}"
            if not ok:
                values = ", ".join(f"{n} = {env[n]:.6g}" for n in req.expr.names)
                text = f"{req.expr.text} fails ({values})"
                return f"{req.reason}: {text}" if req.reason else text
        return next(iter(failed.values()), None)


class _Env(Mapping[str, Any]):
    """Names of an expression: the point's values first, then dotted keys of the config."""

    def __init__(self, point: Mapping[str, Any], cfg: Config) -> None:
        self.point, self.cfg = point, cfg

    def __getitem__(self, name: str) -> Any:
        if name in self.point:
            return self.point[name]
        if "." not in name:
            raise KeyError(name)
        node: Any = self.cfg
        for part in name.split("."):
            node = getattr(node, part)
        return node

    def __iter__(self) -> Iterator[str]:
        return iter(self.point)

    def __len__(self) -> int:
        return len(self.point)


def _default_base(fixed: Mapping[str, Any]) -> Config:
    return Config().replace_dotted(dict(fixed), "sweep fixed keys")


def _derived_value(key: str, value: float | bool) -> Any:
    """A derived value as stored: ints kept, floats to 15 significant digits (so 0.1 - 1e-17
    is written 0.1; an error of at most 5e-16 relative), bools rejected."""
    if isinstance(value, bool):
        raise EvaluationError(f"{key}: a condition, not a number (use --require)")
    if isinstance(value, int):
        return value
    return float(f"{value:.15g}") + 0.0


def round_value(value: Any) -> Any:
    """A generated value as stored: floats rounded to 12 decimals (so 0.1 * 3 is 0.3), others
    unchanged."""
    if isinstance(value, float):
        return round(value, _ROUND) + 0.0  # + 0.0: no -0.0
    return value


def frange(start: float, stop: float, step: float) -> list[float]:
    """``start, start + step, ...`` up to ``stop`` included (within 1e-9 steps), rounded."""
    n = math.floor((stop - start) / step + 1e-9) + 1
    return [round_value(start + i * step) for i in range(max(n, 0))]


def is_variable(key: str) -> bool:
    """A sweep variable: a name without a dot (every config leaf is ``section.key``)."""
    return "." not in key
