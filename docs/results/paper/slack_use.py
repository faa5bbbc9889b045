"""How much each soft constraint's slack is used on a recorded walk (soft-constraints.md).

    python docs/results/paper/slack_use.py RUN_DIR [RUN_DIR ...]

RUN_DIR: a ``cfmpc walk --out`` folder (log.npz + meta.json) of a run with the simulation
paused while solving. Its measured states are replayed through a new controller of the run's
config, tick by tick (a paused run's controller sees nothing else, so the ticks are the
run's); after each solve the soft constraints' slack values (acados sl, su) are read per node.
Printed per constraint block of each phase, over the ticks, of each tick's largest slack at the
nodes from 1 on (the constraint's unit: m, rad, m/s, rad/s): the median, the 95th percentile,
the largest and the node it was at. An interior-point QP leaves every slack slightly above 0
(about 1e-5 here, the QP tolerance's order), so only values well above that are violations
the plan accepts. Node 0 is left out: its state is fixed by x0 and its state-only rows are
inactive.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

from cfmpc.config import Config, from_mapping
from cfmpc.controller import Controller
from cfmpc.robot import load_robot
from cfmpc.sim import load_log


def slack_use(run: Path) -> dict[str, tuple[float, float, float, int]]:
    """Per "phase.constraint": (median, p95, largest of each tick's largest slack, the node of
    the largest)."""
    meta = json.loads((run / "meta.json").read_text())
    cfg = from_mapping(Config, meta["config"], str(run / "meta.json"))
    log = load_log(run)
    robot = load_robot(cfg.sim.robot)
    ctl = Controller(robot, cfg)
    stages = ctl.problem.stages
    per_tick: dict[str, list[float]] = defaultdict(list)
    peak: dict[str, tuple[float, int]] = defaultdict(lambda: (0.0, -1))
    for t, q, v in zip(log.t, log.q, log.v, strict=True):
        ctl.step(float(t), q, v)
        s = np.maximum(ctl.solver.get("sl"), ctl.solver.get("su"))
        tick: dict[str, float] = defaultdict(float)
        off = 0
        for st in stages:
            if st.index > 0:
                lay = st.model.slack_layout
                phase = "wb" if st.group in ("wb", "transition") else "srb"
                for name, _ in lay.items():
                    val = float(np.max(s[off:off + st.ns][lay.slice(name)]))
                    key = f"{phase}.{name}"
                    tick[key] = max(tick[key], val)
                    if val > peak[key][0]:
                        peak[key] = (val, st.index)
            off += st.ns
        for key, val in tick.items():
            per_tick[key].append(val)
    ctl.close()
    return {k: (float(np.median(v)), float(np.percentile(v, 95)), *peak[k])
            for k, v in sorted(per_tick.items())}


def main(argv: list[str]) -> int:
    for arg in argv:
        print(f"{arg}:")
        for key, (median, p95, value, node) in slack_use(Path(arg)).items():
            print(f"  {key:18s} median {median:9.3g}  p95 {p95:9.3g}  max {value:9.3g} "
                  f"(node {node})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
