"""One walking run end to end: robot -> controller -> simulation -> log and summary.

``run_walk(cfg, out_dir=...)`` builds the MPC controller through the single factory
``cfmpc.controller.make_controller(robot, cfg)`` (imported lazily), unless a
``controller_factory`` is passed (tests, baselines). Files written in ``out_dir``:
``log.npz`` + ``meta.json`` (:mod:`cfmpc.sim.logfile`) and ``summary.json``
(:func:`cfmpc.sim.metrics.summarize`, with ``terrain``: the specs of the ground walked on).
The plots of ``cfmpc walk`` (:func:`cfmpc.viz.plots.plot_run`) are drawn by the command line
from the result's log.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from cfmpc.config import Config
from cfmpc.robot import Robot, load_robot
from cfmpc.sim.log import RunLog, json_safe
from cfmpc.sim.logfile import LOG_FILE, META_FILE
from cfmpc.sim.loop import simulate
from cfmpc.sim.plant import plant_for
from cfmpc.sim.terrain import log_terrain
from cfmpc.sim.types import ControllerLike

__all__ = [
    "ControllerFactory",
    "WalkResult",
    "default_out_dir",
    "load_controller_factory",
    "run_walk",
]

#: Builds a controller for a robot and a config.
ControllerFactory = Callable[[Robot, Config], ControllerLike]
SUMMARY_FILE = "summary.json"


def load_controller_factory() -> ControllerFactory:
    """``cfmpc.controller.make_controller`` (imported on first use: it pulls in CasADi)."""
    from cfmpc.controller import make_controller

    return make_controller


def default_out_dir() -> Path:
    """``out/walk-<YYYYmmdd-HHMMSS>`` under the current directory."""
    return Path("out") / time.strftime("walk-%Y%m%d-%H%M%S")


@dataclass
class WalkResult:
    """A finished run: its log, summary (metrics dict) and the files written."""

    log: RunLog
    summary: dict[str, Any]
    out_dir: Path
    log_path: Path
    meta_path: Path
    summary_path: Path


def run_walk(
    cfg: Config,
    *,
    out_dir: str | Path | None = None,
    controller_factory: ControllerFactory | None = None,
    robot: Robot | None = None,
    json_path: str | Path | None = None,
    command_line: Sequence[str] | None = None,
    **sim_options: Any,
) -> WalkResult:
    """Simulate ``cfg`` and write the log and ``summary.json`` (also to ``json_path``).

    robot: default ``load_robot(cfg.sim.robot)``; controller_factory: default
    :func:`load_controller_factory`; sim_options (pushes, callbacks, observers, live, plant,
    ...): the keyword arguments of :class:`~cfmpc.sim.loop.Simulation`; without a ``plant``
    the run's plant is :func:`~cfmpc.sim.plant.plant_for` (``sim.terrain``'s ground). The log
    is saved even if the run stops on an error.
    """
    from cfmpc.sim.metrics import summarize

    out = Path(out_dir) if out_dir is not None else default_out_dir()
    factory = controller_factory if controller_factory is not None else load_controller_factory()
    rob = robot if robot is not None else load_robot(cfg.sim.robot)
    if sim_options.get("plant") is None:
        sim_options["plant"] = plant_for(rob, cfg)
    controller = factory(rob, cfg)
    log = simulate(
        rob,
        controller,
        cfg,
        out_dir=out,
        command_line=command_line,
        **sim_options,
    )
    summary = summarize(log, cfg)
    summary["terrain"] = list(log_terrain(log.meta).specs)
    text = json.dumps(json_safe(summary), indent=2, allow_nan=False) + "\n"
    summary_path = out / SUMMARY_FILE
    summary_path.write_text(text)
    if json_path is not None:
        jp = Path(json_path)
        jp.parent.mkdir(parents=True, exist_ok=True)
        jp.write_text(text)
    return WalkResult(
        log=log,
        summary=summary,
        out_dir=out,
        log_path=out / LOG_FILE,
        meta_path=out / META_FILE,
        summary_path=summary_path,
    )
