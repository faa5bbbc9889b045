"""The robustness suite: bisection, push timing, command profiles, tracking, rounds on the
sweep engine (resumable), the report, `cfmpc robustness` / `cfmpc plot`, and one real
CI-sized run."""

from __future__ import annotations

import dataclasses
import json
import math
import os

import numpy as np
import pytest
from robust_fakes import TERRAIN_LIMITS, fake_scenario_walk, push_limit
from sweep_fakes import TESTS_DIR

from cfmpc.cli import main
from cfmpc.config import load_config
from cfmpc.experiments import robustness as R
from cfmpc.experiments.robustness import rounds
from cfmpc.experiments.robustness import scenarios as robustness_scenarios
from cfmpc.experiments.robustness import suites as robustness_suites
from cfmpc.experiments.sweep.results import read_rows
from cfmpc.gait.schedule import ContactSchedule
from cfmpc.sim.metrics import tracking


@pytest.fixture(autouse=True)
def _own_ledger(tmp_path, monkeypatch):
    """The sweep engine's host ledger in the test's folder (not the machine-wide one)."""
    monkeypatch.setenv("CFMPC_RUNS_DIR", str(tmp_path / "ledger"))


@pytest.fixture(scope="module")
def base():
    return load_config(None, {"controller.realtime": False})


def _err(capsys, prog: str = "cfmpc robustness") -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith(f"{prog}: error: "), err
    return err


# ------------------------------------------------------------------------- pieces


def _bisect(limit: float, start=10.0, cap=60.0, res=1.0) -> list[tuple[float, bool]]:
    hist: list[tuple[float, bool]] = []
    while (nxt := R.bisect_next(hist, start, cap, res)) is not None:
        hist.append((nxt, nxt <= limit))
        assert len(hist) < 20
    return hist


@pytest.mark.parametrize("limit", [0.0, 3.3, 9.99, 10.0, 23.7, 59.5, 75.0])
def test_bisection_brackets_the_limit_to_the_resolution(limit):
    hist = _bisect(limit)
    lo, hi = R.bisect_limit(hist)
    if limit >= 60.0:
        assert (lo, hi) == (60.0, None) and [j for j, _ in hist] == [10, 20, 40, 60]
    else:
        assert lo <= limit < hi and hi - lo <= 1.0
    assert hist[0][0] == 10.0


def test_bisection_handles_a_non_monotonic_outcome():
    # recovered at 30 after falling at 20: the bracket is [10, 20]
    hist = [(10.0, True), (20.0, False), (30.0, True)]
    assert R.bisect_limit(hist) == (10.0, 20.0)
    assert R.bisect_next(hist, 10.0, 60.0, 1.0) == 15.0


@pytest.mark.parametrize("phase", R.PHASES)
def test_pushes_start_at_their_gait_phase(base, phase):
    sched = ContactSchedule.from_config(base.gait)
    t0 = R.push_start(base, phase)
    t1 = t0 + R.PUSH_DURATION
    assert t0 >= R.PUSH_AFTER
    inside = np.linspace(t0 + 1e-6, t1 - 1e-6, 21)
    contact = sched.contact(inside)
    if phase == "ds":
        assert contact.all()
        assert not sched.contact(t0 - 0.01).all()  # it starts at the touchdown
    else:
        stance = 0 if phase.startswith("ss_left") else 1
        assert contact[:, stance].all() and not contact[:, 1 - stance].any()
        edge = t0 - 0.01 if phase.endswith("early") else t1 + 0.01
        assert sched.contact(edge).all()  # early: lift-off at t0; late: touchdown at t1
    with pytest.raises(R.RobustnessError, match="unknown"):
        R.push_start(base, "midair")


def test_command_profile_steps_ramps_and_polls_on_change():
    prof = R.CommandProfile([[0.0, 0, 0, 0, 0], [1.0, 0.4, 0.0, 0.2, 2.0], [5.0, 0, 0.1, 0, 0]])
    assert prof.command(0.5) == (0.0, 0.0, 0.0)
    assert prof.command(2.0) == pytest.approx((0.2, 0.0, 0.1))
    assert prof.command(3.5) == pytest.approx((0.4, 0.0, 0.2))
    assert prof.command(5.0) == (0.0, 0.1, 0.0)
    assert prof.poll(0.0).velocity == (0.0, 0.0, 0.0)
    assert prof.poll(0.01).velocity is None
    assert prof.poll(3.5).velocity == pytest.approx((0.4, 0.0, 0.2))
    with pytest.raises(R.RobustnessError, match="segment"):
        R.CommandProfile([[0.0, 1.0]])


def _synthetic_log(robot, base_cfg):
    """A log whose base moves as written here: vx rises to 0.4 m/s with time constant 0.5 s
    from t = 1 s plus a gait-cycle wobble, yaw rate 0.25 rad/s (commanded 0.3)."""
    from cfmpc.sim import StandController, simulate

    cfg = base_cfg.replace_dotted({"sim.duration": 0.02})
    tpl = simulate(robot, StandController(robot), cfg)
    t = 0.01 * np.arange(1000)
    on = t >= 1.0
    vx = np.where(on, 0.4 * (1.0 - np.exp(-(t - 1.0) / 0.5)), 0.0)
    vx = vx + 0.05 * np.sin(2.0 * np.pi * t / 0.8)
    wz = np.where(on, 0.25, 0.0)
    yaw = np.cumsum(wz) * 0.01
    qpos = np.zeros((t.size, 7))
    qpos[:, 2] = 0.72
    qpos[:, 3], qpos[:, 6] = np.cos(0.5 * yaw), np.sin(0.5 * yaw)
    qvel = np.zeros((t.size, 6))
    qvel[:, 0], qvel[:, 1], qvel[:, 5] = vx * np.cos(yaw), vx * np.sin(yaw), wz
    command = np.where(on[:, None], [0.4, 0.0, 0.3], 0.0)
    return dataclasses.replace(tpl, t=t, qpos=qpos, qvel=qvel, command=command)


def test_tracking_measures_the_base_motion_per_component(base_cfg=None):
    from cfmpc.robot import load_robot

    robot = load_robot("heron")
    log = _synthetic_log(robot, load_config())
    segs = tracking(log, 0.8)
    assert len(segs) == 1  # the first second is too short to count
    s = segs[0]
    assert s["t_start"] == pytest.approx(1.0) and s["command"] == [0.4, 0.0, 0.3]
    np.testing.assert_allclose(s["steady"], [0.4, 0.0, 0.25], atol=1e-3)
    assert s["ok"] == [True, True, False]
    np.testing.assert_allclose(s["tolerance"], [0.04, 0.02, 0.03])
    # 0.4 (1 - exp(-t / 0.5)) is within 10 % after 0.5 ln 10 = 1.15 s; the one-cycle mean
    # window starting there is already inside a bit earlier
    assert 1.15 - 0.8 <= s["settle_s"][0] <= 1.15 and s["settle_s"][1] == 0.0
    assert s["settle_s"][2] is None


# ------------------------------------------------------------------------- runs and report


def _tiny_suite() -> R.Suite:
    full = {s.name: s for s in R.SUITES["full"]().levels}
    levels = (
        dataclasses.replace(full["friction"], levels=(0.8, 0.5, 0.4, 0.3), seeds=2,
                            duration=2.0),
        dataclasses.replace(full["noise"], levels=(1.0, 4.0), seeds=2, duration=2.0),
        dataclasses.replace(full["payload"], levels=(0.85, 1.25, 1.4), seeds=1, duration=2.0),
    )
    pushes = R.PushSet((0.0, 90.0), ("ds", "ss_left_early"), start=10.0, cap=40.0,
                       resolution=2.5)
    step = robustness_suites._step
    commands = (step((0.3, 0.0, 0.4), 6.0), step((-0.2, 0.0, 0.0), 6.0))
    return R.Suite("tiny", "test suite", pushes, levels, commands)


def test_suite_runs_in_rounds_resumes_and_reports(base, tmp_path):
    suite = _tiny_suite()
    counts = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    rows = read_rows(tmp_path / "results.csv")
    assert counts["executed"] == len(rows) == counts["total"] and counts["errors"] == 0
    assert counts["rounds"] >= 4  # pushes need several rounds
    again = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    assert again["executed"] == 0 and again["skipped"] == counts["total"]

    report = R.build_report(suite, base, rows, command="cfmpc robustness (test)")
    pushes = report["families"]["pushes"]
    for e in pushes["table"]:
        true = push_limit(e["direction_deg"], e["phase"])
        assert e["complete"] and e["limit_Ns"] <= true < e["first_fail_Ns"]
        assert e["first_fail_Ns"] - e["limit_Ns"] <= 2.5
        assert e["fall_after_push_s"] is not None
    assert pushes["goal_met"] is False  # 90 deg in single support recovers only 9 N s
    sets = {s["name"]: s for fam in ("contact", "latency", "mismatch")
            for s in report["families"][fam]["sets"]}
    fr = sets["friction"]
    assert [e["rate"] for e in fr["levels"]] == [1.0, 1.0, 0.0, 0.0]
    assert (fr["limit_below"], fr["first_fail_below"], fr["goal_met"]) == (0.5, 0.4, True)
    assert fr["levels"][2]["fall_times_s"] == [pytest.approx(1.2)] * 2
    noise = sets["noise"]
    assert [e["rate"] for e in noise["levels"]] == [1.0, 0.5]  # seed 1 fails at 4x
    assert (noise["limit_above"], noise["first_fail_above"]) == (1.0, 4.0)
    pay = sets["payload"]
    assert (pay["limit_below"], pay["limit_above"], pay["first_fail_above"]) == (0.85, 1.25, 1.4)
    assert pay["goal_met"] is True
    cmds = report["families"]["commands"]
    assert cmds["all_tracked"] is False and cmds["all_succeeded"] is False
    goals = {g["goal"]: g for g in report["goals"]}
    assert any("wz +0.200 vs +0.40" in g["measured"] for g in goals.values())
    assert any("fell: step -0.2" in g["measured"] for g in goals.values())

    files = R.write_report(report, tmp_path)
    names = sorted(p.name for p in files)
    assert names == sorted(["report.json", "report.md", "pushes_polar.png", "contact.png",
                            "latency.png", "mismatch.png", "commands.png"])
    md = (tmp_path / "report.md").read_text()
    assert "| ds | 20 (22.5, " in md and "**goal missed**" not in md.split("## Contact")[1][:600]
    assert R.load_report(tmp_path)["families"]["pushes"]["table"] == pushes["table"]


def test_a_changed_scenario_definition_is_a_new_run_and_the_old_rows_drop_out(
    base, tmp_path, monkeypatch
):
    suite = R.select(_tiny_suite(), sets=["friction", "payload", "push"])
    ledger = tmp_path / "ledger"
    first = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=ledger)
    original = robustness_scenarios._perturbation_of

    def heavier(key, level, seed):  # friction runs now also carry joint damping
        p = original(key, level, seed)
        if key == "friction":
            p["joint_damping"] = 0.1
        return p

    monkeypatch.setattr(robustness_scenarios, "_perturbation_of", heavier)
    again = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=ledger)
    assert again["executed"] == 8  # 4 friction levels x 2 seeds; payload and pushes kept
    rows = read_rows(tmp_path / "results.csv")
    assert len(rows) == first["executed"] + 8
    report = R.build_report(suite, base, rows)
    fr = report["families"]["contact"]["sets"][0]
    assert [e["runs"] for e in fr["levels"]] == [2, 2, 2, 2]  # the stale rows are not counted
    assert report["runs"] == first["executed"]


def test_crashed_runs_are_rows_and_the_report_still_comes(base, tmp_path, capsys):
    from robust_fakes import crashing_scenario_walk

    suite = R.select(_tiny_suite(), families=["contact"])
    counts = R.run_suite(suite, base, tmp_path, walk_fn=crashing_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    assert counts["errors"] == 8
    report = R.build_report(suite, base, read_rows(tmp_path / "results.csv"))
    fr = report["families"]["contact"]["sets"][0]
    assert all(e["errors"] == 2 and e["rate"] is None for e in fr["levels"])
    assert report["errors"] == 8 and "RuntimeError: boom" in report["error_examples"][0]
    again = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        retry_errors=True, runs_dir=tmp_path / "ledger")
    assert again["executed"] == 8


def _terrain_suite() -> R.Suite:
    full = {t.name: t for t in R.SUITES["full"]().terrain}
    terrain = (
        dataclasses.replace(full["slope_up"], duration=2.0),
        dataclasses.replace(full["slope_down"], duration=2.0),
        dataclasses.replace(full["stairs_up"], seeds=2, duration=2.0, run_cm=30.0),
        dataclasses.replace(full["rough"], seeds=1, duration=2.0),
    )
    return R.Suite("terrain", "test suite", None, (), (), terrain)


def test_terrain_specs_of_the_suite_place_the_feature_per_run():
    full = {t.name: t for t in R.SUITES["full"]().terrain}
    assert set(full) == {"slope_up", "slope_down", "step_up", "step_down", "stairs_up",
                         "stairs_down", "rough"}
    assert R.terrain_spec(full["slope_up"], 2.5, 0) == "slope:2.5,0.3"
    assert R.terrain_spec(full["slope_down"], 2.5, 1) == "slope:-2.5,0.36"
    assert R.terrain_spec(full["step_down"], 3.0, 2) == "step:-3.0,0.42"
    assert R.terrain_spec(full["stairs_down"], 4.0, 0) == "stairs:-4.0,25.0,6,0.3"
    assert R.terrain_spec(full["rough"], 1.5, 2) == "rough:1.5,0.5,2"
    for t in full.values():  # every spec of the suite parses, and its scene is not flat
        from cfmpc.terrain import Terrain

        assert not Terrain((R.terrain_spec(t, t.start, 2),)).flat


def test_terrain_limits_are_bisected_over_every_start_place(base, tmp_path):
    suite = _terrain_suite()
    counts = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    rows = read_rows(tmp_path / "results.csv")
    assert counts["executed"] == len(rows) == counts["total"] and counts["rounds"] >= 4
    for r in rows:  # each run walks its own start place, the plant gets the spec
        scen = r["params"]
        assert scen["family"] == "contact" and r["repeat"] in range(3)
    report = R.build_report(suite, base, rows)
    limits = {t["name"]: t for t in report["families"]["contact"]["limits"]}
    assert report["families"]["contact"]["sets"] == []
    for name in ("slope_up", "stairs_up", "rough"):
        t, true = limits[name], TERRAIN_LIMITS[name]
        assert t["complete"] and t["limit"] <= true < t["first_fail"], t
        assert t["first_fail"] - t["limit"] <= next(
            x.resolution for x in suite.terrain if x.name == name) + 1e-9
    # slope_down: the third start place falls above 4 deg, the other two only above 5.5
    down = limits["slope_down"]
    assert (down["limit"], down["first_fail"]) == (4.0, 4.5)
    assert down["fall_times_s"] == [pytest.approx(1.2)]  # one of the three runs at 4.5 fell
    sizes = {s for s, _ in down["tried"]}
    assert down["runs"] == 3 * len(sizes)
    assert limits["stairs_up"]["runs"] == 2 * len(limits["stairs_up"]["tried"])
    assert limits["stairs_up"]["example_spec"].startswith("stairs:5.0,30.0,6,")
    goals = {g["goal"]: g for g in report["goals"]}
    assert goals["slope up of 5 deg walked blind (2 s, 3 start places)"]["met"] is False
    assert goals["rough of 1.5 cm walked blind (2 s, 1 start place)"]["met"] is True
    again = R.run_suite(suite, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    assert again["executed"] == 0 and again["skipped"] == counts["total"]
    # a changed definition (the stairs' run) is new runs; the old rows drop out
    wider = R.Suite("terrain", "test suite", None, (), (), tuple(
        dataclasses.replace(t, run_cm=35.0) if t.name == "stairs_up" else t
        for t in suite.terrain))
    third = R.run_suite(wider, base, tmp_path, walk_fn=fake_scenario_walk, progress=False,
                        runs_dir=tmp_path / "ledger")
    assert third["executed"] == limits["stairs_up"]["runs"]
    rep = R.build_report(wider, base, read_rows(tmp_path / "results.csv"))
    st = next(t for t in rep["families"]["contact"]["limits"] if t["name"] == "stairs_up")
    assert st["runs"] == limits["stairs_up"]["runs"] and st["example_spec"].count("35.0") == 1
    files = R.write_report(report, tmp_path)
    assert sorted(p.name for p in files) == ["report.json", "report.md", "terrain_limits.png"]
    md = (tmp_path / "report.md").read_text()
    assert "### Terrain limits" in md and "| slope_down | 4 deg (fails at 4.5 deg) | 1.20 |" in md


def test_an_unfinished_terrain_size_waits_for_its_runs(base):
    t = dataclasses.replace(_terrain_suite().terrain[0], seeds=3)
    suite = R.Suite("t", "test", None, (), (), (t,))
    b = robustness_scenarios.TaskBuilder(suite, base)
    first = R.plan_round(suite, base, [])
    assert [task.params["size"] for task in first] == [1.0, 1.0, 1.0]
    assert len({task.scenario["spec"] for task in first}) == 3
    row = {"params": first[0].params, "repeat": 0, "config_hash": first[0].config_hash,
           "base_hash": b.base_hash, "status": "ok", "extra": {"success": True}}
    assert [task.key for task in R.plan_round(suite, base, [row])] == [x.key for x in first]
    rows = [dict(row, params=x.params, repeat=x.repeat, config_hash=x.config_hash)
            for x in first]
    nxt = R.plan_round(suite, base, rows)
    assert sorted({task.params["size"] for task in nxt}) == [1.0, 2.0]  # doubled
    assert rounds.terrain_history(rounds.terrain_runs(t, rows), 3) == [(1.0, True)]
    assert rounds.terrain_history(rounds.terrain_runs(t, rows[:2]), 3) == []


def test_select_reduces_a_suite():
    full = R.SUITES["full"]()
    small = R.select(full, families=["pushes", "contact"], seeds=1, directions=4,
                     phases=["ds"])
    assert small.commands == () and {s.family for s in small.levels} == {"contact"}
    assert all(s.seeds == 1 for s in small.levels)
    assert small.pushes.directions == (0.0, 90.0, 180.0, 270.0) and small.pushes.phases == ("ds",)
    only = R.select(full, sets=["friction", "commands"])
    assert [s.name for s in only.levels] == ["friction"] and only.pushes is None
    assert len(only.commands) == len(full.commands) and only.terrain == ()
    assert {t.name for t in small.terrain} == {t.name for t in full.terrain}
    assert all(t.seeds == 1 for t in small.terrain)
    slope = R.select(full, sets=["slope_up"])
    assert [t.name for t in slope.terrain] == ["slope_up"] and slope.levels == ()


# ------------------------------------------------------------------------- command line


def _cli(tmp_path, *extra: str) -> list[str]:
    return ["robustness", "--walk", "robust_fakes:fake_scenario_walk", "--out", str(tmp_path),
            "--quiet", *extra]


def test_cli_quick_suite_with_a_stand_in_walk_then_plot(tmp_path, capsys):
    assert main(_cli(tmp_path, "--suite", "quick")) == 0
    out = capsys.readouterr().out
    assert "goal MISSED: pushes of 10 N s" in out and "report: " in out
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["suite"] == "quick" and report["command"].startswith("cfmpc robustness")
    for png in (tmp_path / "plots").glob("*.png"):
        png.unlink()
    assert main(["plot", str(tmp_path)]) == 0
    printed = capsys.readouterr().out.split()
    assert len(printed) == 6 and all(os.path.exists(p) for p in printed)
    limits = report["families"]["contact"]["limits"]
    assert [(t["name"], t["runs"], t["tried"]) for t in limits] == [("rough", 1, [[1.5, True]])]
    assert main(_cli(tmp_path, "--suite", "quick", "--dry-run")) == 0
    assert "0 to run" in capsys.readouterr().out


def test_cli_dry_run_lists_the_first_round(tmp_path, capsys):
    assert main(_cli(tmp_path, "--suite", "full", "--family", "latency", "--seeds", "1",
                     "--dry-run")) == 0
    text = capsys.readouterr().out
    assert "16 runs planned now, 16 to run" in text and "set=state_delay level=40.0" in text
    assert main(_cli(tmp_path, "--suite", "full", "--family", "contact", "--only", "stairs_down",
                     "--dry-run")) == 0
    text = capsys.readouterr().out
    assert "3 runs planned now, 3 to run" in text
    assert "family=contact set=stairs_down size=2.0" in text and "seed 2 20 s" in text


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--suite", "huge"], "--suite huge: unknown suite; known: quick, full"),
        (["--family", "weather"], "--family weather: unknown family"),
        (["--only", "gravity"], "--only gravity: no such set in suite 'quick'"),
        (["--seeds", "0"], "--seeds: must be >= 1"),
        (["--directions", "0"], "--directions: must be >= 1"),
        (["--phase", "ds,flight"], "--phase flight: unknown phase"),
        (["--jobs", "0"], "--jobs: must be >= 1"),
        (["--set", "sim.duration=3"], "--set sim.duration: the suite sets it per scenario"),
        (["--set", "horizon.alfa=0.5"], "horizon.alfa: unknown key"),
        (["--set", "horizon.alpha=0.35"], "horizon.alpha"),
        (["--config", "/nonexistent/x.toml"], "config file not found"),
        (["--robot", "no_such_robot"], "no_such_robot"),
        (["--walk", "no_module_xyz:f"], "--walk no_module_xyz:f"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, extra, needle):
    assert main(_cli(tmp_path / "o", *extra)) == 2
    assert needle in _err(capsys)


def test_cli_unwritable_out_and_bad_reports_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(_cli(blocker / "sub", "--suite", "quick")) == 2
    assert f"--out {blocker / 'sub'}: cannot write there" in _err(capsys)
    bad = tmp_path / "report.json"
    bad.write_text(json.dumps({"format": "something-else"}))
    assert main(["plot", str(bad)]) == 2
    assert "report.json: format: expected 'cfmpc-robustness/1'" in _err(capsys, "cfmpc plot")
    bad.write_text("{not json")
    assert main(["plot", str(bad)]) == 2
    assert "cannot read the robustness report" in _err(capsys, "cfmpc plot")


@pytest.mark.slow
def test_cli_ray_local(tmp_path, monkeypatch, capsys):
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'cfmpc[ray]')")
    monkeypatch.setenv("PYTHONPATH",
                       os.pathsep.join([str(TESTS_DIR), os.environ.get("PYTHONPATH", "")]))
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    argv = _cli(tmp_path, "--suite", "quick", "--only", "friction", "--only", "payload",
                "--ray", "local", "--jobs", "1")
    assert main(argv) == 0
    rows = read_rows(tmp_path / "results.csv")
    assert len(rows) == 3 and all(r["engine"] == "ray" for r in rows)
    assert "goal met: friction down to 0.5" in capsys.readouterr().out


# ------------------------------------------------------------------------- the real thing


@pytest.mark.slow
def test_real_quick_subset_ci_sized(tmp_path, capsys):
    """`cfmpc robustness --suite quick` reduced to a friction level and one push direction:
    the real controller on the perturbed plant, the report written."""
    argv = ["robustness", "--suite", "quick", "--only", "friction", "--only", "push",
            "--directions", "1", "--out", str(tmp_path), "--quiet", "--jobs", "1"]
    assert main(argv) == 0
    report = R.load_report(tmp_path)
    fr = report["families"]["contact"]["sets"][0]
    assert fr["name"] == "friction" and fr["levels"][0]["runs"] == 1
    assert fr["goal_met"] is True, fr["levels"][0]["reasons"]  # friction 0.5 walks
    push = report["families"]["pushes"]["table"]
    assert len(push) == 1 and push[0]["complete"] and push[0]["runs"] in (1, 2)
    assert push[0]["limit_Ns"] in (0.0, 10.0, 20.0)
    rows = read_rows(tmp_path / "results.csv")
    assert all(r["extra"]["mass_kg"] == pytest.approx(22.0) for r in rows)
    assert all(math.isfinite(r["solve_ms_mean"]) for r in rows)
    assert (tmp_path / "report.md").read_text().startswith("# Robustness: suite `quick`")
