"""`cfmpc sweep`, `cfmpc robustness`, `cfmpc plot`, `cfmpc bench` (bodies in cfmpc.experiments)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from cfmpc.cli.common import add_config_flags, add_engine_flags, positive_int, usage_error
from cfmpc.errors import CfmpcError

__all__ = [
    "add_sweep",
    "cmd_sweep",
    "add_robustness",
    "cmd_robustness",
    "add_plot",
    "cmd_plot",
    "add_bench",
    "cmd_bench",
]

# ---------------------------------------------------------------------------------------------
# sweep / plot (bodies in cfmpc.experiments.sweep and cfmpc.experiments.sweep.plots)


def add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a resumable parameter sweep of walks (the paper's Figs. 2-4, or any grid)",
        description="Run one walk per grid point and repeat, appending one CSV row per finished "
        "run; rerunning the same command skips the runs already in the file. Presets: "
        "sqp-iters (solver.max_iter 1..10), alpha (horizon.alpha 0.1..0.9, horizon.n 10), dt "
        "(horizon.dt_wb 0.010..0.040 s by 1 ms, horizon.dt_srb = 5 dt_wb), alpha-fixed-T "
        "(alpha 0.1..1.0 at T = 0.6 s), horizon-length (T 0.2..1.2 s at alpha 0.5), "
        "alpha-diagonal (Fig. 3 with T recorded); --list shows their grids. Points whose "
        "derived values fail a condition are left out, printed and recorded (status invalid). "
        "Exit 0 when every run is recorded, 1 if some crashed, 2 for bad arguments, 130 when "
        "interrupted.",
    )
    p.add_argument(
        "preset",
        nargs="?",
        help="sqp-iters | alpha | dt | alpha-fixed-T | horizon-length | alpha-diagonal (--list)",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2|START:STOP:STEP",
        help="sweep a config key (cartesian product; replaces a preset's values)",
    )
    p.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="KEY=FACTOR*SOURCE",
        help="derived key set at every point, e.g. horizon.dt_srb=5*horizon.dt_wb",
    )
    p.add_argument(
        "--derive",
        action="append",
        default=[],
        metavar="KEY=EXPR",
        help="value computed at every point from swept values, sweep variables (names without "
        "a dot, e.g. T) and config keys, e.g. 'horizon.dt_srb=(T - N_wb*horizon.dt_wb) / N_srb'; "
        "a KEY without a dot is a variable recorded in params only",
    )
    p.add_argument(
        "--require",
        action="append",
        default=[],
        metavar="EXPR",
        help="condition every point must meet, e.g. 'horizon.dt_srb >= horizon.dt_wb'; points "
        "that fail are left out and recorded as status invalid",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="runs per point, seeds base+0..R-1, perturbed initial state if R > 1",
    )
    add_config_flags(p, "fixed config override (repeatable)")
    p.add_argument("--duration", type=float, help="simulated time per run (s) [sim.duration]")
    p.add_argument("--vx", type=float, help="target forward velocity (m/s) [target.vx]")
    p.add_argument("--out", metavar="DIR", help="results folder (default: out/sweep-<name>)")
    add_engine_flags(p, jobs_default="number of cores",
                     walk_help="walk function cfg -> summary dict",
                     dry_run_help="list the runs still to do and stop")
    p.add_argument("--list", action="store_true", help="list the presets and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)



def cmd_sweep(args: argparse.Namespace) -> int:
    """`cfmpc sweep [PRESET] [--grid ...]`: exit 0 / 1 (crashed runs) / 2 (usage) / 130."""
    from cfmpc.experiments.sweep import SweepInterrupted, cli_sweep
    from cfmpc.sim.logfile import check_out_dir

    try:
        if args.out and not (args.list or args.dry_run):
            out = Path(args.out)
            check_out_dir(out.parent if out.suffix.lower() == ".csv" else out, "--out")
        return cli_sweep(args)
    except CfmpcError as exc:
        return usage_error("cfmpc sweep", exc)
    except SweepInterrupted as exc:
        print(f"cfmpc sweep: {exc}; rerun the same command to resume", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("cfmpc sweep: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------------------------
# robustness (body in cfmpc.experiments.robustness)


def add_robustness(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robustness",
        help="scenario suite on perturbed plants: success rates and limits (pushes, model "
        "mismatch, latency, noise, contact, commands)",
        description="Walk the unchanged controller on perturbed simulated plants (pushes "
        "bisected per direction and gait phase, payload, link errors, damping, friction, "
        "torque constant, state / torque delay, noise, ground friction, slopes, steps, soft "
        "floor, command steps and ramps) on the sweep engine (resumable results.csv, process "
        "pool or Ray, progress bars) and write report.md, report.json and plots/*.png to "
        "--out. Exit 0 when every run is recorded (falls are findings), 1 if some crashed, 2 "
        "for bad arguments, 130 when interrupted (rerun the same command to resume).",
    )
    p.add_argument("--suite", default="quick", help="quick (CI-sized) | full (default quick)")
    p.add_argument("--family", action="append", default=[], metavar="NAME",
                   help="only this family (repeatable): pushes mismatch latency contact commands")
    p.add_argument("--only", action="append", default=[], metavar="SET",
                   help="only this set (repeatable): a level set's name (payload, friction, "
                   "...), push or commands")
    p.add_argument("--seeds", type=int, help="at most this many seeds per level")
    p.add_argument("--directions", type=int, help="push directions, evenly spaced from 0 deg")
    p.add_argument("--phase", action="append", default=[], metavar="PHASE",
                   help="only these push phases (repeatable or comma-separated): "
                   "ss_left_early ss_left_late ss_right_early ss_right_late ds")
    add_config_flags(p, "config override (repeatable)")
    p.add_argument("--robot", help="robot name or folder [sim.robot]")
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/robustness-SUITE)")
    add_engine_flags(p, jobs_default="1",
                     walk_help="walk function (cfg, scenario) -> summary (a stand-in, for tests)",
                     dry_run_help="list the first round's runs and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_robustness)


def cmd_robustness(args: argparse.Namespace) -> int:
    """`cfmpc robustness [--suite quick|full] ...`: exit 0 / 1 (crashed runs) / 2 / 130."""
    from cfmpc.experiments.robustness import cli_robustness
    from cfmpc.experiments.sweep import SweepInterrupted

    prog = "cfmpc robustness"
    try:
        return cli_robustness(args)
    except CfmpcError as exc:
        return usage_error(prog, exc)
    except (SweepInterrupted, KeyboardInterrupt):
        print(f"{prog}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


def add_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="draw figures of sweep results, a robustness report or a walk log",
        description="Sweep results CSV(s): one PNG per swept key (paper Figs. 2-4: solve time "
        "with the real-time limit, NLP cost, height and velocity error vs the swept value, "
        "mean +- std over repeats, real-time-capable settings green, falls as red crosses); "
        "several files are drawn together (one series per sweep); --map X,Y instead draws one "
        "2-D map of falls and velocity error over two keys of params (e.g. horizon.alpha,T), "
        "with --overlay files drawn as lines on it. A robustness folder (or its report.json): "
        "its plots/*.png. A walk log (run folder or log.npz, also a killed run's truncated "
        "log): the walk plots.",
    )
    p.add_argument("results", nargs="+", help="results CSV(s) written by cfmpc sweep, or one "
                   "robustness folder / report.json, or one walk log")
    p.add_argument("--out", metavar="DIR", help="output folder (default: next to the (first) "
                   "input)")
    p.add_argument("--key", action="append", default=[], help="only this swept key (repeatable)")
    p.add_argument("--map", metavar="X,Y", help="draw the 2-D map over these two params keys")
    p.add_argument(
        "--overlay",
        action="append",
        default=[],
        metavar="CSV",
        help="with --map: another results file drawn on the map as a line (repeatable)",
    )
    p.set_defaults(func=cmd_plot)


def _plot_kind(path: str) -> str:
    from cfmpc.experiments.robustness import REPORT_FILE
    from cfmpc.sim.logfile import CHUNK_DIR, LOG_FILE

    p = Path(path)
    if p.is_dir():
        if (p / REPORT_FILE).exists():
            return "robustness"
        if (p / LOG_FILE).exists() or (p / CHUNK_DIR).is_dir():
            return "log"
        return "results"
    if p.name == REPORT_FILE or p.suffix == ".json":
        return "robustness"
    if p.suffix == ".npz":
        return "log"
    return "results"


def cmd_plot(args: argparse.Namespace) -> int:
    """`cfmpc plot RESULTS... | REPORT | LOG [--out DIR]`: write the PNGs, print their paths;
    0 / 2."""
    prog = "cfmpc plot"
    try:
        kinds = [_plot_kind(r) for r in args.results]
        if all(k == "results" for k in kinds):
            from cfmpc.experiments.sweep.plots import cli_plot

            return cli_plot(args)
        other = next(r for r, k in zip(args.results, kinds, strict=True) if k != "results")
        kind = _plot_kind(other)
        if len(args.results) > 1:
            raise CfmpcError(f"{other}: a {kind} is drawn alone; several inputs must all be "
                             "sweep results CSVs")
        for flag, value in (("--key", args.key), ("--map", args.map),
                            ("--overlay", args.overlay)):
            if value:
                raise CfmpcError(f"{flag}: only for sweep results, not a {kind} ({other})")
        src = Path(other)
        folder = src if src.is_dir() else src.parent
        out = Path(args.out) if args.out else folder / "plots"
        if kind == "robustness":
            from cfmpc.experiments.robustness import load_report, plot_report

            paths = plot_report(load_report(other), out)
        else:
            from cfmpc.sim.logfile import load_log
            from cfmpc.viz.plots import plot_run

            log = load_log(other)
            paths = plot_run(log, out)
            if log.outcome == "truncated":
                print(f"{prog}: {other}: {log.reason}", file=sys.stderr)
    except CfmpcError as exc:
        return usage_error(prog, exc)
    for path in paths:
        print(path)
    return 0


# ---------------------------------------------------------------------------------------------
# bench (body in cfmpc.experiments.bench)


def add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="per-tick controller time on recorded walking states: cascade vs whole-body only",
        description="Replays walking states through the cascade controller and through "
        "whole-body-only horizons of the same N, of the same length in time and of the "
        "cascade's WB stages alone; prints the per-tick time distribution, its split, the "
        "speedups and what the SRB part costs.",
    )
    add_config_flags(p, None)
    p.add_argument("--log", default=None, help="a cfmpc walk log (folder or log.npz) to replay")
    p.add_argument("--record-duration", type=float, default=2.0,
                   help="without --log: walk this long (s) with the configured controller")
    p.add_argument("--repeats", type=positive_int, default=3,
                   help="passes over the states (a reset between passes: the same problems; "
                   "one pass over a 2 s recording has 199 timed ticks, its p99 is its "
                   "second-slowest tick)")
    p.add_argument("--variants", nargs="+", default=None,
                   help="subset of: cascade wb_only_same_n wb_only_same_T wb_part (the "
                   "cascade's WB stages alone: what a free SRB part would cost)")
    p.add_argument("--interleave", action="store_true",
                   help="alternate the variants' passes (pass 1 of each, then pass 2 in the "
                   "reverse order, ...: ratios immune to the machine's drift in speed; use "
                   "with --repeats 6 or more) instead of one variant after the other")
    p.add_argument("--sqp-iters", type=positive_int, default=None, help="solver.max_iter")
    p.add_argument("--robot", default=None, help="robot name or folder [sim.robot]")
    p.add_argument("--json", default=None, help="write the report as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    """`cfmpc bench`: exit 0, or 2 with one line for bad input."""
    from cfmpc.config import load_config
    from cfmpc.experiments import bench
    from cfmpc.progress import Progress
    from cfmpc.robot import load_robot

    progress = Progress.for_cli(quiet=args.quiet)
    try:
        overrides: dict[str, object] = {}
        if args.sqp_iters is not None:
            overrides["solver.max_iter"] = args.sqp_iters
        if args.robot is not None:
            overrides["sim.robot"] = args.robot
        cfg = load_config(args.config, overrides, overrides_source="command line")
        bench.check_variants(cfg, args.variants)  # before a walk is recorded
        robot = load_robot(cfg.sim.robot)
        states = (bench.load_states(args.log) if args.log is not None
                  else bench.record_states(robot, cfg, args.record_duration, progress))
        report = bench.run_bench(robot, cfg, states, args.repeats, args.variants, progress,
                                  args.interleave)
    except CfmpcError as exc:
        return usage_error("cfmpc bench", exc)
    print(bench.format_report(report))
    if args.json:
        print(f"json: {bench.write_json(report, args.json)}")
    return 0
