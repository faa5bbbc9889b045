"""MuJoCo's physics between the control events of one run (:mod:`cfmpc.sim.loop`).

:class:`Physics` holds the run's model and data, the simulated time as a count of physics
steps and the pushes on the base as step intervals [s0, s1). :meth:`Physics.advance` holds a
control for n steps in chunks of ``mujoco.mj_step(m, d, nstep=n)``, split only where a push
starts or ends: no per-step Python work, except for a plant whose sensor keeps every step's
state (a state delay). ``check(data)`` runs after every ``mj_step`` call (the loop's
instability check: MuJoCo resets the data on a bad state, so it cannot wait for the tick).
"""

from __future__ import annotations

import bisect
import time
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.sim.plant import Plant
from cfmpc.sim.types import Push

__all__ = ["Physics"]


class Physics:
    """Physics steps of one run: model (dt s per step), the base body the pushes act on, the
    pushes, the plant (None: the robot's own model) and the check run after every
    ``mj_step`` call. ``wall_s`` (s) and ``calls`` count the time and the calls spent in
    ``mj_step``."""

    def __init__(
        self,
        model: mujoco.MjModel,
        base_body: int,
        dt: float,
        pushes: Sequence[Push],
        plant: Plant | None,
        check: Callable[[mujoco.MjData], None],
    ) -> None:
        self.model = model
        self.dt = dt
        self.plant = plant
        self.check = check
        self._base = base_body
        self.pushes: tuple[Push, ...] = ()
        self.data: mujoco.MjData | None = None
        self.step = 0
        self.wall_s = 0.0
        self.calls = 0
        self.add_pushes(pushes)

    def start(self, data: mujoco.MjData) -> None:
        """Run on ``data`` from step 0."""
        self.data, self.step = data, 0

    def add_pushes(self, pushes: Sequence[Push]) -> None:
        """Add pushes to the run: the intervals [s0, s1) (steps) and the sorted event steps."""
        self.pushes = self.pushes + tuple(pushes)
        self._push_steps = [
            (round(p.start / self.dt), max(round(p.end / self.dt), round(p.start / self.dt) + 1))
            for p in self.pushes
        ]
        self._push_events = sorted({s for iv in self._push_steps for s in iv})

    def push_force(self, step: int) -> NDArray[np.float64]:
        """The sum of the pushes acting at physics step ``step`` (N, world)."""
        f = np.zeros(3)
        for p, (s0, s1) in zip(self.pushes, self._push_steps, strict=True):
            if s0 <= step < s1:
                f += p.force
        return f

    def advance(self, n: int, ctrl: NDArray[np.float64]) -> None:
        """n physics steps with ``ctrl`` held, split only at push events."""
        d = self.data
        assert d is not None
        d.ctrl[:] = ctrl
        end = self.step + n
        while self.step < end:
            i = bisect.bisect_right(self._push_events, self.step)
            nxt = min(end, self._push_events[i]) if i < len(self._push_events) else end
            if self.pushes:
                d.xfrc_applied[self._base, :3] = self.push_force(self.step)
            w0 = time.perf_counter()
            plant = self.plant
            if plant is not None and plant.per_step:  # the sensor keeps every step's state
                for _ in range(nxt - self.step):
                    mujoco.mj_step(self.model, d)
                    plant.record(d)
                self.calls += nxt - self.step
            else:
                mujoco.mj_step(self.model, d, nstep=nxt - self.step)
                self.calls += 1
            self.wall_s += time.perf_counter() - w0
            self.step = nxt
            self.check(d)
