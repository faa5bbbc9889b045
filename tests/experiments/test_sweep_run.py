"""Running sweeps: rows per run, resume after an interruption or a kill, error rows, the
process pool (prebuild once per problem, cache dir, shared-machine marker), torn lines."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
import sweep_fakes
from sweep_fakes import TESTS_DIR, InterruptAfter, crashing_walk, fake_walk, gave_up_walk

from cfmpc.experiments.sweep import (
    SweepInterrupted,
    build_base_config,
    build_spec,
    expand_runs,
    plan_sweep,
    run_sweep,
)
from cfmpc.experiments.sweep.results import (
    RESULT_COLUMNS,
    ResultsError,
    ResultsWriter,
    latest_rows,
    read_rows,
    row_key,
)
from cfmpc.experiments.sweep.run import _HostLedger


def _setup(grids, repeats=1, **kw):
    spec = build_spec(None, grids)
    base = build_base_config(spec, duration=1.0, repeats=repeats, **kw)
    return spec, base


def _keys(rows):
    return [row_key(r) for r in rows]


def _executed(log: Path) -> list[str]:
    if not log.exists():
        return []
    return [json.loads(line)["config_hash"] for line in log.read_text().splitlines()]


def test_inline_sweep_writes_one_typed_row_per_run(tmp_path):
    spec, base = _setup(["solver.max_iter=1,2,5"], repeats=2)
    report = run_sweep(
        spec,
        base,
        tmp_path,
        repeats=2,
        walk_fn=fake_walk,
        jobs=1,
        progress=False,
        runs_dir=tmp_path / "ledger",
    )
    assert (report.total, report.skipped, report.executed, report.engine) == (6, 0, 6, "inline")
    path = tmp_path / "results.csv"
    assert path.read_text().splitlines()[0].split(",") == list(RESULT_COLUMNS)
    rows = read_rows(path)
    assert len(rows) == 6 and len(set(_keys(rows))) == 6
    r = rows[0]
    assert r["params"] == {"solver.max_iter": 1} and r["axes"] == "solver.max_iter"
    assert r["status"] == "ok" and r["fell"] is False and r["error"] is None
    assert r["solve_ms_mean"] == pytest.approx(2.5 + 8 * 0.0 + 2.0 + 0.2 * (-1.0))
    assert r["control_period_ms"] == pytest.approx(10.0)
    assert r["realtime_capable"] is True and r["realtime_statistic"] == "mean"
    assert {row["seed"] for row in rows} == {0, 1}
    assert r["host"] and r["shared_workers"] == 1 and r["jobs"] == 1 and r["wall_s"] >= 0
    slow = [row for row in rows if row["params"]["solver.max_iter"] == 5]
    assert all(row["realtime_capable"] is False for row in slow)  # 14.5 ms > 10 ms
    assert list(tmp_path.glob("config-*.toml"))  # the fixed config next to the results


def test_rerun_skips_every_finished_run(tmp_path):
    spec, base = _setup(["solver.max_iter=1,2,3"])
    run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False)
    again = run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False)
    assert (again.skipped, again.executed) == (3, 0)
    assert len(read_rows(tmp_path / "results.csv")) == 3


def test_resume_after_keyboard_interrupt_runs_exactly_the_missing_runs(tmp_path, monkeypatch):
    log = tmp_path / "executed.jsonl"
    monkeypatch.setenv("CFMPC_FAKE_LOG", str(log))
    spec, base = _setup(["solver.max_iter=1:10:1"])
    walk = InterruptAfter(4)
    with pytest.raises(KeyboardInterrupt) as info:
        run_sweep(spec, base, tmp_path, walk_fn=walk, jobs=1, progress=False)
    assert isinstance(info.value, SweepInterrupted)
    assert info.value.report.executed == 4
    rows = read_rows(tmp_path / "results.csv")
    assert len(rows) == 4  # the interrupted fifth run left no row
    first = _executed(log)
    log.unlink()
    _, pending = plan_sweep(spec, base, tmp_path)
    assert len(pending) == 6
    report = run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False)
    assert (report.skipped, report.executed) == (4, 6)
    second = _executed(log)
    all_hashes = [t.config_hash for t in expand_runs(spec, base)]
    assert sorted(second) == sorted(set(all_hashes) - set(first))
    rows = read_rows(tmp_path / "results.csv")
    assert len(rows) == 10 and sorted(r["config_hash"] for r in rows) == sorted(all_hashes)


def test_resume_after_the_process_is_killed(tmp_path, monkeypatch):
    """SIGKILL the CLI after k rows; the same command reruns exactly the missing runs."""
    out = tmp_path / "sweep"
    log1, log2 = tmp_path / "first.jsonl", tmp_path / "second.jsonl"
    args = [
        "sweep",
        "--grid",
        "solver.max_iter=1:8:1",
        "--walk",
        "sweep_fakes:slow_walk",
        "--jobs",
        "1",
        "--duration",
        "1",
        "--out",
        str(out),
        "--quiet",
    ]
    env = dict(
        os.environ,
        CFMPC_FAKE_LOG=str(log1),
        CFMPC_FAKE_SLEEP="0.25",
        PYTHONPATH=os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]),
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "cfmpc", *args],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    csv_path = out / "results.csv"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if csv_path.exists() and len(csv_path.read_text().splitlines()) >= 4:  # header + 3
                break
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
        if proc.stderr:
            proc.stderr.close()
    before = read_rows(csv_path)
    assert 3 <= len(before) < 8
    monkeypatch.setenv("CFMPC_FAKE_LOG", str(log2))
    monkeypatch.setenv("CFMPC_FAKE_SLEEP", "0")
    from cfmpc.cli import main

    assert main(args) == 0
    after = read_rows(csv_path)
    assert len(after) == 8 and len(set(_keys(after))) == 8  # nothing lost, no duplicates
    done_before = {r["config_hash"] for r in before}
    assert sorted(_executed(log2)) == sorted({r["config_hash"] for r in after} - done_before)
    assert [r for r in after[: len(before)]] == before  # finished rows untouched


def test_a_crashing_run_is_an_error_row_not_a_crashed_sweep(tmp_path):
    spec, base = _setup(["solver.max_iter=5:8:1"])
    report = run_sweep(spec, base, tmp_path, walk_fn=crashing_walk, jobs=1, progress=False)
    assert report.executed == 4 and report.errors == 1
    rows = read_rows(tmp_path / "results.csv")
    bad = [r for r in rows if r["status"] == "error"]
    assert len(bad) == 1 and bad[0]["params"] == {"solver.max_iter": 7}
    assert bad[0]["error"] == "RuntimeError: boom at max_iter = 7 second line"
    assert bad[0]["solve_ms_mean"] is None and bad[0]["realtime_capable"] is None
    # a plain rerun skips the error row; --retry-errors reruns only it
    assert run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False).executed == 0
    retry = run_sweep(
        spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False, retry_errors=True
    )
    assert retry.executed == 1
    latest = latest_rows(read_rows(tmp_path / "results.csv"))
    assert len(latest) == 4 and all(r["status"] == "ok" for r in latest)


def test_walk_stops_map_to_failed_and_error(tmp_path):
    spec, base = _setup(["solver.max_iter=1,2,3"])
    run_sweep(spec, base, tmp_path, walk_fn=gave_up_walk, jobs=1, progress=False)
    status = {r["params"]["solver.max_iter"]: r for r in read_rows(tmp_path / "results.csv")}
    assert status[1]["status"] == "failed" and "consecutive" in status[1]["error"]
    assert status[2]["status"] == "error" and "SolverError" in status[2]["error"]
    assert status[3]["status"] == "ok"
    assert status[1]["solve_ms_mean"] is not None  # the metrics of a stopped walk are kept


def test_fell_runs_are_marked(tmp_path):
    spec, base = _setup(["horizon.alpha=0.2,0.5"], sets=["horizon.n=10"])
    run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False)
    rows = {r["params"]["horizon.alpha"]: r for r in read_rows(tmp_path / "results.csv")}
    assert rows[0.2]["status"] == "fell" and rows[0.2]["fell"] is True
    assert rows[0.2]["fall_time_s"] == 1.2 and rows[0.2]["fall_reason"] == "base too low"
    assert rows[0.5]["status"] == "ok"


def test_torn_last_line_is_dropped_and_rerun(tmp_path):
    spec, base = _setup(["solver.max_iter=1,2,3"])
    path = tmp_path / "results.csv"
    run_sweep(spec, base, path, walk_fn=fake_walk, jobs=1, progress=False)
    text = path.read_text()
    lines = text.splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1][:-3])  # killed in the middle of a write
    assert len(read_rows(path)) == 2  # readers skip the unterminated row
    with ResultsWriter(path):  # plan_sweep (--dry-run) reads a locked file
        assert len(plan_sweep(spec, base, path)[1]) == 1
    report = run_sweep(spec, base, path, walk_fn=fake_walk, jobs=1, progress=False)
    assert (report.skipped, report.executed) == (2, 1)
    assert len(read_rows(path)) == 3 and path.read_text().endswith("\n")


def test_a_second_writer_is_refused(tmp_path):
    with ResultsWriter(tmp_path / "r.csv"), pytest.raises(ResultsError, match="locked"):
        ResultsWriter(tmp_path / "r.csv")


def test_mixed_grids_and_older_headers_stay_readable(tmp_path):
    path = tmp_path / "results.csv"
    sweeps = ((["solver.max_iter=1,2"], []), (["horizon.alpha=0.3,0.5"], ["horizon.n=10"]))
    for grids, extra in sweeps:
        spec, base = _setup(grids, sets=extra)
        run_sweep(spec, base, path, walk_fn=fake_walk, jobs=1, progress=False)
    rows = read_rows(path)
    assert [r["axes"] for r in rows] == ["solver.max_iter"] * 2 + ["horizon.alpha"] * 2
    old = tmp_path / "old.csv"
    old.write_text(
        "sweep,params,repeat,config_hash,status,legacy\n"
        'x,"{""solver.max_iter"": 3}",0,abc,ok,kept\n'
    )
    (row,) = read_rows(old)
    assert row["params"] == {"solver.max_iter": 3} and row["legacy"] == "kept"
    spec, base = _setup(["solver.max_iter=4"])
    run_sweep(spec, base, old, walk_fn=fake_walk, jobs=1, progress=False)
    rows = read_rows(old)
    assert len(rows) == 2 and rows[1]["status"] == "ok" and rows[1]["legacy"] is None


def test_host_ledger_counts_overlapping_runs(tmp_path):
    now = time.time()
    other = {"pid": os.getpid(), "start": now - 5.0, "end": now - 0.5}
    dead = {"pid": 2**22 + 12345, "start": now - 5.0, "end": None}
    (tmp_path / "other.json").write_text(json.dumps(other))
    (tmp_path / "dead.json").write_text(json.dumps(dead))
    ledger = _HostLedger(str(tmp_path))
    ledger.enter()
    ledger.start = now - 1.0
    assert ledger.leave() == 2  # itself + the run that ended 0.5 s ago; the dead one ignored
    assert not (tmp_path / "dead.json").exists()
    lone = _HostLedger(str(tmp_path / "empty"))
    lone.enter()
    assert lone.leave() == 1


def test_process_pool_prebuilds_each_problem_once_and_marks_sharing(tmp_path, monkeypatch):
    log = tmp_path / "executed.jsonl"
    monkeypatch.setenv("CFMPC_FAKE_LOG", str(log))
    monkeypatch.setenv("CFMPC_FAKE_SLEEP", "0.3")
    spec, base = _setup(["horizon.alpha=0.3,0.5", "solver.max_iter=1,2,3"], sets=["horizon.n=10"])
    built = []
    cache = tmp_path / "cache"
    report = run_sweep(
        spec,
        base,
        tmp_path / "out",
        walk_fn=sweep_fakes.slow_walk,
        jobs=2,
        progress=False,
        prebuild=lambda cfg: built.append(cfg.horizon.alpha),
        cache_dir=cache,
        runs_dir=tmp_path / "ledger",
    )
    assert (report.engine, report.jobs, report.executed, report.prebuilt) == ("process", 2, 6, 2)
    assert sorted(built) == [0.3, 0.5]  # solver.max_iter does not change the compiled problem
    rows = read_rows(tmp_path / "out" / "results.csv")
    assert len(rows) == 6 and len(set(_keys(rows))) == 6
    assert all(r["engine"] == "process" and r["jobs"] == 2 for r in rows)
    shared = Counter(r["shared_workers"] for r in rows)
    assert set(shared) <= {1, 2} and shared[2] >= 2  # runs overlapped on this host
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert {x["cache_dir"] for x in lines} == {str(cache.resolve())}
    assert os.getpid() not in {x["pid"] for x in lines}  # ran in worker processes


def test_unpicklable_walk_is_refused_for_workers(tmp_path):
    spec, base = _setup(["solver.max_iter=1,2"])
    from cfmpc.errors import CfmpcError

    with pytest.raises(CfmpcError, match="module-level"):
        run_sweep(spec, base, tmp_path, walk_fn=lambda cfg: fake_walk(cfg), jobs=2, progress=False)


def test_a_run_that_kills_its_worker_is_an_error_row_and_the_others_finish(tmp_path, monkeypatch):
    monkeypatch.setenv("CFMPC_FAKE_SLEEP", "0.1")
    spec, base = _setup(["solver.max_iter=1:5:1"])
    report = run_sweep(spec, base, tmp_path, walk_fn=sweep_fakes.dying_walk, jobs=2, progress=False)
    assert report.executed == 5
    rows = {r["params"]["solver.max_iter"]: r for r in read_rows(tmp_path / "results.csv")}
    assert sorted(rows) == [1, 2, 3, 4, 5]
    assert rows[2]["status"] == "error" and "worker process died" in rows[2]["error"]
    assert all(rows[i]["status"] == "ok" for i in (1, 3, 4, 5))
