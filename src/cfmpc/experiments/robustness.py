"""Robustness suite: named, parameterised perturbations of the simulated plant, their success
rates and measured limits (``cfmpc robustness``).

Every scenario is one closed-loop walk of the unchanged controller (its nominal model, the
config's settings) on a perturbed plant (:class:`cfmpc.sim.perturb.Plant`: everything happens
in the simulator). A run is a *success* when it completes its duration with only the feet
touching the ground (and the base within the loop's height band above the ground: outcome
"completed"). The families and suites: :mod:`~cfmpc.experiments.robustness_suites`.

Stochastic scenarios (noise, link errors) and, when a set runs several seeds, every scenario
(small seeded initial-state perturbations as in ``cfmpc sweep --repeats``) run over seeds;
a level succeeds when every seed does. A set's *limit* is its most severe level reached from
the nominal one with every level in between succeeding.

Runs go through the sweep engine (:func:`cfmpc.experiments.sweep.run_tasks`): one CSV row per
finished run in ``OUT/results.csv``, resumable (a rerun skips finished runs and continues the
bisections where they stopped), a local process pool (``jobs``) or Ray (``ray_address``), a
progress bar per round. The report (:func:`build_report`) goes to ``OUT/report.json``,
``OUT/report.md`` and ``OUT/plots/*.png``; ``cfmpc plot OUT`` redraws the plots from the JSON.

Modules ``robustness_*``: ``suites`` (the families and suites as data), ``scenarios``
(scenarios -> runs), ``walk`` (the walk of one scenario), ``rounds`` (running in rounds, the
push bisection), ``report`` (the report and its files), ``markdown``, ``plots``. This module is
their public face and the body of ``cfmpc robustness``.
"""

from __future__ import annotations

import shlex
import sys
import time
from pathlib import Path
from typing import Any, TextIO

from cfmpc.config import Config, load_config, parse_overrides
from cfmpc.errors import ConfigError
from cfmpc.experiments.results import row_key
from cfmpc.experiments.robustness_markdown import render_markdown
from cfmpc.experiments.robustness_plots import plot_report
from cfmpc.experiments.robustness_report import (
    REPORT_FILE,
    REPORT_FORMAT,
    build_report,
    load_report,
    write_report,
)
from cfmpc.experiments.robustness_rounds import (
    bisect_limit,
    bisect_next,
    plan_round,
    result_rows,
    run_suite,
)
from cfmpc.experiments.robustness_scenarios import TERRAIN_START, TERRAIN_START_STEP, push_start
from cfmpc.experiments.robustness_suites import (
    COMMAND_GRID,
    FAMILIES,
    PHASES,
    PUSH_AFTER,
    PUSH_DURATION,
    PUSH_RECOVERY,
    SUITES,
    CommandRun,
    LevelSet,
    PushSet,
    RobustnessError,
    Suite,
    select,
)
from cfmpc.experiments.robustness_walk import CommandProfile, scenario_walk
from cfmpc.experiments.sweep_run import load_walk_fn
from cfmpc.experiments.sweep_tasks import results_path
from cfmpc.sim.log import check_out_dir

__all__ = [
    "FAMILIES",
    "PHASES",
    "PUSH_DURATION",
    "PUSH_RECOVERY",
    "PUSH_AFTER",
    "REPORT_FORMAT",
    "REPORT_FILE",
    "SUITES",
    "COMMAND_GRID",
    "LevelSet",
    "PushSet",
    "CommandRun",
    "Suite",
    "RobustnessError",
    "CommandProfile",
    "TERRAIN_START",
    "TERRAIN_START_STEP",
    "select",
    "push_start",
    "bisect_next",
    "bisect_limit",
    "scenario_walk",
    "plan_round",
    "run_suite",
    "build_report",
    "write_report",
    "render_markdown",
    "plot_report",
    "load_report",
    "cli_robustness",
]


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
              f"run -> {path} (push bisections add rounds)", file=out_stream)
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
