"""Sweep figures (paper Figs. 2-4 style) and the statistics behind them."""

from __future__ import annotations

import pytest
from sweep_fakes import fake_walk

from cfmpc.experiments.sweep import build_base_config, build_spec, run_sweep
from cfmpc.experiments.sweep.aggregate import aggregate, swept_keys
from cfmpc.experiments.sweep.plots import plot_results
from cfmpc.experiments.sweep.results import read_rows


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """One file with three sweeps: sqp-iters and alpha (2 repeats) and a coarse dt grid."""
    path = tmp_path_factory.mktemp("sweeps") / "results.csv"
    for preset, grids, repeats in (
        ("sqp-iters", [], 2),
        ("alpha", [], 2),
        ("dt", ["horizon.dt_wb=0.010:0.040:0.006"], 1),
    ):
        spec = build_spec(preset, grids)
        base = build_base_config(spec, duration=1.0, repeats=repeats)
        run_sweep(spec, base, path, repeats=repeats, walk_fn=fake_walk, jobs=1, progress=False)
    return path


def test_aggregate_means_stds_realtime_and_falls(results):
    rows = read_rows(results)
    assert swept_keys(rows) == ["solver.max_iter", "horizon.alpha", "horizon.dt_wb"]
    iters = aggregate(rows, "solver.max_iter")
    assert [st.x for st in iters] == list(range(1, 11))
    assert all(st.n == 2 and st.n_error == 0 for st in iters)
    one = iters[0]
    solves = [r["solve_ms_mean"] for r in rows if r["params"].get("solver.max_iter") == 1]
    assert one.mean["solve_ms_mean"] == pytest.approx(sum(solves) / 2)
    assert one.std["solve_ms_mean"] == pytest.approx(abs(solves[0] - solves[1]) / 2**0.5)
    # solve = 2.5 it + 2 (+- 0.2): real-time capable (< 10 ms) up to 3 iterations
    assert [st.realtime_capable for st in iters] == [True] * 3 + [False] * 7
    alpha = aggregate(rows, "horizon.alpha")
    assert [st.fell for st in alpha] == [True, True] + [False] * 7
    dt = aggregate(rows, "horizon.dt_wb")
    assert [st.fell for st in dt] == [True, False, False, False, False, False]


def test_plot_writes_one_png_per_swept_key(results, tmp_path):
    paths = plot_results(results, tmp_path)
    names = sorted(p.name for p in paths)
    assert names == ["horizon.alpha.png", "horizon.dt_wb.png", "solver.max_iter.png"]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000
    only = plot_results(read_rows(results), tmp_path / "one", keys=["horizon.alpha"])
    assert [p.name for p in only] == ["horizon.alpha.png"]
