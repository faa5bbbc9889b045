"""Running a suite in rounds on the sweep engine: every level and command run, and the push and
terrain bisections, each round planned from the results so far (resumable)."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from cfmpc.config import Config, config_hash
from cfmpc.experiments.robustness.scenarios import TaskBuilder, hash_text
from cfmpc.experiments.robustness.suites import RobustnessError, Suite, TerrainLimit
from cfmpc.experiments.robustness.walk import scenario_walk
from cfmpc.experiments.sweep.driver import run_tasks
from cfmpc.experiments.sweep.results import latest_rows, read_rows, row_key
from cfmpc.experiments.sweep.run import default_prebuild
from cfmpc.experiments.sweep.tasks import RunTask, results_path

__all__ = [
    "bisect_next",
    "bisect_limit",
    "succeeded",
    "push_histories",
    "terrain_runs",
    "terrain_history",
    "plan_round",
    "result_rows",
    "run_suite",
]

def bisect_next(
    history: Sequence[tuple[float, bool]], start: float, cap: float, resolution: float
) -> float | None:
    """The next impulse (N s) to try given (impulse, recovered) results, or None when done.

    From ``start`` the impulse doubles while recovered (up to ``cap``), then the bracket
    [largest recovered below the smallest failure, smallest failure] is halved until it is
    no wider than ``resolution``."""
    if not history:
        return start
    fails = [j for j, ok in history if not ok]
    hi = min(fails) if fails else None
    oks = [j for j, ok in history if ok and (hi is None or j < hi)]
    lo = max(oks) if oks else 0.0
    if hi is None:
        return None if lo >= cap - 1e-9 else min(2.0 * lo, cap)
    if hi - lo <= resolution + 1e-9:
        return None
    return round(0.5 * (lo + hi), 6)


def bisect_limit(history: Sequence[tuple[float, bool]]) -> tuple[float, float | None]:
    """(largest recovered impulse below the smallest failure, smallest failure) (N s)."""
    fails = [j for j, ok in history if not ok]
    hi = min(fails) if fails else None
    oks = [j for j, ok in history if ok and (hi is None or j < hi)]
    return (max(oks) if oks else 0.0), hi


def succeeded(row: Mapping[str, Any]) -> bool:
    """Whether a results row's run succeeded (its walk's ``extra.success``, else status ok)."""
    extra = row.get("extra") or {}
    if "success" in extra:
        return bool(extra["success"])
    return row.get("status") == "ok"


def push_histories(
    rows: Sequence[Mapping[str, Any]]
) -> dict[tuple[float, str], list[tuple[float, bool]]]:
    """Per (direction deg, phase) the (impulse N s, recovered) of the push rows (no errors)."""
    out: dict[tuple[float, str], list[tuple[float, bool]]] = {}
    for r in rows:
        p = r.get("params") or {}
        if p.get("family") != "pushes" or r.get("status") == "error":
            continue
        key = (float(p["direction_deg"]), str(p["phase"]))
        out.setdefault(key, []).append((float(p["impulse_Ns"]), succeeded(r)))
    return out


def terrain_runs(
    limit: TerrainLimit, rows: Sequence[Mapping[str, Any]]
) -> dict[float, dict[int, bool]]:
    """Per size (the limit's unit) the outcome (succeeded) of each run (repeat) of terrain
    ``limit`` in ``rows`` (no error rows)."""
    out: dict[float, dict[int, bool]] = {}
    for r in rows:
        p = r.get("params") or {}
        if (p.get("family") != limit.family or p.get("set") != limit.name
                or r.get("status") == "error"):
            continue
        out.setdefault(float(p["size"]), {})[int(r.get("repeat") or 0)] = succeeded(r)
    return out


def terrain_history(
    runs: Mapping[float, Mapping[int, bool]], seeds: int
) -> list[tuple[float, bool]]:
    """(size, every run succeeded) of the sizes whose ``seeds`` runs are all in ``runs``,
    smallest first."""
    return sorted((size, all(by[k] for k in range(seeds))) for size, by in runs.items()
                  if all(k in by for k in range(seeds)))


def _current_rows(
    b: TaskBuilder, rows: Sequence[Mapping[str, Any]], family: str,
    task_of: Callable[[Mapping[str, Any]], RunTask | None],
) -> list[Mapping[str, Any]]:
    """The latest rows of ``family`` on this base config whose run is still defined so
    (``task_of(params)``: the run the suite would make of them now, None if none)."""
    mine = []
    for r in latest_rows(rows):
        p = r.get("params") or {}
        if r.get("base_hash") != b.base_hash or p.get("family") != family:
            continue
        try:
            t = task_of(r)
            same = t is not None and t.key == row_key(r)
        except (KeyError, TypeError, ValueError, RobustnessError):
            same = False
        if same:
            mine.append(r)
    return mine


def plan_round(suite: Suite, base: Config, rows: Sequence[Mapping[str, Any]]) -> list[RunTask]:
    """Every run the suite needs given the results so far: all level and command runs, and
    the next impulse of every unfinished push bisection and the next size of every unfinished
    terrain bisection (their runs already in ``rows`` too)."""
    b = TaskBuilder(suite, base)
    tasks = b.level_tasks() + b.command_tasks()
    for limit in suite.terrain:
        def run_of(r: Mapping[str, Any], limit: TerrainLimit = limit) -> RunTask | None:
            p, k = r["params"], int(r.get("repeat") or 0)
            if p.get("set") != limit.name or not 0 <= k < limit.seeds:
                return None
            return b.terrain_tasks(limit, float(p["size"]))[k]

        runs = terrain_runs(limit, _current_rows(b, rows, limit.family, run_of))
        for size in sorted(runs):
            tasks.extend(b.terrain_tasks(limit, size))
        hist = terrain_history(runs, limit.seeds)
        if len(hist) == len(runs):  # no size waits for a run
            nxt = bisect_next(hist, limit.start, limit.cap, limit.resolution)
            if nxt is not None:
                tasks.extend(b.terrain_tasks(limit, nxt))
    ps = suite.pushes
    if ps is not None:
        def push_of(r: Mapping[str, Any]) -> RunTask:
            p = r["params"]
            return b.push_task(float(p["direction_deg"]), str(p["phase"]),
                               float(p["impulse_Ns"]))

        hist = push_histories(_current_rows(b, rows, "pushes", push_of))
        for direction in ps.directions:
            for phase in ps.phases:
                h = sorted(hist.get((float(direction), phase), []))
                for j, _ in h:
                    tasks.append(b.push_task(direction, phase, j))
                nxt = bisect_next(h, ps.start, ps.cap, ps.resolution)
                if nxt is not None:
                    tasks.append(b.push_task(direction, phase, nxt))
    unique: dict[tuple[str, int, str], RunTask] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    return list(unique.values())


def result_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of the results file ``path`` (none while it does not exist)."""
    return read_rows(path) if path.exists() else []


def run_suite(
    suite: Suite,
    base: Config,
    out: str | Path,
    *,
    walk_fn: Callable[..., Mapping[str, Any]] | None = None,
    jobs: int = 1,
    ray_address: str | None = None,
    cache_dir: str | Path | None = None,
    runs_dir: str | Path | None = None,
    keep_logs: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> dict[str, int]:
    """Run (or resume) every run of the suite into ``out/results.csv``, in rounds (push
    bisections need the previous round's outcomes). walk_fn: ``(cfg, scenario) -> summary``
    (default :func:`scenario_walk`; a module-level function for workers); runs_dir: the
    sweep engine's host ledger (shared-machine marker). Returns counts of runs: total,
    skipped (already done), executed, errors, rounds."""
    stream = stream if stream is not None else sys.stderr
    path = results_path(out)
    fn = walk_fn if walk_fn is not None else _default_walk_fn(keep_logs, Path(out))
    counts = {"total": 0, "skipped": 0, "executed": 0, "errors": 0, "rounds": 0}
    before = {row_key(r) for r in result_rows(path)}
    planned: set[tuple[str, int, str]] = set()
    for rnd in range(1, 1000):
        rows = result_rows(path)
        tasks = plan_round(suite, base, rows)
        planned.update(t.key for t in tasks)
        done = {row_key(r) for r in rows}
        if retry_errors:
            done -= {row_key(r) for r in latest_rows(rows) if r.get("status") == "error"}
            before -= {t.key for t in tasks}  # rerun errors count as runs of this call
        pending = [t for t in tasks if t.key not in done]
        if not pending:
            break
        counts["rounds"] = rnd
        if progress:
            kinds = sorted({str(t.params["family"]) for t in pending})
            stream.write(f"robustness {suite.name} round {rnd}: {len(pending)} runs "
                         f"({', '.join(kinds)})\n")
            stream.flush()
        report = run_tasks(
            pending, out, base=base, walk_fn=fn,
            prebuild=default_prebuild if walk_fn is None else None, jobs=jobs,
            ray_address=ray_address, cache_dir=cache_dir, runs_dir=runs_dir,
            retry_errors=retry_errors, progress=progress, stream=stream,
            bar_label=f"robustness r{rnd}",
        )
        counts["executed"] += report.executed
        counts["errors"] += report.errors
        retry_errors = False  # an error row of this call is final for this call
    counts["total"] = len(planned)
    counts["skipped"] = len(planned & before)
    return counts


class _KeptLogWalk:
    """scenario_walk that keeps each run's log in ``folder/<config hash>-<params hash>``."""

    def __init__(self, folder: str) -> None:
        self.folder = folder

    def __call__(self, cfg: Config, scenario: Mapping[str, Any]) -> dict[str, Any]:
        tag = config_hash(cfg)[:10] + "-" + hash_text(json.dumps(scenario, sort_keys=True))
        return scenario_walk(cfg, scenario, out_dir=Path(self.folder) / tag)


def _default_walk_fn(keep_logs: bool, out: Path) -> Callable[..., Mapping[str, Any]]:
    if keep_logs:
        folder = out if out.suffix.lower() != ".csv" else out.parent
        return _KeptLogWalk(str((folder / "logs").resolve()))
    return scenario_walk
