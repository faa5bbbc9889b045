"""One run of a sweep, in a worker or inline: the default walk, the run's results row, and the
host ledger behind the shared-machine marker.

Each run is one walk (``walk_fn(cfg) -> summary``, default :func:`default_walk`: the config's
target speed and duration, paper 0.3 m/s for 5 s, at ``controller.rate_hz`` with
``controller.realtime = false``: the simulation waits for every solve). A run that raises
becomes a row with ``status = error``.

Shared machine: several runs on one host compete for its cores, which inflates solve times.
Each row's ``shared_workers`` is the peak number of sweep runs (of any sweep) that executed on
the same host during that run, itself included; compare solve times only between rows with
the same marker, or use ``jobs = 1`` for timing-critical figures.
"""

from __future__ import annotations

import importlib
import json
import os
import socket
import tempfile
import time
import uuid
from collections.abc import Callable, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from cfmpc.config import Config
from cfmpc.errors import CfmpcError, ConfigError, one_line
from cfmpc.experiments.sweep.results import REALTIME_STATISTIC, summary_columns
from cfmpc.experiments.sweep.tasks import RunTask

__all__ = [
    "WalkFn",
    "PrebuildFn",
    "default_walk",
    "default_prebuild",
    "load_walk_fn",
    "error_text",
    "make_row",
    "execute_run",
]

#: ``walk_fn(cfg) -> summary`` (the keys of :func:`cfmpc.sim.metrics.summarize`).
WalkFn = Callable[[Config], Mapping[str, Any]]
#: ``prebuild(cfg)``: build (and cache) the compiled problem of ``cfg``; the result is dropped.
PrebuildFn = Callable[[Config], object]


def default_walk(cfg: Config, *, out_dir: str | Path | None = None) -> dict[str, Any]:
    """One closed-loop walk (:func:`cfmpc.sim.walk.run_walk`) -> its summary.

    The log goes to ``out_dir`` when given, else to a temporary directory that is removed.
    Adds ``solve_ms["mean"]`` (ms): the mean of the same per-tick step times as the summary's
    median / p95 / max.
    """
    import numpy as np

    from cfmpc.sim.walk import run_walk

    with tempfile.TemporaryDirectory(prefix="cfmpc-sweep-") as tmp:
        res = run_walk(cfg, out_dir=out_dir if out_dir is not None else tmp)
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


def error_text(exc: BaseException) -> str:
    """``ExceptionType: message`` on one line (at most 500 characters of message)."""
    text = one_line(str(exc), 500)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def make_row(
    task: RunTask,
    summary: Mapping[str, Any] | None,
    *,
    error: str | None,
    wall_s: float | None,
    shared: int | None,
    host: str | None = None,
) -> dict[str, Any]:
    """The results row of ``task``: its identity, the summary's columns and ``status`` (ok,
    fell, failed, error); an ``error`` text or no summary makes an error row. wall_s: the
    run's wall time (s); shared: the shared-machine marker; host: default this host."""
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
        error = error_text(exc)
        summary = None
    finally:
        wall = time.perf_counter() - t0
        shared = ledger.leave()
    return make_row(task, summary, error=error, wall_s=wall, shared=shared)
