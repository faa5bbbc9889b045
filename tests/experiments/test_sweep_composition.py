"""Composition vs horizon length (issue #13): the presets alpha-fixed-T, horizon-length and
alpha-diagonal, derived keys and conditions, left-out points, the alpha x T grid (run, interrupt,
resume, map)."""

from __future__ import annotations

import json

import pytest
from sweep_fakes import InterruptAfter, fake_walk

from cfmpc.cli import main
from cfmpc.errors import ConfigError
from cfmpc.experiments.sweep import (
    PRESETS,
    SweepInterrupted,
    build_base_config,
    build_spec,
    expand_runs,
    left_out_points,
    plan_sweep,
    run_sweep,
)
from cfmpc.experiments.sweep.aggregate import aggregate, aggregate_cells
from cfmpc.experiments.sweep.expr import EvaluationError, parse_expr
from cfmpc.experiments.sweep.plots import plot_map, plot_results
from cfmpc.experiments.sweep.results import read_rows

T_GRID = [round(0.1 * i, 12) for i in range(1, 13)]  # 0.1 .. 1.2 s: 0.1 leaves out every alpha


def _runs(preset, grids=(), **kw):
    spec = build_spec(preset, list(grids), **kw)
    base = build_base_config(spec, duration=1.0)
    return spec, base, expand_runs(spec, base)


def _executed(log):
    return (
        [json.loads(x)["config_hash"] for x in log.read_text().splitlines()] if log.exists() else []
    )


# --------------------------------------------------------------------------------------------
# The presets
# --------------------------------------------------------------------------------------------


def test_alpha_fixed_T_derives_dt_srb_so_that_T_stays_0_6_s():
    spec, base, tasks = _runs("alpha-fixed-T")
    assert spec.keys == ("horizon.alpha",)
    assert [t.params["horizon.alpha"] for t in tasks] == [round(0.1 * i, 12) for i in range(1, 10)]
    for t in tasks:
        h = t.build_config().horizon
        assert (h.n, h.dt_wb) == (10, 0.02)
        assert abs(h.duration - 0.6) <= 1e-12, (t.params, h.duration)
        assert h.n_wb == t.params["N_wb"] and h.n_srb == t.params["N_srb"]
        assert t.params["T"] == 0.6 and t.params["horizon.dt_srb"] == h.dt_srb
    assert [t.build_config().horizon.dt_srb for t in tasks][4] == 0.1  # the paper's point
    (left,) = left_out_points(spec, base)
    assert left.params["horizon.alpha"] == 1.0 and "no SRB stage" in left.reason


def test_alpha_x_T_grid_keeps_every_T_and_leaves_out_what_cannot_hold_it():
    spec, base, tasks = _runs("alpha-fixed-T", [f"T={','.join(map(str, T_GRID))}"])
    assert spec.name == "alpha-fixed-T+T" and spec.keys == ("horizon.alpha", "T")
    assert len(tasks) == 9 * 11  # alpha 0.1..0.9 x T 0.2..1.2
    for t in tasks:
        h = t.build_config().horizon
        assert abs(h.duration - t.params["T"]) <= 1e-12, (t.params, h.duration)
        assert h.dt_wb == 0.02 and h.dt_srb >= h.dt_wb
    left = left_out_points(spec, base)
    assert len(left) == 9 + 12  # T = 0.1 for alpha < 1 (dt_srb < dt_wb), alpha = 1 for every T
    short = [lo for lo in left if lo.params["horizon.alpha"] < 1]
    assert {lo.params["T"] for lo in short} == {0.1}
    assert all("dt_srb >= horizon.dt_wb fails" in lo.reason for lo in short)
    ran = {(t.params["horizon.alpha"], t.params["T"]) for t in tasks}
    assert not ran & {(lo.params["horizon.alpha"], lo.params["T"]) for lo in left}


def test_T_fixed_holds_for_another_dt_wb_from_set():
    spec = build_spec("alpha-fixed-T")
    base = build_base_config(spec, sets=["horizon.dt_wb=0.03"])
    tasks = expand_runs(spec, base)
    assert tasks and all(t.build_config().horizon.dt_wb == 0.03 for t in tasks)
    assert all(abs(t.build_config().horizon.duration - 0.6) <= 1e-12 for t in tasks)


def test_horizon_length_keeps_alpha_and_the_dt_ratio():
    spec, _, tasks = _runs("horizon-length")
    assert spec.keys == ("T",)
    assert [t.params["T"] for t in tasks] == pytest.approx([0.2 + 0.1 * i for i in range(11)])
    for t in tasks:
        h = t.build_config().horizon
        assert (h.n, h.alpha, h.n_wb, h.n_srb) == (10, 0.5, 5, 5)
        assert h.dt_srb / h.dt_wb == pytest.approx(5.0, abs=1e-12)
        assert abs(h.duration - t.params["T"]) <= 1e-12
    assert tasks[4].build_config().horizon.dt_wb == 0.02  # T = 0.6 s: the paper's steps


def test_alpha_diagonal_is_fig3_with_T_recorded():
    spec, base, tasks = _runs("alpha-diagonal")
    assert len(tasks) == 10 and not left_out_points(spec, base)
    for t in tasks:
        h = t.build_config().horizon
        assert (h.dt_wb, h.dt_srb) == (0.02, 0.1)
        assert t.params["T"] == pytest.approx(h.duration, abs=1e-12)
    assert [t.params["T"] for t in tasks][0] == pytest.approx(0.92)
    assert tasks[-1].build_config().horizon.n_srb == 0 and tasks[-1].params["T"] == 0.2


def test_variables_never_reach_the_config():
    _, base, tasks = _runs("alpha-fixed-T")
    assert all(t.params["T"] == 0.6 for t in tasks)
    assert "T" not in json.dumps(tasks[0].config["horizon"])  # horizon has n/alpha/dt_wb/dt_srb
    with pytest.raises(ConfigError, match=r"--set T: a sweep variable.*--grid T=VALUE"):
        build_base_config(build_spec("alpha-fixed-T"), sets=["T=0.5"])


# --------------------------------------------------------------------------------------------
# Expressions, --derive and --require
# --------------------------------------------------------------------------------------------


def test_expressions_evaluate_and_refuse_everything_else():
    e = parse_expr("(T - N_wb*horizon.dt_wb) / N_srb", "t")
    assert e.names == ("T", "N_wb", "horizon.dt_wb", "N_srb")
    assert e.evaluate({"T": 0.6, "N_wb": 5, "horizon.dt_wb": 0.02, "N_srb": 5}) == 0.1
    assert parse_expr("min(1, 2) + max(3, 4) + abs(-1) + round(2.6)", "t").evaluate({}) == 9
    assert parse_expr("1 < 2 <= 2 and not 3 < 1", "t").evaluate({}) is True
    for bad in ("__import__('os')", "x.y()", "'a'", "[1]", "a if b else c", "lambda: 1", ""):
        with pytest.raises(ConfigError, match="^--derive k: "):
            parse_expr(bad, "--derive k")
    with pytest.raises(EvaluationError, match="division by zero"):
        parse_expr("1 / (a - a)", "t").evaluate({"a": 1.0})
    with pytest.raises(EvaluationError, match="finite real"):
        parse_expr("(-1) ** 0.5", "t").evaluate({})


def test_derive_and_require_from_the_command_line_options():
    spec = build_spec(
        None,
        ["horizon.dt_wb=0.01,0.02,0.03"],
        derived=["horizon.dt_srb=4*horizon.dt_wb", "T=10*horizon.dt_wb"],
        requires=["T < 0.25"],
    )
    base = build_base_config(spec)
    tasks = expand_runs(spec, base)
    assert [t.build_config().horizon.dt_srb for t in tasks] == [0.04, 0.08]
    (left,) = left_out_points(spec, base)
    assert left.params["horizon.dt_wb"] == 0.03
    assert left.reason == "T < 0.25 fails (T = 0.3)"


def test_a_derived_value_without_a_finite_value_leaves_the_point_out():
    spec = build_spec(
        None, ["horizon.alpha=0.5,1.0"], derived=["horizon.dt_srb=0.5 / (1 - horizon.alpha)"]
    )
    base = build_base_config(spec)
    assert [t.params["horizon.alpha"] for t in expand_runs(spec, base)] == [0.5]
    (left,) = left_out_points(spec, base)
    assert left.reason.startswith("horizon.dt_srb = 0.5 / (1 - horizon.alpha): ")
    assert "division by zero" in left.reason


@pytest.mark.parametrize(
    ("preset", "grids", "derived", "requires", "needle"),
    [
        (None, ["T=0.1,0.2"], [], [], "--grid T: not a config key"),
        (None, ["horizon.n=10"], ["horizon.dt_srb=T*2"], [], "unknown sweep variable 'T'"),
        (None, ["horizon.n=10"], ["horizon.dt_sb=1"], [], "--derive: horizon.dt_sb: unknown key"),
        (None, ["horizon.n=10"], ["horizon.dt_srb=horizon.dt_wbb"], [], "horizon.dt_wbb"),
        (None, ["horizon.n=10"], ["horizon.dt_srb"], [], "KEY=EXPRESSION"),
        (None, ["horizon.n=10"], ["horizon.dt_srb=1+"], [], "not an expression"),
        (None, ["horizon.n=10"], ["horizon.n=3"], [], "already swept"),
        (None, ["horizon.n=10"], [], ["horizon.nn > 1"], "horizon.nn"),
        ("alpha-fixed-T", ["horizon.dt_srb=0.1"], [], [], "derived by the sweep"),
        ("alpha-fixed-T", [], ["T=1"], [], "fixed sweep variable"),
        (
            None,
            ["horizon.n=10"],
            ["horizon.dt_wb=horizon.dt_srb/5", "horizon.dt_srb=0.1"],
            [],
            "derived after it",
        ),
    ],
)
def test_bad_derived_specs_name_the_flag(preset, grids, derived, requires, needle):
    with pytest.raises(ConfigError, match=needle):
        build_spec(preset, grids, derived=derived, requires=requires)


def test_a_derive_replaces_the_presets_expression():
    spec = build_spec("horizon-length", derived=["horizon.dt_srb=4*horizon.dt_wb"])
    for t in expand_runs(spec, build_base_config(spec)):
        h = t.build_config().horizon
        assert h.dt_srb == pytest.approx(4 * h.dt_wb, abs=1e-15)  # dt_wb still T / 30


# --------------------------------------------------------------------------------------------
# Running: left-out points recorded and never run; interrupt and resume the grid
# --------------------------------------------------------------------------------------------

_TINY = ["horizon.alpha=0.2,0.5,1.0", "T=0.1,0.3,0.6"]


def test_left_out_points_are_recorded_once_and_never_run(tmp_path, monkeypatch):
    log = tmp_path / "executed.jsonl"
    monkeypatch.setenv("CFMPC_FAKE_LOG", str(log))
    spec = build_spec("alpha-fixed-T", _TINY)
    base = build_base_config(spec, duration=1.0, repeats=2)
    report = run_sweep(spec, base, tmp_path, repeats=2, walk_fn=fake_walk, jobs=1, progress=False)
    assert (report.total, report.executed) == (8, 8)  # (0.2, 0.5) x (0.3, 0.6) x 2 repeats
    assert sorted(lo.label() for lo in report.left_out) == [
        "alpha=0.2 T=0.1",
        "alpha=0.5 T=0.1",
        "alpha=1.0 T=0.1",
        "alpha=1.0 T=0.3",
        "alpha=1.0 T=0.6",
    ]
    rows = read_rows(tmp_path / "results.csv")
    invalid = [r for r in rows if r["status"] == "invalid"]
    assert len(invalid) == 5 and all(r["error"].startswith("left out: ") for r in invalid)
    assert all(r["repeat"] is None and r["solve_ms_mean"] is None for r in invalid)
    executed = _executed(log)
    assert sorted(executed) == sorted(r["config_hash"] for r in rows if r["status"] != "invalid")
    cells = aggregate_cells(rows, "horizon.alpha", "T")
    assert cells[(1.0, 0.6)].n == 0 and cells[(1.0, 0.6)].n_invalid == 1
    assert cells[(0.2, 0.6)].n == 2 and cells[(0.2, 0.6)].n_fell == 2  # fake: alpha < 0.25 falls
    again = run_sweep(spec, base, tmp_path, repeats=2, walk_fn=fake_walk, jobs=1, progress=False)
    assert (again.skipped, again.executed) == (8, 0)
    assert len(read_rows(tmp_path / "results.csv")) == len(rows)  # left-out rows not rewritten


def test_alpha_x_T_grid_resumes_after_an_interrupt(tmp_path, monkeypatch):
    log = tmp_path / "executed.jsonl"
    monkeypatch.setenv("CFMPC_FAKE_LOG", str(log))
    spec = build_spec("alpha-fixed-T", _TINY)
    base = build_base_config(spec, duration=1.0)
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(spec, base, tmp_path, walk_fn=InterruptAfter(2), jobs=1, progress=False)
    assert info.value.report.executed == 2
    first = _executed(log)
    log.unlink()
    _, pending = plan_sweep(spec, base, tmp_path)
    assert len(pending) == 2
    report = run_sweep(spec, base, tmp_path, walk_fn=fake_walk, jobs=1, progress=False)
    assert (report.skipped, report.executed) == (2, 2)
    every = {t.config_hash for t in expand_runs(spec, base)}
    assert sorted(_executed(log)) == sorted(every - set(first))
    rows = read_rows(tmp_path / "results.csv")
    assert sum(r["status"] != "invalid" for r in rows) == 4
    assert sum(r["status"] == "invalid" for r in rows) == 5  # written by the first invocation


def test_cli_prints_left_out_points_and_lists_the_presets(tmp_path, capsys):
    argv = ["sweep", "alpha-fixed-T", *(f"--grid={g}" for g in _TINY), "--out", str(tmp_path)]
    argv += ["--walk", "sweep_fakes:fake_walk", "--jobs", "1", "--duration", "1", "--quiet"]
    assert main([*argv, "--dry-run"]) == 0
    dry = capsys.readouterr().out
    assert "4 runs (4 points x 1 repeats)" in dry and "5 points left out" in dry
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert "alpha=1.0 T=0.6: alpha = 1 has no SRB stage" in out
    assert "alpha=0.5 T=0.1: the SRB step would be shorter than dt_wb" in out
    assert "         1  left out: alpha = 1 has no SRB" in out  # the table's left-out settings
    assert main(["sweep", "--list"]) == 0
    listing = capsys.readouterr().out
    for name in ("alpha-fixed-T", "horizon-length", "alpha-diagonal"):
        assert name in listing and PRESETS[name].description[:30] in listing
    assert "horizon.dt_srb = (T - N_wb*horizon.dt_wb) / N_srb" in listing
    assert main(["sweep", "--grid", "horizon.n=10", "--derive", "horizon.dt_srb=x"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cfmpc sweep: error: --derive horizon.dt_srb") and "\n" not in err


# --------------------------------------------------------------------------------------------
# Figures
# --------------------------------------------------------------------------------------------


def test_presets_aggregate_separately_in_one_file_and_plot(tmp_path):
    path = tmp_path / "both.csv"
    for preset in ("alpha-fixed-T", "alpha-diagonal"):
        spec = build_spec(preset, ["horizon.alpha=0.2,0.5,1.0"])
        base = build_base_config(spec, duration=1.0)
        run_sweep(spec, base, path, walk_fn=fake_walk, jobs=1, progress=False)
    rows = read_rows(path)
    stats = aggregate(rows, "horizon.alpha")
    assert {st.series for st in stats} == {"alpha-fixed-T", "alpha-diagonal"}
    fixed = {st.x: st for st in stats if st.series == "alpha-fixed-T"}
    assert fixed[1.0].n == 0 and fixed[1.0].n_invalid == 1 and fixed[0.5].n == 1
    (png,) = plot_results(rows, tmp_path, ["horizon.alpha"])
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_map_of_the_grid_with_an_overlay(tmp_path, capsys):
    grid, diag = tmp_path / "grid", tmp_path / "diag"
    spec = build_spec("alpha-fixed-T", ["horizon.alpha=0.2,0.5,0.9,1.0", "T=0.1,0.3,0.6,0.9"])
    run_sweep(
        spec, build_base_config(spec, duration=1.0), grid, walk_fn=fake_walk, jobs=1, progress=False
    )
    spec = build_spec("alpha-diagonal")
    run_sweep(
        spec, build_base_config(spec, duration=1.0), diag, walk_fn=fake_walk, jobs=1, progress=False
    )
    rows = read_rows(grid / "results.csv")
    png = plot_map(
        rows, "horizon.alpha", "T", tmp_path / "m.png", [read_rows(diag / "results.csv")]
    )
    assert png is not None and png.stat().st_size > 10_000
    assert plot_map(rows, "horizon.alpha", "nope", tmp_path / "x.png") is None
    argv = ["plot", str(grid / "results.csv"), "--map", "horizon.alpha,T", "--out", str(tmp_path)]
    assert main([*argv, "--overlay", str(diag / "results.csv")]) == 0
    assert capsys.readouterr().out.strip().endswith("map-horizon.alpha-T.png")
    assert main(["plot", str(grid / "results.csv"), "--map", "horizon.alpha"]) == 2
    assert "X_KEY,Y_KEY" in capsys.readouterr().err
    assert main(["plot", str(grid / "results.csv"), "--overlay", str(diag / "results.csv")]) == 2
    assert "only with --map" in capsys.readouterr().err
