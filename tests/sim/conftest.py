"""Fixtures for the simulation tests: the default config, a control recorder, a walk with a
video (the robot, heron, comes from tests/conftest.py)."""

from __future__ import annotations

from collections.abc import Iterator

import mujoco
import pytest
from sim_helpers import ControlRecorder

from cfmpc.config import Config, load_config
from cfmpc.robot import Robot


@pytest.fixture(scope="session")
def base_cfg() -> Config:
    return load_config()


@pytest.fixture
def control_recorder(robot: Robot) -> Iterator[ControlRecorder]:
    rec = ControlRecorder(0.001, robot.mj_base_body_id)
    mujoco.set_mjcb_control(rec)
    try:
        yield rec
    finally:
        mujoco.set_mjcb_control(None)
