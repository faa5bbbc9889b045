"""Deterministic stand-ins for the robustness suite's scenario walk (module level, so spawned
and Ray workers and ``cfmpc robustness --walk robust_fakes:fake_scenario_walk`` import them).

Rules: a push recovers up to ``push_limit(direction, phase)`` N s; a level run fails for
friction < 0.45, payload ratio > 1.3, state delay > 25 ms, and noise scale > 3 on odd seeds
only (a stochastic failure); a terrain run fails above ``TERRAIN_LIMITS[set]`` (its run 2,
the third start place, of slope_down already above 4 deg); commands track vx and vy exactly
and wz at half its value (so the tracking goal is missed on wz), and the -0.2 m/s step falls
at 3.5 s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from cfmpc.config import Config


def push_limit(direction_deg: float, phase: str) -> float:
    """The largest impulse (N s) the fake robot recovers from."""
    base = 14.0 if phase == "ds" else 9.0
    return base + 6.0 * math.cos(math.radians(direction_deg))


#: The largest terrain size (deg or cm) the fake robot walks, per terrain limit.
TERRAIN_LIMITS = {"slope_up": 3.3, "slope_down": 5.5, "step_up": 1.2, "step_down": 2.6,
                  "stairs_up": 4.5, "stairs_down": 7.0, "rough": 1.7}


def _fails(scenario: Mapping[str, Any], seed: int) -> bool:
    kind = scenario["kind"]
    if kind == "terrain":
        limit = TERRAIN_LIMITS[scenario["set"]]
        if scenario["set"] == "slope_down" and scenario["spec"].endswith(",0.42"):
            limit = 4.0
        return scenario["size"] > limit
    if kind == "push":
        return scenario["impulse_Ns"] > push_limit(scenario["direction_deg"], scenario["phase"])
    if kind == "level":
        name, x = scenario["set"], scenario["level"]
        return ((name == "friction" and x < 0.45) or (name == "payload" and x > 1.3)
                or (name == "state_delay" and x > 25.0) or (name == "noise" and x > 3.0
                                                             and seed % 2 == 1))
    return kind == "commands" and scenario["name"].startswith("step -0.2")


def fake_scenario_walk(cfg: Config, scenario: Mapping[str, Any]) -> dict[str, Any]:
    """A pretend walk of one scenario: a summary like scenario_walk's, with ``extra``."""
    seed = cfg.sim.seed
    fell = _fails(scenario, seed)
    duration = cfg.sim.duration
    t_fall = 3.5 if scenario["kind"] == "commands" else 0.6 * duration
    extra: dict[str, Any] = {
        "success": not fell, "outcome": "fell" if fell else "completed",
        "fall_time_s": t_fall if fell else None, "stop_time_s": t_fall if fell else None,
        "reason": "base too low" if fell else None, "mass_kg": 22.0,
        "max_penetration_m": 0.001, "fallbacks": 0,
    }
    if scenario["kind"] == "push":
        extra["push_start_s"] = scenario["push"]["start"]
        extra["yaw_at_push_deg"] = 0.0
    if scenario["kind"] == "commands":
        c = list(scenario["segments"][-1][1:4])
        steady = [c[0], c[1], 0.5 * c[2]]
        tol = [max(0.1 * abs(c[0]), 0.02), max(0.1 * abs(c[1]), 0.02), max(0.1 * abs(c[2]), 0.03)]
        err = [s - x for s, x in zip(steady, c, strict=True)]
        extra["tracking"] = [] if fell else [{
            "t_start": scenario["segments"][-1][0], "t_end": duration, "command": c,
            "steady": steady, "error": err, "tolerance": tol,
            "ok": [abs(e) <= t for e, t in zip(err, tol, strict=True)],
            "settle_s": [0.5, 0.5, None if abs(err[2]) > tol[2] else 0.5],
        }]
    return {
        "outcome": extra["outcome"], "reason": extra["reason"], "fell": fell,
        "duration_s": t_fall if fell else duration, "fall_time_s": extra["fall_time_s"],
        "fall_reason": extra["reason"], "distance_m": 0.3 * duration, "mean_speed_mps": 0.3,
        "velocity_rmse_mps": 0.07, "height_rmse_m": 0.002,
        "solve_ms": {"mean": 6.0, "median": 6.0, "p95": 7.0, "max": 9.0},
        "sqp_iters_mean": 3.0, "nlp_cost_mean": 1.0, "fallbacks": 0, "realtime_factor": 50.0,
        "torque_clipped_ticks": 0, "ticks": int(100 * duration), "extra": extra,
    }


def crashing_scenario_walk(cfg: Config, scenario: Mapping[str, Any]) -> dict[str, Any]:
    """Raises for friction levels (a crashed run), else as fake_scenario_walk."""
    if scenario.get("set") == "friction":
        raise RuntimeError("boom")
    return fake_scenario_walk(cfg, scenario)
