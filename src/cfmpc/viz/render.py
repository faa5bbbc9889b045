"""Headless (offscreen) rendering of a robot's MuJoCo model: GL backend, camera, frames.

OpenGL backend: ``MUJOCO_GL`` when it is set (egl, osmesa, or glfw/glx with a display), else
EGL if a throw-away child process can open an EGL context, else OSMesa likewise; the first
that works is used in this process (:func:`gl_backend`). The probe runs in a child process
because PyOpenGL binds its platform once per process. Neither working is one
:class:`RenderError` line naming both reasons.

:func:`render_model` dresses a copy of the robot's model for pictures only (checker floor,
sky, directional light); bodies, joints and geoms are those of the simulation (its terrain
included), so a MuJoCo state of the run can be shown as it is.
"""

from __future__ import annotations

import importlib
import math
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.errors import CfmpcError
from cfmpc.robot import Robot
from cfmpc.sim.terrain import add_terrain
from cfmpc.terrain import Terrain

__all__ = [
    "BACKENDS",
    "CAMERAS",
    "CameraView",
    "OffscreenRenderer",
    "RenderError",
    "aim_camera",
    "gl_backend",
    "probe_backend",
    "project_points",
    "render_model",
]

#: Offscreen backends tried in order when ``MUJOCO_GL`` is not set.
BACKENDS = ("egl", "osmesa")
_EXPLICIT = ("egl", "osmesa", "glfw", "glx")
_PACKAGES = "Debian/Ubuntu: libegl1 + libgl1-mesa-dri for EGL, libosmesa6 for OSMesa"

_PROBE = """
import sys
import mujoco
mod = __import__("mujoco." + sys.argv[1], fromlist=["GLContext"])
ctx = mod.GLContext(64, 64)
ctx.make_current()
con = mujoco.MjrContext(mujoco.MjModel.from_xml_string("<mujoco/>"), 100)
con.free()
ctx.free()
"""

_chosen: str | None = None


class RenderError(CfmpcError):
    """Offscreen rendering is unavailable or was asked for something it cannot do."""


def _last_line(text: str) -> str:
    lines = [ln.strip() for ln in str(text).splitlines() if ln.strip()]
    return lines[-1] if lines else "failed"


def probe_backend(name: str, timeout: float = 60.0) -> str | None:
    """None if a child process can render with ``MUJOCO_GL=name``, else why not (one line)."""
    env = dict(os.environ, MUJOCO_GL=name, PYOPENGL_PLATFORM=name)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE, name],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None if proc.returncode == 0 else _last_line(proc.stderr)


def gl_backend(probe: Callable[[str], str | None] = probe_backend) -> str:
    """The OpenGL backend for offscreen rendering (see the module doc); cached per process.

    probe: ``name -> None | reason`` (injectable for tests).
    """
    global _chosen
    env = os.environ.get("MUJOCO_GL", "").strip().lower()
    if env:
        if env not in _EXPLICIT:
            raise RenderError(
                f"MUJOCO_GL={env}: not an OpenGL backend for rendering (egl, osmesa, glfw)"
            )
        return env
    if _chosen is not None:
        return _chosen
    reasons = []
    for name in BACKENDS:
        why = probe(name)
        if why is None:
            _chosen = name
            return name
        reasons.append(f"MUJOCO_GL={name}: {why}")
    raise RenderError(
        "no OpenGL for offscreen rendering (" + "; ".join(reasons) + f"; {_PACKAGES})"
    )


def _gl_context(backend: str, width: int, height: int) -> Any:
    name = "glfw" if backend == "glx" else backend
    platform = os.environ.get("PYOPENGL_PLATFORM", "").strip().lower()
    if name in ("egl", "osmesa") and platform and platform != name:
        raise RenderError(
            f"MUJOCO_GL={backend}: PYOPENGL_PLATFORM={platform} is already set in this process"
        )
    try:
        mod = importlib.import_module(f"mujoco.{name}")
        ctx = mod.GLContext(width, height)
        ctx.make_current()
    except Exception as exc:
        raise RenderError(
            f"MUJOCO_GL={backend}: cannot open an OpenGL context: {type(exc).__name__}: "
            f"{_last_line(str(exc))} ({_PACKAGES})"
        ) from None
    return ctx


def render_model(
    robot: Robot,
    width: int = 1280,
    height: int = 720,
    robot_alpha: float = 0.6,
    terrain: Terrain | None = None,
) -> mujoco.MjModel:
    """The robot's model with picture-only visuals: a 0.5 m checker floor, a sky gradient,
    a directional light, coarser round geoms, the robot's geoms at opacity ``robot_alpha``
    (so the plan drawn inside the feet and the pelvis shows) and an offscreen buffer of
    width x height pixels; on ``terrain`` (the simulated plant's geometry, built by
    :func:`cfmpc.sim.terrain.add_terrain`, with a warmer checker)."""
    spec = robot.make_mj_spec()
    spec.add_texture(
        name="cfmpc_floor", type=mujoco.mjtTexture.mjTEXTURE_2D,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
        rgb1=[0.60, 0.62, 0.65], rgb2=[0.50, 0.52, 0.56],
        mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.70, 0.71, 0.74],
    )  # fmt: skip
    spec.add_texture(
        name="cfmpc_sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
        builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, width=128, height=128,
        rgb1=[0.62, 0.72, 0.86], rgb2=[0.12, 0.14, 0.18],
    )  # fmt: skip
    mat = spec.add_material(name="cfmpc_floor")
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "cfmpc_floor"
    mat.texrepeat = [1.0, 1.0]
    mat.texuniform = True
    for g in spec.geoms:
        if g.name == "floor":
            g.material = "cfmpc_floor"
            g.rgba = [1.0, 1.0, 1.0, 1.0]
        else:
            g.rgba = [g.rgba[0], g.rgba[1], g.rgba[2], g.rgba[3] * robot_alpha]
    names = add_terrain(spec, terrain) if terrain is not None else []
    if names:
        spec.add_texture(
            name="cfmpc_terrain", type=mujoco.mjtTexture.mjTEXTURE_2D,
            builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
            rgb1=[0.66, 0.62, 0.55], rgb2=[0.56, 0.52, 0.46],
            mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.74, 0.71, 0.66],
        )  # fmt: skip
        ground = spec.add_material(name="cfmpc_terrain")
        ground.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "cfmpc_terrain"
        ground.texrepeat = [2.0, 2.0]
        ground.texuniform = True
        for name in names:
            g = spec.geom(name)
            g.material = "cfmpc_terrain"
            g.rgba = [1.0, 1.0, 1.0, 1.0]
    for light in spec.lights:
        light.type = mujoco.mjtLightType.mjLIGHT_DIRECTIONAL
        light.dir = [0.3, 0.5, -1.0]
        light.diffuse = [0.75, 0.75, 0.75]
    model = spec.compile()
    ref = robot.mj_model
    added = (1 if names else 0, len(names))
    if (model.nq, model.nv, model.nbody - added[0], model.ngeom - added[1]) != (
        ref.nq, ref.nv, ref.nbody, ref.ngeom
    ):
        raise RenderError(f"{robot.desc.xml_path}: the picture model differs from the robot's")
    # coarser spheres and capsules than MuJoCo's 28 x 16 (the same picture at 720p, ~20 % less
    # time on software GL, mostly for the overlay's many small spheres)
    model.vis.quality.numslices = 16
    model.vis.quality.numstacks = 8
    model.vis.headlight.ambient[:] = 0.35
    model.vis.headlight.diffuse[:] = 0.45
    model.vis.global_.offwidth = max(int(width), int(model.vis.global_.offwidth))
    model.vis.global_.offheight = max(int(height), int(model.vis.global_.offheight))
    return model


@dataclass(frozen=True)
class CameraView:
    """A camera that looks at a point above the base: azimuth, elevation (deg), distance (m)
    from the look-at point, whose height above the floor is ``height`` (m)."""

    azimuth: float
    elevation: float
    distance: float
    height: float = 0.5

    @classmethod
    def parse(cls, text: str, flag: str = "--camera") -> CameraView:
        """A preset name of :data:`CAMERAS` or ``"AZ,EL,DIST"`` (deg, deg, m)."""
        key = text.strip().lower()
        if key in CAMERAS:
            return CAMERAS[key]
        parts = [p for p in key.replace(" ", "").split(",") if p]
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            vals = []
        if len(vals) != 3 or not all(math.isfinite(v) for v in vals) or vals[2] <= 0:
            raise RenderError(
                f"{flag} {text!r}: expected one of {', '.join(CAMERAS)} or 'AZ,EL,DIST' "
                "(deg, deg, m > 0)"
            )
        return cls(vals[0], vals[1], vals[2])


#: Camera presets of ``--camera``.
CAMERAS: dict[str, CameraView] = {
    "track": CameraView(125.0, -15.0, 2.0, 0.55),
    "side": CameraView(90.0, -6.0, 2.4),
    "front": CameraView(180.0, -8.0, 2.4),
    "back": CameraView(0.0, -10.0, 2.4),
    "top": CameraView(90.0, -88.0, 3.0),
}


def aim_camera(
    cam: Any, view: CameraView, target: Any, *, angles: bool = True, ground: float = 0.0
) -> None:
    """Point a MuJoCo camera (``mujoco.MjvCamera``: a renderer's, or the passive viewer's
    ``cam``) at target (x, y in m; the look-at point at the view's height above the ground,
    whose height there is ``ground``, m) as a free camera; angles: also set the view's
    azimuth, elevation and distance (False keeps the ones a viewer's user chose)."""
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    if angles:
        cam.azimuth, cam.elevation, cam.distance = view.azimuth, view.elevation, view.distance
    cam.lookat[:] = [float(target[0]), float(target[1]), view.height + float(ground)]


def project_points(
    camera: Any, points: NDArray[np.float64], width: int, height: int
) -> NDArray[np.float64]:
    """Pixel coordinates (k, 2: column, row from the top) of world points (k, 3) in a picture
    of width x height pixels from ``camera`` (a scene's ``mujoco.MjvGLCamera`` after
    ``mjv_updateScene``; perspective)."""
    cam = camera
    pos, fwd, up = np.array(cam.pos), np.array(cam.forward), np.array(cam.up)
    right = np.cross(fwd, up)
    rel = np.atleast_2d(points) - pos
    xc, yc, zc = rel @ right, rel @ up, rel @ fwd
    near = cam.frustum_near
    top, bottom, center = cam.frustum_top, cam.frustum_bottom, cam.frustum_center
    half = 0.5 * cam.frustum_width if cam.frustum_width else (
        0.5 * (top - bottom) * width / height)
    x_ndc = (near * xc / zc - center) / half
    y_ndc = (2.0 * near * yc / zc - (top + bottom)) / (top - bottom)
    col = 0.5 * (x_ndc + 1.0) * width
    row = 0.5 * (1.0 - y_ndc) * height
    return np.stack([col, row], axis=1)


class OffscreenRenderer:
    """Renders RGB frames (height, width, 3) of ``model`` into an offscreen buffer.

    backend: an OpenGL backend (default :func:`gl_backend`); extra_geoms: room for overlay
    geoms in the scene. Frames come out top row first.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 1280,
        height: int = 720,
        *,
        backend: str | None = None,
        extra_geoms: int = 2000,
    ) -> None:
        self.width, self.height = int(width), int(height)
        if self.width < 16 or self.height < 16:
            raise RenderError(f"frame size {self.width}x{self.height}: at least 16x16 pixels")
        off = model.vis.global_
        if self.width > off.offwidth or self.height > off.offheight:
            raise RenderError(
                f"frame size {self.width}x{self.height} exceeds the model's offscreen buffer "
                f"{off.offwidth}x{off.offheight} (visual/global offwidth, offheight)"
            )
        self.model = model
        self.backend = backend or gl_backend()
        self._ctx = _gl_context(self.backend, self.width, self.height)
        try:
            self._con = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
            mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._con)
        except Exception as exc:
            self._ctx.free()
            raise RenderError(
                f"MUJOCO_GL={self.backend}: cannot make the MuJoCo render context: {exc}"
            ) from None
        self.scene = mujoco.MjvScene(model, maxgeom=model.ngeom + int(extra_geoms))
        self.option = mujoco.MjvOption()
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False  # acne on software GL, slow
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)
        self._buf = np.empty((self.height, self.width, 3), dtype=np.uint8)

    def look(self, view: CameraView, target: NDArray[np.float64], ground: float = 0.0) -> None:
        """Point the camera at target (x, y in m; the view's height above the ground, at
        height ``ground`` m there)."""
        aim_camera(self.camera, view, target, ground=ground)

    def render(
        self,
        data: mujoco.MjData,
        *,
        draw: Callable[[mujoco.MjvScene], Any] | None = None,
        text: str = "",
        legend: tuple[str, str] | None = None,
    ) -> NDArray[np.uint8]:
        """A frame of ``data`` (positions computed) with the extra geoms ``draw(scene)`` adds,
        a text line at the top left and an optional two-column legend at the bottom left.
        The returned array is reused by the next call."""
        self._ctx.make_current()
        mujoco.mjv_updateScene(
            self.model, data, self.option, None, self.camera,
            mujoco.mjtCatBit.mjCAT_ALL, self.scene,
        )  # fmt: skip
        if draw is not None:
            draw(self.scene)
        mujoco.mjr_render(self._rect, self.scene, self._con)
        font = mujoco.mjtFont.mjFONT_NORMAL
        if text:
            mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_TOPLEFT, self._rect, text, "",
                               self._con)
        if legend is not None:
            mujoco.mjr_overlay(font, mujoco.mjtGridPos.mjGRID_BOTTOMLEFT, self._rect,
                               legend[0], legend[1], self._con)
        mujoco.mjr_readPixels(self._buf, None, self._rect, self._con)
        return self._buf[::-1]

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates (k, 2: column, row from the top) of world points (k, 3) in the
        last rendered frame (perspective camera)."""
        return project_points(self.scene.camera[0], points, self.width, self.height)

    def close(self) -> None:
        """Free the GL resources (idempotent)."""
        if getattr(self, "_ctx", None) is not None:
            self._ctx.make_current()
            self._con.free()
            self._ctx.free()
            self._ctx = None

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
