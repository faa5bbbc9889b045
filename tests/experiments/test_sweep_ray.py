"""The Ray engine on a local Ray instance (``--ray local``); skipped without Ray."""

from __future__ import annotations

import os

import pytest
from sweep_fakes import TESTS_DIR, fake_walk

from cfmpc.experiments.sweep import build_base_config, build_spec, run_sweep
from cfmpc.experiments.sweep.results import read_rows

pytestmark = pytest.mark.slow  # starts a local Ray instance

ray = pytest.importorskip(
    "ray", reason="Ray is not installed (pip install 'cfmpc[ray]' to run the Ray engine test)"
)


def test_ray_local_runs_every_task_and_resumes(tmp_path, monkeypatch):
    # Ray workers import the stand-in walk by name: put its folder on their PYTHONPATH.
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")])
    )
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    spec = build_spec(None, ["solver.max_iter=1,2,3"])
    base = build_base_config(spec, duration=1.0)
    cache = tmp_path / "cache"
    report = run_sweep(
        spec,
        base,
        tmp_path,
        walk_fn=fake_walk,
        ray_address="local",
        jobs=1,
        progress=False,
        cache_dir=cache,
        runs_dir=tmp_path / "ledger",
    )
    assert not ray.is_initialized()  # the instance the sweep started is shut down
    assert (report.engine, report.executed, report.errors) == ("ray", 3, 0)
    rows = read_rows(tmp_path / "results.csv")
    assert sorted(r["params"]["solver.max_iter"] for r in rows) == [1, 2, 3]
    assert all(r["engine"] == "ray" and r["status"] == "ok" for r in rows)
    assert all(r["shared_workers"] == 1 for r in rows)  # one CPU: runs never overlapped
    again = run_sweep(
        spec, base, tmp_path, walk_fn=fake_walk, ray_address="local", jobs=1, progress=False
    )
    assert (again.skipped, again.executed) == (3, 0)
