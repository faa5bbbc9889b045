"""Engines that run a sweep's tasks and hand each row to a callback, and the progress bar.

``jobs = 1`` runs in this process (:func:`run_inline`, no worker); ``jobs > 1`` a spawn-context
``ProcessPoolExecutor`` (:func:`run_pool`: each worker builds its own controller);
``ray_address`` remote Ray tasks (:func:`run_ray`: ``"local"`` starts a local instance).
"""

from __future__ import annotations

import multiprocessing
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from typing import Any, TextIO

from cfmpc.errors import CfmpcError
from cfmpc.experiments.sweep.run import WalkFn, error_text, execute_run, make_row
from cfmpc.experiments.sweep.tasks import RunTask
from cfmpc.progress import Progress

__all__ = ["RunProgress", "OnResult", "run_inline", "run_pool", "run_ray"]


class RunProgress:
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
        """Count one finished run (its row) and show its label and status."""
        self.done += 1
        self.counts[str(row.get("status"))] += 1
        tally = f"ok {self.counts['ok']} fell {self.counts['fell']} err {self.counts['error']}"
        self._bar.advance(status=f"{tally}  last: {label} {row.get('status')}")

    def close(self) -> None:
        """Close the bar."""
        self._bar.close()


#: ``on_result(task, row)``: called in this process with every finished run's results row.
OnResult = Callable[[RunTask, dict[str, Any]], None]


def run_inline(tasks: Sequence[RunTask], walk_fn: WalkFn | None, on_result: OnResult) -> None:
    """Run the tasks one after the other in this process."""
    for task in tasks:
        on_result(task, execute_run(task, walk_fn))


def _terminate_pool(pool: ProcessPoolExecutor) -> None:
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in list(getattr(pool, "_processes", {}).values()):  # the sweep's own workers
        if proc.is_alive():
            proc.terminate()


def _died_row(task: RunTask) -> dict[str, Any]:
    return make_row(
        task,
        None,
        error="worker process died while running this run (crashed or killed)",
        wall_s=None,
        shared=None,
        host="",
    )


def run_pool(
    tasks: Sequence[RunTask], walk_fn: WalkFn | None, jobs: int, on_result: OnResult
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
                    row = make_row(
                        task, None, error=error_text(exc), wall_s=None, shared=None, host=""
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
            row = make_row(task, None, error=error_text(exc), wall_s=None, shared=None, host="")
        except BaseException:
            _terminate_pool(alone)
            raise
        alone.shutdown(wait=True)
        on_result(task, row)


def run_ray(
    tasks: Sequence[RunTask],
    walk_fn: WalkFn | None,
    address: str,
    jobs: int,
    on_result: OnResult,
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
                    row = make_row(
                        task, None, error=error_text(exc), wall_s=None, shared=None, host=""
                    )
                on_result(task, row)
    except BaseException:
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    finally:
        if started:
            ray.shutdown()
