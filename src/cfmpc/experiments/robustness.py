"""Robustness suite: named, parameterised perturbations of the simulated plant, their success
rates and measured limits (``cfmpc robustness``).

Every scenario is one closed-loop walk of the unchanged controller (its nominal model, the
config's settings) on a perturbed plant (:class:`cfmpc.sim.perturb.Plant`: everything happens
in the simulator). A run is a *success* when it completes its duration with only the feet
touching the ground (and the base within the loop's height band above the ground: outcome
"completed"). Families (:data:`FAMILIES`):

* ``pushes``: an impulse on the base (0.1 s of constant force at the base's centre of mass,
  world-horizontal, direction 0 deg = +x = the walking direction, 90 deg = left) at a gait
  phase (:data:`PHASES`) of the third gait cycle; per direction and phase a bisection on the
  magnitude gives the largest recovered impulse (N s).
* ``mismatch``: payload (total mass x ratio, point mass at an offset), link mass and inertia
  errors (seeded), joint damping, joint friction, torque constant (applied / commanded).
* ``latency``: state delay, torque delay, measurement noise (multiples of
  :data:`cfmpc.sim.perturb.NOMINAL_NOISE`, seeded).
* ``contact``: ground friction coefficient, slope, step up / down, soft floor.
* ``commands``: velocity steps and ramps from standing to every command of a grid, and a
  start / stop sequence; per component (vx, vy, wz) the steady tracking error and the settling
  time, measured from the simulated base motion (:func:`cfmpc.sim.metrics.tracking`).

Stochastic scenarios (noise, link errors) and, when a set runs several seeds, every scenario
(small seeded initial-state perturbations as in ``cfmpc sweep --repeats``) run over seeds;
a level succeeds when every seed does. A set's *limit* is its most severe level reached from
the nominal one with every level in between succeeding.

Runs go through the sweep engine (:func:`cfmpc.experiments.sweep.run_tasks`): one CSV row per
finished run in ``OUT/results.csv``, resumable (a rerun skips finished runs and continues the
bisections where they stopped), a local process pool (``jobs``) or Ray (``ray_address``), a
progress bar per round. The report (:func:`build_report`) goes to ``OUT/report.json``,
``OUT/report.md`` and ``OUT/plots/*.png``; ``cfmpc plot OUT`` redraws the plots from the JSON.
"""

from __future__ import annotations

import dataclasses
import json
import math
import shlex
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from cfmpc.config import Config, config_hash, load_config, parse_overrides, to_dict
from cfmpc.errors import CfmpcError, ConfigError
from cfmpc.experiments.results import latest_rows, read_rows, row_key
from cfmpc.experiments.sweep import (
    DEFAULT_INIT_Q_STD,
    DEFAULT_INIT_V_STD,
    RunTask,
    SweepInterrupted,
    default_prebuild,
    problem_key,
    results_path,
    run_tasks,
)
from cfmpc.sim.log import check_out_dir, json_safe
from cfmpc.sim.perturb import NOISE_SOURCES, NOMINAL_NOISE, perturbation_from_mapping
from cfmpc.sim.types import LiveCommand, Push

__all__ = [
    "FAMILIES",
    "PHASES",
    "PUSH_DURATION",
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

#: Scenario families, in report order.
FAMILIES = ("pushes", "mismatch", "latency", "contact", "commands")
#: Gait phases of a push: single support on one foot (the other swinging), early (the push
#: starts at lift-off) or late (it ends at touchdown), and double support.
PHASES = ("ss_left_early", "ss_left_late", "ss_right_early", "ss_right_late", "ds")
#: Duration of every push (s).
PUSH_DURATION = 0.1
#: Walking time after a push before the run ends (s).
PUSH_RECOVERY = 2.5
#: Pushes start in the first gait cycle that begins after this time (s).
PUSH_AFTER = 1.5
#: Format tag of report.json.
REPORT_FORMAT = "cfmpc-robustness/1"
REPORT_FILE = "report.json"
_MD_FILE = "report.md"


class RobustnessError(CfmpcError):
    """A robustness suite, its options or its report are malformed."""


# --------------------------------------------------------------------------------------------
# Suites
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class LevelSet:
    """One perturbation swept over severity levels (a table of the report).

    name: the set (e.g. "payload"); family: one of :data:`FAMILIES`; key: what a level is
    (a :class:`~cfmpc.sim.perturb.Perturbation` field, or "noise_scale", "slope_deg",
    "step_cm"); unit: the level's unit; levels: the values run; nominal: the level of the
    unperturbed plant; seeds: runs per level; duration: walk time (s); goal: the levels the
    issue requires to succeed (inclusive range), or None; stochastic: the level's effect
    depends on the seed (noise, link errors).
    """

    name: str
    family: str
    key: str
    unit: str
    levels: tuple[float, ...]
    nominal: float
    seeds: int = 1
    duration: float = 10.0
    goal: tuple[float, float] | None = None
    stochastic: bool = False
    description: str = ""


@dataclasses.dataclass(frozen=True)
class PushSet:
    """Pushes: directions (deg, world, 0 = +x) x phases, each bisected on the impulse (N s)
    from ``start`` (doubling up to ``cap``, then halving the bracket to ``resolution``)."""

    directions: tuple[float, ...]
    phases: tuple[str, ...]
    start: float = 10.0
    cap: float = 60.0
    resolution: float = 1.0
    goal: float | None = 10.0


@dataclasses.dataclass(frozen=True)
class CommandRun:
    """A velocity command profile from standing: ``segments`` of (t_start s, vx m/s, vy m/s,
    wz rad/s, ramp s) (the first at t = 0 is the initial command, usually 0), ``duration``
    (s); ``kind``: "step", "ramp" or "start_stop"."""

    name: str
    kind: str
    segments: tuple[tuple[float, float, float, float, float], ...]
    duration: float


@dataclasses.dataclass(frozen=True)
class Suite:
    """A named collection of scenario sets."""

    name: str
    description: str
    pushes: PushSet | None
    levels: tuple[LevelSet, ...]
    commands: tuple[CommandRun, ...]


_STEP_AT = 1.0  # s: commands step (or start their ramp) here, after standing still
_RAMP = 2.0  # s


def _step(c: tuple[float, float, float], duration: float) -> CommandRun:
    return CommandRun(f"step {c[0]:+.1f} {c[1]:+.1f} {c[2]:+.1f}", "step",
                      ((0.0, 0.0, 0.0, 0.0, 0.0), (_STEP_AT, *c, 0.0)), duration)


def _ramp(c: tuple[float, float, float], duration: float) -> CommandRun:
    return CommandRun(f"ramp {c[0]:+.1f} {c[1]:+.1f} {c[2]:+.1f}", "ramp",
                      ((0.0, 0.0, 0.0, 0.0, 0.0), (_STEP_AT, *c, _RAMP)), duration)


def _start_stop(seg: float) -> CommandRun:
    seq = [(0.4, 0.0, 0.0), (0.0, 0.0, 0.0), (-0.2, 0.0, 0.0), (0.0, 0.0, 0.0),
           (0.3, 0.1, 0.3), (0.0, 0.0, 0.0)]
    segs = [(0.0, 0.0, 0.0, 0.0, 0.0)] + [(_STEP_AT + i * seg, *c, 0.0) for i, c in enumerate(seq)]
    return CommandRun("start/stop", "start_stop", tuple(segs), _STEP_AT + len(seq) * seg)


#: The command grid of the full suite: every component alone over its range, and combined.
COMMAND_GRID: tuple[tuple[float, float, float], ...] = (
    (0.0, 0.0, 0.0),
    (0.2, 0.0, 0.0), (0.4, 0.0, 0.0), (0.6, 0.0, 0.0), (-0.2, 0.0, 0.0),
    (0.0, 0.2, 0.0), (0.0, -0.2, 0.0),
    (0.0, 0.0, 0.6), (0.0, 0.0, -0.6),
    (0.3, 0.1, 0.3), (0.6, 0.2, 0.6), (0.6, -0.2, -0.6), (-0.2, 0.2, -0.6),
)


def _full_suite() -> Suite:
    levels = (
        LevelSet("payload", "mismatch", "payload_ratio", "x robot mass",
                 (0.7, 0.8, 0.85, 0.9, 1.1, 1.2, 1.25, 1.3, 1.4, 1.5), 1.0, seeds=2,
                 goal=(0.85, 1.25),
                 description="total mass x ratio: a point mass (ratio - 1) M at (0.05, 0, 0.1) "
                 "m in the base frame (removed from the base for ratio < 1)"),
        LevelSet("link_error", "mismatch", "link_error", "+- fraction",
                 (0.05, 0.1, 0.2, 0.3), 0.0, seeds=3, stochastic=True,
                 description="every body's mass and principal inertias x U(1 - e, 1 + e)"),
        LevelSet("joint_damping", "mismatch", "joint_damping", "N m s/rad",
                 (0.5, 1.0, 2.0, 4.0), 0.0, seeds=2,
                 description="extra viscous damping on every joint (nominal 0.1-0.3)"),
        LevelSet("joint_friction", "mismatch", "joint_friction", "N m",
                 (0.25, 0.5, 1.0, 2.0), 0.0, seeds=2,
                 description="dry friction (MuJoCo frictionloss) on every joint"),
        LevelSet("torque_scale", "mismatch", "torque_scale", "applied / commanded",
                 (0.8, 0.9, 0.95, 1.05, 1.1, 1.2), 1.0, seeds=2, goal=(0.9, 1.1),
                 description="every actuator's gain (torque-constant error)"),
        LevelSet("state_delay", "latency", "state_delay", "ms",
                 (5.0, 10.0, 15.0, 20.0, 30.0, 40.0), 0.0, seeds=2, goal=(0.0, 10.0),
                 description="the controller receives the state of this long ago"),
        LevelSet("torque_delay", "latency", "torque_delay", "ms",
                 (5.0, 10.0, 15.0, 20.0, 30.0), 0.0, seeds=2,
                 description="a torque acts this long after the tick that computed it"),
        LevelSet("noise", "latency", "noise_scale", "x nominal levels",
                 (0.5, 1.0, 2.0, 4.0, 8.0), 0.0, seeds=3, stochastic=True,
                 description="white noise on joints and base (levels: NOISE_SOURCES)"),
        LevelSet("friction", "contact", "friction", "mu",
                 (0.8, 0.6, 0.5, 0.4, 0.3, 0.2), 1.0, seeds=2, goal=(0.5, 1.0),
                 description="sliding friction of the ground (nominal 1.0; the controller's "
                 "cone assumes constraints.mu = 0.7)"),
        LevelSet("slope", "contact", "slope_deg", "deg",
                 (-5.0, -2.5, -1.0, 1.0, 2.5, 5.0), 0.0, seeds=2,
                 description="ground rising along +x (negative: downhill) from x = 0.30 m "
                 "(seed 0) or 0.36 m (seed 1)"),
        LevelSet("step", "contact", "step_cm", "cm",
                 (-3.0, -2.0, -1.0, 1.0, 2.0, 3.0), 0.0, seeds=2,
                 description="the ground is this much higher (lower) from x = 0.30 m (seed 0) "
                 "or 0.36 m (seed 1): the edge meets the footfalls at two places"),
        LevelSet("soft_floor", "contact", "floor_timeconst", "s",
                 (0.04, 0.08, 0.15), 0.02, seeds=2,
                 description="ground solref time constant (MuJoCo default 0.02 s)"),
    )
    commands = (
        tuple(_step(c, 60.0) for c in COMMAND_GRID)
        + tuple(_ramp(c, 20.0) for c in ((0.6, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.6),
                                         (0.6, 0.2, 0.6)))
        + (_start_stop(8.0),)
    )
    pushes = PushSet(tuple(float(a) for a in range(0, 360, 45)), PHASES)
    return Suite("full", "every family: 8 directions x 5 phases of bisected pushes, 12 level "
                 "sets over 2-3 seeds, 13 commands walked 60 s, 4 ramps, start/stop",
                 pushes, levels, commands)


def _quick_suite() -> Suite:
    full = {s.name: s for s in _full_suite().levels}
    picks = (("payload", (0.85, 1.25)), ("torque_scale", (0.9,)), ("state_delay", (10.0,)),
             ("noise", (1.0,)), ("friction", (0.5,)), ("step", (1.0,)))
    levels = tuple(dataclasses.replace(full[name], levels=lv, seeds=1, duration=4.0)
                   for name, lv in picks)
    pushes = PushSet((0.0, 90.0, 180.0, 270.0), ("ds",), start=10.0, cap=20.0, resolution=10.0)
    commands = (_step((0.3, 0.1, 0.3), 8.0),)
    return Suite("quick", "CI-sized: 4 directions of pushes in double support (10 / 20 N s), "
                 "6 single-level checks, one combined command step", pushes, levels, commands)


#: The named suites.
SUITES: dict[str, Callable[[], Suite]] = {"quick": _quick_suite, "full": _full_suite}


def select(
    suite: Suite,
    families: Sequence[str] = (),
    sets: Sequence[str] = (),
    seeds: int | None = None,
    directions: int | None = None,
    phases: Sequence[str] = (),
) -> Suite:
    """A reduced suite: only ``families`` / ``sets`` (names of level sets, "push",
    "commands"), at most ``seeds`` seeds per level, ``directions`` evenly spaced push
    directions, only ``phases``. Unknown names raise RobustnessError."""
    for f in families:
        if f not in FAMILIES:
            raise RobustnessError(f"--family {f}: unknown family; known: {', '.join(FAMILIES)}")
    names = [s.name for s in suite.levels]
    for s in sets:
        if s not in names and s not in ("push", "commands"):
            raise RobustnessError(
                f"--only {s}: no such set in suite {suite.name!r}; known: "
                f"{', '.join([*names, 'push', 'commands'])}"
            )
    for p in phases:
        if p not in PHASES:
            raise RobustnessError(f"--phase {p}: unknown phase; known: {', '.join(PHASES)}")
    if seeds is not None and seeds < 1:
        raise RobustnessError(f"--seeds: must be >= 1, got {seeds}")
    if directions is not None and directions < 1:
        raise RobustnessError(f"--directions: must be >= 1, got {directions}")

    def keep(family: str, name: str) -> bool:
        return (not families or family in families) and (not sets or name in sets)

    levels = tuple(
        dataclasses.replace(s, seeds=min(s.seeds, seeds) if seeds else s.seeds)
        for s in suite.levels if keep(s.family, s.name)
    )
    pushes = suite.pushes if keep("pushes", "push") else None
    if pushes is not None and (directions or phases):
        dirs = pushes.directions
        if directions:
            dirs = tuple(round(360.0 * i / directions, 6) for i in range(directions))
        pushes = dataclasses.replace(pushes, directions=dirs,
                                     phases=tuple(phases) or pushes.phases)
    commands = suite.commands if keep("commands", "commands") else ()
    return Suite(suite.name, suite.description, pushes, levels, commands)


# --------------------------------------------------------------------------------------------
# Scenarios -> runs
# --------------------------------------------------------------------------------------------


#: Terrain: the slope or step starts at x = TERRAIN_START + TERRAIN_START_STEP * seed (m), so
#: the seeds put the edge at different places under the footfalls.
TERRAIN_START = 0.30
TERRAIN_START_STEP = 0.06


def _perturbation_of(key: str, level: float, seed: int) -> dict[str, Any]:
    """The full Perturbation mapping (every field explicit, so a changed default is a changed
    scenario) of a level set's ``key`` at ``level`` (units of the set) for ``seed``."""
    p: dict[str, Any] = {"seed": seed}
    start = _round(TERRAIN_START + TERRAIN_START_STEP * seed)
    if key == "noise_scale":
        p["noise"] = to_dict(NOMINAL_NOISE.scaled(level))
    elif key == "slope_deg":
        p["terrain"] = {"slope": math.radians(level), "start_x": start}
    elif key == "step_cm":
        p["terrain"] = {"step": level / 100.0, "start_x": start}
    elif key in ("state_delay", "torque_delay"):
        p[key] = level / 1000.0  # ms -> s
    else:
        p[key] = level
    return perturbation_from_mapping(p, f"level set key {key}").to_dict()


def push_start(cfg: Config, phase: str, after: float = PUSH_AFTER) -> float:
    """Start time (s) of a push at ``phase`` (:data:`PHASES`) in the first gait cycle that
    starts after ``after`` (s)."""
    from cfmpc.gait.schedule import LEFT, RIGHT, ContactSchedule

    if phase not in PHASES:
        raise RobustnessError(f"push phase {phase!r}: unknown; known: {', '.join(PHASES)}")
    g = cfg.gait
    if g.kind != "walk":
        raise RobustnessError("pushes at gait phases need gait.kind = 'walk'")
    sched = ContactSchedule.from_config(g)
    lift = sched.first_liftoff()
    cycle, swing = sched.cycle_time, sched.swing_time
    # single support on the left foot = the right foot swings
    if phase.startswith("ss_left"):
        t0 = float(lift[RIGHT])
    elif phase.startswith("ss_right"):
        t0 = float(lift[LEFT])
    else:  # the double support after the right foot's touchdown
        t0 = float(lift[RIGHT]) + swing
    k = max(0, math.ceil((after - t0) / cycle - 1e-9))
    start = t0 + k * cycle
    if phase.endswith("_late"):
        start += max(swing - PUSH_DURATION, 0.0)
    return round(start, 9)


def bisect_next(
    history: Sequence[tuple[float, bool]], start: float, cap: float, resolution: float
) -> float | None:
    """The next impulse (N s) to try given (impulse, recovered) results, or None when done.

    From ``start`` the impulse doubles while recovered (up to ``cap``), then the bracket
    [largest recovered below the smallest failure, smallest failure] is halved until it is
    no wider than ``resolution``."""
    if not history:
        return start
    fails = [j for j, ok in history if not ok]
    hi = min(fails) if fails else None
    oks = [j for j, ok in history if ok and (hi is None or j < hi)]
    lo = max(oks) if oks else 0.0
    if hi is None:
        return None if lo >= cap - 1e-9 else min(2.0 * lo, cap)
    if hi - lo <= resolution + 1e-9:
        return None
    return round(0.5 * (lo + hi), 6)


def bisect_limit(history: Sequence[tuple[float, bool]]) -> tuple[float, float | None]:
    """(largest recovered impulse below the smallest failure, smallest failure) (N s)."""
    fails = [j for j, ok in history if not ok]
    hi = min(fails) if fails else None
    oks = [j for j, ok in history if ok and (hi is None or j < hi)]
    return (max(oks) if oks else 0.0), hi


def _round(x: float) -> float:
    return round(float(x), 9) + 0.0


class _Builder:
    """Builds the RunTasks of a suite against one base config."""

    def __init__(self, suite: Suite, base: Config) -> None:
        self.suite = suite
        self.base = base
        self.base_hash = config_hash(base)
        self.sweep = f"robustness-{suite.name}"
        self._index = 0
        self._configs: dict[tuple[Any, ...], tuple[dict[str, Any], str, str, float]] = {}

    def task(self, params: dict[str, Any], scenario: dict[str, Any], *, seed: int,
             repeat: int, duration: float, perturbed_init: bool,
             target: tuple[float, float, float] | None = None) -> RunTask:
        # the scenario's own hash joins the results key: a changed definition is a new run
        text = json.dumps(json_safe(scenario), sort_keys=True, separators=(",", ":"))
        params = {**params, "def": _hash_text(text)[:8]}
        over: dict[str, Any] = {"sim.duration": _round(duration), "sim.seed": seed}
        if perturbed_init:
            if self.base.sim.init_q_std == 0.0:
                over["sim.init_q_std"] = DEFAULT_INIT_Q_STD
            if self.base.sim.init_v_std == 0.0:
                over["sim.init_v_std"] = DEFAULT_INIT_V_STD
        if target is not None:
            over.update({"target.vx": target[0], "target.vy": target[1], "target.wz": target[2]})
        key = tuple(sorted(over.items()))
        if key not in self._configs:  # few distinct configs: validate each once
            cfg = self.base.replace_dotted(over, f"robustness scenario {params}")
            self._configs[key] = (to_dict(cfg), config_hash(cfg), problem_key(cfg),
                                  1e3 * cfg.controller.period)
        data, chash, phash, period_ms = self._configs[key]
        self._index += 1
        return RunTask(
            index=self._index, sweep=self.sweep, axes=tuple(params), params=params,
            repeat=repeat, seed=seed, config=data, config_hash=chash, base_hash=self.base_hash,
            problem_hash=phash, period_ms=period_ms, scenario=scenario,
        )

    def level_tasks(self) -> list[RunTask]:
        out = []
        seed0 = self.base.sim.seed
        for s in self.suite.levels:
            for level in s.levels:
                for r in range(s.seeds):
                    params = {"family": s.family, "set": s.name, "level": float(level)}
                    scen = {"kind": "level", "family": s.family, "set": s.name, "key": s.key,
                            "level": float(level),
                            "perturbation": _perturbation_of(s.key, level, seed0 + r)}
                    out.append(self.task(params, scen, seed=seed0 + r, repeat=r,
                                         duration=s.duration, perturbed_init=s.seeds > 1))
        return out

    def command_tasks(self) -> list[RunTask]:
        out = []
        for c in self.suite.commands:
            params = {"family": "commands", "set": c.kind, "command": c.name}
            scen = {"kind": "commands", "family": "commands", "set": c.kind, "name": c.name,
                    "segments": [list(s) for s in c.segments], "perturbation": {}}
            first = c.segments[0]
            out.append(self.task(params, scen, seed=self.base.sim.seed, repeat=0,
                                 duration=c.duration, perturbed_init=False,
                                 target=(first[1], first[2], first[3])))
        return out

    def push_task(self, direction: float, phase: str, impulse: float) -> RunTask:
        ps = self.suite.pushes
        assert ps is not None
        start = push_start(self.base, phase)
        params = {"family": "pushes", "set": "push", "direction_deg": float(direction),
                  "phase": phase, "impulse_Ns": float(impulse)}
        a = math.radians(direction)
        force = impulse / PUSH_DURATION
        scen = {"kind": "push", "family": "pushes", "set": "push",
                "direction_deg": float(direction), "phase": phase, "impulse_Ns": float(impulse),
                "push": {"start": start, "duration": PUSH_DURATION,
                         "force": [_round(force * math.cos(a)), _round(force * math.sin(a)),
                                   0.0]},
                "perturbation": {}}
        return self.task(params, scen, seed=self.base.sim.seed, repeat=0,
                         duration=start + PUSH_RECOVERY, perturbed_init=False)


# --------------------------------------------------------------------------------------------
# The walk of one scenario (runs in the workers)
# --------------------------------------------------------------------------------------------


class CommandProfile:
    """A :class:`~cfmpc.sim.types.LiveInput` that plays a velocity command profile.

    segments: (t_start s, vx m/s, vy m/s, wz rad/s, ramp s); from t_start the command moves
    linearly over ``ramp`` seconds from the previous one to (vx, vy, wz), then holds it.
    """

    def __init__(self, segments: Sequence[Sequence[float]]) -> None:
        segs = sorted((tuple(float(x) for x in s) for s in segments), key=lambda s: s[0])
        for s in segs:
            if len(s) != 5 or not all(math.isfinite(x) for x in s) or s[4] < 0.0:
                raise RobustnessError(f"command segment {s!r}: expected (t, vx, vy, wz, ramp >= 0)")
        self.segments = segs
        self._last: tuple[float, float, float] | None = None

    def command(self, t: float) -> tuple[float, float, float]:
        """The command (vx, vy, wz) at time t (s)."""
        prev = np.zeros(3)
        cur = np.zeros(3)
        for t0, vx, vy, wz, ramp in self.segments:
            if t + 1e-9 < t0:
                break
            target = np.array([vx, vy, wz])
            if ramp > 0.0 and t < t0 + ramp:
                cur = prev + (target - prev) * (t - t0) / ramp
            else:
                cur = target
            prev = target
        return (_round(cur[0]), _round(cur[1]), _round(cur[2]))

    def poll(self, t: float) -> LiveCommand:
        """A new velocity when the profile's command changed since the last poll."""
        c = self.command(t)
        if c == self._last:
            return LiveCommand()
        self._last = c
        return LiveCommand(velocity=c)


def _yaw(qpos: np.ndarray) -> float:
    w, x, y, z = qpos[3:7]
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def scenario_walk(
    cfg: Config, scenario: Mapping[str, Any], *, out_dir: str | Path | None = None
) -> dict[str, Any]:
    """Walk one scenario (a RunTask's ``scenario``) and return the walk summary
    (:func:`cfmpc.sim.metrics.summarize`) with ``extra``: success, fall time and
    reason, the plant's mass, the deepest sole penetration below a flat ground (m), and per
    kind the push (its yaw at the push, deg) or the command tracking
    (:func:`cfmpc.sim.metrics.tracking`). The log goes to ``out_dir`` if given."""
    from cfmpc.controller import make_controller
    from cfmpc.robot import load_robot
    from cfmpc.sim.loop import simulate
    from cfmpc.sim.metrics import summarize, tracking
    from cfmpc.sim.perturb import Plant

    robot = load_robot(cfg.sim.robot)
    pert = perturbation_from_mapping(scenario.get("perturbation") or {}, "scenario.perturbation")
    plant = Plant(robot, pert, cfg.sim.timestep)
    pushes: list[Push] = []
    if scenario.get("push"):
        p = scenario["push"]
        pushes.append(Push(float(p["start"]), float(p["duration"]), tuple(p["force"])))
    live = CommandProfile(scenario["segments"]) if scenario.get("segments") else None
    controller = make_controller(robot, cfg)
    meta = {"scenario": json_safe(dict(scenario))}
    with tempfile.TemporaryDirectory(prefix="cfmpc-robust-") as tmp:
        log = simulate(robot, controller, cfg, out_dir=out_dir if out_dir is not None else tmp,
                       pushes=pushes, live=live, plant=plant, meta=meta)
    summary = summarize(log, cfg)
    solve = np.asarray(log.solve_s, dtype=float)
    solve = solve[np.isfinite(solve)]
    summary["solve_ms"]["mean"] = 1e3 * float(solve.mean()) if solve.size else None
    # sole below the flat ground (> 0); not judged on terrain (the soles' xy are not logged)
    pen = -np.asarray(log.foot_height) if plant.terrain.flat else np.zeros(0)
    extra: dict[str, Any] = {
        "success": log.outcome == "completed",
        "outcome": log.outcome,
        "fall_time_s": log.meta.get("fall_time_s"),
        "stop_time_s": None if log.outcome == "completed" else log.t_end,
        "reason": log.reason,
        "mass_kg": float(np.sum(plant.model.body_mass)),
        "max_penetration_m": float(np.max(pen)) if pen.size else None,
        "fallbacks": int(np.count_nonzero(~log.ok.astype(bool))),
    }
    if pushes:
        i = int(np.searchsorted(log.t, pushes[0].start - 1e-9))
        if i < log.n_ticks:
            extra["yaw_at_push_deg"] = math.degrees(_yaw(log.qpos[i]))
        extra["push_start_s"] = pushes[0].start
    if live is not None:
        extra["tracking"] = tracking(log, cfg.gait.cycle_time)
    summary["extra"] = json_safe(extra)
    return summary


# --------------------------------------------------------------------------------------------
# Planning and running
# --------------------------------------------------------------------------------------------


def _success(row: Mapping[str, Any]) -> bool:
    extra = row.get("extra") or {}
    if "success" in extra:
        return bool(extra["success"])
    return row.get("status") == "ok"


def _push_histories(
    rows: Sequence[Mapping[str, Any]]
) -> dict[tuple[float, str], list[tuple[float, bool]]]:
    out: dict[tuple[float, str], list[tuple[float, bool]]] = {}
    for r in rows:
        p = r.get("params") or {}
        if p.get("family") != "pushes" or r.get("status") == "error":
            continue
        key = (float(p["direction_deg"]), str(p["phase"]))
        out.setdefault(key, []).append((float(p["impulse_Ns"]), _success(r)))
    return out


def plan_round(suite: Suite, base: Config, rows: Sequence[Mapping[str, Any]]) -> list[RunTask]:
    """Every run the suite needs given the results so far: all level and command runs, and
    the next impulse of every unfinished push bisection (its runs already in ``rows`` too)."""
    b = _Builder(suite, base)
    tasks = b.level_tasks() + b.command_tasks()
    ps = suite.pushes
    if ps is not None:
        mine = []
        for r in latest_rows(rows):
            p = r.get("params") or {}
            if r.get("base_hash") != b.base_hash or p.get("family") != "pushes":
                continue
            try:
                same = b.push_task(float(p["direction_deg"]), str(p["phase"]),
                                   float(p["impulse_Ns"])).key == row_key(r)
            except (KeyError, TypeError, ValueError, RobustnessError):
                same = False
            if same:  # a row of the current push definition
                mine.append(r)
        hist = _push_histories(mine)
        for direction in ps.directions:
            for phase in ps.phases:
                h = sorted(hist.get((float(direction), phase), []))
                for j, _ in h:
                    tasks.append(b.push_task(direction, phase, j))
                nxt = bisect_next(h, ps.start, ps.cap, ps.resolution)
                if nxt is not None:
                    tasks.append(b.push_task(direction, phase, nxt))
    unique: dict[tuple[str, int, str], RunTask] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    return list(unique.values())


def _rows(path: Path) -> list[dict[str, Any]]:
    return read_rows(path) if path.exists() else []


def run_suite(
    suite: Suite,
    base: Config,
    out: str | Path,
    *,
    walk_fn: Callable[..., Mapping[str, Any]] | None = None,
    jobs: int = 1,
    ray_address: str | None = None,
    cache_dir: str | Path | None = None,
    runs_dir: str | Path | None = None,
    keep_logs: bool = False,
    retry_errors: bool = False,
    progress: bool = True,
    stream: TextIO | None = None,
) -> dict[str, int]:
    """Run (or resume) every run of the suite into ``out/results.csv``, in rounds (push
    bisections need the previous round's outcomes). walk_fn: ``(cfg, scenario) -> summary``
    (default :func:`scenario_walk`; a module-level function for workers); runs_dir: the
    sweep engine's host ledger (shared-machine marker). Returns counts of runs: total,
    skipped (already done), executed, errors, rounds."""
    stream = stream if stream is not None else sys.stderr
    path = results_path(out)
    fn = walk_fn if walk_fn is not None else _default_walk_fn(keep_logs, Path(out))
    counts = {"total": 0, "skipped": 0, "executed": 0, "errors": 0, "rounds": 0}
    before = {row_key(r) for r in _rows(path)}
    planned: set[tuple[str, int, str]] = set()
    for rnd in range(1, 1000):
        rows = _rows(path)
        tasks = plan_round(suite, base, rows)
        planned.update(t.key for t in tasks)
        done = {row_key(r) for r in rows}
        if retry_errors:
            done -= {row_key(r) for r in latest_rows(rows) if r.get("status") == "error"}
            before -= {t.key for t in tasks}  # rerun errors count as runs of this call
        pending = [t for t in tasks if t.key not in done]
        if not pending:
            break
        counts["rounds"] = rnd
        if progress:
            kinds = sorted({str(t.params["family"]) for t in pending})
            stream.write(f"robustness {suite.name} round {rnd}: {len(pending)} runs "
                         f"({', '.join(kinds)})\n")
            stream.flush()
        report = run_tasks(
            pending, out, base=base, walk_fn=fn,
            prebuild=default_prebuild if walk_fn is None else None, jobs=jobs,
            ray_address=ray_address, cache_dir=cache_dir, runs_dir=runs_dir,
            retry_errors=retry_errors, progress=progress, stream=stream,
            bar_label=f"robustness r{rnd}",
        )
        counts["executed"] += report.executed
        counts["errors"] += report.errors
        retry_errors = False  # an error row of this call is final for this call
    counts["total"] = len(planned)
    counts["skipped"] = len(planned & before)
    return counts


class _KeptLogWalk:
    """scenario_walk that keeps each run's log in ``folder/<config hash>-<params hash>``."""

    def __init__(self, folder: str) -> None:
        self.folder = folder

    def __call__(self, cfg: Config, scenario: Mapping[str, Any]) -> dict[str, Any]:
        tag = config_hash(cfg)[:10] + "-" + _hash_text(json.dumps(scenario, sort_keys=True))
        return scenario_walk(cfg, scenario, out_dir=Path(self.folder) / tag)


def _hash_text(text: str) -> str:
    import hashlib

    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _default_walk_fn(keep_logs: bool, out: Path) -> Callable[..., Mapping[str, Any]]:
    if keep_logs:
        folder = out if out.suffix.lower() != ".csv" else out.parent
        return _KeptLogWalk(str((folder / "logs").resolve()))
    return scenario_walk


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------


def _severity_order(s: LevelSet) -> tuple[list[float], list[float]]:
    """Levels on each side of the nominal, from mildest to most severe: (above, below)."""
    above = sorted(x for x in s.levels if x > s.nominal)
    below = sorted((x for x in s.levels if x < s.nominal), reverse=True)
    return above, below


def _side_limit(levels: list[float], ok: Mapping[float, bool]) -> tuple[float | None, float | None]:
    """(most severe level with every milder level of the side succeeding, first failing)."""
    last = None
    for x in levels:
        if x not in ok:
            return last, None
        if not ok[x]:
            return last, x
        last = x
    return last, None


def _run_entry(r: Mapping[str, Any]) -> dict[str, Any]:
    extra = r.get("extra") or {}
    return {
        "seed": r.get("seed"),
        "status": r.get("status"),
        "success": _success(r),
        "fall_time_s": extra.get("fall_time_s", r.get("fall_time_s")),
        "stop_time_s": extra.get("stop_time_s"),
        "reason": extra.get("reason") or r.get("error") or r.get("fall_reason"),
        "velocity_rmse_mps": r.get("velocity_rmse_mps"),
        "height_rmse_m": r.get("height_rmse_m"),
        "fallbacks": r.get("fallbacks"),
        "max_penetration_m": extra.get("max_penetration_m"),
        "mass_kg": extra.get("mass_kg"),
    }


def _level_set_report(s: LevelSet, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    mine = [r for r in rows if (r.get("params") or {}).get("set") == s.name
            and (r.get("params") or {}).get("family") == s.family]
    levels = []
    ok: dict[float, bool] = {}
    for x in s.levels:
        runs = [_run_entry(r) for r in mine if float(r["params"]["level"]) == float(x)]
        runs.sort(key=lambda e: e["seed"] or 0)
        good = [e for e in runs if e["status"] != "error"]
        n_ok = sum(1 for e in good if e["success"])
        entry = {
            "level": float(x),
            "runs": len(good),
            "errors": len(runs) - len(good),
            "successes": n_ok,
            "rate": (n_ok / len(good)) if good else None,
            "fall_times_s": [e["stop_time_s"] for e in good if not e["success"]],
            "reasons": sorted({str(e["reason"]) for e in good if not e["success"]}),
            "velocity_rmse_mps": _mean([e["velocity_rmse_mps"] for e in good]),
            "height_rmse_m": _mean([e["height_rmse_m"] for e in good]),
            "max_penetration_m": _max([e["max_penetration_m"] for e in good]),
            "complete": len(good) >= s.seeds,
        }
        levels.append(entry)
        if entry["complete"]:
            ok[float(x)] = n_ok == len(good)
    above, below = _severity_order(s)
    hi, hi_fail = _side_limit(above, ok)
    lo, lo_fail = _side_limit(below, ok)
    goal_met = None
    if s.goal is not None:  # judged only when the goal's ends (other than nominal) were run
        inside = [x for x in s.levels if s.goal[0] - 1e-9 <= x <= s.goal[1] + 1e-9]
        ends = [g for g in s.goal if abs(g - s.nominal) > 1e-9]
        tested = all(any(abs(g - x) <= 1e-9 for x in s.levels) for g in ends)
        if tested and all(float(x) in ok for x in inside):
            goal_met = all(ok[float(x)] for x in inside)
    return {
        "name": s.name, "family": s.family, "key": s.key, "unit": s.unit,
        "nominal": s.nominal, "seeds": s.seeds, "duration_s": s.duration,
        "stochastic": s.stochastic, "description": s.description,
        "goal": list(s.goal) if s.goal else None, "goal_met": goal_met,
        "levels": levels,
        "limit_above": hi, "first_fail_above": hi_fail,
        "limit_below": lo, "first_fail_below": lo_fail,
        "has_above": bool(above), "has_below": bool(below),
    }


def _mean(xs: Sequence[Any]) -> float | None:
    v = [float(x) for x in xs if x is not None]
    return sum(v) / len(v) if v else None


def _max(xs: Sequence[Any]) -> float | None:
    v = [float(x) for x in xs if x is not None]
    return max(v) if v else None


def _push_report(ps: PushSet, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    hist = _push_histories(rows)
    by_key: dict[tuple[float, str, float], Mapping[str, Any]] = {}
    for r in rows:
        p = r.get("params") or {}
        if p.get("family") == "pushes":
            by_key[(float(p["direction_deg"]), str(p["phase"]), float(p["impulse_Ns"]))] = r
    table = []
    for phase in ps.phases:
        for d in ps.directions:
            h = sorted(hist.get((float(d), phase), []))
            lo, hi = bisect_limit(h)
            done = bisect_next(h, ps.start, ps.cap, ps.resolution) is None
            fall_after = None
            if hi is not None:
                r = by_key.get((float(d), phase, hi))
                extra = (r or {}).get("extra") or {}
                if extra.get("stop_time_s") is not None and extra.get("push_start_s") is not None:
                    fall_after = float(extra["stop_time_s"]) - float(extra["push_start_s"])
            table.append({
                "direction_deg": float(d), "phase": phase, "limit_Ns": lo,
                "first_fail_Ns": hi, "runs": len(h), "complete": done,
                "capped": hi is None and done, "fall_after_push_s": fall_after,
                "tried": [[j, ok] for j, ok in h],
            })
    limits = [e["limit_Ns"] for e in table if e["complete"]]
    goal_met = None
    if ps.goal is not None and table and all(e["complete"] for e in table):
        goal_met = all(e["limit_Ns"] >= ps.goal - 1e-9 for e in table)
    return {
        "directions_deg": list(ps.directions), "phases": list(ps.phases),
        "duration_s": PUSH_DURATION, "start_Ns": ps.start, "cap_Ns": ps.cap,
        "resolution_Ns": ps.resolution, "goal_Ns": ps.goal, "goal_met": goal_met,
        "min_limit_Ns": min(limits) if limits else None,
        "table": table,
    }


def _command_report(suite: Suite, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    by_name = {(r.get("params") or {}).get("command"): r for r in rows
               if (r.get("params") or {}).get("family") == "commands"}
    table = []
    for c in suite.commands:
        r = by_name.get(c.name)
        if r is None:
            table.append({"name": c.name, "kind": c.kind, "duration_s": c.duration,
                          "done": False})
            continue
        extra = r.get("extra") or {}
        segs = extra.get("tracking") or []  # segments of >= 3 gait cycles (not the start)
        table.append({
            "name": c.name, "kind": c.kind, "duration_s": c.duration, "done": True,
            "status": r.get("status"), "success": _success(r),
            "stop_time_s": extra.get("stop_time_s"), "reason": extra.get("reason"),
            "segments": segs,
            "tracked": all(all(s["ok"]) for s in segs) if segs else None,
        })
    done = [e for e in table if e["done"]]
    step_grid = [e for e in done if e["kind"] == "step"]
    return {
        "table": table,
        "all_succeeded": all(e["success"] for e in done) if done else None,
        "all_tracked": all(bool(e["tracked"]) for e in step_grid) if step_grid else None,
        "step_duration_s": max((e["duration_s"] for e in step_grid), default=None),
    }


def build_report(
    suite: Suite, base: Config, rows: Sequence[Mapping[str, Any]], *,
    command: str = "", wall_s: float | None = None,
) -> dict[str, Any]:
    """The report of a suite from its results rows (JSON-ready): per family the tables of
    success rates and limits, and the issue's goals with their measured figures."""
    keys = {t.key for t in plan_round(suite, base, rows)}  # the suite as defined now
    mine = [r for r in latest_rows(rows) if row_key(r) in keys]
    families: dict[str, Any] = {}
    if suite.pushes is not None:
        families["pushes"] = _push_report(suite.pushes, mine)
    for fam in ("mismatch", "latency", "contact"):
        sets = [_level_set_report(s, mine) for s in suite.levels if s.family == fam]
        if sets:
            families[fam] = {"sets": sets}
    if suite.commands:
        families["commands"] = _command_report(suite, mine)
    errors = [r for r in mine if r.get("status") == "error"]
    hosts = sorted({str(r.get("host")) for r in mine if r.get("host")})
    report = {
        "format": REPORT_FORMAT,
        "suite": suite.name,
        "description": suite.description,
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "robot": base.sim.robot,
        "config_hash": config_hash(base),
        "config": {"controller.realtime": base.controller.realtime,
                   "controller.rate_hz": base.controller.rate_hz,
                   "controller.fallback": base.controller.fallback,
                   "target": [base.target.vx, base.target.vy, base.target.wz],
                   "horizon": to_dict(base.horizon), "solver.max_iter": base.solver.max_iter,
                   "constraints.mu": base.constraints.mu},
        "runs": len(mine),
        "errors": len(errors),
        "error_examples": sorted({str(r.get("error")) for r in errors})[:5],
        "hosts": hosts,
        "run_wall_s": sum(float(r.get("wall_s") or 0.0) for r in mine),
        "span_s": _span(mine),
        "wall_s": wall_s,
        "noise_levels": to_dict(NOMINAL_NOISE),
        "noise_sources": dict(NOISE_SOURCES),
        "families": families,
    }
    report["goals"] = _goals(report)
    return json_safe(report)


def _span(rows: Sequence[Mapping[str, Any]]) -> float | None:
    """Wall time (s) from the first run's start to the last run's end (over every call)."""
    from datetime import datetime

    ends, starts = [], []
    for r in rows:
        try:
            end = datetime.fromisoformat(str(r["finished_at"])).timestamp()
        except (KeyError, ValueError):
            continue
        ends.append(end)
        starts.append(end - float(r.get("wall_s") or 0.0))
    return max(ends) - min(starts) if ends else None


def _goals(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    fam = report["families"]
    out: list[dict[str, Any]] = []

    def find(family: str, name: str) -> Mapping[str, Any] | None:
        for s in (fam.get(family) or {}).get("sets", []):
            if s["name"] == name:
                return s
        return None

    if "pushes" in fam:
        p = fam["pushes"]
        out.append({"goal": f"pushes of {p['goal_Ns']:g} N s recovered in every direction and "
                    "phase", "met": p["goal_met"],
                    "measured": f"smallest limit {_fmt(p['min_limit_Ns'], 'g')} N s over "
                    f"{len(p['table'])} direction/phase pairs ("
                    f"{sum(1 for e in p['table'] if e['limit_Ns'] < (p['goal_Ns'] or 0))} below "
                    f"{_fmt(p['goal_Ns'], 'g')} N s; 0 = the first impulse tried already fell)"})
    if "commands" in fam:
        c = fam["commands"]
        bad = [f"{e['name']} ({_components_off(e)})" for e in c["table"]
               if e.get("done") and e["kind"] == "step" and not e.get("tracked")]
        out.append({"goal": "every commanded velocity component of the grid tracked within "
                    "10 % (or 0.02 m/s, 0.03 rad/s) in steady walking",
                    "met": c["all_tracked"],
                    "measured": "all within" if not bad else "outside: " + "; ".join(bad)})
        fails = [e["name"] for e in c["table"] if e.get("done") and not e["success"]]
        out.append({"goal": f"{_fmt(c['step_duration_s'], 'g')} s walks at every command of "
                    "the grid succeed", "met": c["all_succeeded"],
                    "measured": "all completed" if not fails else "fell: " + ", ".join(fails)})
    for family, name, text in (
        ("mismatch", "payload", "mass x0.85..x1.25 all succeed"),
        ("latency", "state_delay", "10 ms of state delay succeeds"),
        ("contact", "friction", "friction down to 0.5 succeeds"),
        ("mismatch", "torque_scale", "torque constant x0.9..x1.1 succeeds"),
    ):
        s = find(family, name)
        if s is None:
            continue
        out.append({"goal": text, "met": s["goal_met"], "measured": _limit_text(s)})
    return out


def _components_off(e: Mapping[str, Any]) -> str:
    names = ("vx", "vy", "wz")
    parts = []
    for s in e.get("segments") or []:
        for k in range(3):
            if not s["ok"][k]:
                parts.append(f"{names[k]} {s['steady'][k]:+.3f} vs {s['command'][k]:+.2f}")
    return ", ".join(parts) or "fell before steady walking"


def _fmt(x: Any, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def _limit_text(s: Mapping[str, Any]) -> str:
    parts = []
    for side, word in (("above", "up to"), ("below", "down to")):
        if not s[f"has_{side}"]:
            continue
        lim, ff = s[f"limit_{side}"], s[f"first_fail_{side}"]
        if lim is None and ff is not None:
            parts.append(f"fails at the mildest level {ff:g}")
        elif lim is None:
            parts.append(f"{word} n/a (not run)")
        else:
            parts.append(f"{word} {lim:g}" + (f" (fails at {ff:g})" if ff is not None
                                              else " (all tested levels)"))
    return f"{', '.join(parts)} ({s['unit']})"


def _success_text(e: Mapping[str, Any]) -> str:
    if not e["runs"]:
        return "not run"
    return f"{e['successes']}/{e['runs']}"


def render_markdown(report: Mapping[str, Any]) -> str:
    """The report as Markdown: goals, then one table per family."""
    lines = [f"# Robustness: suite `{report['suite']}` ({report['robot']})", ""]
    if report.get("command"):
        lines += [f"Command: `{report['command']}`", ""]
    cfg = report["config"]
    wall = report.get("span_s") or report.get("wall_s")
    realtime = "on" if cfg["controller.realtime"] else "off (simulation paused while solving)"
    lines += [
        f"{report['description']}. {report['runs']} runs ({report['errors']} crashed), "
        f"{report['run_wall_s'] / 60.0:.1f} min of run time"
        + (f", {wall / 60.0:.1f} min from the first run's start to the last run's end"
           if wall else "") + f"; created {report['created']}.",
        "",
        f"Controller: the unchanged nominal model, {cfg['controller.rate_hz']:g} Hz, "
        f"realtime {realtime}, fallback "
        f"{cfg['controller.fallback']}, wrench cone mu {cfg['constraints.mu']:g}. A success is "
        "a run that completes its duration with only the feet touching the ground (and the "
        "base within 0.10 m of its height above the ground).",
        "",
        "## Goals",
        "",
        "| goal | met | measured |",
        "| --- | --- | --- |",
    ]
    for g in report["goals"]:
        met = {True: "yes", False: "**no**", None: "n/a"}[g["met"]]
        lines.append(f"| {g['goal']} | {met} | {g['measured']} |")
    fam = report["families"]
    if "pushes" in fam:
        p = fam["pushes"]
        lines += ["", "## Pushes", "",
                  f"Largest recovered impulse (N s) of a {p['duration_s']:g} s push at the "
                  "base, world-horizontal (0 deg = +x, the walking direction; 90 deg = left), "
                  f"bisected from {p['start_Ns']:g} N s (doubling up to {p['cap_Ns']:g}) to "
                  f"{p['resolution_Ns']:g} N s. `>= x` = recovered at the cap. In brackets: "
                  "the smallest impulse that made it fall and the time from the push to the "
                  "fall.", ""]
        dirs = p["directions_deg"]
        lines.append("| phase | " + " | ".join(f"{d:g} deg" for d in dirs) + " |")
        lines.append("| --- |" + " --- |" * len(dirs))
        for phase in p["phases"]:
            cells = []
            for d in dirs:
                e = next(x for x in p["table"] if x["phase"] == phase
                         and x["direction_deg"] == d)
                if not e["runs"]:
                    cells.append("not run")
                    continue
                text = (">= " if e["capped"] else "") + f"{e['limit_Ns']:g}"
                if e["limit_Ns"] == 0.0 and e["first_fail_Ns"] is not None:
                    text = "0"  # not even the smallest impulse tried was recovered
                if e["first_fail_Ns"] is not None:
                    fa = e["fall_after_push_s"]
                    text += f" ({e['first_fail_Ns']:g}" + (
                        f", {fa:.2f} s)" if fa is not None else ")")
                if not e["complete"]:
                    text += " (unfinished)"
                cells.append(text)
            lines.append(f"| {phase} | " + " | ".join(cells) + " |")
    titles = {"mismatch": "Model mismatch", "latency": "Latency and noise",
              "contact": "Contact"}
    for family in ("mismatch", "latency", "contact"):
        if family not in fam:
            continue
        lines += ["", f"## {titles[family]}", ""]
        if family == "latency":
            lv = report["noise_levels"]
            lines += ["Nominal noise (1 sigma, white, per 10 ms tick; `noise` levels are "
                      "multiples): " + ", ".join(f"{k} {v:g}" for k, v in lv.items())
                      + " (rad, rad/s, rad, rad/s, m/s). Sources: "
                      + "; ".join(f"{k}: {v}" for k, v in report["noise_sources"].items()), ""]
        lines += ["| set | level | success | fall / stop times (s) | vel. RMSE (m/s) | "
                  "height RMSE (m) | max sole sink (mm) | limit |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for s in fam[family]["sets"]:
            limit = _limit_text(s)
            goal = s["goal"]
            if goal is not None:
                met = {True: "goal met", False: "**goal missed**", None: "goal n/a"}[
                    s["goal_met"]]
                limit += f"; goal {goal[0]:g}..{goal[1]:g}: {met}"
            for i, e in enumerate(s["levels"]):
                falls = ", ".join(f"{t:.2f}" for t in e["fall_times_s"] if t is not None)
                pen = e["max_penetration_m"]
                sink = None if pen is None else 1e3 * pen
                lines.append(
                    f"| {s['name'] if i == 0 else ''} | {e['level']:g} {s['unit']} | "
                    f"{_success_text(e)} | {falls or '-'} | "
                    f"{_fmt(e['velocity_rmse_mps'], '.3f')} | {_fmt(e['height_rmse_m'], '.4f')}"
                    f" | {_fmt(sink, '.1f')} | {limit if i == 0 else ''} |")
        lines.append("")
        for s in fam[family]["sets"]:
            reasons = sorted({r for e in s["levels"] for r in e["reasons"]})
            extra = f" Stops: {'; '.join(reasons[:3])}." if reasons else ""
            lines.append(f"- `{s['name']}`: {s['description']} ({s['seeds']} seed"
                         f"{'s' if s['seeds'] > 1 else ''}, {s['duration_s']:g} s walks)."
                         + extra)
    if "commands" in fam:
        c = fam["commands"]
        lines += ["", "## Commands", "",
                  "From standing, the command steps (or ramps over 2 s) at t = 1 s. Steady "
                  "error: mean of the simulated base motion (heading-frame vx, vy; world yaw "
                  "rate wz) over the second half of each constant-command segment, whole "
                  "gait cycles, minus the command; tolerance max(10 %, 0.02 m/s / 0.03 rad/s)."
                  " Settle: from the command change (a ramp's end) until the one-cycle mean "
                  "stays within the tolerance; n/a: never. `*` = outside the tolerance.", "",
                  "| command | result | segment | vx err (m/s) | vy err (m/s) | wz err (rad/s) "
                  "| settle vx / vy / wz (s) |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for e in c["table"]:
            if not e["done"]:
                lines.append(f"| {e['name']} | not run | | | | | |")
                continue
            res = "ok" if e["success"] else f"fell at {_fmt(e['stop_time_s'], '.2f')} s"
            res = f"{res}, {e['duration_s']:g} s"
            if not e["segments"]:
                lines.append(f"| {e['name']} | {res} | - | | | | |")
            for i, s in enumerate(e["segments"]):
                errs = [f"{s['error'][k]:+.3f}" + ("" if s["ok"][k] else "*") for k in range(3)]
                settle = " / ".join(_fmt(x, ".1f") for x in s["settle_s"])
                cmd = " ".join(f"{x:+.2f}" for x in s["command"])
                lines.append(f"| {e['name'] if i == 0 else ''} | {res if i == 0 else ''} | "
                             f"{cmd} from {s['t_start']:.1f} s | {errs[0]} | {errs[1]} | "
                             f"{errs[2]} | {settle} |")
    if report.get("error_examples"):
        lines += ["", "Crashed runs: " + "; ".join(report["error_examples"])]
    return "\n".join(lines) + "\n"


def plot_report(report: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """PNG figures of a report into ``out_dir``: the push limits (polar, one line per phase),
    success rate against level per family, command tracking errors and settling times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    fam = report["families"]
    if "pushes" in fam:
        p = fam["pushes"]
        fig = plt.figure(figsize=(6.5, 6.0))
        ax = fig.add_subplot(projection="polar")
        dirs = p["directions_deg"]
        for phase in p["phases"]:
            vals = []
            for d in dirs:
                e = next(x for x in p["table"] if x["phase"] == phase
                         and x["direction_deg"] == d)
                vals.append(e["limit_Ns"] if e["runs"] else np.nan)
            th = np.radians([*dirs, dirs[0]])
            ax.plot(th, [*vals, vals[0]], marker="o", label=phase)
        if p["goal_Ns"]:
            ax.plot(np.linspace(0, 2 * np.pi, 100), np.full(100, p["goal_Ns"]), "k--", lw=0.8,
                    label=f"goal {p['goal_Ns']:g} N s")
        ax.set_title(f"largest recovered impulse (N s), {p['duration_s']:g} s pushes\n"
                     "0 deg = walking direction, 90 deg = left")
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
        path = out / "pushes_polar.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    for family in ("mismatch", "latency", "contact"):
        if family not in fam:
            continue
        sets = fam[family]["sets"]
        fig, axes = plt.subplots(len(sets), 1, figsize=(6.5, 1.9 * len(sets) + 0.6),
                                 squeeze=False)
        for ax, s in zip(axes[:, 0], sets, strict=True):
            xs = [e["level"] for e in s["levels"] if e["runs"]]
            ys = [e["rate"] for e in s["levels"] if e["runs"]]
            colors = ["tab:green" if y == 1.0 else "tab:red" for y in ys]
            ax.plot([s["nominal"]], [1.0], marker="*", color="k", ms=10, ls="",
                    label="nominal")
            ax.scatter(xs, ys, c=colors, zorder=3)
            rate = dict(zip(xs, ys, strict=True))
            line_x = sorted([*xs, s["nominal"]])
            ax.plot(line_x, [rate.get(x, 1.0) for x in line_x], color="0.6", lw=0.8, zorder=1)
            if s["goal"]:
                ax.axvspan(s["goal"][0], s["goal"][1], color="tab:blue", alpha=0.08,
                           label="goal range")
            ax.set_ylim(-0.1, 1.1)
            ax.set_ylabel("success")
            ax.set_xlabel(f"{s['name']} ({s['unit']})")
            ax.legend(fontsize=7, loc="lower left")
        fig.suptitle(f"{family}: success rate per level")
        fig.tight_layout()
        path = out / f"{family}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    if "commands" in fam:
        rows = [(e["name"], s) for e in fam["commands"]["table"] if e["done"]
                for s in e["segments"]]
        if rows:
            fig, axes = plt.subplots(2, 1, figsize=(8.0, 7.0))
            names = ("vx", "vy", "wz")
            y = np.arange(len(rows))
            for k in range(3):
                rel = []
                for _, s in rows:
                    tol = s["tolerance"][k]
                    rel.append(s["error"][k] / tol if tol else 0.0)
                axes[0].barh(y + (k - 1) * 0.27, rel, height=0.25, label=names[k])
                settle = [s["settle_s"][k] if s["settle_s"][k] is not None else np.nan
                          for _, s in rows]
                axes[1].barh(y + (k - 1) * 0.27, settle, height=0.25, label=names[k])
            labels = [f"{n} [{' '.join(f'{c:+.1f}' for c in s['command'])}]"
                      for n, s in rows]
            for ax in axes:
                ax.set_yticks(y, labels, fontsize=6)
                ax.legend(fontsize=7)
            axes[0].axvline(-1, color="k", lw=0.8, ls="--")
            axes[0].axvline(1, color="k", lw=0.8, ls="--")
            axes[0].set_xlabel("steady error / tolerance (-): |x| <= 1 is within tolerance")
            axes[1].set_xlabel("settling time (s); missing = never settled")
            fig.tight_layout()
            path = out / "commands.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            paths.append(path)
    return paths


def write_report(report: Mapping[str, Any], out: str | Path) -> list[Path]:
    """``report.json``, ``report.md`` and ``plots/*.png`` into ``out``; the paths."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    js = folder / REPORT_FILE
    js.write_text(json.dumps(json_safe(dict(report)), indent=2, allow_nan=False) + "\n")
    md = folder / _MD_FILE
    md.write_text(render_markdown(report))
    return [js, md, *plot_report(report, folder / "plots")]


def load_report(path: str | Path) -> dict[str, Any]:
    """A report from ``report.json`` or its folder; RobustnessError naming the file."""
    p = Path(path)
    if p.is_dir():
        p = p / REPORT_FILE
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise RobustnessError(f"{p}: robustness report not found") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise RobustnessError(f"{p}: cannot read the robustness report: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != REPORT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise RobustnessError(f"{p}: format: expected {REPORT_FORMAT!r}, got {got!r}")
    for key in ("suite", "families", "goals"):
        if key not in data:
            raise RobustnessError(f"{p}: {key}: missing")
    return data


# --------------------------------------------------------------------------------------------
# Command line (`cfmpc robustness`; the parser lives in cfmpc.cli)
# --------------------------------------------------------------------------------------------


def _base_config(args: Any) -> Config:
    sets = dict(parse_overrides(args.set, "--set"))
    for key in ("sim.duration", "sim.seed", "target.vx", "target.vy", "target.wz"):
        if key in sets:
            raise ConfigError(f"--set {key}: the suite sets it per scenario")
    overrides: dict[str, Any] = {"controller.realtime": False, **sets}
    if args.robot:
        overrides["sim.robot"] = args.robot
    return load_config(args.config, overrides, overrides_source="command line")


def _load_walk(spec: str) -> Callable[..., Mapping[str, Any]]:
    from cfmpc.experiments.sweep import load_walk_fn

    return load_walk_fn(spec)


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
    walk_fn = _load_walk(args.walk) if args.walk else None
    path = results_path(out)
    if args.dry_run:
        tasks = plan_round(suite, base, _rows(path))
        done = {row_key(r) for r in _rows(path)}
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
    if walk_fn is None:
        from cfmpc.sim.walk import load_controller_factory

        load_controller_factory()  # no controller: one clear line before any run
    command = "cfmpc " + " ".join(shlex.quote(a) for a in getattr(args, "argv", []) or [])
    print(f"cfmpc robustness {suite.name}: {suite.description}; robot {base.sim.robot} -> "
          f"{out}", file=out_stream)
    t0 = time.perf_counter()
    try:
        counts = run_suite(
            suite, base, out, walk_fn=walk_fn, jobs=args.jobs or 1, ray_address=args.ray,
            cache_dir=args.cache_dir, keep_logs=args.keep_logs, retry_errors=args.retry_errors,
            progress=not args.quiet,
        )
    except SweepInterrupted:
        raise
    wall = time.perf_counter() - t0
    if counts["executed"] == 0:  # a rebuild: keep the command that ran the suite
        try:
            previous = load_report(out)
        except RobustnessError:
            previous = {}
        if previous.get("suite") == suite.name and previous.get("command"):
            first = str(previous["command"]).split(" (report rebuilt by: ")[0]
            command = f"{first} (report rebuilt by: {command})"
    report = build_report(suite, base, _rows(path), command=command, wall_s=wall)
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
