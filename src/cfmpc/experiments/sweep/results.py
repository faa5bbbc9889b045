"""Sweep results: one CSV row per finished run, appended and fsync'd as each run finishes.

The header is the same for every sweep (the swept values are one JSON column, ``params``), so
files written by different grids or presets mix freely; a file written by an older or newer
column set is still read (unknown columns are kept as text, missing ones are ``None``).

==================  =========================================================================
column              meaning (units)
==================  =========================================================================
sweep               sweep name (preset, or the swept keys joined by ``+``)
axes                the swept keys (linked keys excluded), ``;``-separated
params              JSON object of every value set by the sweep point, linked ones included
repeat, seed        repeat index (-), ``sim.seed`` of the run (-)
config_hash         SHA-256 of the run's full config (:func:`cfmpc.config.config_hash`)
base_hash           SHA-256 of the sweep's fixed config (before the point and the repeat)
problem_hash        hash of the config sections the compiled problem depends on
status              ``ok``; ``fell``; ``failed`` (the controller gave up after
                    ``controller.max_consecutive_failures`` failed solves); ``error`` (the run
                    raised, or the walk stopped on a controller exception); ``invalid`` (a
                    point the sweep's conditions left out: never run, one row per point with
                    no repeat or seed and ``config_hash`` = ``base_hash``)
error               ``Type: message``, the walk's stop reason or why the point was left out
                    (one line), else empty
fell, fall_time_s   the robot fell (bool), when (s)
fall_reason         text from the walk summary
duration_s          simulated time actually run (s)
distance_m          forward distance walked (m)
mean_speed_mps      mean forward speed (m/s)
solve_ms_*          controller step time per tick: mean, median, p95, max (ms)
control_period_ms   ``1000 / controller.rate_hz`` (ms)
realtime_capable    ``solve_ms_<realtime_statistic> < control_period_ms`` (bool)
realtime_statistic  the solve-time statistic used for ``realtime_capable`` (``mean``, as the
                    paper's "average solve time")
realtime_factor     simulated time / wall time of the walk (-)
sqp_iters_mean      mean SQP iterations per solve (-)
nlp_cost_mean       mean NLP cost (-)
height_rmse_m       base-height error RMS (m)
velocity_rmse_mps   forward-velocity error RMS (m/s)
fallbacks           ticks that used a fallback torque (-)
host                host name the run executed on
engine, jobs        ``inline`` / ``process`` / ``ray``; workers the sweep used (-)
shared_workers      the "shared machine" marker: peak number of sweep runs that executed at
                    the same time on this host during this run, itself included (1 = alone).
                    Solve times of rows with ``shared_workers > 1`` were measured while that
                    many runs competed for the host's cores.
wall_s              wall time of the run (s)
finished_at         UTC time the run finished (ISO 8601)
extra               JSON object of a walk function's own results (the summary's ``extra``,
                    e.g. :mod:`cfmpc.experiments.robustness`'s per-scenario measurements)
==================  =========================================================================

A run is identified by :func:`row_key` = (params, repeat, config_hash); a rerun of a sweep skips
every run whose key is already in the file. Statistics over the repeats of a setting:
:mod:`cfmpc.experiments.sweep.aggregate`.
"""

from __future__ import annotations

import csv
import fcntl
import io
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, TextIO

from cfmpc.errors import CfmpcError, one_line

__all__ = [
    "RESULT_COLUMNS",
    "REALTIME_STATISTIC",
    "ResultsError",
    "ResultsWriter",
    "canonical_params",
    "row_key",
    "summary_columns",
    "read_rows",
    "done_keys",
    "latest_rows",
    "finite_number",
]

#: Every column of a results file, in file order, and how its text is read back (text, int,
#: float, bool or a JSON object).
_COLUMNS: tuple[tuple[str, str], ...] = (
    ("sweep", "text"), ("axes", "text"), ("params", "json"), ("repeat", "int"), ("seed", "int"),
    ("config_hash", "text"), ("base_hash", "text"), ("problem_hash", "text"), ("status", "text"),
    ("error", "text"), ("fell", "bool"), ("fall_time_s", "float"), ("fall_reason", "text"),
    ("duration_s", "float"), ("distance_m", "float"), ("mean_speed_mps", "float"),
    ("solve_ms_mean", "float"), ("solve_ms_median", "float"), ("solve_ms_p95", "float"),
    ("solve_ms_max", "float"), ("control_period_ms", "float"), ("realtime_capable", "bool"),
    ("realtime_statistic", "text"), ("realtime_factor", "float"), ("sqp_iters_mean", "float"),
    ("nlp_cost_mean", "float"), ("height_rmse_m", "float"), ("velocity_rmse_mps", "float"),
    ("fallbacks", "int"), ("host", "text"), ("engine", "text"), ("jobs", "int"),
    ("shared_workers", "int"), ("wall_s", "float"), ("finished_at", "text"), ("extra", "json"),
)  # fmt: skip
RESULT_COLUMNS: tuple[str, ...] = tuple(name for name, _ in _COLUMNS)
_KIND = dict(_COLUMNS)

#: The solve-time statistic compared with the control period for ``realtime_capable``.
REALTIME_STATISTIC = "mean"


class ResultsError(CfmpcError):
    """A results file cannot be read, written or locked."""


# --------------------------------------------------------------------------------------------
# Keys and values
# --------------------------------------------------------------------------------------------


def canonical_params(params: Mapping[str, Any]) -> str:
    """The ``params`` column: compact JSON with sorted keys (the same text for equal values)."""
    return json.dumps(dict(params), sort_keys=True, separators=(",", ":"), allow_nan=False)


def row_key(row: Mapping[str, Any]) -> tuple[str, int, str]:
    """(params JSON, repeat, config_hash) of a row, as written or as read back."""
    params = row.get("params")
    text = params if isinstance(params, str) else canonical_params(params or {})
    repeat = row.get("repeat")
    return text, int(repeat) if repeat is not None else -1, str(row.get("config_hash") or "")


def finite_number(value: Any) -> float | None:
    """A finite float of a cell (a number or its text), else None (bools are not numbers)."""
    if value is None or isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def summary_columns(summary: Mapping[str, Any]) -> dict[str, Any]:
    """Columns of a walk summary (:func:`cfmpc.sim.metrics.summarize` keys).

    ``solve_ms`` is a mapping with ``mean`` / ``median`` / ``p95`` / ``max`` (ms); missing
    entries become ``None``. Non-finite numbers become ``None``. A mapping ``extra`` becomes
    the JSON column ``extra`` (it must be JSON-ready).
    """
    solve = summary.get("solve_ms") or {}
    if not isinstance(solve, Mapping):
        solve = {}
    fell = summary.get("fell")
    fallbacks = finite_number(summary.get("fallbacks"))
    reason = summary.get("fall_reason")
    return {
        "fell": None if fell is None else bool(fell),
        "fall_time_s": finite_number(summary.get("fall_time_s")),
        "fall_reason": None if reason is None else one_line(str(reason), 500),
        "duration_s": finite_number(summary.get("duration_s")),
        "distance_m": finite_number(summary.get("distance_m")),
        "mean_speed_mps": finite_number(summary.get("mean_speed_mps")),
        "solve_ms_mean": finite_number(solve.get("mean", summary.get("solve_ms_mean"))),
        "solve_ms_median": finite_number(solve.get("median")),
        "solve_ms_p95": finite_number(solve.get("p95")),
        "solve_ms_max": finite_number(solve.get("max")),
        "realtime_factor": finite_number(summary.get("realtime_factor")),
        "sqp_iters_mean": finite_number(summary.get("sqp_iters_mean")),
        "nlp_cost_mean": finite_number(summary.get("nlp_cost_mean")),
        "height_rmse_m": finite_number(summary.get("height_rmse_m")),
        "velocity_rmse_mps": finite_number(summary.get("velocity_rmse_mps")),
        "fallbacks": None if fallbacks is None else int(fallbacks),
        "extra": dict(extra) if isinstance(extra := summary.get("extra"), Mapping) else None,
    }


def _format(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    if isinstance(value, Mapping):
        return canonical_params(value)
    return one_line(str(value), 2000)


def _parse(column: str, text: str) -> Any:
    if text == "":
        return None
    kind = _KIND.get(column, "text")  # a column of another version of the file: text
    try:
        if kind == "int":
            return int(float(text))
        if kind == "float":
            return float(text)
        if kind == "bool":
            return text.strip().lower() in ("true", "1", "yes")
        if kind == "json":
            value = json.loads(text)
            return value if isinstance(value, dict) else None
    except ValueError:
        return None
    return text


# --------------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------------


class ResultsWriter:
    """Appends rows to a results CSV; the header is written once, each row flushed + fsync'd.

    Opening locks the file (``flock``) against a second concurrent sweep, drops a torn last
    line left by a kill in the middle of a write, and reads the keys already present
    (:attr:`done`; with ``retry_errors`` the keys whose latest row is an error are not done).
    An existing file keeps its own header: rows are written in its column order.
    """

    def __init__(self, path: str | Path, *, retry_errors: bool = False) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh: TextIO = open(self.path, "a+", newline="", encoding="utf-8")
        except OSError as exc:
            raise ResultsError(f"{self.path}: cannot open the results file: {exc}") from exc
        try:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._fh.close()
            raise ResultsError(
                f"{self.path}: the results file is locked by another running sweep"
            ) from None
        self._drop_torn_line()
        self._fh.seek(0)
        header = self._fh.readline()
        if header.strip():
            self.columns: tuple[str, ...] = tuple(next(csv.reader([header])))
            self._fh.seek(0)
            rows = _read_stream(self._fh, str(self.path))
        else:
            self.columns = RESULT_COLUMNS
            rows = []
        self._fh.seek(0, os.SEEK_END)
        self._needs_header = not header.strip()
        self.done: set[tuple[str, int, str]] = done_keys(rows, retry_errors=retry_errors)
        self.missing_columns = [c for c in RESULT_COLUMNS if c not in self.columns]

    def _drop_torn_line(self) -> None:
        self._fh.seek(0, os.SEEK_END)
        size = self._fh.tell()
        if size == 0:
            return
        with open(self.path, "rb") as raw:
            data = raw.read()
        if data.endswith(b"\n"):
            return
        cut = data.rfind(b"\n") + 1  # 0 when there is no complete line at all
        self._fh.truncate(cut)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row (missing columns empty, unknown ones dropped), flush and fsync."""
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        if self._needs_header:
            writer.writerow(self.columns)
        writer.writerow([_format(row.get(c)) for c in self.columns])
        try:
            self._fh.write(buf.getvalue())
            self._fh.flush()
            os.fsync(self._fh.fileno())
        except OSError as exc:
            raise ResultsError(f"{self.path}: cannot append a row: {exc}") from exc
        self._needs_header = False
        self.done.add(row_key(row))

    def close(self) -> None:
        """Release the lock and close the file."""
        if not self._fh.closed:
            fcntl.flock(self._fh.fileno(), fcntl.LOCK_UN)
            self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------------


def _read_stream(fh: TextIO, where: str) -> list[dict[str, Any]]:
    reader = csv.reader(fh)
    header = next(reader, None)
    if not header:
        return []
    if "params" not in header or "config_hash" not in header:
        raise ResultsError(f"{where}: not a cfmpc sweep results file (no params/config_hash)")
    rows = []
    for fields in reader:
        if not fields:
            continue
        if len(fields) != len(header):
            continue  # a torn or foreign line: that run simply counts as not done
        rows.append({c: _parse(c, v) for c, v in zip(header, fields, strict=True)})
    return rows


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """Every row of a results CSV, typed (int, float, bool, ``params`` as a dict); empty ->
    ``None``. Malformed lines and an unterminated last line (a row being written) are
    skipped; no lock is taken, so a running sweep's file can be read."""
    p = Path(path)
    try:
        with open(p, newline="", encoding="utf-8") as fh:
            text = fh.read()
        if not text.endswith("\n"):
            text = text[: text.rfind("\n") + 1]
        return _read_stream(io.StringIO(text, newline=""), str(p))
    except FileNotFoundError:
        raise ResultsError(f"{p}: results file not found") from None
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ResultsError(f"{p}: cannot read the results file: {exc}") from exc


def done_keys(
    rows: Iterable[Mapping[str, Any]], *, retry_errors: bool = False
) -> set[tuple[str, int, str]]:
    """Keys of the finished runs; with ``retry_errors`` those whose latest row is an error are
    not finished."""
    latest = {row_key(r): r for r in rows}
    return {k for k, r in latest.items() if not (retry_errors and r.get("status") == "error")}


def latest_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per :func:`row_key`, the last one written (a retried run replaces its error)."""
    out: dict[tuple[str, int, str], dict[str, Any]] = {}
    for r in rows:
        key = row_key(r)
        out.pop(key, None)
        out[key] = dict(r)
    return list(out.values())
