"""Is a failed tick's NLP infeasible, or did the QP solver fail on it? (soft-constraints.md)

    python docs/results/paper/hard_feasibility.py RUN_DIR [TICK]

RUN_DIR: a ``cfmpc walk --out`` folder of a paused run; TICK: the tick to look at (default:
the run's first failed solve). The run's measured states are replayed through a new
controller of the run's config (step by step from Python, ``controller.tick_program =
false``: the same ticks, and the tick's problem data stays readable) up to TICK; that tick's
NLP, exactly as the controller posed it, is then solved with IPOPT (cfmpc.ocp.ipopt) from a
cold start and from the previous tick's plan. IPOPT's status tells whether the hard NLP has
a feasible point; the largest constraint violation of its answer is printed too.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from cfmpc.config import Config, from_mapping
from cfmpc.controller import Controller
from cfmpc.ocp.blocks import KINDS
from cfmpc.ocp.ipopt import solve_ipopt
from cfmpc.robot import load_robot
from cfmpc.sim import load_log


def check(run: Path, tick: int | None = None) -> None:
    """Replay ``run`` to ``tick`` and print the acados and IPOPT outcomes of that tick (the
    previous plan's states are around the previous q0: a guess, not a re-charted start)."""
    meta = json.loads((run / "meta.json").read_text())
    cfg = from_mapping(Config, meta["config"], str(run / "meta.json"))
    cfg = cfg.replace_dotted({"controller.tick_program": False})
    log = load_log(run)
    if tick is None:
        failed = np.flatnonzero(~np.isin(log.status, (0, 2)))
        if failed.size == 0:
            print(f"{run}: no failed solve")
            return
        tick = int(failed[0])
    robot = load_robot(cfg.sim.robot)
    ctl = Controller(robot, cfg)
    plan = None
    for i in range(tick + 1):
        if i == tick:
            plan = ctl._plan  # the previous tick's solution (t, q0, x per node, u per node)
        res = ctl.step(float(log.t[i]), log.q[i], log.v[i])
    print(f"{run} tick {tick} (t = {log.t[tick]:.3f} s): acados status {res.status}, "
          f"replayed torque equals the run's: {np.array_equal(res.tau, log.tau_cmd[tick])}")
    data = ctl.data
    starts = [("cold start", None, None)]
    if plan is not None:
        starts.append(("previous plan", plan[2], plan[3]))
    for label, xs, us in starts:
        out = solve_ipopt(ctl.problem, data.x0, data, x_init=xs, u_init=us, tol=1e-8,
                          max_iter=3000)
        print(f"  IPOPT from {label}: {out.status} (success {out.success}), cost "
              f"{out.cost:.4g}; largest soft slacks: " + ", ".join(
                  f"{name} {val:.3g} (node {node})"
                  for name, val, node in _largest_slacks(ctl.problem, out)[:4]))
    ctl.close()


def _largest_slacks(problem, out) -> list[tuple[str, float, int]]:
    """(constraint, largest slack, node) of every soft block, largest first (the IPOPT
    result's slack order: u boxes, x boxes but at node 0, linear rows, nonlinear rows)."""
    rows = []
    for st in problem.stages:
        s = np.maximum(out.sl[st.index], out.su[st.index])
        k = 0
        for kind in KINDS:
            if kind == "box_x" and not st.applies_x_boxes:
                continue
            for c in st.model.blocks_of(kind):
                if c.slack is None:
                    continue
                rows.append((f"{st.model.name}.{c.name}", float(np.max(s[k:k + c.dim])),
                             st.index))
                k += c.dim
    return sorted(rows, key=lambda r: -r[1])


def main(argv: list[str]) -> int:
    check(Path(argv[0]), int(argv[1]) if len(argv) > 1 else None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

