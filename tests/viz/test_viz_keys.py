"""Viewer keyboard commands through their command interface, and the interactive viewer in a
closed loop with a stand-in window (no display needed)."""

from __future__ import annotations

import contextlib
import math

import mujoco
import numpy as np
import pytest

from cfmpc.sim import StandController, simulate
from cfmpc.sim.types import SimError
from cfmpc.viz.keys import KEYS, KeyCommands
from cfmpc.viz.viewer import InteractiveViewer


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


class Commanded(StandController):
    def __init__(self, robot) -> None:
        super().__init__(robot)
        self.commands: list[tuple[float, float, float]] = []
        self.resets: list[float] = []

    def set_command(self, vx: float, vy: float, wz: float) -> None:
        self.commands.append((vx, vy, wz))

    def reset(self, t, q, v) -> None:
        self.resets.append(t)


class FakeWindow:
    """Stands in for mujoco.viewer's passive handle; presses keys at given sync counts."""

    def __init__(self, model, data, key_callback, script) -> None:
        self.user_scn = mujoco.MjvScene(model, maxgeom=1000)
        self.press, self.script = key_callback, script
        self.syncs, self.texts, self.running, self.ngeom = 0, [], True, []

    def lock(self):
        return contextlib.nullcontext()

    def sync(self) -> None:
        self.syncs += 1
        self.ngeom.append(self.user_scn.ngeom)
        for key in self.script.pop(self.syncs, []):
            self.press(key)

    def is_running(self) -> bool:
        return self.running

    def set_texts(self, texts) -> None:
        self.texts = texts

    def close(self) -> None:
        self.running = False


def test_interactive_viewer_drives_the_loop(robot, base_cfg):
    cfg = base_cfg.replace_dotted({"sim.duration": 0.15})
    script = {
        2: [KEYS["up"], KEYS["up"]],        # after tick 1: vx 0.3 -> 0.4 from tick 2
        4: [KEYS["home"], KEYS["enter"]],   # after tick 3: push 60 N at 45 deg from tick 4
        6: [KEYS["space"]],                 # after tick 5: pause ...
        9: [KEYS["space"]],                 # ... resume on the third sync while paused
        12: [KEYS["f9"]],                   # reset
    }  # fmt: skip
    windows: list[FakeWindow] = []

    def launch(model, data, key_callback):
        windows.append(FakeWindow(model, data, key_callback, script))
        return windows[-1]

    viewer = InteractiveViewer(robot, cfg, pace=False, launch=launch)
    ctl = Commanded(robot)
    log = simulate(robot, ctl, cfg, observers=[viewer], live=viewer)
    assert log.outcome == "completed" and log.n_ticks == 15
    (win,) = windows
    assert win.syncs == 15 + 3  # one per tick and three while paused
    assert ctl.commands == [(0.4, 0.0, 0.0)]
    np.testing.assert_allclose(log.command[:2, 0], 0.3)
    np.testing.assert_allclose(log.command[2:, 0], 0.4)
    f = log.push_force[4]
    assert np.linalg.norm(f) == pytest.approx(60.0)
    assert math.degrees(math.atan2(f[1], f[0])) == pytest.approx(45.0, abs=2.0)  # yaw ~ 0
    events = [(e["kind"], round(e["t"], 2)) for e in log.meta["live_events"]]
    assert events == [("velocity", 0.02), ("push", 0.04), ("reset", 0.09)]
    assert ctl.resets == [0.0, pytest.approx(0.09)]
    np.testing.assert_allclose(log.qpos[9], log.qpos[0], atol=1e-12)
    # overlays in the viewer's scene (measured forces at least) and the text line
    assert min(win.ngeom) >= 2
    top = win.texts[0][2]
    assert "cmd vx +0.40" in top and "push 60 N at 45 deg" in top
    assert "F9" in win.texts[1][2] and "reset" in win.texts[1][3]
    viewer.close()
    assert not win.running
