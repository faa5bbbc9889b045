"""Run logs: the npz + JSON round trip, load errors, per-tick dicts with gaps."""

from __future__ import annotations

import json

import numpy as np
import pytest
from sim_helpers import Scripted, short

from cfmpc.config import to_dict
from cfmpc.sim import LogError, load_log, simulate
from cfmpc.sim.log import FORMAT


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
