"""`cfmpc sweep` and `cfmpc plot`: end to end with a stand-in walk, one-line errors, exit codes."""

from __future__ import annotations

import pytest

from cfmpc.cli import main
from cfmpc.experiments.sweep.results import read_rows


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err
    return err


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["sweep", "nope"], "unknown preset 'nope'"),
        (
            ["sweep", "--grid", "solver.max_itr=1,2"],
            "--grid: solver.max_itr: unknown key (did you mean 'solver.max_iter'?)",
        ),
        (["sweep", "--grid", "horizon.alpha=0.15"], "horizon.alpha"),
        (["sweep"], "nothing to sweep"),
        (["sweep", "sqp-iters", "--set", "solver.max_iter=3"], "--set solver.max_iter"),
        (["sweep", "alpha", "--repeats", "0"], "--repeats"),
        (["sweep", "alpha", "--jobs", "0", "--walk", "sweep_fakes:fake_walk"], "--jobs"),
        (["sweep", "alpha", "--walk", "nomodule_xyz:f"], "--walk nomodule_xyz:f"),
        (["sweep", "alpha", "--config", "/nonexistent.toml"], "config file not found"),
        (["plot", "/nonexistent/results.csv"], "results file not found"),
    ],
)
def test_cli_errors_are_one_line_exit_2(argv, needle, capsys, tmp_path):
    assert main([*argv, "--out", str(tmp_path)] if argv[0] == "sweep" else argv) == 2
    err = _err(capsys)
    assert err.startswith(f"cfmpc {argv[0]}: error: ") and needle in err


def test_cli_sweep_then_plot(tmp_path, capsys):
    out = tmp_path / "s"
    argv = [
        "sweep",
        "sqp-iters",
        "--grid",
        "solver.max_iter=1:4:1",
        "--repeats",
        "2",
        "--walk",
        "sweep_fakes:fake_walk",
        "--jobs",
        "1",
        "--duration",
        "1",
        "--vx",
        "0.2",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "8 runs: 0 already done, 8 run (8 ok)" in text and "cfmpc plot" in text
    rows = read_rows(out / "results.csv")
    assert len(rows) == 8 and {r["sweep"] for r in rows} == {"sqp-iters"}
    assert main([*argv, "--dry-run"]) == 0
    assert "8 already in" in capsys.readouterr().out
    assert main(argv) == 0
    assert "8 already done, 0 run" in capsys.readouterr().out
    assert main(["plot", str(out / "results.csv"), "--out", str(tmp_path / "fig")]) == 0
    printed = capsys.readouterr().out.split()
    assert [p.rsplit("/", 1)[-1] for p in printed] == ["solver.max_iter.png"]
    assert main(["plot", str(out / "results.csv"), "--key", "horizon.alpha"]) == 2
    assert "not swept here" in _err(capsys)


def test_cli_crashed_runs_exit_1_and_interrupt_exits_130(tmp_path, capsys):
    base = ["sweep", "--grid", "solver.max_iter=6:8:1", "--jobs", "1", "--quiet"]
    assert main([*base, "--walk", "sweep_fakes:crashing_walk", "--out", str(tmp_path / "a")]) == 1
    assert "1 runs crashed" in capsys.readouterr().out
    rc = main([*base, "--walk", "sweep_fakes:interrupting_walk", "--out", str(tmp_path / "b")])
    assert rc == 130
    assert "rerun the same command to resume" in capsys.readouterr().err


def test_cli_list_presets(capsys):
    assert main(["sweep", "--list"]) == 0
    out = capsys.readouterr().out
    assert "sqp-iters" in out and "alpha" in out and "dt" in out
