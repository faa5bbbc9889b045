"""Two controller configurations timed tick by tick in one process (a script, not a test).

Records a walk with the base config (cfmpc.experiments.bench.record_states), then replays its
states through controller A (base + --a overrides) and controller B (base + --b overrides),
alternating which goes first at every tick. The machine's speed drifts by 1.5x within
minutes (docs/results/speed); both see the same drift this way, so a few percent resolve.
Prints, per controller, the median / p90 / p99 of the tick (Controller.step's wall time) and
of its time outside acados, their ratio B / A, and the largest torque difference between
the two (0 when the change should not move the solution).

    python benchmarks/interleaved_ab.py --b controller.tick_program=false [--a K=V ...] \\
        [--config paper] [--duration 2] [--reps 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _stats(a: list[float]) -> tuple[float, float, float]:
    ms = np.asarray(a) * 1e3
    return float(np.median(ms)), float(np.percentile(ms, 90)), float(np.percentile(ms, 99))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--a", action="append", default=[], metavar="KEY=VALUE",
                    help="override of controller A (repeatable)")
    ap.add_argument("--b", action="append", default=[], metavar="KEY=VALUE",
                    help="override of controller B (repeatable)")
    ap.add_argument("--duration", type=float, default=2.0, help="recorded walk (s)")
    ap.add_argument("--reps", type=int, default=3, help="replays of the recording")
    ap.add_argument("--skip", type=int, default=5, help="first ticks left out of the stats")
    args = ap.parse_args()
    if args.reps < 1 or args.duration <= 0:
        raise SystemExit("interleaved_ab: --reps >= 1 and --duration > 0")

    from cfmpc.config import load_config
    from cfmpc.configlib import parse_overrides
    from cfmpc.controller import Controller
    from cfmpc.experiments.bench import record_states
    from cfmpc.robot import load_robot

    base = load_config(args.config)
    robot = load_robot(base.sim.robot)
    cfgs = [load_config(args.config, parse_overrides(sets, where=f"--{name}"),
                        overrides_source=f"--{name}")
            for name, sets in (("a", args.a), ("b", args.b))]
    st = record_states(robot, base, args.duration)
    ctls = [Controller(robot, c) for c in cfgs]
    tick: list[list[float]] = [[], []]
    outside: list[list[float]] = [[], []]
    dtau = 0.0
    for rep in range(args.reps):
        for c in ctls:
            c.reset(float(st.t[0]), st.q[0], st.v[0])
        for i, (t, q, v) in enumerate(zip(st.t, st.q, st.v, strict=True)):
            order = (0, 1) if (i + rep) % 2 == 0 else (1, 0)
            res = [None, None]
            for k in order:
                t0 = time.perf_counter()
                res[k] = ctls[k].step(float(t), q, v)
                dt = time.perf_counter() - t0
                if i >= args.skip:
                    tick[k].append(dt)
                    outside[k].append(dt - res[k].timing.get("solver_acados", 0.0))
            dtau = max(dtau, float(np.max(np.abs(res[0].tau - res[1].tau))))
    print(f"states: {st.source} ({len(st.t)} ticks x {args.reps}, A and B alternating)")
    print(f"A: {args.a or 'the config'}; B: {args.b or 'the config'}")
    print("           tick med / p90 / p99 ms        outside acados med / p90 / p99 ms")
    for k, name in enumerate("AB"):
        a, b = _stats(tick[k]), _stats(outside[k])
        print(f"{name}          {a[0]:7.3f} {a[1]:7.3f} {a[2]:7.3f}          "
              f"{b[0]:7.3f} {b[1]:7.3f} {b[2]:7.3f}")
    ra = [y / x for x, y in zip(_stats(tick[0]), _stats(tick[1]), strict=True)]
    rb = [y / x for x, y in zip(_stats(outside[0]), _stats(outside[1]), strict=True)]
    print(f"B / A      {ra[0]:7.3f} {ra[1]:7.3f} {ra[2]:7.3f}          "
          f"{rb[0]:7.3f} {rb[1]:7.3f} {rb[2]:7.3f}")
    print(f"largest |tau_A - tau_B|: {dtau:.3g} N m")


if __name__ == "__main__":
    main()
