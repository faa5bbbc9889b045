"""Running a sweep's runs into its results file: the pending runs, the engine, the prebuild.

The parent process is the only writer of the results CSV (:mod:`cfmpc.experiments.sweep.results`):
one row per finished run, flushed and fsync'd at once, so an interrupted sweep loses no
finished run and a rerun of the same command skips every run already in the file.

Before fanning out to an engine (:mod:`cfmpc.experiments.sweep.engines`), each distinct compiled
problem (:func:`~cfmpc.experiments.sweep.tasks.problem_key`) is built once in the parent by
``prebuild`` so that workers only load it from the solver cache, whose directory is handed to
every run as ``CFMPC_CACHE_DIR``. On a multi-node Ray cluster give a cache directory on a shared
file system; otherwise every node compiles each problem once itself (the cache is safe under
concurrent builds).
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import sys
from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, TextIO

from cfmpc.config import Config, config_hash, to_toml
from cfmpc.errors import CfmpcError, ConfigError
from cfmpc.experiments.sweep.engines import RunProgress, run_inline, run_pool, run_ray
from cfmpc.experiments.sweep.results import ResultsWriter, done_keys, read_rows, row_key
from cfmpc.experiments.sweep.run import PrebuildFn, WalkFn, default_prebuild, error_text
from cfmpc.experiments.sweep.spec import LeftOut, SweepSpec
from cfmpc.experiments.sweep.tasks import (
    RunTask,
    default_jobs,
    expand_runs,
    left_out_points,
    left_out_row,
    results_path,
)
from cfmpc.solver.codegen import default_cache_dir

__all__ = ["SweepReport", "SweepInterrupted", "plan_sweep", "run_sweep", "run_tasks"]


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
                stream.write(f"prebuild {task.label()}: {error_text(exc)} (runs continue)\n")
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

    out: results CSV or directory (``results.csv`` inside); walk_fn: ``cfg -> summary`` (default
    :func:`~cfmpc.experiments.sweep.run.default_walk`; it must be importable in workers: a
    module-level function); prebuild: called once per distinct problem before fanning out
    (``"auto"``: :func:`default_prebuild` with the default walk, none with an injected one;
    skipped with ``jobs = 1``); jobs: workers (default: cores); ray_address: run as Ray tasks
    there (``"local"`` starts a local instance); cache_dir: compiled-problem cache (default
    ``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc``), exported to every run as ``CFMPC_CACHE_DIR``;
    runs_dir: host ledger of the shared-machine marker (default a per-user temp folder);
    log_dir: keep each default walk's log in ``log_dir/<config_hash[:16]>`` (default: not kept);
    retry_errors: rerun runs whose latest row is an error. Points the spec leaves out are not
    run: each gets one ``status = invalid`` row (once) and is listed in ``report.left_out``.
    Raises :class:`SweepInterrupted` (a KeyboardInterrupt) when interrupted; the finished runs
    stay in the file.
    """
    base_hash = config_hash(base)
    return run_tasks(
        expand_runs(spec, base, repeats),
        out,
        base=base,
        left_out=[(p, left_out_row(spec, base_hash, p)) for p in left_out_points(spec, base)],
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
        cache = str((Path(cache_dir).expanduser() if cache_dir else default_cache_dir()).resolve())
        runs = str(Path(runs_dir).resolve()) if runs_dir else None
        logs = str(Path(log_dir).resolve()) if log_dir else None
        pending = [
            dataclasses.replace(
                t, cache_dir=cache, runs_dir=runs, log_dir=logs, engine=engine, jobs=jobs_used
            )
            for t in pending
        ]
        bar = RunProgress(len(pending), progress, stream, bar_label)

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
                    run_ray(pending, walk_fn, ray_address, jobs, on_result)
                elif engine == "process":
                    run_pool(pending, walk_fn, jobs_used, on_result)
                else:
                    run_inline(pending, walk_fn, on_result)
        except KeyboardInterrupt as exc:
            bar.close()
            raise SweepInterrupted(report) from exc
        bar.close()
    return report


def _write_base_config(folder: Path, base: Config) -> None:
    """``config-<hash12>.toml`` next to the results: the fixed config of these rows."""
    target = folder / f"config-{config_hash(base)[:12]}.toml"
    if not target.exists():
        try:
            target.write_text(to_toml(base))
        except OSError:
            pass
