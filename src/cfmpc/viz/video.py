"""Videos of a run from its log: frames at a fixed rate, the plan overlays, MP4 or GIF.

Frame f shows simulated time ``t_from + f * speed / fps`` (s), with the state, predictions,
contact forces and push of the latest tick at or before it; frames run while that time is
before ``t_to`` (default: the end of the run). Everything comes from the log (rendering never
runs inside the simulation, so a run's solve times do not depend on it), and a frame depends
only on its time: ``cfmpc replay LOG --video`` of a walk's log gives the frames of
``cfmpc walk --video``. The camera looks at the base position averaged over +-0.5 s of the
log (a steady picture through the gait's sway), at the view's height above the ground there.
The ground is the run's terrain, rebuilt from the log's metadata
(:func:`cfmpc.sim.terrain.log_terrain`). Text line: time, commanded velocity, measured
velocity (heading frame, mean over the last 0.5 s), the tick's solve time and the fallbacks so
far. Videos narrower than 1280 px are rendered at the smallest integer multiple of their size
that is at least 1280 px wide and scaled down (same picture at every size).

Encoders: ``.mp4`` through imageio-ffmpeg (the optional extra ``video``: its wheel carries an
ffmpeg binary), H.264 yuv420p; ``.gif`` through Pillow.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.config import Config, from_mapping
from cfmpc.errors import CfmpcError
from cfmpc.robot import Robot, load_robot
from cfmpc.sim.log import RunLog
from cfmpc.sim.metrics import heading_velocity
from cfmpc.sim.terrain import log_terrain
from cfmpc.viz.overlay import OverlayStyle, PlanOverlay, draw_plan, status_text
from cfmpc.viz.render import CameraView, OffscreenRenderer, RenderError, render_model

__all__ = [
    "LEGEND",
    "VIDEO_TYPES",
    "VideoError",
    "VideoOptions",
    "VideoStats",
    "LogFrames",
    "check_output",
    "frame_ticks",
    "log_config",
    "log_robot",
    "open_writer",
    "render_log",
]

#: File suffixes :func:`open_writer` can write.
VIDEO_TYPES = (".mp4", ".gif")
#: The overlay's legend (two columns).
LEGEND = (
    "base path (horizon)\nWB sole paths\nSRB footholds / feet\ncontact forces\npush",
    "yellow\ncyan\nmagenta\ngreen\nred",
)
_WINDOW = 0.5  # s: camera smoothing (centred) and measured-velocity mean (trailing)
_LAYOUT_WIDTH = 1280  # px: smaller videos are rendered at a multiple of their size and scaled
# down, so text and overlays keep their proportions


class VideoError(CfmpcError):
    """A video option or output file is malformed, or the encoder is missing."""


@dataclass(frozen=True)
class VideoOptions:
    """fps: frames per second of the file; width, height: pixels; speed: simulated seconds
    per video second; t_from, t_to: simulated time span (s, None = whole run); camera: a
    preset of :data:`cfmpc.viz.render.CAMERAS` or ``"AZ,EL,DIST"``; overlays: draw the plan,
    forces and text."""

    fps: float = 30.0
    width: int = 1280
    height: int = 720
    speed: float = 1.0
    t_from: float | None = None
    t_to: float | None = None
    camera: str = "track"
    overlays: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.fps) and 1.0 <= self.fps <= 240.0):
            raise VideoError(f"--fps: expected 1..240 frames per second, got {self.fps!r}")
        if not (16 <= int(self.width) <= 7680 and 16 <= int(self.height) <= 4320):
            raise VideoError(f"--size: expected 16x16 .. 7680x4320, got {self.width}x{self.height}")
        if int(self.width) % 2 or int(self.height) % 2:
            raise VideoError(f"--size: width and height must be even, got {self.width}x"
                             f"{self.height}")
        if not (math.isfinite(self.speed) and self.speed > 0.0):
            raise VideoError(f"--speed: expected a positive factor, got {self.speed!r}")
        for name, val in (("--from", self.t_from), ("--to", self.t_to)):
            if val is not None and not (math.isfinite(val) and val >= 0.0):
                raise VideoError(f"{name}: expected a time >= 0 s, got {val!r}")
        if self.t_from is not None and self.t_to is not None and self.t_to <= self.t_from:
            raise VideoError(f"--from/--to: empty span {self.t_from} .. {self.t_to} s")
        try:
            CameraView.parse(self.camera)
        except RenderError as exc:
            raise VideoError(str(exc)) from None

    @staticmethod
    def parse_size(text: str) -> tuple[int, int]:
        """(width, height) from ``"WxH"`` (pixels)."""
        parts = text.lower().replace(" ", "").split("x")
        try:
            w, h = (int(p) for p in parts)
        except ValueError:
            raise VideoError(f"--size {text!r}: expected WIDTHxHEIGHT, e.g. 1280x720") from None
        return w, h


@dataclass
class VideoStats:
    """A written video: path, frames, size (pixels), fps, render and encode time per frame
    (ms, wall clock), file size (bytes), GL backend."""

    path: Path
    frames: int
    width: int
    height: int
    fps: float
    render_ms_per_frame: float
    encode_ms_per_frame: float
    bytes: int
    backend: str

    def describe(self) -> str:
        """One line for the command line."""
        return (
            f"{self.path} ({self.frames} frames, {self.width}x{self.height}, {self.fps:g} fps, "
            f"{self.bytes / 1e6:.2f} MB; render {self.render_ms_per_frame:.1f} ms/frame, "
            f"encode {self.encode_ms_per_frame:.1f} ms/frame, MUJOCO_GL={self.backend})"
        )


def frame_ticks(log: RunLog, options: VideoOptions) -> tuple[NDArray[np.float64], NDArray[Any]]:
    """Frame times (s) and the log tick each frame shows (module doc)."""
    if log.n_ticks == 0:
        raise VideoError("the log has no ticks: nothing to render")
    t0 = float(log.t[0]) if options.t_from is None else float(options.t_from)
    t1 = log.t_end if options.t_to is None else min(float(options.t_to), log.t_end)
    if t0 >= t1:
        raise VideoError(f"--from/--to: {t0:g} .. {t1:g} s is outside the run "
                         f"({float(log.t[0]):g} .. {log.t_end:g} s)")
    step = options.speed / options.fps
    n = max(1, math.ceil((t1 - t0) / step - 1e-9))
    times = t0 + step * np.arange(n)
    ticks = np.clip(np.searchsorted(log.t, times + 1e-9, side="right") - 1, 0, log.n_ticks - 1)
    return times, ticks


def log_config(log: RunLog) -> Config:
    """The run's config from its metadata."""
    try:
        return from_mapping(Config, log.meta["config"], "log meta.json")
    except KeyError:
        raise VideoError("log meta.json: config: missing") from None


def log_robot(log: RunLog) -> Robot:
    """The run's robot: its folder from the metadata, else its name."""
    folder = log.meta.get("robot_folder")
    if folder and Path(folder).is_dir():
        return load_robot(folder if "/" in str(folder) else f"./{folder}")
    name = log.meta.get("robot")
    if not name:
        raise VideoError("log meta.json: robot: missing")
    return load_robot(name)


class LogFrames:
    """Renders the frames of a log (module doc); ``render(f)`` is frame f."""

    def __init__(
        self,
        log: RunLog,
        options: VideoOptions | None = None,
        *,
        robot: Robot | None = None,
        style: OverlayStyle | None = None,
        backend: str | None = None,
    ) -> None:
        self.log = log
        self.options = options or VideoOptions()
        self.robot = robot if robot is not None else log_robot(log)
        if log.qpos.shape[1:] != (self.robot.mj_model.nq,):
            raise VideoError(f"the log's states (nq {log.qpos.shape[1:]}) do not fit robot "
                             f"{self.robot.name!r} (nq {self.robot.mj_model.nq})")
        self.cfg = log_config(log)
        self.style = style
        self.view = CameraView.parse(self.options.camera)
        self.times, self.ticks = frame_ticks(log, self.options)
        o = self.options
        self.scale = max(1, math.ceil(_LAYOUT_WIDTH / int(o.width)))
        rw, rh = self.scale * int(o.width), self.scale * int(o.height)
        self.terrain = log_terrain(log.meta)
        self.model = render_model(self.robot, rw, rh, terrain=self.terrain)
        self.data = mujoco.MjData(self.model)
        self.overlay = PlanOverlay(self.robot, self.cfg)
        self._lookat = self._smoothed_base()
        self._ground = self.terrain.height(self._lookat[:, 0], self._lookat[:, 1])
        self._measured, self._fallbacks = self._status_arrays()
        self.renderer = OffscreenRenderer(self.model, rw, rh, backend=backend)

    def __len__(self) -> int:
        return int(self.times.size)

    def _smoothed_base(self) -> NDArray[np.float64]:
        log = self.log
        xy = log.qpos[:, :2]
        lo = np.searchsorted(log.t, log.t - _WINDOW, side="left")
        hi = np.searchsorted(log.t, log.t + _WINDOW, side="right")
        c = np.vstack([np.zeros((1, 2)), np.cumsum(xy, axis=0)])
        return (c[hi] - c[lo]) / (hi - lo)[:, None]

    def _status_arrays(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        log = self.log
        vel = heading_velocity(log.qpos, log.qvel)
        lo = np.searchsorted(log.t, log.t - _WINDOW + 1e-9, side="left")
        hi = np.arange(1, log.n_ticks + 1)
        c = np.vstack([np.zeros((1, 3)), np.cumsum(vel, axis=0)])
        meas = (c[hi] - c[lo]) / (hi - lo)[:, None]
        return meas, np.cumsum(~np.asarray(log.ok, dtype=bool))

    def text(self, f: int) -> str:
        """The text line of frame f."""
        i = int(self.ticks[f])
        log = self.log
        return status_text(float(self.times[f]), log.command[i], self._measured[i],
                           1e3 * float(log.solve_s[i]), int(self._fallbacks[i]))

    def render(self, f: int, *, overlays: bool | None = None) -> NDArray[np.uint8]:
        """Frame f (height, width, 3), top row first; overlays: default the options'."""
        img = self._render(f, overlays)
        if self.scale == 1:
            return img
        from PIL import Image

        size = (int(self.options.width), int(self.options.height))
        return np.asarray(Image.fromarray(np.ascontiguousarray(img)).resize(size, Image.BOX))

    def project(self, points: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel coordinates (k, 2: column, row) of world points (k, 3) in the last frame."""
        return self.renderer.project(points) / self.scale

    def _render(self, f: int, overlays: bool | None) -> NDArray[np.uint8]:
        i = int(self.ticks[f])
        log, d = self.log, self.data
        d.qpos[:] = log.qpos[i]
        d.qvel[:] = log.qvel[i]
        mujoco.mj_forward(self.model, d)
        self.renderer.look(self.view, self._lookat[i], float(self._ground[i]))
        show = self.options.overlays if overlays is None else overlays
        if not show:
            return self.renderer.render(d)
        geo = self.overlay.from_log(log, i)
        return self.renderer.render(
            d, draw=lambda scn: draw_plan(scn, geo, self.style), text=self.text(f),
            legend=LEGEND,
        )  # fmt: skip

    def close(self) -> None:
        """Free the renderer."""
        self.renderer.close()


class _Mp4Writer:
    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        try:
            import imageio_ffmpeg
        except ImportError:
            raise VideoError(
                f"--video {path}: MP4 needs imageio-ffmpeg: pip install 'cfmpc[video]' "
                "(or write a .gif)"
            ) from None
        self._gen = imageio_ffmpeg.write_frames(
            str(path), (width, height), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
            quality=7, macro_block_size=2, ffmpeg_log_level="error",
            output_params=["-threads", "1"],
        )  # fmt: skip
        self._gen.send(None)

    def write(self, frame: NDArray[np.uint8]) -> None:
        self._gen.send(np.ascontiguousarray(frame))

    def close(self) -> None:
        self._gen.close()


class _GifWriter:
    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        self.path, self.fps = path, fps
        self._frames: list[Any] = []

    def write(self, frame: NDArray[np.uint8]) -> None:
        from PIL import Image

        img = Image.fromarray(np.ascontiguousarray(frame))
        self._frames.append(img.quantize(colors=128, method=Image.Quantize.MEDIANCUT))

    def close(self) -> None:
        if self._frames:
            self._frames[0].save(
                self.path, save_all=True, append_images=self._frames[1:], loop=0,
                duration=round(1000.0 / self.fps), optimize=True, disposal=1,
            )  # fmt: skip
        self._frames = []


def check_output(path: str | Path) -> Path:
    """The output path if its type is known and its encoder installed (before a long run)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in VIDEO_TYPES:
        raise VideoError(f"--video {p}: unknown video type {suffix or '(none)'!r}; use "
                         + " or ".join(VIDEO_TYPES))
    if p.is_dir():
        raise VideoError(f"--video {p}: is a directory")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise VideoError(
                f"--video {p}: MP4 needs imageio-ffmpeg: pip install 'cfmpc[video]' "
                "(or write a .gif)"
            ) from None
    return p


def open_writer(path: str | Path, width: int, height: int, fps: float) -> Any:
    """A frame writer (``write(frame)``, ``close()``) for an ``.mp4`` or ``.gif`` path."""
    p = check_output(path)
    suffix = p.suffix.lower()
    if p.parent and not p.parent.exists():
        try:
            p.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise VideoError(f"--video {p}: cannot create the folder: {exc}") from None
    if suffix == ".gif":
        return _GifWriter(p, width, height, fps)
    return _Mp4Writer(p, width, height, fps)


def render_log(
    log: RunLog,
    path: str | Path,
    options: VideoOptions | None = None,
    *,
    robot: Robot | None = None,
    on_frame: Callable[[int, int], None] | None = None,
) -> VideoStats:
    """Write the video of a log to ``path`` (.mp4 or .gif); on_frame(done, total) after each
    frame (progress). The file is written to a temporary name and renamed when complete."""
    opts = options or VideoOptions()
    p = check_output(path)
    tmp = p.with_name(f".{p.stem}.partial{p.suffix}")
    frames = LogFrames(log, opts, robot=robot)
    writer: Any = None
    render_s = encode_s = 0.0
    try:
        writer = open_writer(tmp, opts.width, opts.height, opts.fps)
        total = len(frames)
        for f in range(total):
            w0 = time.perf_counter()
            img = frames.render(f)
            w1 = time.perf_counter()
            writer.write(img)
            w2 = time.perf_counter()
            render_s += w1 - w0
            encode_s += w2 - w1
            if on_frame is not None:
                on_frame(f + 1, total)
        w0 = time.perf_counter()
        writer.close()
        encode_s += time.perf_counter() - w0
        writer = None
        os.replace(tmp, p)
    finally:
        if writer is not None:
            try:
                writer.close()
            except Exception:  # the original error matters, not the half-written file's
                pass
        frames.close()
        if tmp.exists():
            tmp.unlink()
    n = total
    return VideoStats(
        path=p, frames=n, width=opts.width, height=opts.height, fps=opts.fps,
        render_ms_per_frame=1e3 * render_s / n, encode_ms_per_frame=1e3 * encode_s / n,
        bytes=p.stat().st_size, backend=frames.renderer.backend,
    )  # fmt: skip
