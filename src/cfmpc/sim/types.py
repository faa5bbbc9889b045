"""Types shared by the simulation loop and the controllers it runs.

A controller is anything with ``reset(t, q, v)`` and ``step(t, q, v) -> TickResult``
(:class:`ControllerLike`, :class:`TickResult`: defined in the bottom layer,
:mod:`cfmpc.interfaces`, and re-exported here); states are in Pinocchio's conventions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from cfmpc.errors import CfmpcError
from cfmpc.interfaces import ControllerLike, TickResult

__all__ = [
    "TickResult",
    "ControllerLike",
    "TickCallback",
    "TickInfo",
    "TickObserver",
    "LiveCommand",
    "LiveInput",
    "Push",
    "SimError",
]


class SimError(CfmpcError):
    """A simulation input (push, controller output, initial state) is malformed."""


class TickCallback(Protocol):
    """Observer called after every tick with the MuJoCo model, data and simulated time (s).

    Consumers (viewer, recorders) must not change the state; an exception stops the run.
    """

    def __call__(self, model: Any, data: Any, t: float) -> None:
        """Observe the state at time t (s)."""
        ...


@dataclass(frozen=True)
class TickInfo:
    """What a :data:`TickObserver` sees after a tick: the MuJoCo model and data (at ``t_now``,
    s), the tick's start time ``t`` (s), the measured Pinocchio state (q, v) the controller
    saw, its :class:`TickResult`, the floor force on each foot (2, 3; world, N), the external
    base force at the tick start (3,; world, N) and the commanded velocity (vx, vy in m/s,
    base frame; wz in rad/s)."""

    model: Any
    data: Any
    t: float
    t_now: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    result: TickResult
    contact_force: NDArray[np.float64]
    push_force: NDArray[np.float64]
    command: tuple[float, float, float]


#: Observer called after every tick with a :class:`TickInfo`; it must not change the state.
TickObserver = Callable[[TickInfo], None]


@dataclass(frozen=True)
class LiveCommand:
    """Commands from a live input for the tick about to start.

    velocity: new commanded base velocity (vx, vy in m/s, base frame; wz in rad/s), or None
    for no change; pushes: external base forces to add to the run; reset: restart from the
    initial state (simulated time runs on, the controller is reset).
    """

    velocity: tuple[float, float, float] | None = None
    pushes: tuple[Push, ...] = ()
    reset: bool = False


class LiveInput(Protocol):
    """A source of commands (keyboard, joystick) polled by the loop at every tick start,
    outside the controller's timing."""

    def poll(self, t: float) -> LiveCommand:
        """Commands for the tick starting at simulated time t (s)."""
        ...


@dataclass(frozen=True)
class Push:
    """An external force on the floating base: ``force`` (N, world x y z) from ``start`` (s)
    for ``duration`` (s), applied at the base body's centre of mass via ``xfrc_applied``."""

    start: float
    duration: float
    force: tuple[float, float, float]

    def __post_init__(self) -> None:
        f = tuple(float(x) for x in np.asarray(self.force, dtype=float).ravel())
        if len(f) != 3:
            raise SimError(f"push: force: expected 3 components (N, world xyz), got {len(f)}")
        object.__setattr__(self, "force", f)
        for name, value in (("start", self.start), ("duration", self.duration)) + tuple(
            (f"force[{i}]", x) for i, x in enumerate(f)
        ):
            if not math.isfinite(value):
                raise SimError(f"push: {name}: must be finite, got {value!r}")
        if self.start < 0.0:
            raise SimError(f"push: start: must be >= 0 s, got {self.start!r}")
        if self.duration <= 0.0:
            raise SimError(f"push: duration: must be > 0 s, got {self.duration!r}")

    @property
    def end(self) -> float:
        """Time the push stops (s)."""
        return self.start + self.duration

    @classmethod
    def parse(cls, text: str) -> Push:
        """A push from ``"start,duration,fx,fy,fz"`` (s, s, N, N, N), as on a command line."""
        parts = [p for p in text.replace(" ", "").split(",") if p]
        if len(parts) != 5:
            raise SimError(f"push {text!r}: expected 'start,duration,fx,fy,fz' (s, s, N, N, N)")
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            raise SimError(f"push {text!r}: not five numbers") from None
        return cls(vals[0], vals[1], (vals[2], vals[3], vals[4]))

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON): start (s), duration (s), force (N)."""
        return {"start": self.start, "duration": self.duration, "force": list(self.force)}

