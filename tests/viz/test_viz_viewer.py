"""The interactive viewer in a closed loop with a stand-in window, and the camera it opens on
(no display needed)."""

from __future__ import annotations

import contextlib
import math

import mujoco
import numpy as np
import pytest

from cfmpc.sim import StandController, initial_state, simulate
from cfmpc.viz.keys import KEYS
from cfmpc.viz.render import CAMERAS, aim_camera, project_points
from cfmpc.viz.viewer import InteractiveViewer


def test_the_tracking_camera_frames_the_whole_robot_wherever_it_is(robot, base_cfg):
    model = robot.mj_model
    d, _ = initial_state(robot, model, base_cfg)
    d.qpos[:2] = [3.0, -1.5]
    mujoco.mj_forward(model, d)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    track = CAMERAS["track"]
    aim_camera(cam, track, d.qpos[:2])
    assert cam.type == mujoco.mjtCamera.mjCAMERA_FREE
    np.testing.assert_allclose(cam.lookat, [3.0, -1.5, track.height])
    scn = mujoco.MjvScene(model, maxgeom=model.ngeom + 10)
    mujoco.mjv_updateScene(model, d, mujoco.MjvOption(), None, cam, mujoco.mjtCatBit.mjCAT_ALL,
                           scn)
    glcam = scn.camera[0]
    eye = 0.5 * (np.asarray(glcam.pos) + np.asarray(scn.camera[1].pos))  # between the eyes
    assert np.linalg.norm(eye - cam.lookat) == pytest.approx(track.distance, rel=1e-6)  # float32
    # every robot geom (centre +- its bounding radius, the feet's soles included) in a 16:9 frame
    robot_geoms = [g for g in range(model.ngeom) if g != robot.mj_floor_geom_id]
    pts = [d.geom_xpos[g] + r * np.array(s) for g in robot_geoms
           for r in (model.geom_rbound[g],) for s in ((0, 0, 0), (0, 0, 1), (0, 0, -1))]
    px = project_points(glcam, np.array(pts), 1280, 720)
    assert (px[:, 0] > 0.05 * 1280).all() and (px[:, 0] < 0.95 * 1280).all()
    assert (px[:, 1] > 0.05 * 720).all() and (px[:, 1] < 0.95 * 720).all()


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
        self.cam = mujoco.MjvCamera()  # the passive viewer's camera (default: free)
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
    # the video's tracking camera, its look-at point the mean base of the last 0.5 s
    track = CAMERAS["track"]
    assert win.cam.type == mujoco.mjtCamera.mjCAMERA_FREE
    assert (win.cam.azimuth, win.cam.elevation, win.cam.distance) == (
        track.azimuth, track.elevation, track.distance)
    np.testing.assert_allclose(win.cam.lookat, [*viewer.lookat, track.height])
    np.testing.assert_allclose(viewer.lookat, log.final_qpos[:2], atol=0.01)
    viewer.close()
    assert not win.running


def test_the_viewer_keeps_the_users_camera_angles_while_following(robot, base_cfg):
    cfg = base_cfg.replace_dotted({"sim.duration": 0.1, "target.vx": 0.0})
    windows: list[FakeWindow] = []

    def launch(model, data, key_callback):
        windows.append(FakeWindow(model, data, key_callback, {}))
        return windows[-1]

    side = CAMERAS["side"]
    viewer = InteractiveViewer(robot, cfg, pace=False, launch=launch, view=side)

    def push(model, data, t):  # the base moves 2 cm per tick; the user turns the camera
        data.qpos[0] += 0.02
        windows[0].cam.azimuth = 33.0

    log = simulate(robot, StandController(robot), cfg, observers=[viewer], callbacks=[push])
    (win,) = windows
    assert log.n_ticks == 10 and win.cam.azimuth == 33.0
    assert (win.cam.elevation, win.cam.distance) == (side.elevation, side.distance)
    assert win.cam.lookat[2] == side.height
    assert win.cam.lookat[0] > log.qpos[0, 0] + 0.05  # it followed the base along x

