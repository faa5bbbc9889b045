"""Views of a run, above the simulation: pictures and videos from its log, its plots, the
interactive viewer and its keyboard commands. Nothing here is part of the loop's logic: the
viewer is a tick observer and a live input of :class:`cfmpc.sim.Simulation`, the rest reads a
:class:`cfmpc.sim.RunLog`.

    from cfmpc.viz import VideoOptions, plot_run, render_log
    render_log(load_log("out/walk"), "walk.mp4", VideoOptions(fps=30))
    plot_run(load_log("out/walk"), "out/walk/plots")

Modules: :mod:`~cfmpc.viz.render` (offscreen OpenGL, cameras), :mod:`~cfmpc.viz.overlay` (the
plan as scene geoms), :mod:`~cfmpc.viz.video` (a log's frames, MP4 / GIF),
:mod:`~cfmpc.viz.plots` (PNG plots of a log), :mod:`~cfmpc.viz.keys` (keyboard commands),
:mod:`~cfmpc.viz.viewer` (MuJoCo's passive viewer).
"""

from cfmpc.viz.keys import KEYS, KeyCommands
from cfmpc.viz.overlay import OverlayStyle, PlanGeometry, PlanOverlay, draw_plan
from cfmpc.viz.plots import PLOTS, plot_run
from cfmpc.viz.render import (
    CAMERAS,
    CameraView,
    OffscreenRenderer,
    RenderError,
    gl_backend,
    render_model,
)
from cfmpc.viz.video import LogFrames, VideoError, VideoOptions, VideoStats, render_log
from cfmpc.viz.viewer import InteractiveViewer, display_available, open_interactive_viewer

__all__ = [
    "CAMERAS",
    "KEYS",
    "PLOTS",
    "CameraView",
    "InteractiveViewer",
    "KeyCommands",
    "LogFrames",
    "OffscreenRenderer",
    "OverlayStyle",
    "PlanGeometry",
    "PlanOverlay",
    "RenderError",
    "VideoError",
    "VideoOptions",
    "VideoStats",
    "display_available",
    "draw_plan",
    "gl_backend",
    "open_interactive_viewer",
    "plot_run",
    "render_log",
    "render_model",
]
