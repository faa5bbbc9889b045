"""Parameter sweeps of closed-loop walks: the paper's experiments (Sec. III, Figs. 2-4) and grids.

A sweep is a :class:`SweepSpec`: axes (a config key and its values, plus keys *linked* to it,
e.g. ``horizon.dt_srb = 5 * horizon.dt_wb``) whose cartesian product gives the points, and fixed
overrides. Every point runs ``repeats`` times with ``sim.seed = base seed + repeat`` and, when
``repeats > 1``, small seeded initial-state perturbations (:data:`DEFAULT_INIT_Q_STD` rad,
:data:`DEFAULT_INIT_V_STD` m/s unless the config or ``--set`` gives them) for error bars::

    spec = build_spec("alpha")                                   # or grids=["solver.max_iter=1:5"]
    base = build_base_config(spec, config="paper", repeats=3)
    report = run_sweep(spec, base, "sweeps/alpha", repeats=3, jobs=2)

Presets (:data:`PRESETS`):

* ``sqp-iters``: ``solver.max_iter`` 1..10 (Fig. 2), ``solver.nlp_solver = "SQP"``.
* ``alpha``: ``horizon.alpha`` 0.1..0.9 step 0.1 with ``horizon.n = 10`` (Fig. 3).
* ``dt``: ``horizon.dt_wb`` 0.010..0.040 s step 0.001 s with ``horizon.dt_srb = 5 dt_wb``
  (Fig. 4). A 1 ms grid, because the values the paper's text reports (unstable below 15 ms,
  smallest height error at ~21 ms, falls above 37 ms) lie on a 1 ms grid and on none of the
  2 ms grid from 10 ms; ``--grid horizon.dt_wb=0.010:0.040:0.002`` keeps the link and halves it.
* ``alpha-fixed-T``: model composition at a fixed horizon length: ``horizon.alpha`` 0.1..1.0
  with N = 10, ``dt_wb`` = 0.02 s and ``dt_srb`` derived so that ``T = N_wb dt_wb + N_srb
  dt_srb`` = 0.6 s (the sweep variable ``T``; ``--grid T=...`` makes it the alpha x T map).
  Points with ``dt_srb < dt_wb`` and alpha = 1 (no SRB step to absorb T) are left out.
* ``horizon-length``: horizon length at a fixed composition: ``T`` 0.2..1.2 s at alpha = 0.5,
  N = 10, ``dt_wb = T / (N_wb + 5 N_srb)``, ``dt_srb = 5 dt_wb``.
* ``alpha-diagonal``: the paper's Fig. 3 (dt_wb = 0.02 s, dt_srb = 0.1 s fixed) with alpha = 1
  added and ``T`` recorded: alpha and T change together.

Derived values (:class:`Derived`, ``--derive KEY=EXPR``) are expressions
(:mod:`cfmpc.experiments.sweep_expr`) of swept values, sweep variables, earlier derived values
and the base config, evaluated at every point in order, e.g.
``horizon.dt_srb = (T - N_wb*horizon.dt_wb) / N_srb``. A dotted key is a config key set in the
run config; a name without a dot is a *sweep variable* (``T``, ``N_wb``), only recorded in the
row's ``params``: an axis over a variable (``--grid T=0.3,0.6``) sweeps something that is not a
config key. Conditions (:class:`Require`, ``--require EXPR``) leave a point out when they fail
or when a derived value has no finite value there (alpha = 1: division by zero); a left-out
point is printed, never run, and recorded as one row with ``status = invalid`` and the reason.

Each run is one walk (``walk_fn(cfg) -> summary``, default :func:`default_walk`: the config's
target speed and duration, paper 0.3 m/s for 5 s, at ``controller.rate_hz`` with
``controller.realtime = false``: the simulation waits for every solve). The parent process is
the only writer of the results CSV (:mod:`cfmpc.experiments.results`): one row per finished run,
flushed and fsync'd at once, so an interrupted sweep loses no finished run and a rerun of the
same command skips every run already in the file. A run that raises becomes a row with
``status = error``.

Engines: ``jobs = 1`` runs in this process (no worker); ``jobs > 1`` a spawn-context
``ProcessPoolExecutor`` (each worker builds its own controller); ``ray_address`` remote Ray
tasks (``"local"`` starts a local instance). Before fanning out, each distinct compiled problem
(:func:`problem_key`) is built once in the parent by ``prebuild`` so that workers only load it
from the solver cache, whose directory is handed to every run as ``CFMPC_CACHE_DIR``. On a
multi-node Ray cluster give a cache directory on a shared file system; otherwise every node
compiles each problem once itself (the cache is safe under concurrent builds).

Shared machine: several runs on one host compete for its cores, which inflates solve times.
Each row's ``shared_workers`` is the peak number of sweep runs (of any sweep) that executed on
the same host during that run, itself included; compare solve times only between rows with
the same marker, or use ``jobs = 1`` for timing-critical figures.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import importlib
import itertools
import json
import math
import multiprocessing
import os
import pickle
import socket
import sys
import tempfile
import time
import typing
import uuid
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal, TextIO

from cfmpc.config import Config, config_hash, from_mapping, load_config, parse_overrides, to_dict
from cfmpc.config import to_toml as _to_toml
from cfmpc.errors import CfmpcError, ConfigError, one_line
from cfmpc.experiments.results import (
    REALTIME_STATISTIC,
    ResultsWriter,
    canonical_params,
    done_keys,
    read_rows,
    row_key,
    summary_columns,
)
from cfmpc.experiments.sweep_expr import EvaluationError, Expr, parse_expr
from cfmpc.progress import Progress

__all__ = [
    "DEFAULT_INIT_Q_STD",
    "DEFAULT_INIT_V_STD",
    "RESULTS_FILE",
    "PRESETS",
    "Link",
    "Axis",
    "Derived",
    "Require",
    "LeftOut",
    "SweepSpec",
    "RunTask",
    "SweepReport",
    "SweepInterrupted",
    "WalkFn",
    "PrebuildFn",
    "parse_grid",
    "parse_link",
    "parse_derived",
    "left_out_points",
    "build_spec",
    "build_base_config",
    "expand_runs",
    "problem_key",
    "results_path",
    "default_jobs",
    "default_walk",
    "default_prebuild",
    "load_walk_fn",
    "execute_run",
    "plan_sweep",
    "run_sweep",
    "run_tasks",
    "describe_presets",
    "cli_sweep",
]

#: Std of the initial q perturbation when ``repeats > 1`` and none is given (rad; m for the
#: base position).
DEFAULT_INIT_Q_STD = 0.005
#: Std of the initial v perturbation when ``repeats > 1`` and none is given (m/s, rad/s).
DEFAULT_INIT_V_STD = 0.02
#: Name of the results file inside a sweep's output directory.
RESULTS_FILE = "results.csv"

#: ``walk_fn(cfg) -> summary`` (the keys of :func:`cfmpc.sim.metrics.summarize`).
WalkFn = Callable[[Config], Mapping[str, Any]]
#: ``prebuild(cfg)``: build (and cache) the compiled problem of ``cfg``; the result is dropped.
PrebuildFn = Callable[[Config], object]

_ROUND = 12  # decimals kept of generated float values (so 0.1 * 3 is written as 0.3)


# --------------------------------------------------------------------------------------------
# Specs
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Link:
    """A derived key: ``key = factor * value of source`` at every point (units of ``key``)."""

    key: str
    factor: float
    source: str

    def value(self, source_value: Any) -> Any:
        """The linked value for a source value (rounded to 12 decimals)."""
        return _clean(self.factor * float(source_value))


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


def _clean(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, _ROUND) + 0.0  # + 0.0: no -0.0
    return value


def _frange(start: float, stop: float, step: float) -> list[float]:
    n = math.floor((stop - start) / step + 1e-9) + 1
    return [_clean(start + i * step) for i in range(max(n, 0))]


def _derived(key: str, text: str) -> Derived:
    return Derived(key, parse_expr(text, f"preset {key}"))


def _require(text: str, reason: str) -> Require:
    return Require(parse_expr(text, "preset condition"), reason)


#: The horizon split as sweep variables: N_wb and N_srb (-), as :class:`cfmpc.config.HorizonConfig`.
_SPLIT = (
    _derived("N_wb", "round(horizon.n*horizon.alpha)"),
    _derived("N_srb", "horizon.n - N_wb"),
)

PRESETS: dict[str, SweepSpec] = {
    "sqp-iters": SweepSpec(
        "sqp-iters",
        (Axis("solver.max_iter", tuple(range(1, 11))),),
        {"solver.nlp_solver": "SQP"},
        "Fig. 2: SQP iteration budget solver.max_iter = 1..10",
    ),
    "alpha": SweepSpec(
        "alpha",
        (Axis("horizon.alpha", tuple(_frange(0.1, 0.9, 0.1))),),
        {"horizon.n": 10},
        "Fig. 3: WB fraction horizon.alpha = 0.1..0.9 with horizon.n = 10",
    ),
    "dt": SweepSpec(
        "dt",
        (
            Axis(
                "horizon.dt_wb",
                tuple(_frange(0.010, 0.040, 0.001)),
                (Link("horizon.dt_srb", 5.0, "horizon.dt_wb"),),
            ),
        ),
        {},
        "Fig. 4: horizon.dt_wb = 0.010..0.040 s (1 ms steps), horizon.dt_srb = 5 dt_wb",
    ),
    "alpha-fixed-T": SweepSpec(
        "alpha-fixed-T",
        (Axis("horizon.alpha", tuple(_frange(0.1, 1.0, 0.1))),),
        {"horizon.n": 10, "horizon.dt_wb": 0.02},
        "composition at fixed horizon length: horizon.alpha = 0.1..1.0, horizon.n = 10, "
        "dt_wb = 0.02 s, dt_srb derived so that T = N_wb dt_wb + N_srb dt_srb = 0.6 s; left out: "
        "dt_srb < dt_wb, and alpha = 1 (no SRB step: T = N dt_wb); --grid T=... for the map",
        variables={"T": 0.6},
        derived=(*_SPLIT, _derived("horizon.dt_srb", "(T - N_wb*horizon.dt_wb) / N_srb")),
        requires=(
            _require(
                "horizon.alpha < 1",
                "alpha = 1 has no SRB stage, so T = N dt_wb whatever dt_srb (the WB-only point "
                "is in preset alpha-diagonal)",
            ),
            _require("horizon.dt_srb >= horizon.dt_wb", "the SRB step would be shorter than dt_wb"),
        ),
    ),
    "horizon-length": SweepSpec(
        "horizon-length",
        (Axis("T", tuple(_frange(0.2, 1.2, 0.1))),),
        {"horizon.n": 10, "horizon.alpha": 0.5},
        "horizon length at fixed composition: T = 0.2..1.2 s, horizon.alpha = 0.5, "
        "horizon.n = 10, dt_wb = T / (N_wb + 5 N_srb), dt_srb = 5 dt_wb",
        derived=(
            *_SPLIT,
            _derived("horizon.dt_wb", "T / (N_wb + 5*N_srb)"),
            _derived("horizon.dt_srb", "5*horizon.dt_wb"),
        ),
    ),
    "alpha-diagonal": SweepSpec(
        "alpha-diagonal",
        (Axis("horizon.alpha", tuple(_frange(0.1, 1.0, 0.1))),),
        {"horizon.n": 10, "horizon.dt_wb": 0.02, "horizon.dt_srb": 0.1},
        "the paper's Fig. 3 as it varies T too: horizon.alpha = 0.1..1.0, horizon.n = 10, "
        "dt_wb = 0.02 s, dt_srb = 0.1 s, T = N_wb dt_wb + N_srb dt_srb (0.92..0.2 s) recorded",
        derived=(*_SPLIT, _derived("T", "N_wb*horizon.dt_wb + N_srb*horizon.dt_srb")),
    ),
}


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _parse_value(text: str, where: str) -> Any:
    value = parse_overrides([f"v={text}"], where)["v"]
    return _clean(value)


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
            values = _frange(float(start), float(stop), float(step))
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


def _is_variable(key: str) -> bool:
    """A sweep variable: a name without a dot (every config leaf is ``section.key``)."""
    return "." not in key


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
        if not _is_variable(axis.key):
            _check_key(axis.key, f"--grid {axis.key}")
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
        _check_key(link.key, f"--link {link.key}")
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
        if _is_variable(d.key):
            if not d.key.isidentifier():
                raise ConfigError(f"{where}: not a config key nor a variable name")
        else:
            _check_key(d.key, where)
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
            if _is_variable(name):
                names = sorted(n for n in known if _is_variable(n))
                hint = f" (known: {', '.join(names)})" if names else ""
                raise ConfigError(f"{where}: unknown sweep variable {name!r}{hint}")
            _check_key(name, f"{where}: {name}")
        if key is not None:
            known.add(key)
            later.discard(key)
    for name in [a.key for a in axes] + list(variables):
        if _is_variable(name) and name not in used:
            raise ConfigError(
                f"--grid {name}: not a config key (no dot) and no derived value or condition "
                "reads it"
            )


def _check_key(key: str, where: str) -> None:
    """Raise ConfigError (naming ``where`` and the key) unless ``key`` is a dotted config leaf."""
    parts = key.split(".")
    if not all(parts):
        raise ConfigError(f"{where}: malformed dotted key")
    tp: Any = Config
    for i, part in enumerate(parts):
        if not (dataclasses.is_dataclass(tp) and isinstance(tp, type)):
            raise ConfigError(f"{where}: '{'.'.join(parts[:i])}' is a value, not a table")
        names = [f.name for f in dataclasses.fields(tp) if f.init]
        if part not in names:
            close = difflib.get_close_matches(part, names, n=1, cutoff=0.6)
            here = ".".join(parts[:i])
            hint = f" (did you mean '{here + '.' if here else ''}{close[0]}'?)" if close else ""
            raise ConfigError(f"{where}: unknown config key{hint}")
        tp = typing.get_type_hints(tp)[part]
    if dataclasses.is_dataclass(tp):
        raise ConfigError(f"{where}: is a table, not a value")


# --------------------------------------------------------------------------------------------
# Configs and runs
# --------------------------------------------------------------------------------------------


def build_base_config(
    spec: SweepSpec,
    config: str | Path | None = None,
    sets: Mapping[str, Any] | Sequence[str] = (),
    *,
    duration: float | None = None,
    vx: float | None = None,
    repeats: int = 1,
) -> Config:
    """The sweep's fixed config: file, then preset fixed keys, ``controller.realtime = false``,
    ``--set`` overrides, ``duration`` (s) and ``vx`` (m/s); with ``repeats > 1`` zero initial
    perturbation scales become :data:`DEFAULT_INIT_Q_STD` / :data:`DEFAULT_INIT_V_STD` unless
    set explicitly. A key both set and swept is an error."""
    if repeats < 1:
        raise ConfigError(f"--repeats: must be >= 1, got {repeats}")
    user = dict(parse_overrides(sets, "--set") if not isinstance(sets, Mapping) else sets)
    swept = set(spec.keys) | set(spec.linked_keys)
    for key in user:
        if key in swept:
            raise ConfigError(f"--set {key}: the key is swept; drop it from --set or the grid")
        if _is_variable(key) and key in spec.variables:
            raise ConfigError(
                f"--set {key}: a sweep variable, not a config key; use --grid {key}=VALUE"
            )
    if repeats > 1 and "sim.seed" in swept:
        raise ConfigError("--grid sim.seed: with --repeats the seed is set per repeat")
    overrides: dict[str, Any] = {**spec.fixed, "controller.realtime": False, **user}
    if duration is not None:
        overrides["sim.duration"] = duration
    if vx is not None:
        overrides["target.vx"] = vx
    cfg = load_config(config, overrides)
    if repeats > 1:
        extra: dict[str, Any] = {}
        for key, default in (
            ("sim.init_q_std", DEFAULT_INIT_Q_STD),
            ("sim.init_v_std", DEFAULT_INIT_V_STD),
        ):
            name = key.split(".")[1]
            if key not in user and key not in swept and getattr(cfg.sim, name) == 0.0:
                extra[key] = default
        if extra:
            cfg = cfg.replace_dotted(extra, "--repeats defaults")
    return cfg


#: Config sections the compiled problem depends on (with ``sim.robot``): the OCP is built from
#: the robot, the horizon, the gait, the costs and the constraints; solver options, the target,
#: the controller loop and the rest of ``sim`` only enter at run time.
_PROBLEM_SECTIONS = ("horizon", "gait", "cost", "constraints")


def problem_key(cfg: Config) -> str:
    """Hash of what the compiled problem depends on: two configs with the same key share it."""
    data = to_dict(cfg)
    payload = {s: data[s] for s in _PROBLEM_SECTIONS}
    payload["robot"] = cfg.sim.robot
    text = json.dumps(payload, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


@dataclasses.dataclass(frozen=True)
class RunTask:
    """Everything a worker needs for one run (picklable; the config as a plain dict)."""

    index: int
    sweep: str
    axes: tuple[str, ...]
    params: Mapping[str, Any]
    repeat: int
    seed: int
    config: Mapping[str, Any]
    config_hash: str
    base_hash: str
    problem_hash: str
    period_ms: float
    cache_dir: str | None = None
    runs_dir: str | None = None
    log_dir: str | None = None
    engine: str = "inline"
    jobs: int = 1
    scenario: Mapping[str, Any] | None = None
    """Plain data handed to the walk function as ``walk_fn(cfg, scenario)`` (None:
    ``walk_fn(cfg)``), for runs that differ by more than their config (robustness scenarios)."""

    @property
    def key(self) -> tuple[str, int, str]:
        """The results-file key (params JSON, repeat, config hash)."""
        return canonical_params(self.params), self.repeat, self.config_hash

    def label(self) -> str:
        """Short text for progress lines: ``key=value ... r<repeat>``."""
        vals = " ".join(f"{k.split('.')[-1]}={self.params[k]}" for k in self.axes)
        return f"{vals} r{self.repeat}"

    def build_config(self) -> Config:
        """The run's Config (rebuilt and validated from the plain dict)."""
        return from_mapping(Config, self.config, f"sweep run {self.label()}")


def expand_runs(spec: SweepSpec, base: Config, repeats: int = 1) -> list[RunTask]:
    """Every run of the sweep: points x repeats, ``sim.seed = base seed + repeat``.

    Every run config is validated here, so a point the config rejects (for example an alpha
    that does not split ``horizon.n`` into an integer) fails the sweep before any run. Points
    that the spec's conditions leave out are not runs (:func:`left_out_points`); sweep
    variables (names without a dot) go to ``params`` only, not to the config.
    """
    base_hash = config_hash(base)
    seed0 = base.sim.seed
    tasks = []
    for point in spec.points(base):
        text = ", ".join(f"{k}={v}" for k, v in point.items())
        config_keys = {k: v for k, v in point.items() if not _is_variable(k)}
        for r in range(repeats):
            overrides = {**config_keys, "sim.seed": seed0 + r}
            cfg = base.replace_dotted(overrides, f"sweep point {text}")
            tasks.append(
                RunTask(
                    index=len(tasks),
                    sweep=spec.name,
                    axes=spec.keys,
                    params=dict(point),
                    repeat=r,
                    seed=seed0 + r,
                    config=to_dict(cfg),
                    config_hash=config_hash(cfg),
                    base_hash=base_hash,
                    problem_hash=problem_key(cfg),
                    period_ms=1e3 * cfg.controller.period,
                )
            )
    return tasks


def left_out_points(spec: SweepSpec, base: Config) -> list[LeftOut]:
    """The points of the sweep that its conditions leave out (never run), with the reasons."""
    return spec.split_points(base)[1]


def _left_out_row(spec: SweepSpec, base_hash: str, point: LeftOut) -> dict[str, Any]:
    """The results row of a left-out point: ``status = invalid``, the reason in ``error``; no
    repeat, no seed, and the base config's hash (the point has no run config)."""
    return {
        "sweep": spec.name,
        "axes": ";".join(spec.keys),
        "params": dict(point.params),
        "config_hash": base_hash,
        "base_hash": base_hash,
        "status": "invalid",
        "error": one_line(f"left out: {point.reason}", 500),
        "host": socket.gethostname(),
        "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def results_path(out: str | Path) -> Path:
    """The results CSV for ``out``: itself if it ends in ``.csv``, else ``out/results.csv``."""
    p = Path(out)
    return p if p.suffix.lower() == ".csv" else p / RESULTS_FILE


def default_jobs() -> int:
    """Cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


# --------------------------------------------------------------------------------------------
# The walk, the prebuild and the run wrapper
# --------------------------------------------------------------------------------------------


def _real_walk() -> Callable[..., Any]:
    """``cfmpc.sim.walk.run_walk`` once its controller factory imports, else CfmpcError."""
    try:
        from cfmpc.sim.walk import load_controller_factory, run_walk
    except ImportError as exc:
        raise CfmpcError(f"the sweep's default walk needs cfmpc.sim.walk.run_walk: {exc}") from exc
    load_controller_factory()  # raises ControllerUnavailableError (a CfmpcError) with the cause
    return run_walk


def default_walk(cfg: Config, *, out_dir: str | Path | None = None) -> dict[str, Any]:
    """One closed-loop walk (:func:`cfmpc.sim.walk.run_walk`, no plots) -> its summary.

    The log goes to ``out_dir`` when given, else to a temporary directory that is removed.
    Adds ``solve_ms["mean"]`` (ms): the mean of the same per-tick step times as the summary's
    median / p95 / max.
    """
    import numpy as np

    run_walk = _real_walk()
    with tempfile.TemporaryDirectory(prefix="cfmpc-sweep-") as tmp:
        res = run_walk(cfg, out_dir=out_dir if out_dir is not None else tmp, plots=False)
    summary = dict(res.summary)
    solve = dict(summary.get("solve_ms") or {})
    if solve.get("mean") is None:
        s = np.asarray(res.log.solve_s, dtype=float)
        s = np.where(np.isfinite(s), s, np.asarray(res.log.step_s, dtype=float))
        s = s[np.isfinite(s)]
        solve["mean"] = 1e3 * float(s.mean()) if s.size else None
    summary["solve_ms"] = solve
    return summary


def default_prebuild(cfg: Config) -> None:
    """Build the controller of ``cfg`` once (compiling its problem into the cache); drop it."""
    from cfmpc.controller import make_controller
    from cfmpc.robot import load_robot

    make_controller(load_robot(cfg.sim.robot), cfg)


def load_walk_fn(spec: str) -> WalkFn:
    """A walk function from ``MODULE:FUNCTION`` (``--walk``)."""
    module_name, sep, func_name = spec.partition(":")
    if not sep or not module_name or not func_name:
        raise ConfigError(f"--walk {spec}: expected MODULE:FUNCTION")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise ConfigError(f"--walk {spec}: cannot import {module_name}: {exc}") from exc
    fn = getattr(module, func_name, None)
    if not callable(fn):
        raise ConfigError(f"--walk {spec}: {module_name} has no function {func_name}")
    return fn


class _HostLedger:
    """Files ``<dir>/<pid>-<id>.json`` with each run's start and end time on this host.

    At the end of a run the peak number of runs alive at once during it (itself included) is
    read from the files of the runs that overlap it. Files of dead processes that never ended
    are ignored and removed, as are ended files older than a day.
    """

    _KEEP_S = 86400.0

    def __init__(self, directory: str | None) -> None:
        root = directory or os.environ.get("CFMPC_RUNS_DIR")
        self.dir = Path(root) if root else Path(tempfile.gettempdir()) / f"cfmpc-runs-{os.getuid()}"
        self.path: Path | None = None
        self.start = time.time()

    def _write(self, data: dict[str, Any]) -> None:
        assert self.path is not None
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data))
        os.replace(tmp, self.path)

    def enter(self) -> None:
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
            self.path = self.dir / f"{os.getpid()}-{uuid.uuid4().hex[:12]}.json"
            self.start = time.time()
            self._write({"pid": os.getpid(), "start": self.start, "end": None})
        except OSError:
            self.path = None

    def leave(self) -> int | None:
        if self.path is None:
            return None
        end = time.time()
        try:
            self._write({"pid": os.getpid(), "start": self.start, "end": end})
            intervals = []
            for f in self.dir.glob("*.json"):
                try:
                    d = json.loads(f.read_text())
                    s, e = float(d["start"]), d.get("end")
                except (OSError, ValueError, KeyError, TypeError):
                    continue
                if e is None:
                    if not _alive(int(d.get("pid", -1))):
                        f.unlink(missing_ok=True)  # killed before it could end
                        continue
                    e = end
                e = float(e)
                if e < end - self._KEEP_S:
                    f.unlink(missing_ok=True)
                    continue
                if s <= end and e >= self.start:
                    intervals.append((max(s, self.start), min(e, end)))
        except OSError:
            return None
        events = sorted(
            [(s, 1) for s, _ in intervals] + [(e, -1) for _, e in intervals],
            key=lambda ev: (ev[0], -ev[1]),
        )
        peak = alive = 0
        for _, step in events:
            alive += step
            peak = max(peak, alive)
        return max(peak, 1)


def _alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _error_text(exc: BaseException) -> str:
    text = one_line(str(exc), 500)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def _make_row(
    task: RunTask,
    summary: Mapping[str, Any] | None,
    *,
    error: str | None,
    wall_s: float | None,
    shared: int | None,
    host: str | None = None,
) -> dict[str, Any]:
    row: dict[str, Any] = {
        "sweep": task.sweep,
        "axes": ";".join(task.axes),
        "params": dict(task.params),
        "repeat": task.repeat,
        "seed": task.seed,
        "config_hash": task.config_hash,
        "base_hash": task.base_hash,
        "problem_hash": task.problem_hash,
        "control_period_ms": task.period_ms,
        "realtime_statistic": REALTIME_STATISTIC,
        "host": socket.gethostname() if host is None else host,
        "engine": task.engine,
        "jobs": task.jobs,
        "shared_workers": shared,
        "wall_s": wall_s,
        "finished_at": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if error is not None or summary is None:
        row["status"] = "error"
        row["error"] = error or "no summary"
        return row
    row.update(summary_columns(summary))
    outcome = summary.get("outcome")
    if outcome in ("error", "failed"):  # the walk stopped on its own: controller gave up / raised
        row["status"] = str(outcome)
        row["error"] = one_line(str(summary.get("reason") or outcome), 500)
    else:
        row["status"] = "fell" if row.get("fell") else "ok"
    solve = row.get(f"solve_ms_{REALTIME_STATISTIC}")
    row["realtime_capable"] = None if solve is None else bool(solve < task.period_ms)
    return row


def execute_run(task: RunTask, walk_fn: WalkFn | None = None) -> dict[str, Any]:
    """Run one task (in a worker or inline) and return its results row; never raises for a
    failing walk (the row gets ``status = error``); KeyboardInterrupt propagates."""
    if task.cache_dir:
        os.environ["CFMPC_CACHE_DIR"] = task.cache_dir
    ledger = _HostLedger(task.runs_dir)
    ledger.enter()
    t0 = time.perf_counter()
    summary: Mapping[str, Any] | None = None
    error = None
    try:
        cfg = task.build_config()
        if walk_fn is None:
            if task.scenario is not None:
                raise CfmpcError("a run with a scenario needs a walk function for it")
            out = Path(task.log_dir) / task.config_hash[:16] if task.log_dir else None
            summary = default_walk(cfg, out_dir=out)
        elif task.scenario is not None:
            summary = walk_fn(cfg, task.scenario)  # type: ignore[call-arg]
        else:
            summary = walk_fn(cfg)
        if not isinstance(summary, Mapping):
            raise CfmpcError(f"walk_fn returned {type(summary).__name__}, expected a mapping")
    except Exception as exc:  # a crashing run is a row, not a crashed sweep
        error = _error_text(exc)
        summary = None
    finally:
        wall = time.perf_counter() - t0
        shared = ledger.leave()
    return _make_row(task, summary, error=error, wall_s=wall, shared=shared)


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class _Progress:
    """A bar of finished runs with the tally (:mod:`cfmpc.progress`: tqdm, on a terminal
    only)."""

    def __init__(
        self, total: int, enabled: bool, stream: TextIO | None = None, label: str = "sweep"
    ) -> None:
        self.total = total
        self.done = 0
        self.counts: Counter[str] = Counter()
        progress = Progress.for_cli(quiet=not enabled or total <= 0, stream=stream)
        self._bar = progress.bar(label, total=total, unit="run")

    def update(self, row: Mapping[str, Any], label: str) -> None:
        self.done += 1
        self.counts[str(row.get("status"))] += 1
        tally = f"ok {self.counts['ok']} fell {self.counts['fell']} err {self.counts['error']}"
        self._bar.advance(status=f"{tally}  last: {label} {row.get('status')}")

    def close(self) -> None:
        self._bar.close()


# --------------------------------------------------------------------------------------------
# Engines
# --------------------------------------------------------------------------------------------

_OnResult = Callable[[RunTask, dict[str, Any]], None]


def _run_inline(tasks: Sequence[RunTask], walk_fn: WalkFn | None, on_result: _OnResult) -> None:
    for task in tasks:
        on_result(task, execute_run(task, walk_fn))


def _terminate_pool(pool: ProcessPoolExecutor) -> None:
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list(getattr(pool, "_processes", {}).values()):  # the sweep's own workers
        if proc.is_alive():
            proc.terminate()


def _died_row(task: RunTask) -> dict[str, Any]:
    return _make_row(
        task,
        None,
        error="worker process died while running this run (crashed or killed)",
        wall_s=None,
        shared=None,
        host="",
    )


def _run_pool(
    tasks: Sequence[RunTask], walk_fn: WalkFn | None, jobs: int, on_result: _OnResult
) -> None:
    """Spawned worker processes. When a worker dies, every unfinished task is a suspect and
    is rerun alone in a one-worker pool: the one that kills its worker again is recorded as an
    error row, the others as normal."""
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)), mp_context=ctx)
    futures: dict[Future[dict[str, Any]], RunTask] = {
        pool.submit(execute_run, t, walk_fn): t for t in tasks
    }
    suspects: list[RunTask] = []
    try:
        while futures:
            finished, _ = wait(futures, return_when=FIRST_COMPLETED)
            for fut in finished:
                task = futures.pop(fut)
                try:
                    row = fut.result()
                except BrokenProcessPool:
                    suspects.append(task)
                    continue
                except Exception as exc:
                    row = _make_row(
                        task, None, error=_error_text(exc), wall_s=None, shared=None, host=""
                    )
                on_result(task, row)
    except BaseException:
        _terminate_pool(pool)
        raise
    pool.shutdown(wait=True)
    for task in sorted(suspects, key=lambda t: t.index):
        alone = ProcessPoolExecutor(max_workers=1, mp_context=ctx)
        try:
            row = alone.submit(execute_run, task, walk_fn).result()
        except BrokenProcessPool:
            row = _died_row(task)
        except Exception as exc:
            row = _make_row(task, None, error=_error_text(exc), wall_s=None, shared=None, host="")
        except BaseException:
            _terminate_pool(alone)
            raise
        alone.shutdown(wait=True)
        on_result(task, row)


def _run_ray(
    tasks: Sequence[RunTask],
    walk_fn: WalkFn | None,
    address: str,
    jobs: int,
    on_result: _OnResult,
) -> None:
    """Remote Ray tasks (one CPU each) on the cluster at ``address`` (``"local"``: start one)."""
    try:
        import ray
    except ImportError:
        raise CfmpcError("--ray needs Ray: pip install 'cfmpc[ray]'") from None
    started = False
    if not ray.is_initialized():
        try:
            if address == "local":
                ray.init(
                    num_cpus=jobs,
                    include_dashboard=False,
                    object_store_memory=100 * 1024**2,
                    logging_level="warning",
                )
            else:
                ray.init(address=address, logging_level="warning")
        except (ConnectionError, RuntimeError, ValueError) as exc:
            raise CfmpcError(f"--ray {address}: cannot start or reach Ray: {exc}") from exc
        started = True
    remote = ray.remote(num_cpus=1, max_retries=1)(execute_run)
    refs = {remote.remote(t, walk_fn): t for t in tasks}
    try:
        while refs:
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                task = refs.pop(ref)
                try:
                    row = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    if isinstance(getattr(exc, "cause", None), KeyboardInterrupt):
                        raise KeyboardInterrupt from exc
                    row = _make_row(
                        task, None, error=_error_text(exc), wall_s=None, shared=None, host=""
                    )
                on_result(task, row)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()


# --------------------------------------------------------------------------------------------
# The sweep
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class SweepReport:
    """Outcome of :func:`run_sweep`: counts of runs (-) and where the results are."""

    path: Path
    total: int
    skipped: int
    executed: int = 0
    status: Counter[str] = dataclasses.field(default_factory=Counter)
    engine: str = "inline"
    jobs: int = 1
    prebuilt: int = 0
    left_out: list[LeftOut] = dataclasses.field(default_factory=list)

    @property
    def errors(self) -> int:
        """Runs of this invocation that crashed."""
        return self.status["error"]


class SweepInterrupted(KeyboardInterrupt):
    """The sweep was interrupted; every finished run is in the results file."""

    def __init__(self, report: SweepReport) -> None:
        super().__init__(
            f"interrupted after {report.skipped + report.executed} of {report.total} runs"
        )
        self.report = report


def plan_sweep(
    spec: SweepSpec, base: Config, out: str | Path, *, repeats: int = 1, retry_errors: bool = False
) -> tuple[list[RunTask], list[RunTask]]:
    """(all runs, runs still missing from the results file) without running anything."""
    tasks = expand_runs(spec, base, repeats)
    path = results_path(out)
    if not path.exists():
        return tasks, list(tasks)
    done = done_keys(read_rows(path), retry_errors=retry_errors)
    return tasks, [t for t in tasks if t.key not in done]


@contextmanager
def _env(name: str, value: str) -> Iterator[None]:
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def _prebuild_all(tasks: Iterable[RunTask], prebuild: PrebuildFn, stream: TextIO | None) -> int:
    firsts: dict[str, RunTask] = {}
    for t in tasks:
        firsts.setdefault(t.problem_hash, t)
    for i, task in enumerate(firsts.values()):
        if stream is not None:
            stream.write(f"prebuild {i + 1}/{len(firsts)}: {task.label()}\n")
            stream.flush()
        try:
            prebuild(task.build_config())
        except Exception as exc:  # the runs will record the error themselves
            if stream is not None:
                stream.write(f"prebuild {task.label()}: {_error_text(exc)} (runs continue)\n")
    return len(firsts)


def run_sweep(
    spec: SweepSpec,
    base: Config,
    out: str | Path,
    *,
    repeats: int = 1,
    walk_fn: WalkFn | None = None,
    prebuild: PrebuildFn | Literal["auto"] | None = "auto",
    jobs: int | None = None,
    ray_address: str | None = None,
    cache_dir: str | Path | None = None,
    runs_dir: str | Path | None = None,
    log_dir: str | Path | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> SweepReport:
    """Run every missing run of the sweep and append one row per finished run to the results.

    out: results CSV or directory (``results.csv`` inside); walk_fn: ``cfg -> summary``
    (default :func:`default_walk`, which must be importable in workers: a module-level
    function); prebuild: called once per distinct problem before fanning out (``"auto"``:
    :func:`default_prebuild` with the default walk, none with an injected one; skipped with
    ``jobs = 1``); jobs: workers (default: cores); ray_address: run as Ray tasks there
    (``"local"`` starts a local instance); cache_dir: compiled-problem cache (default
    ``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc``), exported to every run as ``CFMPC_CACHE_DIR``;
    runs_dir: host ledger of the shared-machine marker (default a per-user temp folder);
    log_dir: keep each default walk's log in ``log_dir/<config_hash[:16]>`` (default: not
    kept); retry_errors: rerun runs whose latest row is an error. Points the spec leaves out
    are not run: each gets one ``status = invalid`` row (once) and is listed in
    ``report.left_out``. Raises :class:`SweepInterrupted` (a KeyboardInterrupt) when
    interrupted; the finished runs stay in the file.
    """
    base_hash = config_hash(base)
    return run_tasks(
        expand_runs(spec, base, repeats),
        out,
        base=base,
        left_out=[(p, _left_out_row(spec, base_hash, p)) for p in left_out_points(spec, base)],
        walk_fn=walk_fn,
        prebuild=prebuild,
        jobs=jobs,
        ray_address=ray_address,
        cache_dir=cache_dir,
        runs_dir=runs_dir,
        log_dir=log_dir,
        retry_errors=retry_errors,
        progress=progress,
        stream=stream,
    )


def run_tasks(
    tasks: Sequence[RunTask],
    out: str | Path,
    *,
    base: Config | None = None,
    left_out: Sequence[tuple[LeftOut, dict[str, Any]]] = (),
    walk_fn: WalkFn | Callable[..., Mapping[str, Any]] | None = None,
    prebuild: PrebuildFn | Literal["auto"] | None = "auto",
    jobs: int | None = None,
    ray_address: str | None = None,
    cache_dir: str | Path | None = None,
    runs_dir: str | Path | None = None,
    log_dir: str | Path | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
    bar_label: str = "sweep",
) -> SweepReport:
    """:func:`run_sweep` for runs built by the caller (e.g. with a ``scenario`` each): run
    every task whose key is not in the results yet, one row per finished run. base: the fixed
    config, written next to the results (optional); left_out: (point, its ``invalid`` row)
    of points not run, each row written once; bar_label: the progress bar's name; the other
    arguments as in :func:`run_sweep`."""
    stream = stream if stream is not None else sys.stderr
    if walk_fn is None:
        _real_walk()  # fail before any run when the closed loop is not available
    jobs = default_jobs() if jobs is None else jobs
    if jobs < 1:
        raise ConfigError(f"--jobs: must be >= 1, got {jobs}")
    tasks = list(tasks)
    path = results_path(out)
    with ResultsWriter(path, retry_errors=retry_errors) as writer:
        pending = [t for t in tasks if t.key not in writer.done]
        report = SweepReport(path, total=len(tasks), skipped=len(tasks) - len(pending))
        report.left_out = [point for point, _ in left_out]
        for _, row in left_out:
            if row_key(row) not in writer.done:
                writer.append(row)
        if writer.missing_columns and progress:
            stream.write(
                f"{path}: older header without {', '.join(writer.missing_columns)}; "
                "those columns are not written\n"
            )
        if base is not None:
            _write_base_config(path.parent, base)
        if not pending:
            return report
        engine = "ray" if ray_address else ("process" if jobs > 1 else "inline")
        jobs_used = jobs if ray_address else min(jobs, len(pending))
        report.engine, report.jobs = engine, jobs_used
        if engine != "inline" and walk_fn is not None:
            try:
                pickle.dumps(walk_fn)
            except Exception as exc:
                raise CfmpcError(
                    f"walk_fn {walk_fn!r} cannot be sent to workers ({exc}); use a module-level "
                    "function or --jobs 1"
                ) from exc
        cache = str(Path(cache_dir).expanduser().resolve()) if cache_dir else _cache_dir()
        runs = str(Path(runs_dir).resolve()) if runs_dir else None
        logs = str(Path(log_dir).resolve()) if log_dir else None
        pending = [
            dataclasses.replace(
                t, cache_dir=cache, runs_dir=runs, log_dir=logs, engine=engine, jobs=jobs_used
            )
            for t in pending
        ]
        bar = _Progress(len(pending), progress, stream, bar_label)

        def on_result(task: RunTask, row: dict[str, Any]) -> None:
            writer.append(row)
            report.executed += 1
            report.status[str(row.get("status"))] += 1
            bar.update(row, task.label())

        hook = (default_prebuild if walk_fn is None else None) if prebuild == "auto" else prebuild
        try:
            with _env("CFMPC_CACHE_DIR", cache):
                if hook is not None and engine != "inline":
                    report.prebuilt = _prebuild_all(pending, hook, stream if progress else None)
                if engine == "ray":
                    assert ray_address is not None
                    _run_ray(pending, walk_fn, ray_address, jobs, on_result)
                elif engine == "process":
                    _run_pool(pending, walk_fn, jobs_used, on_result)
                else:
                    _run_inline(pending, walk_fn, on_result)
        except KeyboardInterrupt as exc:
            bar.close()
            raise SweepInterrupted(report) from exc
        bar.close()
    return report


def _cache_dir() -> str:
    env = os.environ.get("CFMPC_CACHE_DIR")
    root = Path(env).expanduser() if env else Path.home() / ".cache" / "cfmpc"
    return str(root.resolve())


def _write_base_config(folder: Path, base: Config) -> None:
    """``config-<hash12>.toml`` next to the results: the fixed config of these rows."""
    target = folder / f"config-{config_hash(base)[:12]}.toml"
    if not target.exists():
        try:
            target.write_text(_to_toml(base))
        except OSError:
            pass


# --------------------------------------------------------------------------------------------
# Command line (`cfmpc sweep`; the parser lives in cfmpc.cli)
# --------------------------------------------------------------------------------------------


def describe_presets() -> str:
    """Per preset: name, points (and left out), description; then its sweep variables,
    derived values and conditions, indented."""
    width = max(len(name) for name in PRESETS)
    lines = []
    for name, spec in PRESETS.items():
        run, left = spec.split_points()
        count = f"{len(run):3d} points" + (f" (+{len(left)} left out)" if left else "")
        lines.append(f"  {name:<{width}} {count}  {spec.description}")
        lines += [f"  {'':<{width}}   {k} = {v!r}" for k, v in spec.variables.items()]
        lines += [f"  {'':<{width}}   {d.key} = {d.expr.text}" for d in spec.derived]
        lines += [f"  {'':<{width}}   require {r.expr.text}" for r in spec.requires]
    return "\n".join(lines)


def _table(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[str]:
    from cfmpc.experiments.results import aggregate

    lines = []
    for key in keys:
        stats = aggregate(rows, key)
        if not stats:
            continue
        lines.append(
            f"  {key:>18}  runs  solve mean [ms]  RT  height err [m]  vel err [m/s]  fell  error"
        )
        for st in stats:
            if st.n + st.n_error == 0 and st.n_invalid:
                lines.append(f"  {st.x:>18g}  {st.invalid[0]}")
                continue
            solve, h, v = (st.mean.get(c) for c in _TABLE_COLS)
            lines.append(
                f"  {st.x:>18g}  {st.n + st.n_error:4d}  {_f(solve, '15.2f')}  "
                f"{'yes' if st.realtime_capable else ' no'}  {_f(h, '14.4f')}  {_f(v, '13.4f')}"
                f"  {st.n_fell:4d}  {st.n_error:5d}" + (f"  [{st.series}]" if st.series else "")
            )
    return lines


_TABLE_COLS = ("solve_ms_mean", "height_rmse_m", "velocity_rmse_mps")


def _f(x: float | None, spec: str) -> str:
    width = int(spec.split(".")[0]) if spec[0].isdigit() else 0
    return format(x, spec) if x is not None else "n/a".rjust(width)


def _print_left_out(left: Sequence[LeftOut], stream: TextIO) -> None:
    if left:
        print(f"  {len(left)} points left out (not run; rows with status invalid):", file=stream)
    for lo in left:
        print(f"    {lo.label()}: {lo.reason}", file=stream)


def cli_sweep(args: Any, stream: TextIO | None = None) -> int:
    """Body of ``cfmpc sweep`` (argparse namespace from :func:`cfmpc.cli.build_parser`).

    Exit 0: every run of the sweep is in the results file without error; 1: some runs are
    error rows; 130: interrupted (rerun the same command to resume). Errors raise CfmpcError.
    """
    out_stream = stream or sys.stdout
    if args.list:
        print("presets:\n" + describe_presets(), file=out_stream)
        return 0
    spec = build_spec(
        args.preset,
        args.grid,
        args.link,
        getattr(args, "derive", ()) or (),
        getattr(args, "require", ()) or (),
    )
    base = build_base_config(
        spec, args.config, args.set, duration=args.duration, vx=args.vx, repeats=args.repeats
    )
    out = Path(args.out) if args.out else Path("out") / f"sweep-{spec.name}"
    path = results_path(out)
    walk_fn = load_walk_fn(args.walk) if args.walk else None
    n_points, left = len(spec.points(base)), left_out_points(spec, base)
    if args.dry_run:
        tasks, pending = plan_sweep(
            spec, base, out, repeats=args.repeats, retry_errors=args.retry_errors
        )
        print(
            f"cfmpc sweep {spec.name}: {len(tasks)} runs ({n_points} points x "
            f"{args.repeats} repeats), {len(tasks) - len(pending)} already in {path}, "
            f"{len(pending)} to run, {len({t.problem_hash for t in tasks})} distinct problems",
            file=out_stream,
        )
        _print_left_out(left, out_stream)
        for t in pending:
            print(f"  {t.label()}  seed {t.seed}  config {t.config_hash[:12]}", file=out_stream)
        return 0
    h = base.horizon
    print(
        f"cfmpc sweep {spec.name}: {n_points} points x {args.repeats} repeats over "
        f"{', '.join(spec.keys)}; walks of {base.sim.duration:g} s at vx {base.target.vx:g} m/s, "
        f"{base.controller.rate_hz:g} Hz (realtime {'on' if base.controller.realtime else 'off'}),"
        f" N {h.n}, {base.solver.max_iter} SQP iters unless swept -> {path}",
        file=out_stream,
    )
    _print_left_out(left, out_stream)
    report = run_sweep(
        spec,
        base,
        out,
        repeats=args.repeats,
        walk_fn=walk_fn,
        jobs=args.jobs,
        ray_address=args.ray,
        cache_dir=args.cache_dir,
        log_dir=path.parent / "logs" if args.keep_logs else None,
        retry_errors=args.retry_errors,
        progress=not args.quiet,
    )
    from cfmpc.experiments.results import latest_rows

    keys = {t.key for t in expand_runs(spec, base, args.repeats)}
    keys |= {row_key(_left_out_row(spec, config_hash(base), lo)) for lo in left}
    mine = [r for r in latest_rows(read_rows(path)) if row_key(r) in keys] if path.exists() else []
    errors = sum(1 for r in mine if r.get("status") == "error")
    ran = ", ".join(f"{v} {k}" for k, v in sorted(report.status.items())) or "nothing to run"
    engine = f"{report.engine} x{report.jobs}" if report.executed else "-"
    print(
        f"  {report.total} runs: {report.skipped} already done, {report.executed} run ({ran}); "
        f"engine {engine}" + (f", {report.prebuilt} problems prebuilt" if report.prebuilt else ""),
        file=out_stream,
    )
    if report.executed and report.jobs > 1:
        print(
            f"  note: solve times were measured with up to {report.jobs} runs sharing a host "
            "(column shared_workers)",
            file=out_stream,
        )
    for line in _table(mine, spec.keys):
        print(line, file=out_stream)
    print(f"  results: {path}; figures: cfmpc plot {path}", file=out_stream)
    if errors:
        print(
            f"  {errors} runs crashed (column error); rerun with --retry-errors to retry them",
            file=out_stream,
        )
    return 1 if errors else 0
