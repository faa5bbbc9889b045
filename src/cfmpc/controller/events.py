"""The controller's contact-event tick (ours): the measured contact -> the gait clock's time
and the ground estimate the tick's references follow.

Each tick with a :class:`~cfmpc.interfaces.ContactReading` (and ``controller.contact_events``)
the detector (:mod:`cfmpc.controller.contact`) turns the feet's normal forces into measured
contact, the gait clock (:mod:`cfmpc.gait.clock`) advances the gait time with it, accepted
touchdowns add footholds to the ground estimate (:mod:`cfmpc.controller.terrain`), and the
references' ground inputs (``References.ground``: the support height under each standing
sole, the lift-off and landing heights of each swing, the ground under the base) are written.
"""

from __future__ import annotations

import numpy as np

from cfmpc.config import Config
from cfmpc.controller.contact import ContactDetector
from cfmpc.controller.references import References
from cfmpc.controller.terrain import TerrainEstimate
from cfmpc.gait.clock import EVENT_EARLY, EVENT_LATE, EVENT_ON_TIME, EVENT_TIMEOUT, GaitClock
from cfmpc.interfaces import ContactReading
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.lie import matrix_yaw, quat_matrix
from cfmpc.robot import SIDES, Robot

__all__ = ["ContactEvents"]


class ContactEvents:
    """The detector, the gait clock and the ground estimate of one controller; writes the
    gait time and the ground into ``references`` (see the module doc)."""

    def __init__(self, robot: Robot, cfg: Config, references: References,
                 kin: SymbolicKinematics) -> None:
        ctl = cfg.controller
        self.robot, self.cfg, self.references = robot, cfg, references
        self.clock = GaitClock(references.sampler.schedule,
                               min_swing_phase=ctl.min_swing_phase,
                               tolerance=ctl.touchdown_tolerance,
                               max_delay=ctl.max_touchdown_delay)
        self.detector = ContactDetector(
            robot.mass * float(np.linalg.norm(robot.gravity)),
            touchdown_force=ctl.touchdown_force, liftoff_force=ctl.liftoff_force,
            touchdown_height=ctl.touchdown_height, touchdown_speed=ctl.touchdown_speed)
        self.terrain = TerrainEstimate(
            footholds=ctl.terrain_footholds, filter=ctl.terrain_filter,
            tilt_max=ctl.terrain_tilt_max, tilt_min=ctl.terrain_tilt_min,
            depth=ctl.support_depth_max, rest=ctl.touch_height)
        self._sole_world = kin.function(["sole_position", "foot_velocity"], name="sole_world")
        self._sole_rot = kin.function(["sole_rotation"], name="sole_rot")
        self._corners = [np.asarray(robot.sole_corners[s], float) for s in SIDES]
        self.foothold = np.zeros((2, 3))
        """Each foot's last foothold (world, m)."""
        self.last: tuple[np.ndarray, np.ndarray, float] | None = None
        """The last tick's (measured contact, event codes, gait time - time); None = no tick."""

    def sole_kinematics(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World sole positions (2, 3) and velocities (2, 3) at (q, v) (m, m/s)."""
        out = self._sole_world(dq=np.zeros(self.robot.nv), v=v, q0=q)
        p = np.stack([np.asarray(out[f"sole_position_{s}"]).ravel() for s in SIDES])
        vel = np.stack([np.asarray(out[f"foot_velocity_{s}"]).ravel() for s in SIDES])
        return p, vel

    def contact_point(self, q: np.ndarray, i: int, p: np.ndarray) -> np.ndarray:
        """Where foot i, its sole at p (world, m), rests on the ground at q: the sole's centre
        p, or, for a sole tilted more than ``terrain_tilt_min`` against the estimated plane
        (a toe-first landing on a lower level), its lowest corner (the centre is in the air)."""
        out = self._sole_rot(dq=np.zeros(self.robot.nv), v=np.zeros(self.robot.nv), q0=q)
        R = np.asarray(out[f"sole_rotation_{SIDES[i]}"]).reshape(3, 3)
        b, c = self.terrain.plane[1:]
        normal = np.array([-b, -c, 1.0]) / np.sqrt(1.0 + b * b + c * c)
        tilt = float(np.arccos(min(1.0, float(R[:, 2] @ normal))))
        if tilt <= self.cfg.controller.terrain_tilt_min:
            return p
        pts = p + self._corners[i] @ R.T
        return pts[int(np.argmin(pts[:, 2]))]

    def reset(self, q: np.ndarray, v: np.ndarray) -> None:
        """The periodic clock, both feet down, the ground through the soles where they stand;
        the references' gait time and ground back to the clock's and the flat floor's."""
        self.clock.reset()
        self.detector.reset()
        self.terrain.reset()
        self.foothold = self.sole_kinematics(np.asarray(q, float), np.asarray(v, float))[0]
        for p in self.foothold:
            self.terrain.add(p)
        self.references.gait_time = None
        for a in self.references.ground.values():
            a[...] = 0.0
        self.last = None

    def tick(self, t: float, q: np.ndarray, v: np.ndarray, reading: ContactReading) -> None:
        """Measured contact -> the gait clock's time and the ground estimate the tick's
        references follow (References.gait_time, References.ground); the events in
        :attr:`last`."""
        kin: list[tuple[np.ndarray, np.ndarray]] = []

        def cues() -> tuple[np.ndarray, np.ndarray]:
            if not kin:
                kin.append(self.sole_kinematics(q, v))
            p, vel = kin[0]
            above = np.array([p[i, 2] - self.terrain.raw_height(p[i, 0], p[i, 1])
                              for i in range(2)])
            return above, vel[:, 2]

        measured = self.detector.update(reading.normal_force, cues)
        w = self.clock.waiting
        if w >= 0 and not measured[w]:
            # a swing foot carries no planned force, so one that reaches the ground during
            # the wait for its late touchdown presses on it hardly at all: it is down once its
            # sole stays touchdown_height above its sinking landing reference
            if not kin:
                kin.append(self.sole_kinematics(q, v))
            lag = kin[0][0][w, 2] - self.references.ground["landing"][w, 0]
            if lag > self.cfg.controller.touchdown_height:
                measured[w] = self.detector.contact[w] = True
        tau = self.clock.advance(t, measured)
        events = self.clock.last_event
        for i in range(2):
            if events[i] == EVENT_TIMEOUT or (
                    events[i] in (EVENT_EARLY, EVENT_LATE, EVENT_ON_TIME) and measured[i]):
                # a timed-out wait leaves the foot as low as it reaches: the ground's there
                if not kin:
                    kin.append(self.sole_kinematics(q, v))
                self.terrain.add(self.contact_point(q, i, kin[0][0][i]))
                self.foothold[i] = kin[0][0][i]
        refs, ter, ctl = self.references, self.terrain, self.cfg.controller
        refs.gait_time = tau
        g = refs.ground
        for i in range(2):
            g["support_z"][i] = ter.height(*self.foothold[i, :2])
        g["liftoff_z"][...] = g["support_z"]
        # each foot's next landing: ahead of its hip by the commanded motion until its
        # touchdown and half a stance (where the SRB foot reference has it at touchdown)
        R = quat_matrix(q[3:7])
        yaw = float(matrix_yaw(R))
        cy, sy = np.cos(yaw), np.sin(yaw)
        vx, vy, _ = refs.sampler.target
        st = refs.sampler.schedule.state(tau)
        nominal = refs.constants.foot_nominal_xy
        roll, pitch = ter.tilt(yaw)
        for i in range(2):
            ttd = float(st.time_to_touchdown[i])
            ahead = (ttd + 0.5 * refs.constants.stance_time) if np.isfinite(ttd) else 0.0
            bx, by = nominal[2 * i] + vx * ahead, nominal[2 * i + 1] + vy * ahead
            x, y = q[0] + cy * bx - sy * by, q[1] + sy * bx + cy * by
            drop = ctl.late_descent_speed * self.clock.descent if self.clock.waiting == i else 0.0
            g["landing"][i] = (ter.height(x, y) - drop, roll, pitch)
        g["ground_z"][0] = ter.height(q[0], q[1])
        self.last = (measured, events.copy(), tau - t)

    def stats(self) -> dict[str, np.ndarray]:
        """The last tick's contact events for the log: gait_shift (1,) gait time minus time
        (s); contact_measured (2,) 1.0 / 0.0 (NaN without readings); contact_event (2,) the
        gait clock's event codes (cfmpc.gait.clock.EVENT_*); touchdown_wait (1,) the wait for
        a late touchdown so far (s); ground (3,) the estimated plane (a, b, c) of
        z = a + b x + c y."""
        if self.last is None:
            measured, events, shift = np.full(2, np.nan), np.zeros(2), 0.0
        else:
            measured, events = self.last[0].astype(float), self.last[1].astype(float)
            shift = self.last[2]
        return {"gait_shift": np.array([shift]), "contact_measured": measured,
                "contact_event": events, "touchdown_wait": np.array([self.clock.descent]),
                "ground": self.terrain.plane.copy()}
