"""The body of ``cfmpc robustness``: the suite selected from the flags, its rounds, its report."""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from cfmpc.config import Config, load_config, parse_overrides
from cfmpc.errors import ConfigError
from cfmpc.experiments.robustness.report import build_report, load_report, write_report
from cfmpc.experiments.robustness.rounds import plan_round, result_rows, run_suite
from cfmpc.experiments.robustness.suites import SUITES, RobustnessError, select
from cfmpc.experiments.sweep.results import row_key
from cfmpc.experiments.sweep.run import load_walk_fn
from cfmpc.experiments.sweep.tasks import results_path
from cfmpc.sim.logfile import check_out_dir

__all__ = ["cli_robustness"]


def _base_config(args: Any) -> Config:
    sets = dict(parse_overrides(args.set, "--set"))
    for key in ("sim.duration", "sim.seed", "target.vx", "target.vy", "target.wz"):
        if key in sets:
            raise ConfigError(f"--set {key}: the suite sets it per scenario")
    overrides: dict[str, Any] = {"controller.realtime": False, **sets}
    if args.robot:
        overrides["sim.robot"] = args.robot
    return load_config(args.config, overrides, overrides_source="command line")


def cli_robustness(args: Any, stream: TextIO | None = None) -> int:
    """Body of ``cfmpc robustness`` (argparse namespace from :func:`cfmpc.cli.build_parser`).

    Exit 0: every run is recorded without a crash and the report is written (falls are
    findings, not errors); 1: some runs crashed; 130: interrupted (rerun to resume). Bad
    input raises CfmpcError (exit 2 in the CLI)."""
    out_stream = stream or sys.stdout
    if args.suite not in SUITES:
        raise RobustnessError(f"--suite {args.suite}: unknown suite; known: {', '.join(SUITES)}")
    if args.jobs is not None and args.jobs < 1:
        raise RobustnessError(f"--jobs: must be >= 1, got {args.jobs}")
    phases = [p for item in args.phase for p in item.split(",") if p]
    suite = select(SUITES[args.suite](), args.family, args.only, args.seeds, args.directions,
                   phases)
    base = _base_config(args)
    out = Path(args.out) if args.out else Path("out") / f"robustness-{suite.name}"
    walk_fn = load_walk_fn(args.walk) if args.walk else None
    path = results_path(out)
    if args.dry_run:
        tasks = plan_round(suite, base, result_rows(path))
        done = {row_key(r) for r in result_rows(path)}
        todo = [t for t in tasks if t.key not in done]
        print(f"cfmpc robustness {suite.name}: {len(tasks)} runs planned now, {len(todo)} to "
              f"run -> {path} (push and terrain bisections add rounds)", file=out_stream)
        for t in todo:
            print("  " + " ".join(f"{k}={v}" for k, v in t.params.items())
                  + f" seed {t.seed} {t.build_config().sim.duration:g} s", file=out_stream)
        return 0
    check_out_dir(out, "--out")
    from cfmpc.robot import load_robot

    load_robot(base.sim.robot)  # a missing or malformed robot: one line before any run
    command = "cfmpc " + " ".join(shlex.quote(a) for a in getattr(args, "argv", []) or [])
    print(f"cfmpc robustness {suite.name}: {suite.description}; robot {base.sim.robot} -> "
          f"{out}", file=out_stream)
    t0 = time.perf_counter()
    counts = run_suite(
        suite, base, out, walk_fn=walk_fn, jobs=args.jobs or 1, ray_address=args.ray,
        cache_dir=args.cache_dir, keep_logs=args.keep_logs, retry_errors=args.retry_errors,
        progress=not args.quiet,
    )
    wall = time.perf_counter() - t0
    if counts["executed"] == 0:  # a rebuild: keep the command that ran the suite
        try:
            previous = load_report(out)
        except RobustnessError:
            previous = {}
        if previous.get("suite") == suite.name and previous.get("command"):
            first = str(previous["command"]).split(" (report rebuilt by: ")[0]
            command = f"{first} (report rebuilt by: {command})"
    report = build_report(suite, base, result_rows(path), command=command, wall_s=wall)
    files = write_report(report, out)
    print(f"  {counts['total']} runs: {counts['skipped']} already done, {counts['executed']} run "
          f"in {counts['rounds']} rounds ({counts['errors']} crashed), {wall:.0f} s",
          file=out_stream)
    for g in report["goals"]:
        met = {True: "met", False: "MISSED", None: "n/a"}[g["met"]]
        print(f"  goal {met}: {g['goal']}: {g['measured']}", file=out_stream)
    print(f"  report: {files[1]} (+ {files[0].name}, {len(files) - 2} plots in "
          f"{files[0].parent / 'plots'}); redraw: cfmpc plot {out}", file=out_stream)
    return 1 if report["errors"] else 0
