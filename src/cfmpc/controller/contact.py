"""Touchdown and lift-off from what a robot measures: the soles' normal forces (a foot force
sensor, :class:`~cfmpc.interfaces.ContactReading`) with hysteresis, and the soles' kinematics.

Per foot, from its force f (N) and the robot's weight m g: a foot off the ground is in contact
once f >= ``touchdown_force`` m g and its sole does not rise faster than ``touchdown_speed``
(the kinematic cue: a foot pushed up off the ground while it lifts is not landing); a foot in
contact has lifted off once f <= ``liftoff_force`` m g (below the touchdown threshold: the
hysteresis). A foot without a reading (NaN) is judged from the kinematics alone: in contact
when its sole is less than ``touchdown_height`` above the estimated ground and not rising
faster than ``touchdown_speed``, lifted off above twice that height. The kinematics (sole
height and vertical velocity, world frame) are only asked for when a cue needs them.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["ContactDetector"]

#: (sole heights above the estimated ground (2,) m, sole vertical velocities (2,) m/s).
Kinematics = Callable[[], tuple[np.ndarray, np.ndarray]]


class ContactDetector:
    """Measured contact of both feet with hysteresis (thresholds: see the module doc).

    weight: m g (N); touchdown_force, liftoff_force: fractions of m g; touchdown_height (m),
    touchdown_speed (m/s): the kinematic cues.
    """

    def __init__(self, weight: float, *, touchdown_force: float, liftoff_force: float,
                 touchdown_height: float, touchdown_speed: float) -> None:
        self.f_on = float(touchdown_force) * float(weight)
        self.f_off = float(liftoff_force) * float(weight)
        self.touchdown_height = float(touchdown_height)
        self.touchdown_speed = float(touchdown_speed)
        self.reset()

    def reset(self, contact: np.ndarray | None = None) -> None:
        """Start with the given contact (default: both feet down)."""
        self.contact = np.ones(2, dtype=bool) if contact is None else np.array(contact, bool)
        """Measured contact of each foot (left, right)."""

    def update(self, force: np.ndarray, kinematics: Kinematics) -> np.ndarray:
        """The measured contact after this tick's normal forces (2,) N (NaN: no reading);
        ``kinematics`` gives (height above the ground, vertical velocity) of both soles and is
        called at most once, only when a cue needs it. Returns :attr:`contact` (a copy)."""
        force = np.asarray(force, dtype=float)
        kin: tuple[np.ndarray, np.ndarray] | None = None
        for i in range(2):
            f = float(force[i])
            if np.isfinite(f):
                if self.contact[i]:
                    self.contact[i] = f > self.f_off
                elif f >= self.f_on:
                    kin = kinematics() if kin is None else kin
                    self.contact[i] = float(kin[1][i]) <= self.touchdown_speed
                continue
            kin = kinematics() if kin is None else kin
            h, vz = float(kin[0][i]), float(kin[1][i])
            if self.contact[i]:
                self.contact[i] = h <= 2.0 * self.touchdown_height
            else:
                self.contact[i] = h <= self.touchdown_height and vz <= self.touchdown_speed
        return self.contact.copy()
