"""MuJoCo passive viewer as a consumer of the loop (a tick observer and a live input), never
part of its logic.

:class:`InteractiveViewer` shows the state with the plan overlays of
:mod:`cfmpc.viz.overlay` (in the viewer's ``user_scn``), a text line and the keyboard commands
of :class:`cfmpc.viz.keys.KeyCommands`, which the loop polls at every tick start (velocity
commands go to the controller's ``set_command``). While paused, the observer
keeps the window alive and the simulation waits; none of it is inside the controller's timing.

The window opens on the video's tracking camera (:data:`cfmpc.viz.render.CAMERAS` ``track``,
or another view): a free camera at the view's azimuth, elevation and distance, looking at the
base at the view's height. It follows the base as it walks: its look-at point is the mean base
position of the last 0.5 s (the video centres that mean on the frame, a live window cannot
look ahead), at the view's height above the ground of ``sim.terrain`` there (the window shows
the simulated model, terrain included); rotating and zooming the window's camera are kept.
"""

from __future__ import annotations

import collections
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from cfmpc.config import Config
from cfmpc.lie import yaw
from cfmpc.robot import Robot
from cfmpc.sim.metrics import heading_velocity
from cfmpc.sim.terrain import start_pose
from cfmpc.sim.types import LiveCommand, TickInfo
from cfmpc.terrain import Terrain
from cfmpc.viz.keys import KeyCommands
from cfmpc.viz.overlay import OverlayStyle, PlanOverlay, draw_plan, status_text
from cfmpc.viz.render import CAMERAS, CameraView, aim_camera

__all__ = [
    "display_available",
    "InteractiveViewer",
    "open_interactive_viewer",
]

_WINDOW = 0.5  # s: trailing mean of the measured velocity (text line) and base (camera)
_PAUSE_POLL = 0.03  # s: window refresh while paused


def display_available() -> tuple[bool, str]:
    """Whether an interactive window can open, and why not (from DISPLAY / MUJOCO_GL)."""
    gl = os.environ.get("MUJOCO_GL", "").lower()
    if gl in ("egl", "osmesa"):
        return False, f"MUJOCO_GL={gl} is an offscreen backend"
    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return False, "no DISPLAY"
    return True, ""


def _launch_passive(model: Any, data: Any, key_callback: Callable[[int], None] | None) -> Any:
    import mujoco.viewer

    return mujoco.viewer.launch_passive(model, data, key_callback=key_callback)


class InteractiveViewer:
    """Passive viewer with the plan overlays, a text line and keyboard commands.

    Pass it to the loop both as an observer and as the live input
    (``simulate(..., observers=[v], live=v)``). keys: the command state (default: starting at
    the config's target velocity); pace: no faster than simulated time; launch:
    ``(model, data, key_callback) -> handle`` (default ``mujoco.viewer.launch_passive``;
    injectable for tests); view: the camera it opens on and follows the base with (default
    the video's ``track``). Closing the window stops the drawing, not the run.
    """

    def __init__(
        self,
        robot: Robot,
        cfg: Config,
        *,
        keys: KeyCommands | None = None,
        pace: bool = True,
        style: OverlayStyle | None = None,
        launch: Callable[[Any, Any, Callable[[int], None] | None], Any] | None = None,
        view: CameraView | None = None,
    ) -> None:
        tgt = cfg.target
        self.keys = keys or KeyCommands(tgt.vx, tgt.vy, tgt.wz)
        self.overlay = PlanOverlay(robot, cfg)
        self.pace = pace
        self.style = style
        self._launch = launch or _launch_passive
        self.view = view or CAMERAS["track"]
        self._base: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self.lookat = np.zeros(2)
        self.terrain = Terrain(cfg.sim.terrain, start_pose(robot))
        self.ground = 0.0
        self._viewer: Any = None
        self._closed = False
        self._yaw = 0.0
        self._t0_wall = self._t0_sim = 0.0
        self._vel: collections.deque[tuple[float, np.ndarray]] = collections.deque()
        self.fallbacks = 0
        self.last_text = ""

    # ------------------------------------------------------------------ live input
    def poll(self, t: float) -> LiveCommand:
        """The keyboard's commands for the tick at t (s); pushes in the current heading."""
        return self.keys.poll(t, self._yaw)

    # ------------------------------------------------------------------ observer
    def _text(self, info: TickInfo) -> str:
        d = info.data
        self._vel.append((info.t, heading_velocity(d.qpos, d.qvel)))
        while self._vel and self._vel[0][0] <= info.t - _WINDOW:
            self._vel.popleft()
        meas = np.mean([v for _, v in self._vel], axis=0)
        self.fallbacks += 0 if info.result.ok else 1
        return status_text(info.t, info.command, meas, 1e3 * float(info.result.solve_s),
                           self.fallbacks, self.keys.status())

    def __call__(self, info: TickInfo) -> None:
        """Draw the tick's plan and text, sync the window, pace, wait while paused."""
        q = info.q
        self._yaw = float(yaw(q[3:7]))
        self.last_text = self._text(info)
        self.lookat = self._follow(info.t_now, info.data.qpos[:2])
        self.ground = float(self.terrain.height(self.lookat[0], self.lookat[1]))
        if self._closed:
            return
        if self._viewer is None:
            self._viewer = self._launch(info.model, info.data, self.keys.press)
            self._t0_wall, self._t0_sim = time.perf_counter(), info.t_now
            with self._viewer.lock():
                aim_camera(self._viewer.cam, self.view, self.lookat, ground=self.ground)
        if not self._viewer.is_running():
            self.close()
            return
        geo = self.overlay.geometry(info.t, q, info.result.predicted, info.contact_force,
                                    info.push_force)
        self._draw(geo)
        self._viewer.sync()
        if self.pace:
            lag = (info.t_now - self._t0_sim) - (time.perf_counter() - self._t0_wall)
            if lag > 0:
                time.sleep(lag)
        paused_at = None
        while self.keys.paused and self._viewer is not None and self._viewer.is_running():
            paused_at = paused_at or time.perf_counter()
            self._draw(geo)  # shows the push preview as it changes
            self._viewer.sync()
            time.sleep(_PAUSE_POLL)
        if paused_at is not None:  # pacing resumes from here
            self._t0_wall += time.perf_counter() - paused_at

    def _follow(self, t: float, xy: np.ndarray) -> np.ndarray:
        """The camera's look-at point (x, y in m): the mean base position over the last
        ``_WINDOW`` s, the true state at simulated time t (s) included."""
        self._base.append((t, np.array(xy, dtype=float)))
        while self._base and self._base[0][0] <= t - _WINDOW:
            self._base.popleft()
        return np.mean([p for _, p in self._base], axis=0)

    def _draw(self, geo: Any) -> None:
        import mujoco

        v = self._viewer
        with v.lock():
            aim_camera(v.cam, self.view, self.lookat, angles=False,
                       ground=self.ground)  # follow the base
            scn = v.user_scn
            scn.ngeom = 0
            draw_plan(scn, geo, self.style, push_preview=self.keys.push_force(self._yaw))
        font = mujoco.mjtFontScale.mjFONTSCALE_150
        v.set_texts([
            (font, mujoco.mjtGridPos.mjGRID_TOPLEFT, self.last_text, ""),
            (font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, *self.keys.help()),
        ])  # fmt: skip

    def close(self) -> None:
        """Close the window (idempotent)."""
        self._closed = True
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


def open_interactive_viewer(
    robot: Robot, cfg: Config, pace: bool = True, view: CameraView | None = None
) -> InteractiveViewer | None:
    """An interactive viewer on ``view`` (default the video's ``track`` camera), or None (with
    a one-line notice on stdout) without a display."""
    ok, why = display_available()
    if not ok:
        print(f"viewer: {why}; running headless")
        return None
    return InteractiveViewer(robot, cfg, pace=pace, view=view)
