"""HPIPM iterations per SQP iteration on a replayed walk (a script, not a test).

Records a walk with the configured controller (cfmpc.experiments.bench.record_states), then
steps a fresh controller through its states and prints the mean and median HPIPM iterations
of each SQP iteration's QP and per tick. The counts do not depend on the machine's speed,
so they compare warm-start and QP options on a drifting machine (docs/results/speed: the
dual warm start's floor was chosen this way).

    python benchmarks/hpipm_iterations.py [--config fast] [--duration 2] \\
        [--base sim.robot=g1 ...] [--set solver.qp_warm_start_floor_sqp=0.1 ...]
"""

from __future__ import annotations

import argparse

import numpy as np

from cfmpc.config import load_config
from cfmpc.configlib import parse_overrides
from cfmpc.controller import Controller
from cfmpc.experiments.bench import record_states
from cfmpc.robot import load_robot


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--duration", type=float, default=2.0, help="recorded walk (s)")
    ap.add_argument("--base", action="append", default=[], metavar="KEY=VALUE",
                    help="config override of both the recording and the replay (repeatable)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override of the replaying controller (repeatable)")
    args = ap.parse_args()
    # through load_config, so that a changed sim.robot brings its robot.toml tuning
    base = load_config(args.config, parse_overrides(args.base, where="--base"),
                       overrides_source="--base")
    robot = load_robot(base.sim.robot)
    states = record_states(robot, base, args.duration)  # always with the unchanged config
    sets = parse_overrides(args.set, where="--set")
    cfg = base.replace_dotted(sets, where="--set") if sets else base
    ctl = Controller(robot, cfg)
    ctl.reset(float(states.t[0]), states.q[0], states.v[0])
    rows = []
    for t, q, v in zip(states.t, states.q, states.v, strict=True):
        it = np.asarray(ctl.step(float(t), q, v).stats["qp_iter"], dtype=float)
        rows.append(np.pad(it, (0, cfg.solver.max_iter - it.size), constant_values=np.nan))
    a = np.asarray(rows[5:])  # the first ticks start from the standing guess
    per_tick = np.nansum(a, axis=1)
    print(f"{args.config} {' '.join(args.base + args.set)}: {len(a)} ticks")
    print("  per SQP iteration: mean", np.round(np.nanmean(a, axis=0), 2),
          "median", np.nanmedian(a, axis=0))
    print(f"  per tick: mean {per_tick.mean():.2f}, median {np.median(per_tick):.0f}, "
          f"p99 {np.percentile(per_tick, 99):.0f}, max {per_tick.max():.0f}")


if __name__ == "__main__":
    main()
