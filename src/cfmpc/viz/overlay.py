"""The controller's plan in world coordinates, and its drawing as MuJoCo scene geoms.

:class:`PlanOverlay` turns one tick's predictions (``TickResult.predicted`` or a log row) into
world-frame points; :func:`draw_plan` appends them to an ``mjvScene`` as user geoms
(``mujoco.mjv_initGeom`` / ``mjv_connector``), for the offscreen renderer and the viewer alike.
Nothing here opens a window or a file.

Conventions of the predictions (``cfmpc.ocp.cascade``, ``cfmpc.kinematics``), around the
tick's linearization point q0 = the measured Pinocchio state q of the tick:

* ``x_wb`` (n_wb + 1, 2 nv): [dq (nv), v (nv)] with q = q0 (+) dq
  (:func:`cfmpc.kinematics.integrate`: p = p0 + R0 dp, R = R0 Exp(dtheta), qj = qj0 + dqj);
  the sole paths are Pinocchio's forward kinematics of these q.
* ``x_srb`` (n_srb + 1, 18): [dq_base (6, the same chart), v_base (6), p_left (3),
  p_right (3)]; the world base position is p0 + R0 dp and the world foot position
  p0 + R0 dp + R0 p_side (paper eq. 11, as the SRB model's foot-height rows use it).

In realtime mode the controller linearizes around the state predicted for the torque's
arrival (a few ms ahead), which the log does not hold; the measured q is used instead, so the
drawing is off by the base's motion over that delay (under 1 cm at 0.3 m/s).

Footholds: the SRB nodes at which the gait schedule (from the run's config, sampled on the
node times of the tick) has the foot in contact, drawn as foot-sized flat boxes, one per
contact phase of each foot (its mean position); the SRB swing nodes are drawn as a path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.config import Config
from cfmpc.gait.schedule import ContactSchedule
from cfmpc.lie import integrate, quat_exp, quat_matrix, quat_mul, so3_exp, yaw
from cfmpc.robot import Robot

__all__ = [
    "OverlayStyle",
    "PlanGeometry",
    "PlanOverlay",
    "draw_plan",
    "srb_world",
    "status_text",
]

Vec = NDArray[np.float64]


@dataclass(frozen=True)
class OverlayStyle:
    """Colours (RGBA, 0..1) and sizes (m) of the overlay geoms.

    force_scale: arrow length per newton (m/N); push_scale likewise for pushes.
    """

    wb: tuple[float, float, float, float] = (0.0, 0.85, 1.0, 1.0)
    srb: tuple[float, float, float, float] = (1.0, 0.25, 0.85, 1.0)
    foothold: tuple[float, float, float, float] = (1.0, 0.25, 0.85, 0.45)
    base: tuple[float, float, float, float] = (1.0, 0.85, 0.1, 1.0)
    force: tuple[float, float, float, float] = (0.2, 0.95, 0.3, 1.0)
    push: tuple[float, float, float, float] = (1.0, 0.15, 0.1, 1.0)
    push_preview: tuple[float, float, float, float] = (1.0, 0.15, 0.1, 0.35)
    point_radius: float = 0.012
    line_width: float = 0.005
    arrow_width: float = 0.02
    force_scale: float = 0.002
    push_scale: float = 0.01
    min_force: float = 1.0  # N: smaller forces are not drawn


@dataclass
class PlanGeometry:
    """One tick's plan and measurements in world coordinates (m, N).

    base_path: predicted base positions, WB nodes then SRB nodes 1.. (n_wb + n_srb + 1, 3);
    wb_soles: WB predicted sole positions (n_wb + 1, 2, 3); srb_feet: SRB foot positions
    (n_srb + 1, 2, 3); srb_contact: planned contact at the SRB nodes (n_srb + 1, 2);
    srb_yaw: base yaw at the SRB nodes (rad); foot_size: (length, width) per foot (2, 2);
    soles: measured sole positions (2, 3); contact_force: floor force on each foot (2, 3);
    base: measured base position (3,); push_force: external base force (3,).
    Arrays are empty (0 rows) where the tick has no (finite) prediction.
    """

    base_path: Vec
    wb_soles: Vec
    srb_feet: Vec
    srb_contact: NDArray[np.bool_]
    srb_yaw: Vec
    foot_size: Vec
    soles: Vec
    contact_force: Vec
    base: Vec
    push_force: Vec = field(default_factory=lambda: np.zeros(3))


def srb_world(q0: Vec, x_srb: Vec) -> tuple[Vec, Vec]:
    """World base positions (k, 3) and foot positions (k, 2, 3) of SRB states (k, 18) around
    q0 (m): p0 + R0 dp and p0 + R0 dp + R0 p_side (paper eq. 11)."""
    x = np.asarray(x_srb, dtype=float).reshape(-1, 18)
    q0 = np.asarray(q0, dtype=float)
    R0 = quat_matrix(q0[3:7])
    base = q0[:3] + x[:, 0:3] @ R0.T
    feet = base[:, None, :] + x[:, 12:18].reshape(-1, 2, 3) @ R0.T
    return base, feet


def status_text(
    t: float,
    command: Vec,
    measured: Vec,
    solve_ms: float,
    fallbacks: int,
    extra: str = "",
) -> str:
    """The overlay's text line: time (s), commanded and measured velocity (m/s, rad/s), solve
    time (ms), fallbacks so far."""
    c, m = np.asarray(command, float), np.asarray(measured, float)
    solve = "n/a" if not math.isfinite(solve_ms) else f"{solve_ms:5.1f} ms"
    text = (
        f"t {t:5.2f} s   cmd vx {c[0]:+.2f} vy {c[1]:+.2f} wz {c[2]:+.2f}   "
        f"meas vx {m[0]:+.2f} vy {m[1]:+.2f} wz {m[2]:+.2f}   solve {solve}   "
        f"fallbacks {fallbacks}"
    )
    return text + (f"   {extra}" if extra else "")


class PlanOverlay:
    """World-frame plans of a robot's controller (see the module doc).

    cfg: the run's config (gait schedule and horizon node times for the SRB contacts).
    """

    def __init__(self, robot: Robot, cfg: Config) -> None:
        self.robot = robot
        self.cfg = cfg
        self.schedule = ContactSchedule.from_config(cfg.gait)
        h = cfg.horizon
        self.n_wb, self.n_srb = h.n_wb, h.n_srb
        self._srb_offsets = np.asarray(h.node_times())[h.n_wb :]
        self._data = robot.pin_model.createData()
        self._soles = [robot.sole_frame_ids[s] for s in robot.sides]
        self.foot_size = np.array([robot.foot_size[s] for s in robot.sides], dtype=float)

    def sole_positions(self, q: Vec) -> Vec:
        """World sole positions (2, 3) at a Pinocchio configuration q (m)."""
        model, data = self.robot.pin_model, self._data
        pin.forwardKinematics(model, data, np.asarray(q, dtype=float))
        return np.array(
            [pin.updateFramePlacement(model, data, f).translation.copy() for f in self._soles]
        )

    def wb_world(self, q0: Vec, x_wb: Vec) -> tuple[Vec, Vec]:
        """World base positions (k, 3) and sole positions (k, 2, 3) of WB states (k, 2 nv)
        around q0: forward kinematics of q0 (+) dq."""
        nv = self.robot.nv
        x = np.asarray(x_wb, dtype=float).reshape(-1, 2 * nv)
        base = np.empty((x.shape[0], 3))
        soles = np.empty((x.shape[0], 2, 3))
        for k, row in enumerate(x):
            q = integrate(q0, row[:nv])
            base[k] = q[:3]
            soles[k] = self.sole_positions(q)
        return base, soles

    def geometry(
        self,
        t: float,
        q: Vec,
        predicted: dict[str, Any],
        contact_force: Vec | None = None,
        push_force: Vec | None = None,
    ) -> PlanGeometry:
        """The plan of the tick at time t (s) with measured Pinocchio configuration q;
        predicted: ``x_wb`` / ``x_srb`` arrays of :class:`~cfmpc.sim.types.TickResult`."""
        q = np.asarray(q, dtype=float)
        empty3 = np.zeros((0, 3))
        base_path, wb_soles = empty3, np.zeros((0, 2, 3))
        srb_feet, srb_contact = np.zeros((0, 2, 3)), np.zeros((0, 2), dtype=bool)
        srb_yaw = np.zeros(0)
        x_wb = predicted.get("x_wb")
        if x_wb is not None and np.all(np.isfinite(x_wb)):
            base_path, wb_soles = self.wb_world(q, x_wb)
        x_srb = predicted.get("x_srb")
        if x_srb is not None and np.all(np.isfinite(x_srb)) and base_path.shape[0]:
            x_srb = np.asarray(x_srb, dtype=float).reshape(-1, 18)
            srb_base, srb_feet = srb_world(q, x_srb)
            base_path = np.concatenate([base_path, srb_base[1:]])
            times = t + self._srb_offsets[: x_srb.shape[0]]
            srb_contact = np.asarray(self.schedule.contact(times), dtype=bool).reshape(-1, 2)
            srb_yaw = yaw(quat_mul(q[3:7], quat_exp(x_srb[:, 3:6])))  # R0 Exp(dtheta)
        return PlanGeometry(
            base_path=base_path,
            wb_soles=wb_soles,
            srb_feet=srb_feet,
            srb_contact=srb_contact,
            srb_yaw=srb_yaw,
            foot_size=self.foot_size,
            soles=self.sole_positions(q),
            contact_force=np.zeros((2, 3)) if contact_force is None else np.asarray(
                contact_force, dtype=float).reshape(2, 3),
            base=q[:3].copy(),
            push_force=np.zeros(3) if push_force is None else np.asarray(push_force, float),
        )

    def from_log(self, log: Any, i: int) -> PlanGeometry:
        """The plan of tick i of a :class:`~cfmpc.sim.log.RunLog`."""
        pred = {k: v[i] for k, v in log.predicted.items()}
        return self.geometry(
            float(log.t[i]), log.q[i], pred, log.contact_force[i], log.push_force[i]
        )


# ---------------------------------------------------------------------------------------------
# drawing

_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_ARROW = int(mujoco.mjtGeom.mjGEOM_ARROW)
_EYE = np.eye(3).ravel()
_LIFT = 0.004  # m: footprints float this far above the floor (no z-fighting)


class _Painter:
    def __init__(self, scene: Any) -> None:
        self.scene = scene
        self.full = False

    def _next(self) -> Any:
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            self.full = True
            return None
        g = scn.geoms[scn.ngeom]
        scn.ngeom += 1
        return g

    def sphere(self, p: Vec, r: float, rgba: Any) -> None:
        g = self._next()
        if g is not None:
            mujoco.mjv_initGeom(g, _SPHERE, np.array([r, r, r]), np.asarray(p, float), _EYE,
                                np.asarray(rgba, np.float32))

    def line(self, a: Vec, b: Vec, width: float, rgba: Any, kind: int = _CAPSULE) -> None:
        if float(np.linalg.norm(np.asarray(b) - np.asarray(a))) < 1e-6:
            return
        g = self._next()
        if g is not None:
            mujoco.mjv_initGeom(g, kind, np.zeros(3), np.zeros(3), _EYE,
                                np.asarray(rgba, np.float32))
            mujoco.mjv_connector(g, kind, width, np.asarray(a, float), np.asarray(b, float))

    def path(self, pts: Vec, r: float, width: float, rgba: Any) -> None:
        for k, p in enumerate(pts):
            self.sphere(p, r, rgba)
            if k:
                self.line(pts[k - 1], p, width, rgba)

    def box(self, p: Vec, half: Vec, heading: float, rgba: Any) -> None:
        g = self._next()
        if g is not None:
            mat = so3_exp(np.array([0.0, 0.0, heading])).ravel()
            mujoco.mjv_initGeom(g, _BOX, np.asarray(half, float), np.asarray(p, float), mat,
                                np.asarray(rgba, np.float32))


def _contact_runs(flags: NDArray[np.bool_]) -> list[np.ndarray]:
    """Index arrays of the contiguous True runs of flags."""
    idx = np.flatnonzero(flags)
    if idx.size == 0:
        return []
    return np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1)


def draw_plan(
    scene: Any,
    geo: PlanGeometry,
    style: OverlayStyle | None = None,
    *,
    push_preview: Vec | None = None,
) -> int:
    """Append the plan's geoms to ``scene`` (an ``mujoco.MjvScene``, e.g. a renderer's scene
    after ``mjv_updateScene`` or a viewer's ``user_scn``); returns the number added.

    push_preview: a push (world force, N) to show as a faint arrow at the base (the viewer's
    pending push). Geoms beyond ``scene.maxgeom`` are dropped.
    """
    st = style or OverlayStyle()
    n0 = scene.ngeom
    pt = _Painter(scene)
    r, w = st.point_radius, st.line_width
    if geo.base_path.shape[0]:
        pt.path(geo.base_path, r, w, st.base)
        ground = geo.base_path.copy()
        ground[:, 2] = _LIFT  # its track on the floor, visible under the robot
        pt.path(ground, 0.6 * r, 0.6 * w, st.base)
    for side in range(2):
        if geo.wb_soles.shape[0]:
            pt.path(geo.wb_soles[:, side], r, w, st.wb)
        if geo.srb_feet.shape[0]:
            feet, contact = geo.srb_feet[:, side], geo.srb_contact[:, side]
            half = np.array([0.5 * geo.foot_size[side, 0], 0.5 * geo.foot_size[side, 1], 0.002])
            for run in _contact_runs(contact):
                p = feet[run].mean(axis=0)
                p[2] = max(p[2], 0.0) + _LIFT
                pt.box(p, half, float(np.mean(geo.srb_yaw[run])), st.foothold)
            pt.path(feet, 0.8 * r, w, st.srb)
        f = geo.contact_force[side]
        if float(np.linalg.norm(f)) >= st.min_force:
            a = geo.soles[side]
            pt.line(a, a + st.force_scale * f, st.arrow_width, st.force, _ARROW)
    for force, rgba in ((geo.push_force, st.push), (push_preview, st.push_preview)):
        if force is not None and float(np.linalg.norm(force)) >= st.min_force:
            tip = geo.base
            pt.line(tip - st.push_scale * np.asarray(force, float), tip, 1.5 * st.arrow_width,
                    rgba, _ARROW)
    return int(scene.ngeom - n0)
