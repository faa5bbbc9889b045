"""Instructions and simulated cache misses per control tick, under callgrind (a script, not a
test): a speed measure that does not drift with the machine.

Records a walk with the configured controller (cfmpc.experiments.bench.record_states), saves
its states, then replays them through a fresh controller inside
``valgrind --tool=callgrind --cache-sim=yes`` with the instrumentation on for the measured
ticks only (after ``--warmup`` ticks). Prints, per measured tick: instructions (Ir), level-1
misses (instruction, data read, data write), last-level misses, and the estimate
Ir + 10 x L1 misses + 100 x LL misses (cycles of a simple in-order model, a common
callgrind rule of thumb). On a shared machine whose speed drifts by 1.5x within minutes
(docs/results/speed) wall-clock A/B runs cannot resolve a few percent; these counts are
deterministic for a given tree, config and recording. ``--loop`` measures the simulation
loop instead: a walk whose controller replays the recorded torques, so only the loop's own
work (MuJoCo, checks, logging) is counted, per control period.

Needs valgrind (Debian package ``valgrind``; callgrind_control comes with it).

    python benchmarks/tick_cycles.py [--config fast] [--ticks 40] [--warmup 10] \\
        [--set solver.max_iter=2 ...] [--loop] [--keep OUT.callgrind]
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np

_CHILD = "CFMPC_TICK_CYCLES_CHILD"
_EVENTS = ("Ir", "I1mr", "D1mr", "D1mw", "ILmr", "DLmr", "DLmw")


def _totals(path: str) -> dict[str, int]:
    """The event totals of a callgrind output file."""
    events, totals = None, None
    with open(path) as fh:
        for line in fh:
            if line.startswith("events:"):
                events = line.split()[1:]
            elif line.startswith(("summary:", "totals:")):
                totals = [int(x) for x in line.split()[1:]]
    if events is None or totals is None:
        raise SystemExit(f"tick_cycles: {path}: no events / totals line")
    return dict(zip(events, totals, strict=False))


def _callgrind(on: bool) -> None:
    subprocess.run(["callgrind_control", "-i", "on" if on else "off", str(os.getpid())],
                   capture_output=True, check=False)


def _child(args: argparse.Namespace, states_path: str) -> None:
    """Inside valgrind: replay the recorded states (or torques with --loop)."""
    from cfmpc.config import load_config
    from cfmpc.configlib import parse_overrides
    from cfmpc.robot import load_robot

    sets = parse_overrides(args.set, where="--set")
    cfg = load_config(args.config, sets, overrides_source="--set")
    robot = load_robot(cfg.sim.robot)
    rec = np.load(states_path)
    if args.loop:
        from cfmpc.interfaces import TickResult
        from cfmpc.sim.loop import simulate

        taus = rec["tau"]

        class _Replay:
            def __init__(self) -> None:
                self.k = 0

            def reset(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
                self.k = 0

            def step(self, t: float, q: np.ndarray, v: np.ndarray) -> TickResult:
                tau = taus[min(self.k, len(taus) - 1)].copy()
                self.k += 1
                return TickResult(tau=tau, solve_s=0.0)

        n = len(taus)
        run_cfg = cfg.replace_dotted({"sim.duration": n * cfg.controller.period})
        _callgrind(True)
        simulate(robot, _Replay(), run_cfg)
        _callgrind(False)
        return
    from cfmpc.controller import Controller

    t, q, v = rec["t"], rec["q"], rec["v"]
    ctl = Controller(robot, cfg)
    ctl.reset(float(t[0]), q[0], v[0])
    for i in range(args.warmup):
        ctl.step(float(t[i]), q[i], v[i])
    _callgrind(True)
    for i in range(args.warmup, args.warmup + args.ticks):
        ctl.step(float(t[i]), q[i], v[i])
    _callgrind(False)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--ticks", type=int, default=40, help="measured ticks (or periods)")
    ap.add_argument("--warmup", type=int, default=10, help="ticks before the measured ones")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="config override of the replaying controller (repeatable)")
    ap.add_argument("--loop", action="store_true",
                    help="the simulation loop alone (recorded torques replayed)")
    ap.add_argument("--keep", metavar="FILE", help="keep the callgrind output here")
    ap.add_argument("--states", help=argparse.SUPPRESS)  # the child's recording
    args = ap.parse_args()
    if os.environ.get(_CHILD):
        _child(args, args.states)
        return
    if shutil.which("valgrind") is None or shutil.which("callgrind_control") is None:
        raise SystemExit("tick_cycles: needs valgrind and callgrind_control on PATH "
                         "(Debian: apt install valgrind)")
    if args.ticks < 1 or args.warmup < 0:
        raise SystemExit("tick_cycles: --ticks >= 1 and --warmup >= 0")
    from cfmpc.config import load_config
    from cfmpc.experiments.bench import record_states
    from cfmpc.robot import load_robot

    base = load_config(args.config)
    robot = load_robot(base.sim.robot)
    n = args.ticks + args.warmup
    duration = (n + 1) * base.controller.period
    if args.loop:
        from cfmpc.controller import Controller
        from cfmpc.sim.loop import simulate

        log = simulate(robot, Controller(robot, base),
                       base.replace_dotted({"sim.duration": args.ticks * base.controller.period}))
        arrays = {"tau": np.asarray(log.tau_cmd[: log.n_ticks])}
    else:
        st = record_states(robot, base, duration)  # always with the unchanged config
        if len(st.t) < n:
            raise SystemExit(f"tick_cycles: the recording has {len(st.t)} ticks, {n} needed "
                             f"({st.description})")
        arrays = {"t": st.t, "q": st.q, "v": st.v}
    with tempfile.TemporaryDirectory(prefix="cfmpc-cycles-") as tmp:
        states = os.path.join(tmp, "states.npz")
        np.savez(states, **arrays)
        out = args.keep or os.path.join(tmp, "callgrind.out")
        cmd = ["valgrind", "--tool=callgrind", "--cache-sim=yes", "--instr-atstart=no",
               f"--callgrind-out-file={out}", sys.executable, os.path.abspath(__file__),
               "--config", args.config, "--ticks", str(args.ticks), "--warmup",
               str(args.warmup), "--states", states]
        cmd += [x for kv in args.set for x in ("--set", kv)] + (["--loop"] if args.loop else [])
        env = dict(os.environ, **{_CHILD: "1", "OPENBLAS_NUM_THREADS": "1"})
        run = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
        if run.returncode != 0:
            raise SystemExit(f"tick_cycles: the valgrind run failed:\n{run.stderr[-2000:]}")
        tot = _totals(out)
    per = {k: tot.get(k, 0) / args.ticks for k in _EVENTS}
    l1 = per["I1mr"] + per["D1mr"] + per["D1mw"]
    ll = per["ILmr"] + per["DLmr"] + per["DLmw"]
    what = "period (loop only)" if args.loop else "tick"
    print(f"{args.config} {' '.join(args.set)}: {args.ticks} measured, per {what}:")
    print(f"  Ir {per['Ir'] / 1e6:.3f} M; L1 misses I {per['I1mr'] / 1e3:.1f} k, "
          f"Dr {per['D1mr'] / 1e3:.1f} k, Dw {per['D1mw'] / 1e3:.1f} k; LL misses "
          f"{ll / 1e3:.2f} k")
    est = per["Ir"] + 10 * l1 + 100 * ll
    print(f"  estimated cycles (Ir + 10 L1 + 100 LL): {est / 1e6:.3f} M")


if __name__ == "__main__":
    main()
