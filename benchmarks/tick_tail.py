"""Where the tick's tail comes from: the problem or the machine (a script, not a test).

Records a walk, replays its states through one controller several times (a reset between
passes: every pass solves the same problems), and prints:

- each pass's median / p99 tick (ms): their spread is the machine's drift;
- the median / p95 / p99 / max over all ticks, and of each tick's fastest time over the
  passes (what the problem itself costs, the machine's slow moments taken out);
- HPIPM iterations per tick, their correlation with the fastest times, and their mean by
  tick index modulo --period (the gait's event grid in ticks: 10 for 0.1 s at 100 Hz).

    python benchmarks/tick_tail.py [--config paper] [--duration 2] [--passes 5] \\
        [--set KEY=VALUE ...] [--period 10]
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _pct(a: np.ndarray) -> str:
    return (f"median {np.median(a):.3f}  p95 {np.percentile(a, 95):.3f}  "
            f"p99 {np.percentile(a, 99):.3f}  max {a.max():.3f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override of the replaying controller (repeatable)")
    ap.add_argument("--duration", type=float, default=2.0, help="recorded walk (s)")
    ap.add_argument("--passes", type=int, default=5, help="replays of the recording")
    ap.add_argument("--skip", type=int, default=5, help="first ticks of a pass left out")
    ap.add_argument("--period", type=int, default=10, help="tick grid of the gait's events")
    args = ap.parse_args()
    if args.passes < 2 or args.duration <= 0 or args.period < 1:
        raise SystemExit("tick_tail: --passes >= 2, --duration > 0, --period >= 1")

    from cfmpc.config import load_config
    from cfmpc.configlib import parse_overrides
    from cfmpc.controller import Controller
    from cfmpc.experiments.bench import record_states
    from cfmpc.robot import load_robot

    base = load_config(args.config)
    robot = load_robot(base.sim.robot)
    cfg = load_config(args.config, parse_overrides(args.set, where="--set"),
                      overrides_source="--set")
    st = record_states(robot, base, args.duration)
    ctl = Controller(robot, cfg)
    n = len(st.t)
    if n <= args.skip + 1:
        raise SystemExit(f"tick_tail: the recording has {n} ticks, --skip is {args.skip}")
    ms = np.zeros((args.passes, n))
    iters = np.zeros((args.passes, n))
    for p in range(args.passes):
        ctl.reset(float(st.t[0]), st.q[0], st.v[0])
        for i, (t, q, v) in enumerate(zip(st.t, st.q, st.v, strict=True)):
            t0 = time.perf_counter()
            res = ctl.step(float(t), q, v)
            ms[p, i] = (time.perf_counter() - t0) * 1e3
            iters[p, i] = np.nansum(res.stats["qp_iter"])
    ms, iters = ms[:, args.skip:], iters[:, args.skip:]
    fastest = ms.min(axis=0)
    print(f"states: {st.source} ({n} ticks x {args.passes} passes, first {args.skip} left "
          f"out); overrides: {args.set or 'none'}")
    for p in range(args.passes):
        print(f"pass {p}: median {np.median(ms[p]):.3f}  p99 {np.percentile(ms[p], 99):.3f} ms")
    print(f"all ticks:        {_pct(ms.ravel())}")
    print(f"fastest per tick: {_pct(fastest)}")
    same = bool((iters == iters[0]).all())
    it = iters[0]
    print(f"HPIPM iterations per tick: median {np.median(it):.0f}  p99 "
          f"{np.percentile(it, 99):.1f}  max {it.max():.0f} (the same in every pass: {same}); "
          f"correlation with the fastest times {np.corrcoef(fastest, it)[0, 1]:.3f}")
    phase = (np.arange(it.size) + args.skip) % args.period
    means = " ".join(f"{np.mean(it[phase == k]):.2f}" for k in range(args.period))
    print(f"mean HPIPM iterations by tick index mod {args.period}: {means}")


if __name__ == "__main__":
    main()
