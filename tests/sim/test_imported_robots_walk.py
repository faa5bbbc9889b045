"""The imported robots walk with their robot.toml tuning and nothing else (2 s closed loop)."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.config import load_config
from cfmpc.robot import load_robot
from cfmpc.sim import load_controller_factory
from cfmpc.sim.loop import simulate
from cfmpc.sim.metrics import summarize


@pytest.mark.slow
@pytest.mark.parametrize("name", ["g1", "talos"])
def test_walks_two_seconds_at_the_default_command(name, tmp_path):
    cfg = load_config(overrides={"sim.robot": name, "sim.duration": 2.0})
    robot = load_robot(cfg.sim.robot)
    log = simulate(robot, load_controller_factory()(robot, cfg), cfg, out_dir=tmp_path)
    s = summarize(log, cfg)
    assert not s["fell"], s["reason"]
    assert s["duration_s"] == pytest.approx(2.0)
    assert s["distance_m"] > 0.3  # ~0.3 m/s after 0.1 s of double support
    assert np.all(np.abs(log.q[:, 2] - robot.q_stand[2]) < 0.05)
    assert s["fallbacks"] == 0
