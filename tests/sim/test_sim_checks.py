"""Why a run stops (cfmpc.sim.checks): each check ends the run with its outcome and one line,
and the log of the ticks so far is kept."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from sim_helpers import Scripted, short

from cfmpc.sim import StandController, initial_state, load_log, simulate, target_base_height
from cfmpc.sim.checks import FALL_BAND, fall_reason, unstable_warning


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


def test_unstable_warning_names_the_first_bad_warning(robot):
    d = mujoco.MjData(robot.mj_model)
    assert unstable_warning(d) is None
    d.warning[int(mujoco.mjtWarning.mjWARN_CONTACTFULL)].number = 1  # not an instability
    assert unstable_warning(d) is None
    d.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 2
    assert unstable_warning(d) == "BADQACC"
    d.warning[int(mujoco.mjtWarning.mjWARN_BADQPOS)].number = 1
    assert unstable_warning(d) == "BADQPOS"


def test_fall_reason_judges_the_height_band_and_foreign_contacts(robot, base_cfg):
    model = robot.mj_model
    d, _ = initial_state(robot, model, base_cfg)
    h = target_base_height(robot, base_cfg)
    ground, feet = frozenset({robot.mj_floor_geom_id}), [robot.mj_foot_geom_ids[s]
                                                         for s in robot.sides]
    assert fall_reason(model, d, 0.0, h, FALL_BAND, ground, feet) is None
    low = fall_reason(model, d, 0.0, h + FALL_BAND + 0.01, FALL_BAND, ground, feet)
    assert low is not None and low.startswith("base height") and "above the ground" not in low
    raised = fall_reason(model, d, 0.2, h, FALL_BAND, ground, feet)  # ground 0.2 m higher
    assert raised is not None and "above the ground" in raised
    assert "touched the floor" in fall_reason(model, d, 0.0, h, FALL_BAND, ground, feet[:1])
