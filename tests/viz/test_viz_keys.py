"""Viewer keyboard commands through their command interface."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cfmpc.sim.types import SimError
from cfmpc.viz.keys import KEYS, KeyCommands


def test_keys_change_the_command_within_bounds():
    k = KeyCommands(0.3, 0.0, 0.0, dv=0.05, dw=0.1, v_max=0.4, w_max=0.15)
    assert k.press(KEYS["up"]) == "vx +" and k.command == (0.35, 0.0, 0.0)
    k.press(KEYS["up"])
    k.press(KEYS["up"])
    assert k.command[0] == 0.4  # clipped at v_max
    k.press(KEYS["down"])
    k.press(KEYS["page_up"])
    k.press(KEYS["left"])
    k.press(KEYS["left"])
    assert k.command == (0.35, 0.05, 0.15)
    k.press(KEYS["right"])
    k.press(KEYS["page_down"])
    k.press(KEYS["page_down"])
    assert k.command == (0.35, -0.05, 0.05)
    assert k.press(ord("A")) is None and k.command == (0.35, -0.05, 0.05)


def test_poll_sends_changes_once_and_consumes_requests():
    k = KeyCommands(0.3, 0.0, 0.0)
    first = k.poll(0.0)
    assert first.velocity == (0.3, 0.0, 0.0) and not first.pushes and not first.reset
    assert k.poll(0.01).velocity is None  # unchanged
    k.change_velocity(dwz=0.2)
    assert k.poll(0.02).velocity == (0.3, 0.0, 0.2)
    k.press(KEYS["enter"])
    k.press(KEYS["f9"])
    cmd = k.poll(0.5, yaw=0.0)
    assert cmd.reset and len(cmd.pushes) == 1
    p = cmd.pushes[0]
    assert p.start == 0.5 and p.duration == pytest.approx(0.1)
    np.testing.assert_allclose(p.force, [60.0, 0.0, 0.0])
    again = k.poll(0.51)
    assert not again.reset and not again.pushes and again.velocity is None


def test_push_direction_and_size_follow_the_heading():
    k = KeyCommands(push_size=50.0, push_step=10.0, push_max=70.0)
    k.press(KEYS["home"])
    k.press(KEYS["home"])  # 90 deg: to the left of the robot
    assert k.push_angle == 90.0
    k.press(KEYS["insert"])
    k.press(KEYS["insert"])
    k.press(KEYS["insert"])
    assert k.push_size == 70.0  # clipped at push_max
    np.testing.assert_allclose(k.push_force(yaw=0.0), [0.0, 70.0, 0.0], atol=1e-12)
    # heading pi/2 (facing +y): "left" is -x in the world
    np.testing.assert_allclose(k.push_force(yaw=math.pi / 2), [-70.0, 0.0, 0.0], atol=1e-12)
    k.press(KEYS["end"])
    k.press(KEYS["end"])
    k.press(KEYS["end"])
    assert k.push_angle == 315.0
    for _ in range(8):
        k.press(KEYS["delete"])
    assert k.push_size == 0.0
    k.request_push()
    assert k.poll(1.0).pushes == ()  # a zero push is no push
    assert "push 0 N at 315 deg" in k.status()


def test_pause_toggles_and_shows():
    k = KeyCommands()
    assert not k.paused and "PAUSED" not in k.status()
    k.press(KEYS["space"])
    assert k.paused and "PAUSED" in k.status()
    k.toggle_pause()
    assert not k.paused
    keys, actions = k.help()
    assert keys.count("\n") == actions.count("\n") == 7


def test_bad_key_settings_are_refused():
    with pytest.raises(SimError, match="dv"):
        KeyCommands(dv=0.0)
    with pytest.raises(SimError, match="not finite"):
        KeyCommands().set_velocity(math.nan, 0.0, 0.0)
