"""A sweep's runs: the fixed base config, one :class:`RunTask` per point and repeat (with
``sim.seed = base seed + repeat``), the rows of left-out points, and where results go."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import socket
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cfmpc.config import Config, config_hash, from_mapping, load_config, parse_overrides, to_dict
from cfmpc.errors import ConfigError, one_line
from cfmpc.experiments.sweep.results import canonical_params
from cfmpc.experiments.sweep.spec import LeftOut, SweepSpec, is_variable

__all__ = [
    "DEFAULT_INIT_Q_STD",
    "DEFAULT_INIT_V_STD",
    "RESULTS_FILE",
    "RunTask",
    "build_base_config",
    "problem_key",
    "expand_runs",
    "left_out_points",
    "left_out_row",
    "results_path",
    "default_jobs",
]

#: Std of the initial q perturbation when ``repeats > 1`` and none is given (rad; m for the
#: base position).
DEFAULT_INIT_Q_STD = 0.005
#: Std of the initial v perturbation when ``repeats > 1`` and none is given (m/s, rad/s).
DEFAULT_INIT_V_STD = 0.02
#: Name of the results file inside a sweep's output directory.
RESULTS_FILE = "results.csv"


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
        if is_variable(key) and key in spec.variables:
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
        config_keys = {k: v for k, v in point.items() if not is_variable(k)}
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


def left_out_row(spec: SweepSpec, base_hash: str, point: LeftOut) -> dict[str, Any]:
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
