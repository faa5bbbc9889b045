"""Run logs: errors stop the run and keep the log; the npz + JSON round trip."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from sim_helpers import Scripted, short

from cfmpc.config import to_dict
from cfmpc.sim import LogError, StandController, load_log, simulate
from cfmpc.sim.log import FORMAT


def _check_saved(out, n_ticks: int, outcome: str):
    assert (out / "log.npz").exists() and (out / "meta.json").exists()
    log = load_log(out)
    assert log.n_ticks == n_ticks and log.outcome == outcome
    assert json.loads((out / "meta.json").read_text())["outcome"] == outcome
    return log


def test_nan_state_stops_the_run_and_keeps_the_log(robot, base_cfg, tmp_path):
    def corrupt(model, data, t):
        if t >= 0.03 - 1e-9:
            data.qvel[0] = np.nan

    log = simulate(
        robot, StandController(robot), short(base_cfg, 1.0), out_dir=tmp_path, callbacks=[corrupt]
    )
    assert log.outcome == "error" and "non-finite state" in log.reason
    assert log.t_end == pytest.approx(0.03)
    loaded = _check_saved(tmp_path, 3, "error")
    assert loaded.reason == log.reason
    assert np.isnan(loaded.final_qvel[0])


def test_mujoco_instability_stops_the_run(robot, base_cfg, tmp_path):
    def kick(model, data):  # inside mj_step, in the middle of the third tick's hold
        if data.time >= 0.025 - 1e-9:
            data.qvel[6] = 1e12  # finite, but MuJoCo rejects it (BADQVEL) and resets the data

    mujoco.set_mjcb_control(kick)
    try:
        log = simulate(robot, StandController(robot), short(base_cfg, 1.0), out_dir=tmp_path)
    finally:
        mujoco.set_mjcb_control(None)
    assert log.outcome == "error" and "unstable" in log.reason and "BADQVEL" in log.reason
    _check_saved(tmp_path, 3, "error")


def test_implausible_measured_state_stops_before_the_controller(robot, base_cfg, tmp_path):
    def kick(model, data, t):
        if t >= 0.02 - 1e-9:
            data.qvel[6] = 1e6  # finite, MuJoCo accepts it, no joint moves that fast

    log = simulate(
        robot, StandController(robot), short(base_cfg, 1.0), out_dir=tmp_path, callbacks=[kick]
    )
    assert log.outcome == "error" and "\n" not in log.reason
    assert log.reason.startswith("measured state at tick 2 (t = 0.020 s): joint left_hip_yaw")
    assert "exceeds" in log.reason and "controller was not called" in log.reason
    _check_saved(tmp_path, 2, "error")


def test_controller_exception_stops_the_run_and_keeps_the_log(robot, base_cfg, tmp_path):
    log = simulate(robot, Scripted(robot, raise_at=5), short(base_cfg, 1.0), out_dir=tmp_path)
    assert log.outcome == "error"
    assert log.reason == "controller.step raised RuntimeError: boom at t = 0.050 s"
    loaded = _check_saved(tmp_path, 5, "error")
    assert "RuntimeError: boom" in loaded.meta["traceback"]


def test_non_finite_torque_stops_the_run(robot, base_cfg, tmp_path):
    log = simulate(robot, Scripted(robot, nan_at=2), short(base_cfg, 1.0), out_dir=tmp_path)
    assert log.outcome == "error" and "non-finite tau" in log.reason
    _check_saved(tmp_path, 2, "error")


def test_reset_exception_keeps_an_empty_log(robot, base_cfg, tmp_path):
    class BadReset(StandController):
        def reset(self, t, q, v):
            raise ValueError("no solver")

    log = simulate(robot, BadReset(robot), short(base_cfg, 0.1), out_dir=tmp_path)
    assert log.reason == "controller.reset raised ValueError: no solver"
    loaded = _check_saved(tmp_path, 0, "error")
    assert loaded.q.shape == (0, robot.nq) and loaded.contact_force.shape == (0, 2, 3)


def test_consecutive_failures_stop_the_run(robot, base_cfg):
    cfg = short(base_cfg, 1.0, controller__max_consecutive_failures=3)
    log = simulate(robot, Scripted(robot, fail=True), cfg)
    assert log.outcome == "failed" and "3 consecutive failed solves" in log.reason
    assert log.n_ticks == 3 and not log.ok.any()
    assert list(log.fallback) == ["solver failed"] * 3


def test_round_trip_of_every_field(robot, base_cfg, tmp_path):
    cfg = short(base_cfg, 0.08)
    log = simulate(robot, Scripted(robot), cfg, out_dir=tmp_path, command_line=["cfmpc", "x"])
    loaded = load_log(tmp_path / "log.npz")
    for name in ("t", "q", "v", "qpos", "qvel", "tau_cmd", "tau", "ctrl", "clipped", "t_apply"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(log, name), err_msg=name)
    for name in ("contact_force", "foot_height", "push_force", "solve_s", "step_s", "sqp_iter"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(log, name), err_msg=name)
    for name in ("cost", "status", "ok", "fallback", "contact_plan", "final_qpos", "final_qvel"):
        np.testing.assert_array_equal(getattr(loaded, name), getattr(log, name), err_msg=name)
    assert loaded.q.shape == (8, robot.nq) and loaded.qpos.shape == (8, robot.nq)
    np.testing.assert_allclose(loaded.cost, np.arange(8))
    # predictions: ticks 0, 3, 6 had none -> NaN rows
    x_wb = loaded.predicted["x_wb"]
    assert x_wb.shape == (8, 6, 36)
    assert np.isnan(x_wb[[0, 3, 6]]).all() and (x_wb[1] == 1.0).all() and (x_wb[7] == 7.0).all()
    assert set(loaded.predicted) == {"x_wb", "u_wb"}
    np.testing.assert_allclose(loaded.timing["qp"], [2e-3, 1e-3] * 4)
    assert np.isnan(loaded.timing["lin"][1::2]).all()
    np.testing.assert_array_equal(loaded.contact_plan[:, 0], [True, False] * 4)
    m = loaded.meta
    assert m["format"] == FORMAT and m["robot"] == "heron" and m["command_line"] == ["cfmpc", "x"]
    assert m["config"] == json.loads(json.dumps(to_dict(cfg)))
    assert m["joint_names"] == list(robot.joint_names)
    assert {"mujoco", "numpy", "cfmpc", "python"} <= set(m["versions"])
    assert m["physics_us_per_step"] > 0


def test_load_log_errors(tmp_path):
    with pytest.raises(LogError, match="not found"):
        load_log(tmp_path / "missing")
    (tmp_path / "log.npz").write_text("garbage")
    with pytest.raises(LogError, match="log.npz"):
        load_log(tmp_path)
    np.savez(tmp_path / "other.npz", a=np.zeros(2))
    with pytest.raises(LogError, match="meta_json: missing"):
        load_log(tmp_path / "other.npz")


def test_stacked_per_tick_dicts_mark_missing_and_misshaped_entries_nan():
    from cfmpc.sim.log import _stack_dicts

    rows = [{"a": 1.0, "b": np.arange(3.0), "c": np.ones((2, 2))},
            {"a": 2.0, "b": np.arange(3.0) + 1},
            {"a": np.float64(3.0), "b": np.arange(4.0), "c": np.zeros((2, 2))}]
    out = _stack_dicts(rows)
    np.testing.assert_array_equal(out["a"], [1.0, 2.0, 3.0])
    assert out["b"].shape == (3, 3)
    np.testing.assert_array_equal(out["b"][:2], [[0, 1, 2], [1, 2, 3]])
    assert np.isnan(out["b"][2]).all()  # mis-shaped in the last tick
    assert out["c"].shape == (3, 2, 2)
    assert np.isnan(out["c"][1]).all() and (out["c"][2] == 0).all()  # missing in tick 1
    full = _stack_dicts([{"x": np.full(2, 7.0)}, {"x": np.full(2, 8.0)}])
    assert full["x"].dtype == np.float64 and full["x"].tolist() == [[7, 7], [8, 8]]
