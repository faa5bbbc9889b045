"""The MuJoCo loop: pure torque control at ``controller.rate_hz`` with a zero-order hold.

Timing (dt = ``sim.timestep``, k = period / dt physics steps per control period, both s):

* Tick i starts at simulated time t_i (an integer number of physics steps). The loop reads
  the state, calls ``controller.step(t_i, q, v)`` and maps the returned joint torques to the
  actuators (``ctrl = pinv(B_joints) tau``: ctrl order = actuator order), clipped to each
  actuator's ``ctrlrange`` (clipped ticks are counted and logged).
* ``controller.realtime = false`` (default): the simulation is paused while the controller
  runs; the new torque acts from t_i and is held for k steps; t_{i+1} = t_i + k dt.
* ``controller.realtime = true``: the step's wall time s, measured with the loop's ``clock``,
  becomes a delay of d = ceil(s / dt) physics steps. The previous tick's torque keeps acting
  for d steps (before the first torque arrives: ``initial_tau``, default zero), the new torque
  acts from t_i + d dt. If d < k the new torque is held to t_{i+1} = t_i + k dt; otherwise the
  next tick starts when the solve ends, t_{i+1} = t_i + d dt (the state the next tick reads is
  the one at the moment the solve finished). ``TickResult.solve_s`` is logged, not used.
* The run ends at ``sim.duration`` (the last hold is cut there), at a fall, or on an error.

Checks at every tick start (resolution: one tick): a NaN/inf state or a MuJoCo instability
warning (MuJoCo resets the data on BADQPOS / BADQVEL / BADQACC, so warnings are checked after
every ``mj_step`` call) stops the run with outcome "error"; the base height above the ground
leaving target +- ``fall_band`` (target = ``target.base_height`` or the standing keyframe's)
or a ground contact of any geom other than the two foot geoms is a fall (outcome "fell"). A
measured state (what the controller is about to receive) that is non-finite or implausible
(:func:`implausible_state`: an unnormalised quaternion, a base faster than
:data:`PLAUSIBLE_BASE_SPEED`, joints far outside their range or faster than
:data:`PLAUSIBLE_JOINT_SPEED` x their limit) stops the run ("error") with one line naming the
tick and the entry. A controller exception or a non-finite / mis-sized torque stops the run
("error"); ``controller.max_consecutive_failures`` failed ticks in a row stop it ("failed").
The log is built and saved in a ``finally`` block, so it survives every stop, including
KeyboardInterrupt; with an ``out_dir`` it is also written in chunks as the run goes
(:func:`cfmpc.sim.log.start_log`), so a killed process keeps all but the last chunk.

Plant (``plant``, :class:`cfmpc.sim.perturb.Plant`): the perturbed model to simulate instead
of the robot's, the ground geoms and height (falls are judged against them), and the sensor
model between the true state and the controller (state delay, noise). Without one the
controller receives the true state of the robot's own model on the flat floor.

Live input (``live``, e.g. the viewer's keyboard): polled at every tick start before the
state is read, outside the controller's timing. A new velocity goes to the controller's
``set_command(vx, vy, wz)`` (logged per tick as ``command``), pushes join the run's pushes
(and ``meta["pushes"]``), a reset puts the robot back to the initial state (simulated time runs
on) and resets the controller; each command is listed in ``meta["live_events"]``. Observers
(``observers``) get a :class:`~cfmpc.sim.types.TickInfo` after every tick, callbacks
``(model, data, t)``; neither is timed as part of the controller's step.

Physics runs in chunks of ``mujoco.mj_step(m, d, nstep=n)`` between events (tick starts,
torque arrival, push start / end); there is no per-physics-step Python work.
"""

from __future__ import annotations

import bisect
import copy
import math
import platform
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

import cfmpc
from cfmpc.config import Config, config_hash, to_dict
from cfmpc.errors import one_line
from cfmpc.robot import Robot, mj_to_pin_q, mj_to_pin_v
from cfmpc.sim.log import CHUNK_TICKS, LogRecorder, RunLog, save_log, start_log
from cfmpc.sim.perturb import Plant
from cfmpc.sim.types import (
    ControllerLike,
    LiveCommand,
    LiveInput,
    Push,
    SimError,
    TickCallback,
    TickInfo,
    TickObserver,
    TickResult,
)

__all__ = [
    "FALL_BAND",
    "PLAUSIBLE_BASE_SPEED",
    "PLAUSIBLE_BASE_RATE",
    "PLAUSIBLE_JOINT_SPEED",
    "PLAUSIBLE_JOINT_MARGIN",
    "implausible_state",
    "Simulation",
    "simulate",
    "initial_state",
    "target_base_height",
    "foot_contact_forces",
    "versions",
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
_EPS = 1e-9
_BAD_WARNINGS = tuple(
    (int(getattr(mujoco.mjtWarning, name)), name[len("mjWARN_") :])
    for name in ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC", "mjWARN_BADCTRL")
)
_BAD_IDS = sorted(idx for idx, _ in _BAD_WARNINGS)
# consecutive in MuJoCo's enum: one slice of the counts reads them (checked every period)
_BAD_WARNING_IDS = (slice(_BAD_IDS[0], _BAD_IDS[-1] + 1)
                    if _BAD_IDS == list(range(_BAD_IDS[0], _BAD_IDS[-1] + 1))
                    else np.array(_BAD_IDS))


def versions() -> dict[str, str]:
    """Versions of cfmpc, Python, numpy, MuJoCo and Pinocchio (for run metadata)."""
    out = {
        "cfmpc": cfmpc.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "mujoco": mujoco.__version__,
    }
    try:
        import pinocchio

        out["pinocchio"] = str(pinocchio.__version__)
    except ImportError:  # pragma: no cover - pinocchio is a dependency
        pass
    return out


def target_base_height(robot: Robot, cfg: Config) -> float:
    """Base height reference (m): ``target.base_height``, else the standing keyframe's."""
    h = cfg.target.base_height
    return float(robot.qpos_stand[2] if h is None else h)


def initial_state(
    robot: Robot, model: mujoco.MjModel, cfg: Config
) -> tuple[mujoco.MjData, dict[str, Any]]:
    """MjData at the standing keyframe, perturbed by seeded Gaussian noise (``cfg.sim``).

    ``init_q_std`` (rad) perturbs the joint angles only (clipped to their ranges); the base is
    then shifted vertically so the lowest sole corner touches z = 0 (feet neither float nor
    penetrate). ``init_v_std`` (m/s, rad/s) perturbs all of qvel (base and joints).
    Returns the data (after ``mj_forward``) and a dict of the perturbation applied.
    """
    sim = cfg.sim
    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, robot.mj_stand_key_id)
    rng = np.random.default_rng(sim.seed)
    dq = np.zeros(robot.nj)
    dv = np.zeros(robot.nv)
    if sim.init_q_std > 0.0:
        dq = rng.normal(0.0, sim.init_q_std, robot.nj)
        joints = np.clip(d.qpos[7:] + dq, robot.q_min, robot.q_max)
        dq = joints - d.qpos[7:]
        d.qpos[7:] = joints
        mujoco.mj_kinematics(model, d)
        corners = [c for s in robot.sides for c in robot.mj_corner_site_ids[s]]
        d.qpos[2] -= float(np.min(d.site_xpos[corners, 2]))
    if sim.init_v_std > 0.0:
        dv = rng.normal(0.0, sim.init_v_std, robot.nv)
        d.qvel[:] += dv
    mujoco.mj_forward(model, d)
    return d, {"seed": sim.seed, "dq_joints": dq.tolist(), "dv": dv.tolist()}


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


def foot_contact_forces(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    floor: int | Sequence[int],
    feet: Sequence[int],
) -> NDArray[np.float64]:
    """Ground force on each foot geom, world frame (N), shape (len(feet), 3).

    floor: the ground geom id, or several (terrain). Sum over the ground contacts of each
    foot of ``mj_contactForce`` (normal + tangential, in the contact frame) rotated to the
    world; the sign makes it the force ON the foot.
    """
    out = np.zeros((len(feet), 3))
    ncon = data.ncon
    if ncon == 0:
        return out
    ground = (floor,) if isinstance(floor, int | np.integer) else tuple(floor)
    contact = data.contact
    foot_of = {int(g): j for j, g in enumerate(feet)}
    rows, signs, foot = [], [], []
    for i, (a, b) in enumerate(zip(contact.geom1.tolist(), contact.geom2.tolist(),
                                   strict=True)):
        if a in ground:
            other, sign = b, 1.0  # the normal points from geom1 (floor) to geom2 (foot)
        elif b in ground:
            other, sign = a, -1.0
        else:
            continue
        j = foot_of.get(other)
        if j is not None:
            rows.append(i)
            signs.append(sign)
            foot.append(j)
    if not rows:
        return out
    f6 = np.empty((len(rows), 6))
    for k, i in enumerate(rows):
        mujoco.mj_contactForce(model, data, i, f6[k])
    # each contact's force in the world: R^T f (the frame's rows are the contact axes)
    frames = contact.frame[rows].reshape(-1, 3, 3)
    world = np.matmul(frames.transpose(0, 2, 1), f6[:, :3, None])[:, :, 0]
    np.add.at(out, foot, world * np.asarray(signs)[:, None])  # in contact order, as a loop
    return out


class _Stop(Exception):
    """Internal: end the run with an outcome and a reason."""

    def __init__(self, outcome: str, reason: str, detail: str | None = None):
        super().__init__(reason)
        self.outcome = outcome
        self.reason = reason
        self.detail = detail


def _error_line(exc: BaseException) -> str:
    text = one_line(exc)
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


class Simulation:
    """One closed-loop run of ``controller`` on ``robot`` under ``cfg`` (see the module doc).

    pushes: external base forces; callbacks: observers called after every tick with
    (model, data, t); observers: called after every tick with a TickInfo; live: a live input
    polled at every tick start (velocity commands, pushes, reset); clock: wall clock (s) used
    to measure the controller's step (and hence the realtime delay), inject a fake one for
    deterministic tests; initial_tau: joint torques
    (N m) acting before the first torque arrives in realtime mode (default zero);
    fall_band: allowed base-height deviation (m); meta: extra metadata for the log; plant:
    the perturbed plant (:class:`~cfmpc.sim.perturb.Plant`, built for ``sim.timestep``);
    chunk_ticks: ticks per log chunk written as the run goes (with an ``out_dir``).
    """

    def __init__(
        self,
        robot: Robot,
        controller: ControllerLike,
        cfg: Config,
        *,
        pushes: Sequence[Push] = (),
        callbacks: Sequence[TickCallback] = (),
        observers: Sequence[TickObserver] = (),
        live: LiveInput | None = None,
        clock: Callable[[], float] = time.perf_counter,
        initial_tau: NDArray[np.float64] | None = None,
        fall_band: float = FALL_BAND,
        meta: dict[str, Any] | None = None,
        plant: Plant | None = None,
        chunk_ticks: int = CHUNK_TICKS,
    ) -> None:
        self.robot = robot
        self.controller = controller
        self.cfg = cfg
        self.pushes = tuple(pushes)
        for p in self.pushes:
            if not isinstance(p, Push):
                raise SimError(f"pushes: expected cfmpc.sim.Push items, got {type(p).__name__}")
        self.callbacks = tuple(callbacks)
        self.observers = tuple(observers)
        self.live = live
        self.live_events: list[dict[str, Any]] = []
        self.clock = clock
        self.fall_band = float(fall_band)
        self.extra_meta = dict(meta or {})
        self.plant = plant
        self.chunk_ticks = int(chunk_ticks)

        if plant is not None:
            if plant.robot is not robot:
                raise SimError("plant: built for another robot object than the simulation's")
            if abs(plant.timestep - cfg.sim.timestep) > 1e-15:
                raise SimError(
                    f"plant: built for timestep {plant.timestep!r} s, the run uses "
                    f"sim.timestep = {cfg.sim.timestep!r} s"
                )
            self.model = plant.model
            self.extra_meta.setdefault("plant", plant.describe())
        else:
            self.model = copy.copy(robot.mj_model)  # the robot's model stays untouched
        self.model.opt.timestep = cfg.sim.timestep
        self.dt = float(cfg.sim.timestep)
        self.steps_per_tick = round(cfg.controller.period / self.dt)
        self.total_steps = math.ceil(cfg.sim.duration / self.dt - _EPS)
        self.realtime = bool(cfg.controller.realtime)
        self.target_height = target_base_height(robot, cfg)

        bj = np.asarray(robot.B[6:, :], dtype=float)  # joint torques = bj @ ctrl
        self._bj = bj
        self._ctrl_of_tau = np.linalg.pinv(bj)
        if not np.allclose(bj @ self._ctrl_of_tau, np.eye(robot.nj), atol=1e-9):
            raise SimError(
                f"{robot.desc.xml_path}: <actuator>: the actuators cannot produce every joint "
                "torque (B is not of full row rank)"
            )
        self._ctrl_lo = np.asarray(robot.ctrl_min, dtype=float)
        self._ctrl_hi = np.asarray(robot.ctrl_max, dtype=float)
        self._feet = tuple(robot.mj_foot_geom_ids[s] for s in robot.sides)
        self._soles = [robot.mj_sole_site_ids[s] for s in robot.sides]
        self._floor = robot.mj_floor_geom_id
        self._ground = plant.ground_geoms if plant is not None else (self._floor,)
        self._ground_set = frozenset(self._ground)
        self._base = robot.mj_base_body_id

        self._schedule_pushes()

        tau0 = np.zeros(robot.nj) if initial_tau is None else np.asarray(initial_tau, float)
        if tau0.shape != (robot.nj,) or not np.all(np.isfinite(tau0)):
            raise SimError(f"initial_tau: expected {robot.nj} finite joint torques (N m)")
        self._ctrl_initial = np.clip(self._ctrl_of_tau @ tau0, self._ctrl_lo, self._ctrl_hi)

        self.data: mujoco.MjData | None = None
        self.step = 0
        self.physics_wall_s = 0.0
        self.physics_calls = 0

    # ------------------------------------------------------------------ helpers

    def _schedule_pushes(self) -> None:
        """The pushes as physics-step intervals [s0, s1) and their sorted event steps."""
        self._push_steps = [
            (round(p.start / self.dt), max(round(p.end / self.dt), round(p.start / self.dt) + 1))
            for p in self.pushes
        ]
        self._push_events = sorted({s for iv in self._push_steps for s in iv})

    def _apply_live(
        self, d: mujoco.MjData, cmd: LiveCommand, t: float, command: tuple[float, float, float]
    ) -> tuple[tuple[float, float, float], bool]:
        """Apply a live command at tick start t (s); the new commanded velocity and whether the
        state was reset."""
        if cmd.velocity is not None:
            vel = tuple(float(x) for x in cmd.velocity)
            if len(vel) != 3 or not all(math.isfinite(x) for x in vel):
                raise _Stop("error", f"live input: velocity {cmd.velocity!r}: not 3 finite numbers")
            if vel != command:
                set_command = getattr(self.controller, "set_command", None)
                if set_command is None:
                    raise _Stop(
                        "error",
                        f"live input: {type(self.controller).__name__} has no "
                        "set_command(vx, vy, wz) for velocity commands",
                    )
                try:
                    set_command(*vel)
                except Exception as exc:
                    raise _Stop(
                        "error", f"controller.set_command raised {_error_line(exc)}"
                    ) from exc
                command = (vel[0], vel[1], vel[2])
                self.live_events.append({"t": t, "kind": "velocity", "value": list(vel)})
        if cmd.pushes:
            for p in cmd.pushes:
                if not isinstance(p, Push):
                    raise _Stop("error", f"live input: push {p!r} is not a cfmpc.sim.Push")
                self.live_events.append({"t": t, "kind": "push", "value": p.to_dict()})
            self.pushes = self.pushes + tuple(cmd.pushes)
            self._schedule_pushes()
        reset = bool(cmd.reset)
        if reset:
            d0, _ = initial_state(self.robot, self.model, self.cfg)
            d.qpos[:], d.qvel[:] = d0.qpos, d0.qvel
            d.act[:] = d0.act
            d.qacc_warmstart[:] = 0.0
            d.time = t
            mujoco.mj_forward(self.model, d)
            self.live_events.append({"t": t, "kind": "reset", "value": None})
        return command, reset

    def _push_force(self, step: int) -> NDArray[np.float64]:
        f = np.zeros(3)
        for p, (s0, s1) in zip(self.pushes, self._push_steps, strict=True):
            if s0 <= step < s1:
                f += p.force
        return f

    def _check_warnings(self, d: mujoco.MjData) -> None:
        counts = d.warning.number
        if not counts[_BAD_WARNING_IDS].any():
            return
        for idx, name in _BAD_WARNINGS:
            if counts[idx] > 0:
                raise _Stop(
                    "error",
                    f"simulation unstable at t = {self.step * self.dt:.3f} s: MuJoCo warning "
                    f"{name} (NaN, inf or huge value; MuJoCo reset the state)",
                )

    def _advance(self, n: int, ctrl: NDArray[np.float64]) -> None:
        """n physics steps with ``ctrl`` held, split only at push events."""
        d = self.data
        assert d is not None
        d.ctrl[:] = ctrl
        end = self.step + n
        while self.step < end:
            i = bisect.bisect_right(self._push_events, self.step)
            nxt = min(end, self._push_events[i]) if i < len(self._push_events) else end
            if self.pushes:
                d.xfrc_applied[self._base, :3] = self._push_force(self.step)
            w0 = time.perf_counter()
            plant = self.plant
            if plant is not None and plant.per_step:  # the sensor keeps every step's state
                for _ in range(nxt - self.step):
                    mujoco.mj_step(self.model, d)
                    plant.record(d)
                self.physics_calls += nxt - self.step
            else:
                mujoco.mj_step(self.model, d, nstep=nxt - self.step)
                self.physics_calls += 1
            self.physics_wall_s += time.perf_counter() - w0
            self.step = nxt
            self._check_warnings(d)

    def _check_state(self, d: mujoco.MjData) -> None:
        self._check_warnings(d)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            raise _Stop("error", f"non-finite state (NaN/inf) at t = {self.step * self.dt:.3f} s")

    def _fall_reason(self, d: mujoco.MjData) -> str | None:
        z = float(d.qpos[2])
        ground = 0.0
        if self.plant is not None:
            ground = self.plant.ground_height(float(d.qpos[0]), float(d.qpos[1]))
        if abs(z - ground - self.target_height) > self.fall_band:
            above = f" ({z - ground:.3f} m above the ground)" if ground else ""
            return (
                f"base height {z:.3f} m{above} left the band {self.target_height:.3f} +- "
                f"{self.fall_band:.2f} m"
            )
        g1, g2 = d.contact.geom1, d.contact.geom2
        ground_ids = self._ground_set
        for i in range(d.ncon):
            a, b = int(g1[i]), int(g2[i])
            other = b if a in ground_ids else a if b in ground_ids else -1
            if other >= 0 and other not in self._feet:
                name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, other)
                return f"geom {name or f'#{other}'!r} touched the floor"
        return None

    def _check_result(self, res: Any) -> NDArray[np.float64]:
        nj = self.robot.nj
        tau = getattr(res, "tau", None)
        if tau is None:
            raise _Stop("error", f"controller returned {type(res).__name__}, not a TickResult")
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (nj,):
            raise _Stop("error", f"controller returned tau of shape {tau.shape}, expected ({nj},)")
        if not np.isfinite(tau).all():
            raise _Stop(
                "error", f"controller returned non-finite tau at t = {self.step * self.dt:.3f} s"
            )
        return tau

    def _meta(self, command_line: Sequence[str] | None) -> dict[str, Any]:
        r, cfg = self.robot, self.cfg
        return {
            "robot": r.name,
            "robot_folder": str(r.desc.folder),
            "joint_names": list(r.joint_names),
            "actuator_names": list(r.actuator_names),
            "sides": list(r.sides),
            "config": to_dict(cfg),
            "config_hash": config_hash(cfg),
            "versions": versions(),
            "command_line": list(sys.argv if command_line is None else command_line),
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "timestep": self.dt,
            "period": cfg.controller.period,
            "steps_per_tick": self.steps_per_tick,
            "duration": cfg.sim.duration,
            "realtime": self.realtime,
            "target_base_height": self.target_height,
            "target_velocity": [cfg.target.vx, cfg.target.vy, cfg.target.wz],
            "fall_band": self.fall_band,
            "pushes": [p.to_dict() for p in self.pushes],
            "controller_class": type(self.controller).__qualname__,
            **self.extra_meta,
        }

    # ------------------------------------------------------------------ the loop

    def run(
        self, out_dir: str | Path | None = None, command_line: Sequence[str] | None = None
    ) -> RunLog:
        """Run to the end, a fall or an error; save to ``out_dir`` (if given) in any case."""
        r, cfg = self.robot, self.cfg
        d, perturbation = initial_state(r, self.model, cfg)
        self.data, self.step = d, 0
        meta = self._meta(command_line)
        meta["initial_perturbation"] = perturbation
        chunks = start_log(out_dir, meta) if out_dir is not None else None
        rec = LogRecorder(nq=r.nq, nv=r.nv, nq_mj=self.model.nq, nj=r.nj, nu=r.nu, meta=meta,
                          chunk_dir=chunks, chunk_ticks=self.chunk_ticks)
        if self.plant is not None:
            self.plant.reset(d)
        outcome, reason, detail = "completed", None, None
        fall_time: float | None = None
        ctrl_now = self._ctrl_initial.copy()
        k, dt, n_total = self.steps_per_tick, self.dt, self.total_steps
        max_fail = cfg.controller.max_consecutive_failures
        fails = clipped_ticks = 0
        tgt = cfg.target
        command = (float(tgt.vx), float(tgt.vy), float(tgt.wz))
        ctrl_wall = reset_wall = 0.0
        wall0 = time.perf_counter()
        try:
            try:
                w0 = time.perf_counter()
                self.controller.reset(0.0, mj_to_pin_q(d.qpos), mj_to_pin_v(d.qpos, d.qvel))
                reset_wall = time.perf_counter() - w0
            except Exception as exc:
                raise _Stop(
                    "error", f"controller.reset raised {_error_line(exc)}", traceback.format_exc()
                ) from exc
            while True:
                self._check_state(d)
                # positions / contacts of the current state (mj_step leaves them 1 step stale)
                mujoco.mj_forward(self.model, d)
                self._check_warnings(d)
                fall = self._fall_reason(d)
                if fall is not None:
                    fall_time = self.step * dt
                    raise _Stop("fell", f"{fall} at t = {fall_time:.3f} s")
                if self.step >= n_total:
                    break
                t = self.step * dt
                if self.live is not None:
                    try:
                        live_cmd = self.live.poll(t)
                    except Exception as exc:
                        raise _Stop(
                            "error",
                            f"live input {type(self.live).__name__} raised {_error_line(exc)}",
                            traceback.format_exc(),
                        ) from exc
                    command, was_reset = self._apply_live(d, live_cmd, t, command)
                    if was_reset:
                        ctrl_now = self._ctrl_initial.copy()
                        fails = 0
                        if self.plant is not None:
                            self.plant.reset(d)
                        try:
                            self.controller.reset(
                                t, mj_to_pin_q(d.qpos), mj_to_pin_v(d.qpos, d.qvel)
                            )
                        except Exception as exc:
                            raise _Stop(
                                "error",
                                f"controller.reset raised {_error_line(exc)}",
                                traceback.format_exc(),
                            ) from exc
                qpos, qvel = d.qpos.copy(), d.qvel.copy()
                if self.plant is None:
                    q, v = mj_to_pin_q(qpos), mj_to_pin_v(qpos, qvel)
                else:
                    q, v = self.plant.measure(qpos, qvel)
                bad = implausible_state(r, q, v)
                if bad is not None:
                    raise _Stop(
                        "error",
                        f"measured state at tick {len(rec)} (t = {t:.3f} s): {bad}; the "
                        "controller was not called",
                    )
                contact = foot_contact_forces(self.model, d, self._ground, self._feet)
                heights = d.site_xpos[self._soles, 2].copy()
                push = self._push_force(self.step)

                c0, w0 = self.clock(), time.perf_counter()
                try:
                    res: TickResult = self.controller.step(t, q.copy(), v.copy())
                except Exception as exc:
                    raise _Stop(
                        "error",
                        f"controller.step raised {_error_line(exc)} at t = {t:.3f} s",
                        traceback.format_exc(),
                    ) from exc
                step_s = float(self.clock() - c0)
                ctrl_wall += time.perf_counter() - w0
                tau_cmd = self._check_result(res)

                raw = self._ctrl_of_tau @ tau_cmd
                ctrl_new = np.clip(raw, self._ctrl_lo, self._ctrl_hi)
                clipped = bool(np.any(ctrl_new != raw))
                clipped_ticks += clipped
                if self.realtime:
                    delay = max(0, math.ceil(step_s / dt - _EPS))
                    self._advance(min(delay, n_total - self.step), ctrl_now)
                    t_apply = self.step * dt
                    ctrl_now = ctrl_new
                    rest = min(max(k - delay, 0), n_total - self.step)
                else:
                    t_apply = t
                    ctrl_now = ctrl_new
                    rest = min(k, n_total - self.step)
                rec.add(
                    t=t,
                    q=q,
                    v=v,
                    qpos=qpos,
                    qvel=qvel,
                    tau_cmd=tau_cmd,
                    tau=self._bj @ ctrl_new,
                    ctrl=ctrl_new,
                    clipped=clipped,
                    t_apply=t_apply,
                    contact_force=contact,
                    foot_height=heights,
                    push_force=push,
                    step_s=step_s,
                    result=res,
                    command=command,
                )
                self._advance(rest, ctrl_now)

                fails = 0 if getattr(res, "ok", True) else fails + 1
                if fails >= max_fail:
                    raise _Stop(
                        "failed",
                        f"{fails} consecutive failed solves (controller.max_consecutive_failures"
                        f" = {max_fail}) at t = {t:.3f} s",
                    )
                if self.observers:
                    info = TickInfo(
                        model=self.model, data=d, t=t, t_now=self.step * dt, q=q, v=v,
                        result=res, contact_force=contact, push_force=push, command=command,
                    )  # fmt: skip
                    for ob in self.observers:
                        try:
                            ob(info)
                        except Exception as exc:
                            raise _Stop(
                                "error",
                                f"observer {type(ob).__name__} raised {_error_line(exc)}",
                                traceback.format_exc(),
                            ) from exc
                for cb in self.callbacks:
                    try:
                        cb(self.model, d, self.step * dt)
                    except Exception as exc:
                        raise _Stop(
                            "error",
                            f"callback {type(cb).__name__} raised {_error_line(exc)}",
                            traceback.format_exc(),
                        ) from exc
        except _Stop as stop:
            outcome, reason, detail = stop.outcome, stop.reason, stop.detail
        except KeyboardInterrupt:
            outcome, reason = "interrupted", f"KeyboardInterrupt at t = {self.step * dt:.3f} s"
            raise
        except BaseException as exc:
            outcome, reason = "error", f"internal error: {_error_line(exc)}"
            detail = traceback.format_exc()
            raise
        finally:
            wall = time.perf_counter() - wall0
            rec.final_qpos = d.qpos.copy()
            rec.final_qvel = d.qvel.copy()
            steps = self.step
            rec.meta.update(
                outcome=outcome,
                reason=reason,
                traceback=detail,
                t_end=steps * dt,
                fall_time_s=fall_time,
                fall_reason=reason if outcome == "fell" else None,
                ticks=len(rec),
                torque_clipped_ticks=int(clipped_ticks),
                wall_s=wall,
                reset_wall_s=reset_wall,
                controller_wall_s=ctrl_wall,
                physics_wall_s=self.physics_wall_s,
                physics_steps=steps,
                physics_calls=self.physics_calls,
                physics_us_per_step=1e6 * self.physics_wall_s / steps if steps else None,
                loop_overhead_s=wall - ctrl_wall - self.physics_wall_s - reset_wall,
                pushes=[p.to_dict() for p in self.pushes],
                live_events=list(self.live_events),
            )
            log = rec.build()
            if out_dir is not None:
                save_log(log, out_dir)
        return log


def simulate(
    robot: Robot,
    controller: ControllerLike,
    cfg: Config,
    *,
    out_dir: str | Path | None = None,
    command_line: Sequence[str] | None = None,
    **options: Any,
) -> RunLog:
    """Run one closed-loop simulation, ``Simulation(robot, controller, cfg, **options)`` (its
    keyword arguments: pushes, callbacks, observers, live, plant, ...); saves to ``out_dir``
    if given."""
    return Simulation(robot, controller, cfg, **options).run(out_dir, command_line)
