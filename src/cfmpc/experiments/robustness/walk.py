"""The walk of one scenario (runs in the workers): the perturbed plant, the push or the
command profile, and the summary with the scenario's own measurements."""

from __future__ import annotations

import math
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cfmpc.config import Config
from cfmpc.experiments.robustness.scenarios import rounded
from cfmpc.experiments.robustness.suites import RobustnessError
from cfmpc.sim.log import json_safe
from cfmpc.sim.perturb import perturbation_from_mapping
from cfmpc.sim.types import LiveCommand, Push

__all__ = ["CommandProfile", "scenario_walk"]

class CommandProfile:
    """A :class:`~cfmpc.sim.types.LiveInput` that plays a velocity command profile.

    segments: (t_start s, vx m/s, vy m/s, wz rad/s, ramp s); from t_start the command moves
    linearly over ``ramp`` seconds from the previous one to (vx, vy, wz), then holds it.
    """

    def __init__(self, segments: Sequence[Sequence[float]]) -> None:
        segs = sorted((tuple(float(x) for x in s) for s in segments), key=lambda s: s[0])
        for s in segs:
            if len(s) != 5 or not all(math.isfinite(x) for x in s) or s[4] < 0.0:
                raise RobustnessError(f"command segment {s!r}: expected (t, vx, vy, wz, ramp >= 0)")
        self.segments = segs
        self._last: tuple[float, float, float] | None = None

    def command(self, t: float) -> tuple[float, float, float]:
        """The command (vx, vy, wz) at time t (s)."""
        prev = np.zeros(3)
        cur = np.zeros(3)
        for t0, vx, vy, wz, ramp in self.segments:
            if t + 1e-9 < t0:
                break
            target = np.array([vx, vy, wz])
            if ramp > 0.0 and t < t0 + ramp:
                cur = prev + (target - prev) * (t - t0) / ramp
            else:
                cur = target
            prev = target
        return (rounded(cur[0]), rounded(cur[1]), rounded(cur[2]))

    def poll(self, t: float) -> LiveCommand:
        """A new velocity when the profile's command changed since the last poll."""
        c = self.command(t)
        if c == self._last:
            return LiveCommand()
        self._last = c
        return LiveCommand(velocity=c)


def scenario_walk(
    cfg: Config, scenario: Mapping[str, Any], *, out_dir: str | Path | None = None
) -> dict[str, Any]:
    """Walk one scenario (a RunTask's ``scenario``) and return the walk summary
    (:func:`cfmpc.sim.metrics.summarize`) with ``extra``: success, fall time and
    reason, the plant's mass, the deepest sole penetration below a flat ground (m), and per
    kind the push (its yaw at the push, deg) or the command tracking
    (:func:`cfmpc.sim.metrics.tracking`). The log goes to ``out_dir`` if given."""
    from cfmpc.controller import make_controller
    from cfmpc.robot import load_robot
    from cfmpc.sim.loop import simulate
    from cfmpc.sim.metrics import summarize, tracking, yaw_of_qpos
    from cfmpc.sim.plant import plant_for

    robot = load_robot(cfg.sim.robot)
    pert = perturbation_from_mapping(scenario.get("perturbation") or {}, "scenario.perturbation")
    plant = plant_for(robot, cfg, pert)  # a terrain scenario's ground replaces sim.terrain
    assert plant is not None
    pushes: list[Push] = []
    if scenario.get("push"):
        p = scenario["push"]
        pushes.append(Push(float(p["start"]), float(p["duration"]), tuple(p["force"])))
    live = CommandProfile(scenario["segments"]) if scenario.get("segments") else None
    controller = make_controller(robot, cfg)
    meta = {"scenario": json_safe(dict(scenario))}
    with tempfile.TemporaryDirectory(prefix="cfmpc-robust-") as tmp:
        log = simulate(robot, controller, cfg, out_dir=out_dir if out_dir is not None else tmp,
                       pushes=pushes, live=live, plant=plant, meta=meta)
    summary = summarize(log, cfg)
    solve = np.asarray(log.solve_s, dtype=float)
    solve = solve[np.isfinite(solve)]
    summary["solve_ms"]["mean"] = 1e3 * float(solve.mean()) if solve.size else None
    # sole below the flat ground (> 0); not judged on terrain (the soles' xy are not logged)
    pen = -np.asarray(log.foot_height) if plant.terrain.flat else np.zeros(0)
    extra: dict[str, Any] = {
        "success": log.outcome == "completed",
        "outcome": log.outcome,
        "fall_time_s": log.meta.get("fall_time_s"),
        "stop_time_s": None if log.outcome == "completed" else log.t_end,
        "reason": log.reason,
        "mass_kg": float(np.sum(plant.model.body_mass)),
        "max_penetration_m": float(np.max(pen)) if pen.size else None,
        "fallbacks": int(np.count_nonzero(~log.ok.astype(bool))),
    }
    if pushes:
        i = int(np.searchsorted(log.t, pushes[0].start - 1e-9))
        if i < log.n_ticks:
            extra["yaw_at_push_deg"] = math.degrees(float(yaw_of_qpos(log.qpos[i])))
        extra["push_start_s"] = pushes[0].start
    if live is not None:
        extra["tracking"] = tracking(log, cfg.gait.cycle_time)
    summary["extra"] = json_safe(extra)
    return summary
