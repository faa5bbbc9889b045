"""PNG plots of one run from its log (matplotlib ``Figure`` + Agg canvas: no pyplot, no display).

``plot_run(log, out_dir)`` writes base_height.png, forward_velocity.png, solve_time.png,
foot_height.png, joint_torques.png and contact_forces.png and returns their paths.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cfmpc.robot.description import SIDES
from cfmpc.sim.metrics import heading_velocity

if TYPE_CHECKING:
    from cfmpc.sim.log import RunLog

__all__ = ["plot_run", "PLOTS"]

_DPI = 110


def _finish(ax: Axes, log: RunLog, ylabel: str) -> None:
    ax.set_xlabel("time (s)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    fall = log.meta.get("fall_time_s")
    if fall is not None:
        ax.axvline(fall, color="k", ls=":", lw=1, label=f"fall ({fall:.2f} s)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best", fontsize=8)


def _base_height(ax: Axes, log: RunLog) -> None:
    ax.plot(log.t, log.qpos[:, 2], label="base height")
    h = log.meta.get("target_base_height")
    band = log.meta.get("fall_band", 0.10)
    if h is not None:
        ax.axhline(h, color="C1", ls="--", label=f"target {h:.3f} m")
        ax.axhspan(h - band, h + band, color="C1", alpha=0.1, label=f"fall band +-{band:.2f} m")
    ax.set_title("Base height")
    _finish(ax, log, "z (m)")


def _forward_velocity(ax: Axes, log: RunLog) -> None:
    vel = heading_velocity(log.qpos, log.qvel)
    ax.plot(log.t, vel[:, 0], label="forward")
    ax.plot(log.t, vel[:, 1], alpha=0.6, label="lateral")
    target = log.meta.get("target_velocity")
    if target:
        ax.axhline(target[0], color="C0", ls="--", label=f"target vx {target[0]:.2f} m/s")
        if target[1]:
            ax.axhline(target[1], color="C1", ls="--", label=f"target vy {target[1]:.2f} m/s")
    ax.set_title("Base velocity (heading frame)")
    _finish(ax, log, "velocity (m/s)")


def _solve_time(ax: Axes, log: RunLog) -> None:
    solve = np.where(np.isfinite(log.solve_s), log.solve_s, log.step_s) * 1e3
    ax.plot(log.t, solve, ".", ms=3, label="solve time")
    bad = ~log.ok.astype(bool)
    if np.any(bad):
        ax.plot(log.t[bad], solve[bad], "rx", ms=5, label="fallback")
    period = log.meta.get("period")
    if period:
        ax.axhline(period * 1e3, color="r", ls="--", label=f"control period {period * 1e3:g} ms")
    ax.set_ylim(bottom=0.0)
    ax.set_title("Controller step time per tick")
    _finish(ax, log, "time (ms)")


def _foot_height(ax: Axes, log: RunLog) -> None:
    for i, side in enumerate(log.meta.get("sides", list(SIDES))):
        ax.plot(log.t, log.foot_height[:, i], label=side)
        plan = log.contact_plan[:, i].astype(bool)
        if np.any(plan):
            ax.fill_between(
                log.t,
                0,
                1,
                where=plan,
                color=f"C{i}",
                alpha=0.08,
                step="post",
                transform=ax.get_xaxis_transform(),
                label=f"{side} planned contact",
            )
    ax.set_title("Sole heights")
    _finish(ax, log, "z (m)")


def _joint_torques(ax: Axes, log: RunLog) -> None:
    names = log.meta.get("joint_names") or [f"j{i}" for i in range(log.tau.shape[1])]
    for j, name in enumerate(names):
        ax.plot(log.t, log.tau[:, j], lw=1, label=name, ls="-" if j < len(names) / 2 else "--")
    ax.set_title(f"Applied joint torques ({int(np.count_nonzero(log.clipped))} ticks clipped)")
    _finish(ax, log, "torque (N m)")
    if ax.get_legend() is not None:
        ax.legend(loc="upper right", fontsize=6, ncol=2)


def _contact_forces(ax: Axes, log: RunLog) -> None:
    for i, side in enumerate(log.meta.get("sides", list(SIDES))):
        ax.plot(log.t, log.contact_force[:, i, 2], label=f"{side} normal")
    ax.set_title("Floor contact force on the feet (world z)")
    _finish(ax, log, "force (N)")


#: File stem -> plotting function.
PLOTS: dict[str, Callable[[Axes, RunLog], None]] = {
    "base_height": _base_height,
    "forward_velocity": _forward_velocity,
    "solve_time": _solve_time,
    "foot_height": _foot_height,
    "joint_torques": _joint_torques,
    "contact_forces": _contact_forces,
}


def plot_run(log: RunLog, out_dir: str | Path) -> list[Path]:
    """Write one PNG per entry of :data:`PLOTS` into ``out_dir``; returns the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for stem, draw in PLOTS.items():
        fig = Figure(figsize=(8, 4.5), dpi=_DPI, layout="constrained")
        FigureCanvasAgg(fig)
        draw(fig.add_subplot(), log)
        path = out / f"{stem}.png"
        fig.savefig(path)
        paths.append(path)
    return paths
