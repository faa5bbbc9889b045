"""Parameter sweeps of closed-loop walks: the paper's experiments (Sec. III, Figs. 2-4) and grids.

A sweep is a :class:`SweepSpec` (:mod:`~cfmpc.experiments.sweep.spec`): axes whose cartesian
product gives the points, fixed overrides, derived values and conditions; a preset
(:data:`PRESETS`, :mod:`~cfmpc.experiments.sweep.presets`) or one built from the command line
(:func:`build_spec`, :mod:`~cfmpc.experiments.sweep.parse`). Every point runs ``repeats`` times
with ``sim.seed = base seed + repeat`` and, when ``repeats > 1``, small seeded initial-state
perturbations (:data:`DEFAULT_INIT_Q_STD` rad, :data:`DEFAULT_INIT_V_STD` m/s unless the config
or ``--set`` gives them) for error bars (:mod:`~cfmpc.experiments.sweep.tasks`)::

    spec = build_spec("alpha")                                   # or grids=["solver.max_iter=1:5"]
    base = build_base_config(spec, config="paper", repeats=3)
    report = run_sweep(spec, base, "sweeps/alpha", repeats=3, jobs=2)

Each run is one walk (:mod:`~cfmpc.experiments.sweep.run`), run inline, in a process pool or on
Ray (:mod:`~cfmpc.experiments.sweep.engines`), one row per finished run in a resumable results
file (:mod:`~cfmpc.experiments.sweep.results`, :mod:`~cfmpc.experiments.sweep.driver`);
:mod:`~cfmpc.experiments.sweep.aggregate` takes statistics over repeats and
:mod:`~cfmpc.experiments.sweep.plots` draws them. This package is the public face of all of
them; :mod:`~cfmpc.experiments.sweep.cli` is the body of ``cfmpc sweep``.
"""

from __future__ import annotations

from cfmpc.experiments.sweep.cli import cli_sweep, describe_presets
from cfmpc.experiments.sweep.driver import (
    SweepInterrupted,
    SweepReport,
    plan_sweep,
    run_sweep,
    run_tasks,
)
from cfmpc.experiments.sweep.parse import build_spec, parse_derived, parse_grid, parse_link
from cfmpc.experiments.sweep.presets import PRESETS
from cfmpc.experiments.sweep.run import (
    PrebuildFn,
    WalkFn,
    default_prebuild,
    default_walk,
    execute_run,
    load_walk_fn,
)
from cfmpc.experiments.sweep.spec import Axis, Derived, LeftOut, Link, Require, SweepSpec
from cfmpc.experiments.sweep.tasks import (
    DEFAULT_INIT_Q_STD,
    DEFAULT_INIT_V_STD,
    RESULTS_FILE,
    RunTask,
    build_base_config,
    default_jobs,
    expand_runs,
    left_out_points,
    problem_key,
    results_path,
)

__all__ = [
    "DEFAULT_INIT_Q_STD",
    "DEFAULT_INIT_V_STD",
    "RESULTS_FILE",
    "PRESETS",
    "Link",
    "Axis",
    "Derived",
    "Require",
    "LeftOut",
    "SweepSpec",
    "RunTask",
    "SweepReport",
    "SweepInterrupted",
    "WalkFn",
    "PrebuildFn",
    "parse_grid",
    "parse_link",
    "parse_derived",
    "left_out_points",
    "build_spec",
    "build_base_config",
    "expand_runs",
    "problem_key",
    "results_path",
    "default_jobs",
    "default_walk",
    "default_prebuild",
    "load_walk_fn",
    "execute_run",
    "plan_sweep",
    "run_sweep",
    "run_tasks",
    "describe_presets",
    "cli_sweep",
]
