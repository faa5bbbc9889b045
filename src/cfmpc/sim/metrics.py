"""Scalar metrics of one walking run, from its :class:`~cfmpc.sim.log.RunLog`.

Velocities are the base's world linear velocity (MuJoCo qvel[0:3]) expressed in the heading
frame (world rotated by the base yaw): forward = along the heading, lateral = to its left.
Errors are taken over all logged ticks (the state each tick started from).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from cfmpc.config import Config
from cfmpc.lie import quat_matrix, yaw

if TYPE_CHECKING:
    from cfmpc.sim.log import RunLog

__all__ = [
    "summarize",
    "yaw_of_qpos",
    "heading_velocity",
    "TRACKING_REL_TOL",
    "TRACKING_ABS_TOL",
    "command_segments",
    "tracking",
    "MEAN_SPEED_WINDOW",
]

#: Window of ``mean_speed_mps`` at the end of the run (s).
MEAN_SPEED_WINDOW = 3.0
#: Tracking tolerance: this fraction of the commanded value (-) ...
TRACKING_REL_TOL = 0.10
#: ... or these absolute errors (vx, vy in m/s; wz in rad/s), whichever is larger.
TRACKING_ABS_TOL = (0.02, 0.02, 0.03)


def yaw_of_qpos(qpos: NDArray[np.float64]) -> NDArray[np.float64]:
    """Base yaw (rad) from MuJoCo qpos rows (quaternion w, x, y, z at 3:7), shape (...,)."""
    return yaw(qpos[..., 3:7], "wxyz")


def heading_velocity(qpos: NDArray[np.float64], qvel: NDArray[np.float64]) -> NDArray[np.float64]:
    """Base velocity of MuJoCo states (..., nq) / (..., nv), shape (..., 3): forward and
    lateral (m/s) in the heading frame, yaw rate (rad/s, world z; the free joint's qvel holds
    the world linear and the body angular velocity)."""
    qpos, qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
    psi = yaw_of_qpos(qpos)
    c, s = np.cos(psi), np.sin(psi)
    vx, vy = qvel[..., 0], qvel[..., 1]
    wz = np.einsum("...j,...j->...", quat_matrix(qpos[..., 3:7], "wxyz")[..., 2, :], qvel[..., 3:6])
    return np.stack([c * vx + s * vy, -s * vx + c * vy, wz], axis=-1)


def command_segments(
    t: NDArray[np.float64], command: NDArray[np.float64], min_duration: float
) -> list[tuple[int, int]]:
    """Tick ranges [i0, i1) over which the command (n, 3) is constant for at least
    ``min_duration`` s (t: tick times, s)."""
    n = len(t)
    if n == 0:
        return []
    change = np.flatnonzero(np.any(np.abs(np.diff(command, axis=0)) > 1e-12, axis=1)) + 1
    bounds = [0, *change.tolist(), n]
    dt = float(t[1] - t[0]) if n > 1 else 0.0
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True)
            if (b - a) * dt >= min_duration - 1e-9]


def tracking(
    log: RunLog, cycle: float, *, min_duration: float | None = None
) -> list[dict[str, Any]]:
    """Steady tracking error and settling time of every constant-command segment of a run.

    The measured motion is :func:`heading_velocity` (true MuJoCo state); within a gait cycle it
    oscillates, so it is averaged over whole cycles (``cycle``, s). Per segment (the command
    constant for at least ``min_duration`` s, default 3 cycles), per component (vx, vy, wz):
    ``steady`` = mean over the segment's second half cut to whole cycles, ``error`` = steady -
    command, ``ok`` = |error| <= max(TRACKING_REL_TOL |command|, TRACKING_ABS_TOL), and
    ``settle_s`` = time from the segment start until the centred one-cycle mean enters that band
    for good (None if it never does before the segment's last half cycle). JSON-ready.
    """
    n = log.n_ticks
    if n < 2:
        return []
    t = np.asarray(log.t, dtype=float)
    dt = float(t[1] - t[0])
    per = max(1, round(cycle / dt))
    vel = heading_velocity(log.qpos, log.qvel)
    cmd = np.asarray(log.command, dtype=float)
    out = []
    for i0, i1 in command_segments(t, cmd, 3.0 * cycle if min_duration is None else min_duration):
        c = cmd[i0]
        length = i1 - i0
        cycles = max(1, (length // 2) // per)
        s0 = i1 - cycles * per
        steady = vel[s0:i1].mean(axis=0)
        tol = np.maximum(TRACKING_REL_TOL * np.abs(c), TRACKING_ABS_TOL)
        err = steady - c
        # centred one-cycle mean over the segment (valid from i0 + per/2 to i1 - per/2)
        kernel = np.ones(per) / per
        settle: list[float | None] = []
        for k in range(3):
            avg = np.convolve(vel[i0:i1, k], kernel, mode="valid")  # avg[j]: ticks j..j+per-1
            inside = np.abs(avg - c[k]) <= tol[k]
            if inside.size == 0 or not inside[-1]:
                settle.append(None)
                continue
            last_out = np.flatnonzero(~inside)
            j = 0 if last_out.size == 0 else int(last_out[-1]) + 1
            settle.append(float(j * dt))  # the first window inside for good starts at tick j
        out.append({
            "t_start": float(t[i0]),
            "t_end": float(t[i1 - 1] + dt),
            "command": c.tolist(),
            "steady": steady.tolist(),
            "error": err.tolist(),
            "tolerance": tol.tolist(),
            "ok": (np.abs(err) <= tol).tolist(),
            "settle_s": settle,
        })
    return out


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _target_height(log: RunLog, cfg: Config) -> float:
    if cfg.target.base_height is not None:
        return float(cfg.target.base_height)
    h = log.meta.get("target_base_height")
    if h is None:
        return float("nan")
    return float(h)


def summarize(log: RunLog, cfg: Config, *, window_s: float = MEAN_SPEED_WINDOW) -> dict[str, Any]:
    """Metrics of a run (JSON-ready; NaN reported as None). Units in the key names.

    fell, duration_s (simulated time reached), distance_m (base displacement along the initial
    heading, first tick to the final state), mean_speed_mps (mean forward heading-frame
    velocity over the last ``window_s`` s, or the whole run if shorter), velocity_rmse_mps
    (RMS of the forward + lateral velocity error vs target.vx / vy, heading frame),
    height_rmse_m (base height vs the target), solve_ms {median, p95, max} (controller's
    step time), sqp_iters_mean, nlp_cost_mean (finite costs), fallbacks (ticks with ok =
    False), realtime_factor (simulated time / wall time of the whole loop), fall_time_s,
    fall_reason, torque_clipped_ticks, ticks, outcome, reason.
    """
    n = log.n_ticks
    t_end = log.t_end
    out: dict[str, Any] = {
        "outcome": log.outcome,
        "reason": log.reason,
        "fell": bool(log.fell),
        "duration_s": float(t_end),
        "fall_time_s": log.meta.get("fall_time_s"),
        "fall_reason": log.meta.get("fall_reason"),
        "ticks": int(n),
        "torque_clipped_ticks": int(np.count_nonzero(log.clipped)),
        "fallbacks": int(np.count_nonzero(~log.ok.astype(bool))),
    }
    nan = float("nan")
    if n:
        p0 = log.qpos[0, :3]
        final = log.final_qpos if np.all(np.isfinite(log.final_qpos)) else log.qpos[-1]
        yaw0 = float(yaw_of_qpos(log.qpos[0]))
        heading = np.array([math.cos(yaw0), math.sin(yaw0)])
        distance = float((final[:2] - p0[:2]) @ heading)
        vel = heading_velocity(log.qpos, log.qvel)
        in_window = log.t >= t_end - window_s - 1e-9
        if not np.any(in_window):
            in_window[:] = True
        mean_speed = float(np.mean(vel[in_window, 0]))
        err = vel[:, :2] - np.array([cfg.target.vx, cfg.target.vy])
        vel_rmse = float(np.sqrt(np.mean(np.sum(err**2, axis=1))))
        h_rmse = float(np.sqrt(np.mean((log.qpos[:, 2] - _target_height(log, cfg)) ** 2)))
    else:
        distance = mean_speed = vel_rmse = h_rmse = nan
    solve = np.asarray(log.solve_s, dtype=float)
    solve = np.where(np.isfinite(solve), solve, np.asarray(log.step_s, dtype=float))
    solve = solve[np.isfinite(solve)] * 1e3
    if solve.size:
        solve_ms = {
            "median": float(np.median(solve)),
            "p95": float(np.percentile(solve, 95)),
            "max": float(np.max(solve)),
        }
    else:
        solve_ms = {"median": None, "p95": None, "max": None}
    cost = np.asarray(log.cost, dtype=float)
    cost = cost[np.isfinite(cost)]
    wall = log.meta.get("wall_s")
    out.update(
        distance_m=_f(distance),
        mean_speed_mps=_f(mean_speed),
        velocity_rmse_mps=_f(vel_rmse),
        height_rmse_m=_f(h_rmse),
        solve_ms=solve_ms,
        sqp_iters_mean=_f(float(np.mean(log.sqp_iter))) if n else None,
        nlp_cost_mean=_f(float(np.mean(cost))) if cost.size else None,
        realtime_factor=_f(t_end / wall) if wall else None,
    )
    return out
