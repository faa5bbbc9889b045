"""Robustness suite: named, parameterised perturbations of the simulated plant, their success
rates and measured limits (``cfmpc robustness``).

Every scenario is one closed-loop walk of the unchanged controller (its nominal model, the
config's settings) on a perturbed plant (:class:`cfmpc.sim.plant.Plant`: everything happens
in the simulator). A run is a *success* when it completes its duration with only the feet
touching the ground (and the base within the loop's height band above the ground: outcome
"completed"). The families and suites: :mod:`~cfmpc.experiments.robustness.suites`.

Stochastic scenarios (noise, link errors) and, when a set runs several seeds, every scenario
(small seeded initial-state perturbations as in ``cfmpc sweep --repeats``) run over seeds;
a level succeeds when every seed does. A set's *limit* is its most severe level reached from
the nominal one with every level in between succeeding.

Runs go through the sweep engine (:func:`cfmpc.experiments.sweep.run_tasks`): one CSV row per
finished run in ``OUT/results.csv``, resumable (a rerun skips finished runs and continues the
bisections where they stopped), a local process pool (``jobs``) or Ray (``ray_address``), a
progress bar per round. The report (:func:`build_report`) goes to ``OUT/report.json``,
``OUT/report.md`` and ``OUT/plots/*.png``; ``cfmpc plot OUT`` redraws the plots from the JSON.

Modules: ``suites`` (the families and suites as data), ``scenarios`` (scenarios -> runs),
``walk`` (the walk of one scenario), ``rounds`` (running in rounds, the push and terrain
bisections),
``report`` (the report and its files), ``markdown``, ``plots``, ``cli`` (the body of
``cfmpc robustness``). This package is their public face.
"""

from __future__ import annotations

from cfmpc.experiments.robustness.cli import cli_robustness
from cfmpc.experiments.robustness.markdown import render_markdown
from cfmpc.experiments.robustness.plots import plot_report
from cfmpc.experiments.robustness.report import (
    REPORT_FILE,
    REPORT_FORMAT,
    build_report,
    load_report,
    write_report,
)
from cfmpc.experiments.robustness.rounds import (
    bisect_limit,
    bisect_next,
    plan_round,
    run_suite,
)
from cfmpc.experiments.robustness.scenarios import (
    TERRAIN_START,
    TERRAIN_START_STEP,
    push_start,
    terrain_spec,
)
from cfmpc.experiments.robustness.suites import (
    COMMAND_GRID,
    FAMILIES,
    PHASES,
    PUSH_AFTER,
    PUSH_DURATION,
    PUSH_RECOVERY,
    SUITES,
    TERRAIN_KINDS,
    CommandRun,
    LevelSet,
    PushSet,
    RobustnessError,
    Suite,
    TerrainLimit,
    select,
)
from cfmpc.experiments.robustness.walk import CommandProfile, scenario_walk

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
    "TerrainLimit",
    "TERRAIN_KINDS",
    "CommandRun",
    "Suite",
    "RobustnessError",
    "CommandProfile",
    "TERRAIN_START",
    "TERRAIN_START_STEP",
    "select",
    "push_start",
    "terrain_spec",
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
