"""Metrics on synthetic logs with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfmpc.sim.log import RunLog
from cfmpc.sim.metrics import summarize

REQUIRED = {
    "fell", "duration_s", "distance_m", "mean_speed_mps", "velocity_rmse_mps", "height_rmse_m",
    "solve_ms", "sqp_iters_mean", "nlp_cost_mean", "fallbacks", "realtime_factor",
    "fall_time_s", "fall_reason", "torque_clipped_ticks", "ticks",
}  # fmt: skip


def synthetic(
    speed: np.ndarray, *, yaw: float, height: float, dt: float = 0.01, **meta: object
) -> RunLog:
    """A log of a base moving at ``speed[i]`` (m/s) along heading ``yaw`` (rad) at ``height``."""
    n = speed.size
    t = dt * np.arange(n)
    heading = np.array([math.cos(yaw), math.sin(yaw)])
    x = np.concatenate([[0.0], np.cumsum(speed) * dt])  # positions at t_0 .. t_n
    qpos = np.zeros((n + 1, 19))
    qpos[:, :2] = 1.0 + x[:, None] * heading  # start away from the origin
    qpos[:, 2] = height
    qpos[:, 3], qpos[:, 6] = math.cos(yaw / 2), math.sin(yaw / 2)
    qvel = np.zeros((n, 18))
    qvel[:, :2] = speed[:, None] * heading
    z = np.zeros(n)
    base_meta: dict[str, object] = {
        "outcome": "completed", "reason": None, "t_end": n * dt, "fall_time_s": None,
        "fall_reason": None, "wall_s": n * dt / 2.0, "target_base_height": 0.70,
        "target_velocity": [0.3, 0.0, 0.0], "period": dt, "fall_band": 0.1,
        "sides": ["left", "right"], "joint_names": [f"j{i}" for i in range(12)],
    }  # fmt: skip
    base_meta.update(meta)
    return RunLog(
        meta=base_meta, t=t, q=np.zeros((n, 19)), v=np.zeros((n, 18)), qpos=qpos[:n],
        qvel=qvel, tau_cmd=np.zeros((n, 12)), tau=np.ones((n, 12)), ctrl=np.ones((n, 12)),
        clipped=np.arange(n) < 2, t_apply=t, contact_force=np.ones((n, 2, 3)),
        foot_height=np.zeros((n, 2)), push_force=np.zeros((n, 3)),
        solve_s=1e-3 * (1.0 + np.arange(n) % 10), step_s=z + 1e-3,
        sqp_iter=np.where(np.arange(n) % 2 == 0, 2, 3), cost=np.arange(n, dtype=float),
        status=np.zeros(n, dtype=int), ok=np.arange(n) >= 3, fallback=np.array([""] * n),
        contact_plan=np.ones((n, 2), dtype=bool), final_qpos=qpos[n], final_qvel=np.zeros(18),
    )  # fmt: skip


def test_known_metrics(base_cfg):
    log = synthetic(np.full(500, 0.25), yaw=0.3, height=0.72)
    s = summarize(log, base_cfg.replace_dotted({"target.base_height": 0.70}))
    assert REQUIRED <= set(s)
    assert s["fell"] is False and s["fall_time_s"] is None and s["ticks"] == 500
    assert s["duration_s"] == pytest.approx(5.0)
    assert s["distance_m"] == pytest.approx(1.25)  # 0.25 m/s for 5 s along the heading
    assert s["mean_speed_mps"] == pytest.approx(0.25)
    assert s["velocity_rmse_mps"] == pytest.approx(0.05)  # target 0.3 m/s, heading frame
    assert s["height_rmse_m"] == pytest.approx(0.02)
    assert s["solve_ms"]["median"] == pytest.approx(5.5)  # 1..10 ms, uniformly
    assert s["solve_ms"]["max"] == pytest.approx(10.0)
    assert s["solve_ms"]["p95"] == pytest.approx(10.0)
    assert s["sqp_iters_mean"] == pytest.approx(2.5)
    assert s["nlp_cost_mean"] == pytest.approx(249.5)
    assert s["fallbacks"] == 3 and s["torque_clipped_ticks"] == 2
    assert s["realtime_factor"] == pytest.approx(2.0)


def test_mean_speed_window_and_lateral_error(base_cfg):
    speed = np.where(np.arange(600) < 300, 0.0, 0.2)  # 6 s: still, then 0.2 m/s
    log = synthetic(speed, yaw=-1.0, height=0.70)
    cfg = base_cfg.replace_dotted({"target.vx": 0.2, "target.vy": 0.1})
    s = summarize(log, cfg)  # target height from the log (the keyframe's)
    assert s["mean_speed_mps"] == pytest.approx(0.2)  # last 3 s only
    assert s["distance_m"] == pytest.approx(0.6)
    err2 = np.where(speed == 0.0, 0.2**2, 0.0) + 0.1**2
    assert s["velocity_rmse_mps"] == pytest.approx(math.sqrt(err2.mean()))
    assert s["height_rmse_m"] == pytest.approx(0.0)
    short = summarize(synthetic(speed[:200] + 0.1, yaw=0.0, height=0.7), cfg)
    assert short["mean_speed_mps"] == pytest.approx(0.1)  # shorter than 3 s: whole run


def test_fallen_and_empty_logs(base_cfg):
    log = synthetic(
        np.full(50, 0.1), yaw=0.0, height=0.7, outcome="fell", reason="x", fall_time_s=0.5,
        fall_reason="base height 0.5 m left the band",
    )  # fmt: skip
    s = summarize(log, base_cfg)
    assert s["fell"] is True and s["fall_time_s"] == 0.5 and "band" in s["fall_reason"]
    empty = synthetic(np.zeros(0), yaw=0.0, height=0.7, t_end=0.0)
    s = summarize(empty, base_cfg)
    assert s["ticks"] == 0 and s["distance_m"] is None and s["solve_ms"]["median"] is None
