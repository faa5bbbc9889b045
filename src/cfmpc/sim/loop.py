"""The MuJoCo loop: pure torque control at ``controller.rate_hz`` with a zero-order hold.

Timing (dt = ``sim.timestep``, k = period / dt physics steps per control period, both s):

* Tick i starts at simulated time t_i (an integer number of physics steps). The loop reads
  the state, calls ``controller.step(t_i, q, v)`` and maps the returned joint torques to the
  actuators (``ctrl = pinv(B_joints) tau``: ctrl order = actuator order), clipped to each
  actuator's ``ctrlrange`` (clipped ticks are counted and logged).
* ``controller.realtime = false`` (default): the simulation is paused while the controller
  runs; the new torque acts from t_i and is held for k steps; t_{i+1} = t_i + k dt.
* ``controller.realtime = true``: the step's solve time s becomes a delay of d = ceil(s / dt)
  physics steps. The previous tick's torque keeps acting for d steps (before the first torque
  arrives: ``initial_tau``, default zero), the new torque acts from t_i + d dt. If d < k the
  new torque is held to t_{i+1} = t_i + k dt; otherwise the next tick starts when the solve
  ends, t_{i+1} = t_i + d dt (the state the next tick reads is the one at the moment the solve
  finished): a slow solve both delays the torque and stretches the control period. s is the
  step's wall time measured with the loop's ``clock`` (``controller.solve_time_model =
  "measured"``; ``TickResult.solve_s`` is then logged, not used) or the controller's modelled
  ``TickResult.solve_s`` (any other model, e.g. "paper": the run no longer depends on the
  machine).
* The run ends at ``sim.duration`` (the last hold is cut there), at a fall, or on an error.

Checks at every tick start (:mod:`cfmpc.sim.checks`): an unstable or non-finite state, an
implausible measurement or a bad torque stops the run with outcome "error", the base leaving
its height band or a ground contact of a geom other than the feet with "fell",
``controller.max_consecutive_failures`` failed ticks in a row with "failed".
The log is built and saved in a ``finally`` block, so it survives every stop, including
KeyboardInterrupt; with an ``out_dir`` it is also written in chunks as the run goes
(:func:`cfmpc.sim.logfile.start_log`), so a killed process keeps all but the last chunk.

Plant (``plant``, :class:`cfmpc.sim.plant.Plant`): the perturbed model to simulate instead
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

import copy
import inspect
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
from cfmpc.interfaces import ContactReading
from cfmpc.robot import Robot, mj_to_pin_q, mj_to_pin_v
from cfmpc.sim.checks import FALL_BAND, fall_reason, implausible_state, unstable_warning
from cfmpc.sim.log import CHUNK_TICKS, LogRecorder, RunLog
from cfmpc.sim.logfile import save_log, start_log
from cfmpc.sim.physics import Physics
from cfmpc.sim.plant import Plant
from cfmpc.sim.state import foot_contact_forces, initial_state, target_base_height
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

__all__ = ["Simulation", "simulate", "versions"]

_EPS = 1e-9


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


def _guarded(what: str, fn: Callable[..., Any], *args: Any) -> Any:
    """``fn(*args)``; an exception stops the run (outcome "error", naming ``what``)."""
    try:
        return fn(*args)
    except Exception as exc:
        raise _Stop("error", f"{what} raised {_error_line(exc)}", traceback.format_exc()) from exc


class Simulation:
    """One closed-loop run of ``controller`` on ``robot`` under ``cfg`` (see the module doc).

    pushes: external base forces; callbacks: observers called after every tick with
    (model, data, t); observers: called after every tick with a TickInfo; live: a live input
    polled at every tick start (velocity commands, pushes, reset); clock: wall clock (s) used
    to measure the controller's step (and hence the realtime delay), inject a fake one for
    deterministic tests; initial_tau: joint torques
    (N m) acting before the first torque arrives in realtime mode (default zero);
    fall_band: allowed base-height deviation (m); meta: extra metadata for the log; plant:
    the perturbed plant (:class:`~cfmpc.sim.plant.Plant`, built for ``sim.timestep``);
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
        for p in pushes:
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
        self.measured = cfg.controller.solve_time_model == "measured"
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
        # a controller whose step takes ``contact`` gets the feet's force readings
        try:
            params = inspect.signature(controller.step).parameters
        except (TypeError, ValueError):
            params = {}
        self._takes_contact = "contact" in params
        self._soles = [robot.mj_sole_site_ids[s] for s in robot.sides]
        self._floor = robot.mj_floor_geom_id
        self._ground = plant.ground_geoms if plant is not None else (self._floor,)
        self._ground_set = frozenset(self._ground)
        self.physics = Physics(self.model, robot.mj_base_body_id, self.dt, pushes, plant,
                               self._check_warnings)

        tau0 = np.zeros(robot.nj) if initial_tau is None else np.asarray(initial_tau, float)
        if tau0.shape != (robot.nj,) or not np.all(np.isfinite(tau0)):
            raise SimError(f"initial_tau: expected {robot.nj} finite joint torques (N m)")
        self._ctrl_initial = np.clip(self._ctrl_of_tau @ tau0, self._ctrl_lo, self._ctrl_hi)

    # ------------------------------------------------------------------ helpers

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
            self.physics.add_pushes(cmd.pushes)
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

    def _check_warnings(self, d: mujoco.MjData) -> None:
        name = unstable_warning(d)
        if name is not None:
            raise _Stop(
                "error",
                f"simulation unstable at t = {self.physics.step * self.dt:.3f} s: MuJoCo warning "
                f"{name} (NaN, inf or huge value; MuJoCo reset the state)",
            )

    def _check_state(self, d: mujoco.MjData) -> None:
        self._check_warnings(d)
        if not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
            t = self.physics.step * self.dt
            raise _Stop("error", f"non-finite state (NaN/inf) at t = {t:.3f} s")

    def _fall_reason(self, d: mujoco.MjData) -> str | None:
        ground = 0.0
        if self.plant is not None:
            ground = self.plant.ground_height(float(d.qpos[0]), float(d.qpos[1]))
        return fall_reason(self.model, d, ground, self.target_height, self.fall_band,
                           self._ground_set, self._feet)

    def _check_result(self, res: Any) -> NDArray[np.float64]:
        nj = self.robot.nj
        tau = getattr(res, "tau", None)
        if tau is None:
            raise _Stop("error", f"controller returned {type(res).__name__}, not a TickResult")
        tau = np.asarray(tau, dtype=float)
        if tau.shape != (nj,):
            raise _Stop("error", f"controller returned tau of shape {tau.shape}, expected ({nj},)")
        if not np.isfinite(tau).all():
            t = self.physics.step * self.dt
            raise _Stop("error", f"controller returned non-finite tau at t = {t:.3f} s")
        return tau

    def _modelled_solve(self, res: Any, t: float) -> float:
        """The controller's modelled solve time (s) of the tick at t (s): its finite,
        non-negative ``solve_s``."""
        s = float(getattr(res, "solve_s", math.nan))
        if not (math.isfinite(s) and s >= 0.0):
            model = self.cfg.controller.solve_time_model
            raise _Stop("error", f"controller reported solve_s = {s!r} at t = {t:.3f} s; "
                        f"controller.solve_time_model = {model!r} needs a finite time >= 0")
        return s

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
            "pushes": [p.to_dict() for p in self.physics.pushes],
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
        ph = self.physics
        ph.start(d)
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
            w0 = time.perf_counter()
            _guarded("controller.reset", self.controller.reset, 0.0, mj_to_pin_q(d.qpos),
                     mj_to_pin_v(d.qpos, d.qvel))
            reset_wall = time.perf_counter() - w0
            while True:
                self._check_state(d)
                # positions / contacts of the current state (mj_step leaves them 1 step stale)
                mujoco.mj_forward(self.model, d)
                self._check_warnings(d)
                fall = self._fall_reason(d)
                if fall is not None:
                    fall_time = ph.step * dt
                    raise _Stop("fell", f"{fall} at t = {fall_time:.3f} s")
                if ph.step >= n_total:
                    break
                t = ph.step * dt
                if self.live is not None:
                    live_cmd = _guarded(f"live input {type(self.live).__name__}", self.live.poll, t)
                    command, was_reset = self._apply_live(d, live_cmd, t, command)
                    if was_reset:
                        ctrl_now = self._ctrl_initial.copy()
                        fails = 0
                        if self.plant is not None:
                            self.plant.reset(d)
                        _guarded("controller.reset", self.controller.reset, t,
                                 mj_to_pin_q(d.qpos), mj_to_pin_v(d.qpos, d.qvel))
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
                reading = None
                if self._takes_contact:
                    # a foot force sensor's reading: the force along each sole's normal
                    normals = d.site_xmat[self._soles].reshape(-1, 3, 3)[:, :, 2]
                    reading = ContactReading(np.einsum("ij,ij->i", contact, normals))
                push = ph.push_force(ph.step)

                c0, w0 = self.clock(), time.perf_counter()
                try:
                    if reading is None:
                        res: TickResult = self.controller.step(t, q.copy(), v.copy())
                    else:
                        res = self.controller.step(t, q.copy(), v.copy(), contact=reading)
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
                    solve_s = step_s if self.measured else self._modelled_solve(res, t)
                    delay = max(0, math.ceil(solve_s / dt - _EPS))
                    ph.advance(min(delay, n_total - ph.step), ctrl_now)
                    t_apply = ph.step * dt
                    ctrl_now = ctrl_new
                    rest = min(max(k - delay, 0), n_total - ph.step)
                else:
                    t_apply = t
                    ctrl_now = ctrl_new
                    rest = min(k, n_total - ph.step)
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
                ph.advance(rest, ctrl_now)

                fails = 0 if getattr(res, "ok", True) else fails + 1
                if fails >= max_fail:
                    raise _Stop(
                        "failed",
                        f"{fails} consecutive failed solves (controller.max_consecutive_failures"
                        f" = {max_fail}) at t = {t:.3f} s",
                    )
                if self.observers:
                    info = TickInfo(
                        model=self.model, data=d, t=t, t_now=ph.step * dt, q=q, v=v,
                        result=res, contact_force=contact, push_force=push, command=command,
                    )  # fmt: skip
                    for ob in self.observers:
                        _guarded(f"observer {type(ob).__name__}", ob, info)
                for cb in self.callbacks:
                    _guarded(f"callback {type(cb).__name__}", cb, self.model, d, ph.step * dt)
        except _Stop as stop:
            outcome, reason, detail = stop.outcome, stop.reason, stop.detail
        except KeyboardInterrupt:
            outcome, reason = "interrupted", f"KeyboardInterrupt at t = {ph.step * dt:.3f} s"
            raise
        except BaseException as exc:
            outcome, reason = "error", f"internal error: {_error_line(exc)}"
            detail = traceback.format_exc()
            raise
        finally:
            wall = time.perf_counter() - wall0
            rec.final_qpos = d.qpos.copy()
            rec.final_qvel = d.qvel.copy()
            steps = ph.step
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
                physics_wall_s=ph.wall_s,
                physics_steps=steps,
                physics_calls=ph.calls,
                physics_us_per_step=1e6 * ph.wall_s / steps if steps else None,
                loop_overhead_s=wall - ctrl_wall - ph.wall_s - reset_wall,
                pushes=[p.to_dict() for p in self.physics.pushes],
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
