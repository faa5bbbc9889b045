"""Keyboard commands of the interactive viewer, independent of any window.

:class:`KeyCommands` holds the commanded velocity, the pause flag and the next push; its
command interface (:meth:`~KeyCommands.change_velocity`, :meth:`~KeyCommands.toggle_pause`,
:meth:`~KeyCommands.request_push`, ...) is what the keys call (:meth:`~KeyCommands.press`
maps GLFW key codes to it) and what the simulation loop reads through
:meth:`~KeyCommands.poll` (a :class:`~cfmpc.sim.types.LiveCommand` per tick). Thread-safe: the
viewer's key callback runs on the window's thread.

Keys (GLFW codes; MuJoCo's viewer binds most letters and Backspace itself, so these avoid them):

=================  ===========================================================
Up / Down          vx +- ``dv`` (m/s)
Left / Right       wz +- ``dw`` (rad/s; Left turns left)
Page Up / Down     vy +- ``dv`` (m/s; Up = to the left)
Space              pause / resume
Enter              push the base now (``push_size`` N for ``push_duration`` s)
Home / End         push direction +- 45 deg (0 = forward, 90 = to the left)
Insert / Delete    push size +- ``push_step`` (N)
F9                 reset to the initial state
=================  ===========================================================
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from cfmpc.sim.types import LiveCommand, Push, SimError

__all__ = ["KEYS", "KeyCommands"]

#: GLFW key codes used here.
KEYS = {
    "space": 32, "enter": 257, "insert": 260, "delete": 261, "right": 262, "left": 263,
    "down": 264, "up": 265, "page_up": 266, "page_down": 267, "home": 268, "end": 269,
    "f9": 298,
}  # fmt: skip


class KeyCommands:
    """Commanded velocity, pause and push state driven by keys (module doc).

    vx, vy (m/s), wz (rad/s): initial command; dv (m/s), dw (rad/s): step per key press;
    v_max (m/s), w_max (rad/s): command bounds (+-); push_size (N), push_step (N),
    push_max (N), push_duration (s): the push the push key applies.
    """

    def __init__(
        self,
        vx: float = 0.0,
        vy: float = 0.0,
        wz: float = 0.0,
        *,
        dv: float = 0.05,
        dw: float = 0.1,
        v_max: float = 1.0,
        w_max: float = 1.0,
        push_size: float = 60.0,
        push_step: float = 10.0,
        push_max: float = 300.0,
        push_duration: float = 0.1,
    ) -> None:
        for name, val in (("dv", dv), ("dw", dw), ("v_max", v_max), ("w_max", w_max),
                          ("push_step", push_step), ("push_max", push_max),
                          ("push_duration", push_duration)):
            if not (math.isfinite(val) and val > 0.0):
                raise SimError(f"viewer keys: {name}: must be a positive number, got {val!r}")
        self.dv, self.dw, self.v_max, self.w_max = dv, dw, v_max, w_max
        self.push_step, self.push_max, self.push_duration = push_step, push_max, push_duration
        self._lock = threading.Lock()
        self._cmd = (self._clip(vx, v_max), self._clip(vy, v_max), self._clip(wz, w_max))
        self._sent: tuple[float, float, float] | None = None
        self._paused = False
        self._push_angle = 0.0  # deg, heading frame
        self._push_size = min(max(float(push_size), 0.0), push_max)
        self._push_pending = False
        self._reset_pending = False
        self._actions: dict[int, tuple[str, Callable[[], None]]] = {
            KEYS["up"]: ("vx +", lambda: self.change_velocity(dvx=self.dv)),
            KEYS["down"]: ("vx -", lambda: self.change_velocity(dvx=-self.dv)),
            KEYS["page_up"]: ("vy +", lambda: self.change_velocity(dvy=self.dv)),
            KEYS["page_down"]: ("vy -", lambda: self.change_velocity(dvy=-self.dv)),
            KEYS["left"]: ("wz +", lambda: self.change_velocity(dwz=self.dw)),
            KEYS["right"]: ("wz -", lambda: self.change_velocity(dwz=-self.dw)),
            KEYS["space"]: ("pause", self.toggle_pause),
            KEYS["enter"]: ("push", self.request_push),
            KEYS["home"]: ("push direction +", lambda: self.rotate_push(45.0)),
            KEYS["end"]: ("push direction -", lambda: self.rotate_push(-45.0)),
            KEYS["insert"]: ("push size +", lambda: self.change_push_size(self.push_step)),
            KEYS["delete"]: ("push size -", lambda: self.change_push_size(-self.push_step)),
            KEYS["f9"]: ("reset", self.request_reset),
        }

    @staticmethod
    def _clip(x: float, bound: float) -> float:
        x = float(x)
        if not math.isfinite(x):
            raise SimError(f"viewer keys: command {x!r} is not finite")
        return round(min(max(x, -bound), bound), 9)

    # ------------------------------------------------------------------ state
    @property
    def command(self) -> tuple[float, float, float]:
        """Commanded (vx, vy in m/s, wz in rad/s)."""
        with self._lock:
            return self._cmd

    @property
    def paused(self) -> bool:
        """Whether the run is paused."""
        with self._lock:
            return self._paused

    @property
    def push_angle(self) -> float:
        """Push direction in the heading frame (deg; 0 forward, 90 left), in [0, 360)."""
        with self._lock:
            return self._push_angle

    @property
    def push_size(self) -> float:
        """Push force magnitude (N)."""
        with self._lock:
            return self._push_size

    # ------------------------------------------------------------------ command interface
    def change_velocity(self, dvx: float = 0.0, dvy: float = 0.0, dwz: float = 0.0) -> None:
        """Add to the command (m/s, m/s, rad/s), clipped to the bounds."""
        with self._lock:
            vx, vy, wz = self._cmd
            self._cmd = (self._clip(vx + dvx, self.v_max), self._clip(vy + dvy, self.v_max),
                         self._clip(wz + dwz, self.w_max))

    def set_velocity(self, vx: float, vy: float, wz: float) -> None:
        """Set the command (m/s, m/s, rad/s), clipped to the bounds."""
        with self._lock:
            self._cmd = (self._clip(vx, self.v_max), self._clip(vy, self.v_max),
                         self._clip(wz, self.w_max))

    def toggle_pause(self) -> None:
        """Pause or resume."""
        with self._lock:
            self._paused = not self._paused

    def rotate_push(self, degrees: float) -> None:
        """Turn the push direction (deg, counter-clockwise seen from above)."""
        with self._lock:
            self._push_angle = float((self._push_angle + degrees) % 360.0)

    def change_push_size(self, newtons: float) -> None:
        """Change the push size (N), kept in [0, push_max]."""
        with self._lock:
            self._push_size = min(max(self._push_size + newtons, 0.0), self.push_max)

    def request_push(self) -> None:
        """Push at the next tick."""
        with self._lock:
            self._push_pending = True

    def request_reset(self) -> None:
        """Reset at the next tick."""
        with self._lock:
            self._reset_pending = True

    def press(self, key: int) -> str | None:
        """Apply a GLFW key code; returns the action's name, None for an unbound key."""
        entry = self._actions.get(int(key))
        if entry is None:
            return None
        entry[1]()
        return entry[0]

    # ------------------------------------------------------------------ outputs
    def push_force(self, yaw: float = 0.0) -> NDArray[np.float64]:
        """The push as a world force (N, (3,)) for a base heading yaw (rad)."""
        with self._lock:
            a, size = math.radians(self._push_angle) + yaw, self._push_size
        return np.array([size * math.cos(a), size * math.sin(a), 0.0])

    def poll(self, t: float, yaw: float = 0.0) -> LiveCommand:
        """The commands for the tick at time t (s): the velocity when it changed since the
        last poll, the requested push (from t, in the heading yaw (rad)), the reset; the
        requests are consumed."""
        force = self.push_force(yaw)
        with self._lock:
            vel = None if self._cmd == self._sent else self._cmd
            self._sent = self._cmd
            pushes: tuple[Push, ...] = ()
            if self._push_pending and self._push_size > 0.0:
                pushes = (Push(float(t), self.push_duration, tuple(force)),)  # type: ignore[arg-type]
            self._push_pending = False
            reset, self._reset_pending = self._reset_pending, False
        return LiveCommand(velocity=vel, pushes=pushes, reset=reset)

    def status(self) -> str:
        """One line: push direction and size, pause."""
        with self._lock:
            text = f"push {self._push_size:.0f} N at {self._push_angle:.0f} deg (Enter)"
            return text + ("   PAUSED (Space)" if self._paused else "")

    def help(self) -> tuple[str, str]:
        """Two columns (keys, actions) for an overlay."""
        keys = "Up / Down\nLeft / Right\nPgUp / PgDn\nSpace\nEnter\nHome / End\nIns / Del\nF9"
        acts = (f"vx +- {self.dv:g} m/s\nwz +- {self.dw:g} rad/s\nvy +- {self.dv:g} m/s\n"
                "pause\npush\npush direction +- 45 deg\n"
                f"push size +- {self.push_step:g} N\nreset")
        return keys, acts
