"""`cfmpc bench` on a few recorded states: report structure, split and speedup."""

import json

import numpy as np
import pytest

from cfmpc.cli import main
from cfmpc.config import load_config
from cfmpc.errors import ConfigError
from cfmpc.experiments.bench import RecordedStates, format_report, run_bench, variant_configs
from cfmpc.robot import load_robot


def _standing_states(robot, n=6):
    t = np.arange(n) * 0.01
    q = np.tile(robot.q_stand, (n, 1))
    v = np.zeros((n, robot.nv))
    return RecordedStates(t, q, v, "standing")


def test_variants_share_the_horizon_length():
    cfg = load_config()
    v = variant_configs(cfg)
    h = cfg.horizon
    T = h.n_wb * h.dt_wb + h.n_srb * h.dt_srb
    assert v["wb_only_same_n"].horizon.n == h.n and v["wb_only_same_n"].horizon.n_srb == 0
    same_t = v["wb_only_same_T"].horizon
    assert same_t.n_srb == 0 and same_t.n * same_t.dt_wb == pytest.approx(T)


def test_report_has_the_distribution_split_and_speedup():
    robot = load_robot("heron")
    states = _standing_states(robot)
    rep = run_bench(robot, load_config(), states, variants=["cascade", "wb_only_same_n"])
    for name in ("cascade", "wb_only_same_n"):
        r = rep["variants"][name]
        assert r["ticks"] == len(states.t) - 1  # the cold start is excluded
        assert 0 < r["median_ms"] <= r["p95_ms"] <= r["p99_ms"] <= r["max_ms"]
        split = r["split_median_ms"]
        assert set(split) == {"lin_terms", "refs_params", "acados_lin", "qp", "reg", "glue",
                              "python", "other"}
        # the parts cover the step: only acados time outside lin / QP / reg is not itemised
        parts = sum(r["split_mean_ms"].values())
        assert 0.8 * r["mean_ms"] <= parts <= 1.01 * r["mean_ms"]
    expected = rep["variants"]["wb_only_same_n"]["median_ms"] / rep["variants"]["cascade"][
        "median_ms"]
    assert rep["speedup_vs_wb_only"] == pytest.approx(expected)
    m = rep["machine"]
    assert m["cpu"] and m["logical_cpus"] >= 1 and len(m["load_avg_after"]) == len(m["load_avg"])
    assert m["cpu"] in format_report(rep)
    json.dumps(rep)  # serialisable as written by --json


def test_each_pass_leaves_its_cold_start_out():
    """Every pass starts from a reset controller: each pass's first tick is a cold start
    (tens of HPIPM iterations) and is left out, so passes time the same warm ticks."""
    robot = load_robot("heron")
    states = _standing_states(robot, n=4)
    one = run_bench(robot, load_config(), states, repeats=1, variants=["cascade"])
    three = run_bench(robot, load_config(), states, repeats=3, variants=["cascade"])
    a, b = one["variants"]["cascade"], three["variants"]["cascade"]
    assert a["ticks"] == len(states.t) - 1 and b["ticks"] == 3 * (len(states.t) - 1)
    assert b["hpipm_iters"]["per_qp_max"] == a["hpipm_iters"]["per_qp_max"]


def test_unknown_variant_and_bad_log(tmp_path, capsys):
    robot = load_robot("heron")
    with pytest.raises(ConfigError, match="unknown variant"):
        run_bench(robot, load_config(), _standing_states(robot), variants=["nope"])
    assert main(["bench", "--log", str(tmp_path / "missing")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cfmpc bench: error:")


def test_wb_part_is_the_cascade_without_its_srb_stages():
    cfg = load_config()
    h = cfg.horizon
    part = variant_configs(cfg)["wb_part"].horizon
    assert part.n == part.n_wb == h.n_wb and part.n_srb == 0 and part.dt_wb == h.dt_wb


def test_interleaved_bench_gives_every_variant_the_same_ticks_and_solutions():
    """Interleaving changes only when each controller runs: the HPIPM iterations (the
    solutions) of every variant equal those of the sequential bench."""
    robot = load_robot("heron")
    states = _standing_states(robot, n=4)
    names = ["cascade", "wb_only_same_n", "wb_part"]
    seq = run_bench(robot, load_config(), states, repeats=2, variants=names)
    inter = run_bench(robot, load_config(), states, repeats=2, variants=names, interleave=True)
    assert inter["interleaved"] and not seq["interleaved"]
    for name in names:
        a, b = seq["variants"][name], inter["variants"][name]
        assert a["ticks"] == b["ticks"] == 2 * (len(states.t) - 1)
        assert a["hpipm_iters"] == b["hpipm_iters"]
    med = {n: inter["variants"][n]["median_ms"] for n in names}
    assert inter["srb_part_ms"] == pytest.approx(med["cascade"] - med["wb_part"])
    assert inter["speedup_vs_wb_only_if_srb_free"] == pytest.approx(
        med["wb_only_same_n"] / med["wb_part"])
    text = format_report(inter)
    assert "interleaved" in text and "srb_part_ms" in text


def test_cli_rejects_an_unknown_variant_before_recording(monkeypatch, capsys):
    """The variant names are checked before a walk is recorded (seconds of work)."""
    import cfmpc.experiments.bench as bench

    def no_recording(*_a, **_k):
        raise AssertionError("a walk was recorded for a bench that cannot run")

    monkeypatch.setattr(bench, "record_states", no_recording)
    assert main(["bench", "--variants", "cascade", "nope", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "unknown variant(s) ['nope']" in err and "wb_part" in err
