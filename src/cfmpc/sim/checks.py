"""Why a run stops: the checks of the loop (:mod:`cfmpc.sim.loop`) at every tick start.

Resolution: one tick. A NaN/inf state or a MuJoCo instability warning (MuJoCo resets the data
on BADQPOS / BADQVEL / BADQACC, so warnings are checked after every ``mj_step`` call:
:func:`unstable_warning`) stops the run with outcome "error"; the base height above the ground
leaving target +- ``fall_band`` (target = ``target.base_height`` or the standing keyframe's)
or a ground contact of any geom other than the two foot geoms is a fall (outcome "fell",
:func:`fall_reason`). A measured state (what the controller is about to receive) that is
non-finite or implausible (:func:`implausible_state`: an unnormalised quaternion, a base faster
than :data:`PLAUSIBLE_BASE_SPEED`, joints far outside their range or faster than
:data:`PLAUSIBLE_JOINT_SPEED` x their limit) stops the run ("error") with one line naming the
tick and the entry. A controller exception or a non-finite / mis-sized torque stops the run
("error"); ``controller.max_consecutive_failures`` failed ticks in a row stop it ("failed").
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import mujoco
import numpy as np
from numpy.typing import NDArray

from cfmpc.robot import Robot

__all__ = [
    "FALL_BAND",
    "PLAUSIBLE_BASE_SPEED",
    "PLAUSIBLE_BASE_RATE",
    "PLAUSIBLE_JOINT_SPEED",
    "PLAUSIBLE_JOINT_MARGIN",
    "unstable_warning",
    "implausible_state",
    "fall_reason",
]

#: Allowed base-height deviation from the target before a run counts as fallen (m).
FALL_BAND = 0.10
#: Largest plausible measured base speed (m/s) and angular speed (rad/s) of a walking biped.
PLAUSIBLE_BASE_SPEED = 20.0
PLAUSIBLE_BASE_RATE = 50.0
#: Largest plausible measured joint speed, as a multiple of the joint's velocity limit (-).
PLAUSIBLE_JOINT_SPEED = 10.0
#: Largest plausible measured excursion of a joint beyond its range (rad).
PLAUSIBLE_JOINT_MARGIN = 1.0
_BAD_WARNINGS = tuple(
    (int(getattr(mujoco.mjtWarning, name)), name[len("mjWARN_") :])
    for name in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")
)
_BAD_IDS = sorted(idx for idx, _ in _BAD_WARNINGS)
# consecutive in MuJoCo's enum: one slice of the counts reads them (checked every period)
_BAD_WARNING_IDS = (slice(_BAD_IDS[0], _BAD_IDS[-1] + 1)
                    if _BAD_IDS == list(range(_BAD_IDS[0], _BAD_IDS[-1] + 1))
                    else np.array(_BAD_IDS))


def unstable_warning(data: mujoco.MjData) -> str | None:
    """The name of the first MuJoCo instability warning data has counted (BADQPOS, BADQVEL,
    BADQACC, BADCTRL), or None."""
    counts = data.warning.number
    if not counts[_BAD_WARNING_IDS].any():
        return None
    for idx, name in _BAD_WARNINGS:
        if counts[idx] > 0:
            return name
    return None


def implausible_state(
    robot: Robot, q: NDArray[np.float64], v: NDArray[np.float64]
) -> str | None:
    """Why a measured Pinocchio state (q, v) cannot be a walking robot's, or None.

    Non-finite entries; a base quaternion of norm off 1 by more than 1e-3; a base faster than
    :data:`PLAUSIBLE_BASE_SPEED` (m/s) or :data:`PLAUSIBLE_BASE_RATE` (rad/s); a joint more
    than :data:`PLAUSIBLE_JOINT_MARGIN` (rad) outside its range or faster than
    :data:`PLAUSIBLE_JOINT_SPEED` x its velocity limit. The text names the entry and its value.
    """
    if q.shape != (robot.nq,) or v.shape != (robot.nv,):
        return f"shapes q {q.shape}, v {v.shape}, expected ({robot.nq},), ({robot.nv},)"
    for name, arr in (("q", q), ("v", v)):
        if np.isfinite(arr).all():
            continue
        bad = np.flatnonzero(~np.isfinite(arr))
        return f"{name}[{bad[0]}] = {float(arr[bad[0]])!r} is not finite"
    b = q[3:7].tolist() + v[0:6].tolist()
    norm = math.sqrt(b[0] * b[0] + b[1] * b[1] + b[2] * b[2] + b[3] * b[3])
    if abs(norm - 1.0) > 1e-3:
        return f"base quaternion q[3:7] has norm {norm:.6g}, not 1"
    lin = math.sqrt(b[4] * b[4] + b[5] * b[5] + b[6] * b[6])
    ang = math.sqrt(b[7] * b[7] + b[8] * b[8] + b[9] * b[9])
    if lin > PLAUSIBLE_BASE_SPEED:
        return f"base speed |v[0:3]| = {lin:.4g} m/s exceeds {PLAUSIBLE_BASE_SPEED:g} m/s"
    if ang > PLAUSIBLE_BASE_RATE:
        return f"base angular speed |v[3:6]| = {ang:.4g} rad/s exceeds {PLAUSIBLE_BASE_RATE:g}"
    qj, vj = q[7:], v[6:]
    out = np.maximum(robot.q_min - qj, qj - robot.q_max)
    j = int(np.argmax(out))
    if out[j] > PLAUSIBLE_JOINT_MARGIN:
        return (
            f"joint {robot.joint_names[j]} (q[{7 + j}]) = {qj[j]:.4g} rad is "
            f"{out[j]:.3g} rad outside its range [{robot.q_min[j]:.3g}, {robot.q_max[j]:.3g}]"
        )
    ratio = np.abs(vj) / robot.v_max
    j = int(np.argmax(ratio))
    if ratio[j] > PLAUSIBLE_JOINT_SPEED:
        return (
            f"joint {robot.joint_names[j]} velocity (v[{6 + j}]) = {vj[j]:.4g} rad/s exceeds "
            f"{PLAUSIBLE_JOINT_SPEED:g} x its limit {robot.v_max[j]:g} rad/s"
        )
    return None


def fall_reason(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    ground: float,
    target_height: float,
    fall_band: float,
    ground_ids: frozenset[int],
    feet: Sequence[int],
) -> str | None:
    """Why the state of ``data`` (positions computed) is a fall, or None: the base height
    above the ground (``ground``: its height under the base, m) off ``target_height`` by more
    than ``fall_band`` (m), or a contact of a ground geom (``ground_ids``) with a geom that is
    not one of the ``feet``."""
    d = data
    z = float(d.qpos[2])
    if abs(z - ground - target_height) > fall_band:
        above = f" ({z - ground:.3f} m above the ground)" if ground else ""
        return (
            f"base height {z:.3f} m{above} left the band {target_height:.3f} +- "
            f"{fall_band:.2f} m"
        )
    g1, g2 = d.contact.geom1, d.contact.geom2
    for i in range(d.ncon):
        a, b = int(g1[i]), int(g2[i])
        other = b if a in ground_ids else a if b in ground_ids else -1
        if other >= 0 and other not in feet:
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, other)
            return f"geom {name or f'#{other}'!r} touched the floor"
    return None
