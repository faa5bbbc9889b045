"""A terrain scene (:class:`cfmpc.terrain.Terrain`) as MuJoCo geometry, added to a robot's
MjSpec: the one builder of the simulated plant (:mod:`cfmpc.sim.plant`) and of the pictures
(:func:`cfmpc.viz.render.render_model`), so a video shows the ground the run walked on.

:func:`add_terrain` appends one static body (:data:`TERRAIN_BODY`, last, so no id of the
robot's model moves) holding the scene's boxes or its height field (asset
:data:`HFIELD_NAME`), and moves the floor plane to the scene's floor height.
:func:`start_pose` is where a robot's run starts (the scene's origin); :func:`log_terrain`
is the scene a run's log recorded.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import mujoco
import numpy as np

from cfmpc.lie import quat_from_rpy
from cfmpc.robot import Robot
from cfmpc.robot.model import FLOOR_NAME
from cfmpc.sim.types import SimError
from cfmpc.terrain import Stairs, Terrain, TerrainError
from cfmpc.terrain.rough import BASE
from cfmpc.terrain.scene import THICK

__all__ = [
    "TERRAIN_BODY",
    "HFIELD_NAME",
    "TERRAIN_RGBA",
    "add_terrain",
    "check_fits",
    "start_pose",
    "log_terrain",
]

#: Name of the static body holding a scene's geoms.
TERRAIN_BODY = "cfmpc_terrain"
#: Name of a rough scene's height field asset (and of its geom).
HFIELD_NAME = "cfmpc_rough"
#: Colour of the scene's geoms.
TERRAIN_RGBA = (0.72, 0.72, 0.68, 1.0)


def _wxyz(pitch: float, yaw: float) -> list[float]:
    x, y, z, w = quat_from_rpy(0.0, pitch, yaw)
    return [float(w), float(x), float(y), float(z)]


def _geom(body: Any, name: str, kind: Any, pos: np.ndarray, quat: list[float]) -> Any:
    g = body.add_geom()
    g.name = name
    g.type = kind
    g.pos = [float(p) for p in pos]
    g.quat = quat
    g.contype = 1
    g.conaffinity = 1
    g.rgba = list(TERRAIN_RGBA)
    return g


def add_terrain(spec: mujoco.MjSpec, terrain: Terrain) -> list[str]:
    """Add ``terrain``'s geometry to the robot's ``spec`` (module doc); the names of the geoms
    added (the ground besides the floor plane). A flat scene adds nothing."""
    floor = spec.geom(FLOOR_NAME)
    if floor is None:
        raise SimError(f"terrain: the model has no floor geom {FLOOR_NAME!r}")
    if terrain.flat:
        return []
    floor.pos = [float(floor.pos[0]), float(floor.pos[1]), terrain.floor_z]
    body = spec.worldbody.add_body()
    body.name = TERRAIN_BODY
    yaw = terrain.start[2]
    names: list[str] = []

    def place(u: float, v: float, z: float) -> np.ndarray:
        x, y = terrain.world(u, v)
        return np.array([float(x), float(y), z])

    grid = terrain.grid
    if grid is not None:
        rows, cols = grid.shape
        hf = spec.add_hfield()
        hf.name = HFIELD_NAME
        hf.nrow, hf.ncol = rows, cols
        hx, hy = grid.half_size
        hf.size = [hx, hy, max(grid.scale, 1e-9), BASE]
        hf.userdata = grid.data.ravel().tolist()
        cu, cv = grid.center
        g = _geom(body, HFIELD_NAME, mujoco.mjtGeom.mjGEOM_HFIELD, place(cu, cv, grid.z0),
                  _wxyz(0.0, yaw))
        g.hfieldname = HFIELD_NAME
        return [HFIELD_NAME]
    half_w = terrain.extent[2]
    for i, p in enumerate(terrain.boxes):
        name = f"{TERRAIN_BODY}_{i}"
        if p.angle == 0.0:  # a level box from its top down below the floor
            bottom = terrain.floor_z - THICK
            half = (0.5 * (p.u1 - p.u0), half_w, 0.5 * (p.z0 - bottom))
            pos = place(0.5 * (p.u0 + p.u1), 0.0, 0.5 * (p.z0 + bottom))
        else:  # a slab whose top face runs from (u0, z0) to (u1, z1)
            c, s = np.cos(p.angle), np.sin(p.angle)
            length = (p.u1 - p.u0) / c
            # centre = rear top edge + R (length / 2, 0, -THICK / 2), R: local x -> (c, 0, s)
            du, dz = 0.5 * length * c + 0.5 * THICK * s, 0.5 * length * s - 0.5 * THICK * c
            half = (0.5 * length, half_w, 0.5 * THICK)
            pos = place(p.u0 + du, 0.0, p.z0 + dz)
        g = _geom(body, name, mujoco.mjtGeom.mjGEOM_BOX, pos, _wxyz(-p.angle, yaw))
        g.size = list(half)
        names.append(name)
    return names


def start_pose(robot: Robot) -> tuple[float, float, float]:
    """Where ``robot``'s runs start: the standing keyframe's base (x, y) (m) and yaw (rad)."""
    from cfmpc.lie import yaw

    q = np.asarray(robot.qpos_stand, dtype=float)
    return (float(q[0]), float(q[1]), float(yaw(q[3:7], "wxyz")))


def check_fits(robot: Robot, terrain: Terrain) -> None:
    """SimError (naming the spec and field) when a tread is shorter than the robot's sole."""
    for f in terrain.features:
        if not isinstance(f, Stairs):
            continue
        corners = np.asarray(robot.sole_corners[robot.sides[0]], dtype=float)
        foot_cm = 100.0 * float(np.ptp(corners[:, 0]))
        if f.count > 1 and f.run_cm < foot_cm:
            raise SimError(f"{f.text}: RUN_CM: {f.run_cm:g} cm is shorter than the sole of "
                           f"robot {robot.name!r} ({foot_cm:g} cm)")


def log_terrain(meta: Mapping[str, Any]) -> Terrain:
    """The scene a run's metadata recorded (``meta["plant"]["terrain"]``, written by
    :meth:`cfmpc.sim.plant.Plant.describe`); the flat floor when it has none."""
    plant = meta.get("plant")
    data = plant.get("terrain") if isinstance(plant, Mapping) else None
    if data is None:
        return Terrain()
    try:
        return Terrain.from_dict(data, "log meta.json: plant.terrain")
    except TerrainError as exc:
        raise SimError(str(exc)) from None
