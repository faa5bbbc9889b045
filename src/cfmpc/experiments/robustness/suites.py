"""The robustness scenarios as data: the families, the suites (:data:`SUITES`: ``quick``,
``full``) of level sets, pushes and command profiles, and :func:`select` to reduce one.

Families (:data:`FAMILIES`):

* ``pushes``: an impulse on the base (0.1 s of constant force at the base's centre of mass,
  world-horizontal, direction 0 deg = +x = the walking direction, 90 deg = left) at a gait
  phase (:data:`PHASES`) of the third gait cycle; per direction and phase a bisection on the
  magnitude gives the largest recovered impulse (N s).
* ``mismatch``: payload (total mass x ratio, point mass at an offset), link mass and inertia
  errors (seeded), joint damping, joint friction, torque constant (applied / commanded).
* ``latency``: state delay, torque delay, measurement noise (multiples of
  :data:`cfmpc.sim.perturb.NOMINAL_NOISE`, seeded).
* ``contact``: ground friction coefficient, slope, step up / down, soft floor at fixed
  levels; and per terrain kind (:class:`TerrainLimit`: slope up / down, step up / down,
  stairs up / down at a fixed run, rough amplitude) a bisection on its size, as pushes, giving
  the largest size walked at every start place (:mod:`cfmpc.terrain.spec`).
* ``commands``: velocity steps and ramps from standing to every command of a grid, and a
  start / stop sequence; per component (vx, vy, wz) the steady tracking error and the settling
  time, measured from the simulated base motion (:func:`cfmpc.sim.metrics.tracking`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence

from cfmpc.errors import CfmpcError

__all__ = [
    "FAMILIES",
    "PHASES",
    "PUSH_DURATION",
    "PUSH_RECOVERY",
    "PUSH_AFTER",
    "COMMAND_GRID",
    "SUITES",
    "RobustnessError",
    "LevelSet",
    "PushSet",
    "TerrainLimit",
    "TERRAIN_KINDS",
    "CommandRun",
    "Suite",
    "select",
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


class RobustnessError(CfmpcError):
    """A robustness suite, its options or its report are malformed."""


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


#: Terrain kinds a :class:`TerrainLimit` bisects (the size's unit).
TERRAIN_KINDS = {"slope": "deg", "step": "cm", "stairs": "cm", "rough": "cm"}


@dataclasses.dataclass(frozen=True)
class TerrainLimit:
    """One terrain kind bisected on its size, as pushes on their impulse: from ``start``
    doubling while every run succeeds (up to ``cap``), then halving the bracket to
    ``resolution``; units of :data:`TERRAIN_KINDS` (slope deg, step and stairs rise cm, rough
    amplitude cm), sizes > 0 with ``sign`` -1 for down.

    Each size runs ``seeds`` walks of ``duration`` (s): run r puts the feature's X0 at
    :data:`~cfmpc.experiments.robustness.scenarios.TERRAIN_START` +
    r :data:`~cfmpc.experiments.robustness.scenarios.TERRAIN_START_STEP` (rough: SEED r);
    a size succeeds when every run does. Stairs: ``count`` risers every ``run_cm``; rough:
    random heights every ``wavelength`` m. goal: the size the walk must reach, or None.
    """

    name: str
    kind: str
    sign: float
    start: float
    cap: float
    resolution: float
    seeds: int = 3
    duration: float = 20.0
    run_cm: float = 25.0
    count: int = 6
    wavelength: float = 0.5
    goal: float | None = None
    description: str = ""

    @property
    def unit(self) -> str:
        """The size's unit."""
        return TERRAIN_KINDS[self.kind]

    @property
    def family(self) -> str:
        """The family of every terrain limit."""
        return "contact"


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
    terrain: tuple[TerrainLimit, ...] = ()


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
                 "sets over 2-3 seeds, 7 bisected terrain limits over 3 start places, 13 "
                 "commands walked 60 s, 4 ramps, start/stop",
                 pushes, levels, commands, _terrain_limits())


def _terrain_limits() -> tuple[TerrainLimit, ...]:
    where = "from x = 0.30, 0.36 or 0.42 m ahead of the start (one run each)"
    return (
        TerrainLimit("slope_up", "slope", 1.0, 1.0, 16.0, 0.5, goal=5.0,
                     description=f"the ground rises at this angle {where}"),
        TerrainLimit("slope_down", "slope", -1.0, 1.0, 16.0, 0.5, goal=5.0,
                     description=f"the ground falls at this angle {where}"),
        TerrainLimit("step_up", "step", 1.0, 1.0, 16.0, 0.5, goal=3.0,
                     description=f"the ground is this much higher {where}"),
        TerrainLimit("step_down", "step", -1.0, 1.0, 16.0, 0.5, goal=3.0,
                     description=f"the ground is this much lower {where}"),
        TerrainLimit("stairs_up", "stairs", 1.0, 2.0, 16.0, 1.0,
                     description=f"6 risers of this height every 25 cm, the first {where}"),
        TerrainLimit("stairs_down", "stairs", -1.0, 2.0, 16.0, 1.0,
                     description="6 risers of this height down every 25 cm (the robot starts "
                     f"on the top landing), the first {where}"),
        TerrainLimit("rough", "rough", 1.0, 1.0, 8.0, 0.5, goal=1.5,
                     description="a height field of this amplitude (largest |height|), random "
                     "heights every 0.5 m, level within 0.35 m of the start; seeds 0, 1, 2"),
    )


def _quick_suite() -> Suite:
    full = {s.name: s for s in _full_suite().levels}
    picks = (("payload", (0.85, 1.25)), ("torque_scale", (0.9,)), ("state_delay", (10.0,)),
             ("noise", (1.0,)), ("friction", (0.5,)), ("step", (1.0,)))
    levels = tuple(dataclasses.replace(full[name], levels=lv, seeds=1, duration=4.0)
                   for name, lv in picks)
    pushes = PushSet((0.0, 90.0, 180.0, 270.0), ("ds",), start=10.0, cap=20.0, resolution=10.0)
    commands = (_step((0.3, 0.1, 0.3), 8.0),)
    rough = next(t for t in _terrain_limits() if t.name == "rough")
    terrain = (dataclasses.replace(rough, start=1.5, cap=1.5, resolution=1.5, seeds=1,
                                   duration=4.0),)  # one run: the goal's amplitude
    return Suite("quick", "CI-sized: 4 directions of pushes in double support (10 / 20 N s), "
                 "6 single-level checks, one rough-ground walk, one combined command step",
                 pushes, levels, commands, terrain)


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
    """A reduced suite: only ``families`` / ``sets`` (names of level sets and terrain limits,
    "push", "commands"), at most ``seeds`` seeds per level (start places per terrain size),
    ``directions`` evenly spaced push directions, only ``phases``. Unknown names raise
    RobustnessError."""
    for f in families:
        if f not in FAMILIES:
            raise RobustnessError(f"--family {f}: unknown family; known: {', '.join(FAMILIES)}")
    names = [s.name for s in suite.levels] + [t.name for t in suite.terrain]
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
    terrain = tuple(
        dataclasses.replace(t, seeds=min(t.seeds, seeds) if seeds else t.seeds)
        for t in suite.terrain if keep(t.family, t.name)
    )
    return Suite(suite.name, suite.description, pushes, levels, commands, terrain)
