"""The cascaded-fidelity MPC controller: state -> parameters / references -> solve -> torques.

Each tick (one call of :meth:`Controller.step`):

1. the measured Pinocchio state (q, v) becomes the linearization point q0 = q, v0 = v and the
   initial state x0 = [dq = 0, v] (realtime mode: the state predicted for the time the torque
   will arrive, see :meth:`Controller._predict`);
2. the fixed dynamics terms of eq. (3) and the SRB terms of eq. (8) become the stage parameters
   (:mod:`cfmpc.controller.params`);
3. the gait sampled on the horizon's node times gives the tick's references
   (:mod:`cfmpc.controller.references`), which every term writes into its rows
   (:mod:`cfmpc.controller.writer`);
4. the previous solution, re-expressed around the new q0, is the warm start;
5. the SQP runs and the first torque is returned. A failed or non-finite solve, or a
   warm start that is not finite, falls back (``controller.fallback``), counted and logged.

Steps 2-5 of a warm-started tick run as one tick program (``controller.tick_program``,
:mod:`cfmpc.solver.program`): the compiled functions, copies and sends in one C crossing,
after Python has written the state, the node times and the integral action's offset. It
gives the step-by-step path's results bit for bit (tests/controller/test_controller_core.py).

Nodes of the horizon (acados stages): ``0 .. n_wb-1`` whole-body, ``n_wb`` transition, then
SRB stages and the terminal node. Gait row of node j: j up to the transition, j - 1 after it
(the transition node and the first SRB node share a time).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from cfmpc.config import Config
from cfmpc.controller.events import ContactEvents
from cfmpc.controller.guess import rechart_function
from cfmpc.controller.params import Linearization
from cfmpc.controller.references import References
from cfmpc.controller.solve_time import paper_iteration_s
from cfmpc.controller.writer import TermWriter
from cfmpc.errors import SolverError
from cfmpc.interfaces import ContactReading, TickResult
from cfmpc.kinematics import SymbolicKinematics
from cfmpc.lie import heading_xy, integrate
from cfmpc.ocp.cascade import build_models, build_problem
from cfmpc.robot import SIDES, Robot
from cfmpc.solver import Solver
from cfmpc.solver.compiled import CompiledFunction
from cfmpc.solver.program import Call, Check, Copy, TickProgram
from cfmpc.solver.solver import ITER_COLUMNS, Timing

__all__ = ["Controller", "make_controller"]

_TIMING_FIELDS = tuple(f.name for f in dataclasses.fields(Timing))
_TIMING_KEYS = tuple((f"solver_{k}", k) for k in _TIMING_FIELDS)


class Controller:
    """The cascaded-fidelity MPC of the paper: one compiled problem serves every tick.

    Fallback (``controller.fallback``): when the solve fails (acados status other than success
    or max-iterations) or returns non-finite values, "previous_plan" plays the previous
    successful plan's input for the current time (its whole-body stage that covers it),
    "hold" repeats the last applied torque, "damping" applies -D_fb v on the joints, "abort"
    raises SolverError. Each fallback is counted (``failures`` in a row, ``fallbacks`` in
    all) and reported in the tick result; the simulation loop stops a run after
    ``controller.max_consecutive_failures`` in a row (with its log kept).

    Warm start: the previous solution, re-expressed around the new q0 (``cfmpc.lie.rechart``,
    batched) without a time shift, is the initial guess of the next solve.

    Realtime mode (``controller.realtime``): the torque of a tick acts only once its solve is
    done, so the tick solves from the state predicted for that moment (t + the running mean of
    the step time; :meth:`_predict`) instead of the measured one.

    Solve time (``controller.solve_time_model``): the step's wall time, or with "paper" the
    time modelled on the paper's computer (:mod:`cfmpc.controller.solve_time`: the tick's SQP
    iterations times the modelled time of one on this horizon). It is the result's
    ``solve_s`` and the step time of the delay estimate.
    """

    def __init__(self, robot: Robot, cfg: Config, *, cache_dir: str | None = None,
                 kin: SymbolicKinematics | None = None) -> None:
        self.robot, self.cfg = robot, cfg
        self.kin = kin or SymbolicKinematics.from_robot(robot)
        self.models = build_models(robot, cfg, self.kin)
        self.problem = build_problem(self.models)
        values = self.kin.evaluate(robot.q_stand, np.zeros(robot.nv))
        nominal = np.concatenate([values[f"sole_position_body_{s}"][:2] for s in SIDES])
        self.references = References(robot, cfg, self.models.n_wb, self.models.dt_wb,
                                     self.models.geometry.fz_max, nominal, kin=self.kin,
                                     cache_dir=cache_dir)
        self.linearization = Linearization(robot, kin=self.kin, cache_dir=cache_dir)
        self.writer = TermWriter(self.problem, self.models,
                                 open_cone_floor=cfg.solver.mask_open_bounds,
                                 cache_dir=cache_dir)
        self.solver = Solver(self.problem, cfg.solver, cache_dir=cache_dir)
        self.data = self.solver.data
        # the tick's chain, bound once: the linearization and the reference function write
        # into the term writer's input buffers, the term writer into the solver data
        self._tick_fields = self.writer.bind(self.data)
        self.linearization.bind(self._tick_fields["wb_params"],
                                self._tick_fields.get("srb_params"))
        self.references.bind(self._tick_fields)
        self.rate_hz = cfg.controller.rate_hz
        self.n_wb, self.n_srb = self.models.n_wb, self.models.n_srb
        self._sole_body = self.kin.function(["sole_position_body"], name="sole_body")
        self.events = ContactEvents(robot, cfg, self.references, self.kin)
        nv = robot.nv
        # where each stage's base position / rotation and joint coordinates sit in the
        # concatenated x (WB layout: [dq_base, dq_joints, v]; SRB: [dq_base, v_base, p_l, p_r])
        offs = np.cumsum([0] + [st.nx for st in self.problem.stages])
        joints = [int(o) + 6 for o, st in zip(offs[:-1], self.problem.stages, strict=False)
                  if st.nx == 2 * nv]
        self._rechart = CompiledFunction(
            *rechart_function(int(offs[-1]), robot.nq, [int(o) for o in offs[:-1]], joints),
            cache_dir)
        # the warm start's states are re-charted straight into the solver's iterate buffer
        self._rechart.bind([self.solver.iterate_buffer("x")])
        self._x0 = np.zeros(2 * nv)
        n_wb, n_srb = self.n_wb, self.n_srb
        nx_wb, nu_wb = self.models.wb.nx, self.models.wb.nu
        self._predicted_views = [
            ("x_wb", "x_flat", slice(0, (n_wb + 1) * nx_wb), n_wb + 1),
            ("u_wb", "u_flat", slice(0, n_wb * nu_wb), n_wb)]
        if n_srb:
            nx_s, nu_s = self.models.srb.nx, self.models.srb.nu
            x0s, u0s = (n_wb + 1) * nx_wb, n_wb * nu_wb
            self._predicted_views += [
                ("x_srb", "x_flat", slice(x0s, x0s + (n_srb + 1) * nx_s), n_srb + 1),
                ("u_srb", "u_flat", slice(u0s, u0s + n_srb * nu_s), n_srb)]
        # every stage's wrench entries in the concatenated u, with its gait row and side: a
        # swing foot's wrench does not act (the model's contact parameter), the plan and the
        # warm start zero it
        w_idx, w_row, w_side = [], [], []
        u_off = 0
        for st in self.problem.stages:
            if st.nu:
                row = self.writer.gait_rows[st.model.name].start + st.k
                for side_k, side in enumerate(SIDES):
                    sl = st.model.u_layout.slice(f"w_{side}")
                    w_idx += range(u_off + sl.start, u_off + sl.stop)
                    w_row += [row] * (sl.stop - sl.start)
                    w_side += [side_k] * (sl.stop - sl.start)
            u_off += st.nu
        # u entries of each node's wrenches, and the flat index of their (node, side) contact
        self._wrench_at = (np.array(w_idx), np.array(w_row) * 2 + np.array(w_side))
        self._phase_dt = {"x_wb": self.models.dt_wb, "u_wb": self.models.dt_wb,
                          "x_srb": self.models.dt_srb, "u_srb": self.models.dt_srb}
        # the last successful plan's concatenated x and u and its q0, written in place (the
        # tick program reads these arrays)
        self._plan_x = np.zeros(self.solver.iterate_buffer("x").size)
        self._plan_u = np.zeros(self.solver.iterate_buffer("u").size)
        self._plan_q = np.zeros(robot.nq)
        self._program = self._build_program() if cfg.controller.tick_program else None
        # controller.solve_time_model = "paper": the modelled time of one SQP iteration (s)
        self._iteration_s = (paper_iteration_s((st.nx, st.nu) for st in self.problem.stages)
                             if cfg.controller.solve_time_model == "paper" else None)
        self._closed = False
        self.reset(0.0, robot.q_stand, np.zeros(nv))

    # ------------------------------------------------------------------ helpers
    def _build_program(self) -> TickProgram:
        """A warm-started tick after the Python-side inputs (:meth:`_program_tick`) as one
        solver crossing: linearization -> references -> term writer, x0, the re-charted
        warm start, the sends and the solve (cfmpc.solver.program)."""
        lin, refs, nv = self.linearization, self.references, self.robot.nv
        lq, lv = lin.inputs
        ri = refs.inputs
        steps: list[Call | Copy | Check] = [lin.program_step()]
        steps += [Copy(ri["q0"], lq), Copy(ri["v0"], lv)]
        for k, side in enumerate(SIDES):
            steps += [Copy(ri[f"jc_{side}"], lin.jc[k]),
                      Copy(ri[f"sole_rot_{side}"], lin.sole_rot[k])]
        steps.append(refs.program_step())
        writer_steps, touched = self.writer.program_steps()
        steps += writer_steps
        steps.append(Copy(self.data.x0[nv:], lv))  # x0 = [dq = 0, v]
        it_x, it_u = self.solver.iterate_buffer("x"), self.solver.iterate_buffer("u")
        rx, rq0, rq = self._rechart.inputs
        steps += [Copy(it_u, self._plan_u), Copy(rx, self._plan_x), Copy(rq0, self._plan_q),
                  Copy(rq, lq), Call(self._rechart, "warm_start"),
                  Check(it_x, f"iterate x needs {it_x.size} finite values (warm start)"),
                  Check(it_u, f"iterate u needs {it_u.size} finite values (warm start)")]
        # the order of Solver.solve's flush: the changed fields sorted, the weights, the iterate
        fields = sorted((set(touched) | {"x0"}) - {"w", "W"})
        fields += ["w"] if "w" in touched else []
        return self.solver.program(steps, [*fields, "x", "u"])

    def _program_tick(self, t: float, q: np.ndarray, v: np.ndarray) -> bool:
        """Whether this tick runs the program; if so its Python-side inputs are written."""
        prog = self._program
        if prog is None or self._plan is None or self.cfg.controller.warm_start_shift \
                or not self.solver.options.warm_start or self.data.full_w:
            return False
        lq, lv = self.linearization.inputs
        lq[...] = q
        lv[...] = v
        self.references.load_commanded(t)
        return True

    def _initial_guess(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A standing guess at (q, v): WB states [0, v], SRB states with the feet where they
        are, zero inputs (concatenated x, u)."""
        x_wb = np.concatenate([np.zeros(self.robot.nv), v])
        out = self._sole_body(dq=np.zeros(self.robot.nv), v=v, q0=q)
        feet = [np.asarray(out[f"sole_position_body_{s}"]).ravel() for s in SIDES]
        x_srb = np.concatenate([np.zeros(6), v[:6], *feet])
        xs = [x_wb if st.nx == x_wb.size else x_srb for st in self.problem.stages]
        return np.concatenate(xs), np.zeros(sum(st.nu for st in self.problem.stages))

    def _time_shifted(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The previous plan's (x, u) at the nodes of a horizon starting at t (s): each phase's
        node values linearly interpolated at t - t_plan after them (the last node of a phase
        keeps its value), concatenated copies."""
        assert self._plan is not None
        x, u = self._plan_x.copy(), self._plan_u.copy()
        if not self.cfg.controller.warm_start_shift:
            return x, u
        shift = t - self._plan[0]
        flats = {"x_flat": x, "u_flat": u}
        for name, flat, sl, rows in self._predicted_views:
            f = min(max(shift / self._phase_dt[name], 0.0), 1.0)
            a = flats[flat][sl].reshape(rows, -1)
            a[:-1] += f * (a[1:] - a[:-1])
        return x, u

    def _warm_start(self, t: float, q: np.ndarray) -> None:
        """The next solve's iterate: the previous plan (time-shifted with
        controller.warm_start_shift), its states re-charted around q, written into the
        solver's iterate buffers (the solver's u is the last solution's, sent again after a
        failed solve)."""
        if self.cfg.controller.warm_start_shift:
            x, u = self._time_shifted(t)
        else:
            x, u = self._plan_x, self._plan_u
        np.copyto(self.solver.iterate_buffer("u"), u)
        self._rechart.load_inputs((x, self._plan[1], q))
        self._rechart.run_bound()
        self.solver.use_iterate_buffers()

    def _update_delay(self, step_s: float) -> None:
        """Realtime mode: the expected delay of the next torque, the running mean of the step
        time (EMA, weight controller.delay_ema) rounded up to the simulation step and capped at two
        control periods (the loop applies a torque after ceil(step / timestep) steps); none
        with controller.delay_ema = 0 (no delay compensation)."""
        a = self.cfg.controller.delay_ema
        if a == 0.0:
            return
        ema = step_s if self._step_ema is None else (1.0 - a) * self._step_ema + a * step_s
        self._step_ema = ema
        ts = self.cfg.sim.timestep
        self._delay = min(math.ceil(ema / ts - 1e-9) * ts, 2.0 * self.cfg.controller.period)

    def _plan_stage(self, t: float) -> int:
        """The WB stage of the previous plan that covers time t (s)."""
        t_plan = self._plan[0]
        return int(np.clip(np.floor((t - t_plan) / self.models.dt_wb + 1e-9), 0, self.n_wb - 1))

    def _predict(self, t: float, q: np.ndarray, v: np.ndarray, delay: float
                 ) -> tuple[float, np.ndarray, np.ndarray]:
        """Delay compensation (realtime mode, ours): the state at t + delay, when the torque of
        this tick will start to act, predicted from the measured one with the WB model of eq.
        (3) at (q, v) under the torque now applied and the previous plan's contact wrenches
        for that time, one forward-Euler step (eq. 2)."""
        nj = self.robot.nj
        us = self._plan[3]
        a = self.linearization.wb_acceleration(q, v, self._last_tau,
                                               us[self._plan_stage(t)][nj:nj + 12])
        q1 = integrate(q, delay * v)
        return t + delay, q1, v + delay * a

    def _integrate_velocity(self, q: np.ndarray, v: np.ndarray) -> None:
        """Integral action (controller.velocity_integral_gain): the base velocity reference's
        offset += gain * period * (command - measured planar velocity), heading frame; the
        offset stays within controller.velocity_offset_max + velocity_offset_fraction x the
        command."""
        gain = self.cfg.controller.velocity_integral_gain
        if gain <= 0.0:
            return
        meas = heading_xy(q[3:7], v[:3])  # R v (world) in the heading frame
        ctl = self.cfg.controller
        k = gain * ctl.period
        off = self.references.velocity_offset.tolist()
        target = self.references.sampler.target
        new = []
        for i in range(2):
            cmd = float(target[i])
            limit = ctl.velocity_offset_max + ctl.velocity_offset_fraction * abs(cmd)
            new.append(min(max(off[i] + k * (cmd - meas[i]), -limit), limit))
        self.references.velocity_offset = np.array(new)

    def _fallback_tau(self, t: float, v: np.ndarray) -> np.ndarray:
        policy = self.cfg.controller.fallback
        if policy == "previous_plan" and self._plan is not None:
            return self._plan[3][self._plan_stage(t)][: self.robot.nj].copy()
        if policy == "damping":
            return -self.robot.damping[6:] * v[6:]
        return self._last_tau.copy()

    # ------------------------------------------------------------------ interface
    def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Forget the previous plan, the failure and fallback counts, the integral action and
        the delay estimate; the next solve starts from a standing guess at (q, v) with the
        solver's duals reset."""
        self._plan: tuple[float, np.ndarray, list[np.ndarray], list[np.ndarray]] | None = None
        self._step_ema: float | None = None
        self._delay = 0.0
        self.failures = self.fallbacks = 0
        self._last_tau = np.zeros(self.robot.nj)
        self.references.velocity_offset = np.zeros(2)
        self.solver.reset_duals()
        # the event-driven schedule and the ground estimate start from the clock and the
        # soles where they stand
        self.events.reset(q, v)

    def set_command(self, vx: float, vy: float, wz: float) -> None:
        """Command the base velocity (vx, vy in m/s, base frame; wz in rad/s) from the next
        tick on (the config's ``target`` is the initial command)."""
        self.references.sampler.set_target(vx, vy, wz)

    def close(self) -> None:
        """Free the compiled solver (idempotent); a closed controller's step raises
        SolverError. ``with make_controller(robot, cfg) as controller:`` closes it too."""
        self._closed = True
        self.solver.close()

    def __enter__(self) -> Controller:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def step(self, t: float, q: np.ndarray, v: np.ndarray,
             contact: ContactReading | None = None) -> TickResult:
        """One control tick at time t (s) from the measured Pinocchio state: a TickResult.

        contact: the feet's force readings; with them (and ``controller.contact_events``) the
        contact schedule follows the measured touchdowns and the references the estimated
        ground; None: the periodic clock on the flat floor."""
        if self._closed:
            raise SolverError("controller: step after close()")
        t_start = time.perf_counter()
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            raise SolverError("controller: the measured state contains NaN or inf")
        t_meas = t
        self._integrate_velocity(q, v)
        self.events.last = None
        if contact is not None and self.cfg.controller.contact_events:
            self.events.tick(t, q, v, contact)
        if self._delay > 0.0 and self._plan is not None:
            t, q, v = self._predict(t, q, v, self._delay)
            if self.references.gait_time is not None:
                self.references.gait_time += t - t_meas
        prog = self._program if self._program_tick(t, q, v) else None
        if prog is None:
            lin = self.linearization
            lin.update_bound(q, v)
            t_lin = time.perf_counter()
            self.references.tick_bound(t, q, v, lin.jc, lin.sole_rot)
            self.writer.write_bound()
            self._x0[self.robot.nv:] = v
            self.solver.data.set_x0(self._x0)
        else:
            t_lin = time.perf_counter()
        t_prep = t_lin
        contact = self._tick_fields["contact"]  # (horizon rows, 2), 1.0 / 0.0
        error = ""
        try:
            if prog is not None:
                res = self.solver.run_program(prog)
            else:
                if self._plan is None:
                    self.solver.set_iterate(*self._initial_guess(q, v))
                else:
                    self._warm_start(t, q)
                t_prep = time.perf_counter()
                res = self.solver.solve()
        except SolverError as exc:
            res = None
            error = str(exc)
        t_solve = time.perf_counter()
        if res is not None:
            # the acting wrenches (a swing foot's: 0) in the result's own copy of u (res.u
            # views it), for the plan, the log and the warm start. Warm-starting a swing
            # wrench at its free, solved value (stale stance forces) made the node that
            # touches down start from them: on the 60 s walks at (0.6, +-0.2, +-0.6) the robot
            # fell (robustness suite, 2026-12-16); from 0 it walks as before the change
            idx, at = self._wrench_at
            res.u_flat[idx] *= contact.reshape(-1)[at]
        ok = res is not None and res.status in (0, 2) and bool(
            np.isfinite(self.solver.last_u).all())
        fallback = None
        if ok:
            tau = res.u[0][: self.robot.nj].copy()
            np.copyto(self._plan_x, res.x_flat)
            np.copyto(self._plan_u, res.u_flat)
            self._plan_q[...] = q
            self._plan = (t, self._plan_q, res.x, res.u)
            self.failures = 0
        else:
            self.failures += 1
            self.fallbacks += 1
            if res is None:
                fallback = f"solver error: {error}"
            else:
                fallback = f"status {res.status}" if res.status not in (0, 2) else "non-finite"
            if self.cfg.controller.fallback == "abort":
                raise SolverError(f"controller: solve failed at t = {t:.3f} s ({fallback})")
            tau = self._fallback_tau(t_meas, v)
        tau = np.minimum(np.maximum(tau, self.robot.tau_min), self.robot.tau_max)
        self._last_tau = tau
        t_end = time.perf_counter()
        solve_s = t_end - t_start
        if self._iteration_s is not None:  # the modelled solve time
            iters = int(res.sqp_iter) if res is not None else 0
            solve_s = (iters or self.cfg.solver.max_iter) * self._iteration_s
        if self.cfg.controller.realtime:
            self._update_delay(solve_s)
        timing = ({key: getattr(res.timing, k) for key, k in _TIMING_KEYS}
                  if res is not None else {})
        steps_s = lin_s = 0.0
        if prog is not None:  # the program's steps count as preparation, as in Python
            steps_s, lin_s = prog.times("linearization")
        timing.update(lin_terms=t_lin - t_start + lin_s, prepare=t_prep - t_start + steps_s,
                      solve_call=t_solve - t_prep - steps_s, finish=t_end - t_solve)
        predicted = {}
        if res is not None:
            # the phases' stages are contiguous in the flat solution: (stages, size) views
            predicted = {name: getattr(res, flat)[sl].reshape(rows, -1)
                         for name, flat, sl, rows in self._predicted_views}
        qp_iter = np.full(self.cfg.solver.max_iter, np.nan)
        if res is not None:
            qp_iter[: res.iterations.shape[0]] = res.iterations[:, ITER_COLUMNS.index("qp_iter")]
        return TickResult(
            tau=tau, ok=ok, status=int(res.status) if res is not None else -1,
            sqp_iter=int(res.sqp_iter) if res is not None else 0,
            cost=float(res.cost) if res is not None else math.nan, solve_s=solve_s,
            timing=timing, fallback=fallback, predicted=predicted,
            contact_plan=contact[0] > 0.5, stats={"qp_iter": qp_iter, **self.events.stats()},
        )


def make_controller(robot: Robot, cfg: Config) -> Controller:
    """The controller `cfmpc walk` and the experiments use: :class:`Controller` for ``robot``
    under ``cfg``, its compiled code cached in ``$CFMPC_CACHE_DIR`` or ``~/.cache/cfmpc``."""
    return Controller(robot, cfg)
