"""Fixtures for the robot tests: seeded random MuJoCo states of the robot (heron, from
tests/conftest.py)."""

from __future__ import annotations

import numpy as np
import pytest

from cfmpc.robot import Robot


def random_states(robot: Robot, n: int, seed: int):
    """(qpos, qvel) pairs: any base pose, joints inside their ranges, random velocities."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        qpos = np.empty(robot.mj_model.nq)
        qpos[0:3] = rng.uniform(-1.0, 1.0, 3) + [0.0, 0.0, 1.5]
        quat = rng.normal(size=4)
        qpos[3:7] = quat / np.linalg.norm(quat)
        qpos[7:] = rng.uniform(robot.q_min, robot.q_max)
        qvel = rng.normal(0.0, 1.5, robot.nv)
        yield qpos, qvel


@pytest.fixture
def states(robot: Robot):
    return list(random_states(robot, 15, seed=1234))
