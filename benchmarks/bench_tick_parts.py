"""Where the time outside acados goes in one control tick (a script, not a test).

Records a walk with the configured controller (cfmpc.experiments.bench.record_states), then,
on a fresh controller, replays its states and times each part of Controller.step separately
(medians over the replayed ticks, microseconds):

  integral action, stage parameters (Linearization.update_bound), references (the compiled
  tick function into the term writer's inputs, the gait schedule included: tick_bound), term
  writing (write_bound), x0, warm start (the plan re-charted into the solver's iterate
  buffers: Controller._warm_start), the solver's sends (flush: one crossing), the C solve
  (acados' own time and the glue beyond it) and, for comparison, the whole step; the
  controller's bound path, as Controller.step runs it.

Each part is timed on its own call after the tick's real step has run (with the same
inputs; the integral action's offset is restored after its timed call), so the solver state
is the replay's; the sum of the parts is not exactly the step (caches, the step's own
bookkeeping), and the repeated calls slow the next step's acados time a little.

    python benchmarks/bench_tick_parts.py [--config fast] [--duration 2] [--repeats 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cfmpc.config import load_config
from cfmpc.controller import Controller
from cfmpc.experiments.bench import record_states
from cfmpc.robot import load_robot


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--duration", type=float, default=2.0, help="recorded walk (s)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the states")
    args = ap.parse_args()
    cfg = load_config(args.config)
    robot = load_robot(cfg.sim.robot)
    states = record_states(robot, cfg, args.duration)
    ctl = Controller(robot, cfg)
    refs, lin, writer, solver = ctl.references, ctl.linearization, ctl.writer, ctl.solver
    times: dict[str, list[float]] = {}

    def timed(name, fn, *a):
        t0 = time.perf_counter()
        out = fn(*a)
        times.setdefault(name, []).append(time.perf_counter() - t0)
        return out

    ctl.reset(float(states.t[0]), states.q[0], states.v[0])
    for rep in range(args.repeats):
        for i, (t, q, v) in enumerate(zip(states.t, states.q, states.v, strict=True)):
            t = float(t)
            res = ctl.step(t, q, v)
            if rep == 0 and i < 5:
                continue  # first ticks: cold caches, standing guess
            times.setdefault("whole step", []).append(res.solve_s)
            times.setdefault("C solve: acados", []).append(res.timing["solver_acados"])
            times.setdefault("C solve: glue beyond acados", []).append(res.timing["solver_glue"])
            times.setdefault("solver Python around C", []).append(res.timing["solver_python"])
            offset = refs.velocity_offset.copy()
            timed("integral action", ctl._integrate_velocity, q, v)
            refs.velocity_offset = offset  # the timed call must not add a second update
            timed("stage parameters", lin.update_bound, q, v)
            timed("references (compiled, gait included)", refs.tick_bound, t, q, v, lin.jc,
                  lin.sole_rot)
            timed("term writing", writer.write_bound)
            timed("x0", solver.data.set_x0, ctl._x0)
            timed("warm start (re-chart into the solver's buffers)", ctl._warm_start, t, q)
            timed("sends (flush)", solver._flush)
    width = max(len(k) for k in times)
    print(f"{args.config}: {len(times['whole step'])} ticks; median / p99 (us)")
    for name, v in times.items():
        a = np.asarray(v) * 1e6
        print(f"  {name:{width}s} {np.median(a):8.1f} {np.percentile(a, 99):8.1f}")


if __name__ == "__main__":
    main()
