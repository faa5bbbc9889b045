"""Typed, frozen run configuration, loaded from TOML (``configs/paper.toml`` is the paper's setup).

Every section is a frozen dataclass owned by its layer (:mod:`cfmpc.gait.config`,
:mod:`cfmpc.ocp.config`, :class:`cfmpc.solver.SolverOptions`; the controller and simulation
sections here); a :class:`Config` aggregates them, is built once and passed explicitly. The
loading machinery is :mod:`cfmpc.configlib` (re-exported here). Unknown keys, wrong types,
non-finite numbers and out-of-range values raise :class:`~cfmpc.errors.ConfigError` naming the
source (file) and the dotted field at fault::

    configs/paper.toml: horizon.alpha: must be in (0, 1], got 1.5

A dataclass may define ``validate(self)``; the loader calls it after construction and re-raises
its ``ValueError`` / ``ConfigError`` with the file and field context. Raise
:class:`FieldValueError` from ``validate`` to point at a sub-field (relative dotted name); a
plain ``ValueError("[ClassName.]field: text")`` is mapped to that field too. The ``solver``
section is :class:`cfmpc.solver.SolverOptions`, loaded by the same code.

Units: SI throughout (s, m, m/s, rad, rad/s, N, Hz) unless a field's docstring says otherwise.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import Literal

from cfmpc.configlib import (
    INT_TOL,
    FieldValueError,
    Section,
    config_hash,
    from_mapping,
    leaf_type,
    nonnegative,
    parse_overrides,
    positive,
    read_toml,
    replace_dotted,
    require,
    to_dict,
    to_toml,
)
from cfmpc.errors import ConfigError, RobotError
from cfmpc.gait.config import GaitConfig, HorizonConfig, TargetConfig
from cfmpc.ocp.config import (
    ConstraintsConfig,
    CostConfig,
    CostWeights,
    ReachBox,
    Slack,
    SRBCost,
    WBCost,
)
from cfmpc.resources import CONFIGS, data_dir
from cfmpc.robot.description import TOML_NAME, parse_description, resolve_robot_folder
from cfmpc.solver.options import SolverOptions
from cfmpc.terrain import TerrainError, parse_specs

__all__ = [
    "CONFIG_DIR",
    "DEFAULT_CONFIG",
    "FieldValueError",
    "HorizonConfig",
    "GaitConfig",
    "TargetConfig",
    "CostWeights",
    "WBCost",
    "SRBCost",
    "CostConfig",
    "ReachBox",
    "Slack",
    "ConstraintsConfig",
    "SolverOptions",
    "ControllerConfig",
    "SimConfig",
    "Config",
    "from_mapping",
    "load_config",
    "replace_dotted",
    "parse_overrides",
    "leaf_type",
    "to_dict",
    "to_toml",
    "config_hash",
    "default_robot",
    "robot_overrides",
]

#: Folder of the bundled configuration files (``configs/`` of the repository, ``cfmpc/configs``
#: when installed), found with importlib.resources.
CONFIG_DIR: Path = data_dir(CONFIGS)
#: The default configuration: the paper's setup. Its ``sim.robot`` is the default robot.
DEFAULT_CONFIG: Path = CONFIG_DIR / "paper.toml"

_NO_OVERRIDES: Mapping[str, object] = types.MappingProxyType({})


@dataclasses.dataclass(frozen=True, slots=True)
class ControllerConfig(Section):
    """The MPC loop."""

    rate_hz: float = 100.0
    """Control rate (Hz); one MPC solve per tick."""
    realtime: bool = False
    """False: simulation pauses while solving; True: simulated time advances by the solve time
    (``solve_time_model``) and the new torque arrives that late; a solve longer than the
    period delays the next tick to its end."""
    fallback: Literal["previous_plan", "hold", "damping", "abort"] = "previous_plan"
    """On a failed solve: play the previous plan's next input, hold the last torque, apply joint
    damping, or abort the run."""
    max_consecutive_failures: int = 10
    """After this many failed solves in a row the run is declared failed (-)."""
    velocity_integral_gain: float = 0.5
    """Integral action on the planar velocity (1/s): the base velocity reference is the command
    plus this gain times the integral of (command - measured velocity), heading frame; 0 =
    off. Removes the steady shortfall of the planned speed (ours)."""
    warm_start_shift: bool = False
    """Warm start from the previous plan moved in time to the new tick (linear interpolation
    between its nodes, within each phase) instead of the plan as it was (ours; fewer HPIPM
    iterations, slightly larger height error: measured in configs/paper.toml)."""
    tick_program: bool = True
    """Run a warm-started tick's compiled steps (linearization, references, term writer,
    re-charted warm start), its sends and its solve in one C crossing
    (cfmpc.solver.program); false: step by step from Python. Same results (tested)."""
    velocity_offset_max: float = 0.1
    """Integral action: the velocity offset stays within this (m/s) plus
    ``velocity_offset_fraction`` of the command (ours)."""
    velocity_offset_fraction: float = 0.3
    """See ``velocity_offset_max`` (-)."""
    approach_time: float = 0.1
    """Time constant (s) of the base height / roll / pitch approach references
    (cfmpc.controller.references; ours); 0 = step references. Measured in configs/paper.toml."""
    support_depth_max: float = 0.01
    """Deepest support height below z = 0 (m) a standing foot holds (its soft-contact
    penetration; ours)."""
    support_tilt_max: float = 0.1
    """Largest support roll / pitch (rad) a standing foot holds (ours)."""
    touch_height: float = 5e-4
    """Sole height (m) below which a foot rests on the floor; above it, its support is the
    flat floor (ours)."""
    delay_ema: float = 0.2
    """Realtime mode: weight of the newest step time in the running delay estimate (ours);
    0 = no delay compensation (every tick solves from the measured state)."""
    solve_time_model: Literal["measured", "paper"] = "measured"
    """A tick's solve time: "measured" (its wall time) or "paper" (modelled on the paper's
    computer from the horizon's size and the tick's SQP iterations,
    :mod:`cfmpc.controller.solve_time`; deterministic). It is the reported ``solve_s`` and,
    with ``realtime``, the delay of the torque and of the next tick (ours)."""
    contact_events: bool = False
    """With foot force readings (Controller.step's ``contact``): the contact schedule follows the
    measured touchdowns (cfmpc.gait.clock) and the ground is estimated from the footholds
    (cfmpc.controller.terrain); false, or without readings: the periodic clock on flat ground,
    the paper's prescribed schedule (ours; not yet walking slopes or steps, see
    docs/results/terrain/README.md)."""
    touchdown_force: float = 0.1
    """Normal force, as a fraction of the robot's weight m g, above which a sole is in contact
    (-; ours)."""
    liftoff_force: float = 0.03
    """Normal force, fraction of m g, below which a sole in contact has lifted off (-; below
    touchdown_force: the hysteresis; ours)."""
    min_swing_phase: float = 0.5
    """A touchdown is accepted only after this fraction of the swing (-; ours)."""
    touchdown_tolerance: float = 0.02
    """A touchdown measured less than this before its scheduled time (s) keeps the schedule
    (the clock's own touchdown follows within it; ours)."""
    touchdown_height: float = 0.01
    """Kinematic cue of a foot without a force reading: a sole less than this (m) above the
    estimated ground is in contact, more than twice this above it has lifted off; during the
    wait for a late touchdown, a sole more than this above its sinking landing reference is
    on the ground (ours)."""
    touchdown_speed: float = 0.2
    """Kinematic cue: a touchdown needs the sole's vertical velocity below this (m/s; a sole
    rising faster is not landing; ours)."""
    max_touchdown_delay: float = 0.1
    """Longest time (s) the schedule waits before a touchdown that has not been measured; then
    it goes on as planned (ours)."""
    late_descent_speed: float = 0.2
    """While the schedule waits for a late touchdown, the swing foot's landing height
    reference moves down at this speed (m/s; ours)."""
    terrain_footholds: int = 6
    """Footholds (sole positions at accepted touchdowns) the ground plane is fitted to (-;
    ours)."""
    terrain_filter: float = 0.5
    """Weight of each new plane fit in the filtered ground estimate (0, 1] (-; ours)."""
    terrain_tilt_max: float = 0.2
    """Largest slope (rad) of the estimated ground plane (ours)."""
    terrain_tilt_min: float = 0.02
    """A smaller estimated slope (rad) gives the soles no tilt (a flat floor's fitting
    noise; ours)."""

    def validate(self) -> None:
        """Check a positive rate and failure count, non-negative tuning values."""
        positive(self.rate_hz, "rate_hz")
        for name in ("velocity_integral_gain", "velocity_offset_max", "velocity_offset_fraction",
                     "approach_time", "support_depth_max", "support_tilt_max", "touch_height",
                     "touchdown_tolerance", "touchdown_height", "touchdown_speed",
                     "max_touchdown_delay", "late_descent_speed", "terrain_tilt_max",
                     "terrain_tilt_min"):
            nonnegative(getattr(self, name), name)
        require(0.0 < self.liftoff_force < self.touchdown_force, "liftoff_force",
                f"must be in (0, touchdown_force = {self.touchdown_force}), got "
                f"{self.liftoff_force}")
        require(0.0 <= self.min_swing_phase < 1.0, "min_swing_phase",
                f"must be in [0, 1), got {self.min_swing_phase}")
        require(self.terrain_footholds >= 1, "terrain_footholds",
                f"must be >= 1, got {self.terrain_footholds}")
        require(0.0 < self.terrain_filter <= 1.0, "terrain_filter",
                f"must be in (0, 1], got {self.terrain_filter}")
        require(0.0 <= self.delay_ema <= 1.0, "delay_ema",
                f"must be in [0, 1], got {self.delay_ema}")
        require(
            self.max_consecutive_failures >= 1,
            "max_consecutive_failures",
            f"must be >= 1, got {self.max_consecutive_failures}",
        )

    @property
    def period(self) -> float:
        """Control period (s)."""
        return 1.0 / self.rate_hz


@cache
def default_robot() -> str:
    """The default robot: ``sim.robot`` of :data:`DEFAULT_CONFIG` (no robot is named in code)."""
    sim = read_toml(DEFAULT_CONFIG).get("sim", {})
    name = sim.get("robot") if isinstance(sim, Mapping) else None
    if not isinstance(name, str) or not name:
        raise ConfigError(f"{DEFAULT_CONFIG}: sim.robot: missing (it names the default robot)")
    return name


@dataclasses.dataclass(frozen=True, slots=True)
class SimConfig(Section):
    """MuJoCo simulation of one run."""

    robot: str = dataclasses.field(default_factory=default_robot)
    """Bundled robot name or robot folder path; default: the one named by DEFAULT_CONFIG."""
    timestep: float = 0.001
    """Physics step (s)."""
    duration: float = 5.0
    """Simulated time of a run (s)."""
    seed: int = 0
    """Seed of the initial-state perturbation (-)."""
    init_q_std: float = 0.0
    """Std of the Gaussian initial perturbation of q (m for base position, rad otherwise)."""
    init_v_std: float = 0.0
    """Std of the Gaussian initial perturbation of v (m/s, rad/s)."""
    terrain: tuple[str, ...] = ()
    """The simulated ground: terrain specs (cfmpc.terrain.spec: slope:DEG[,X0], step:CM[,X0],
    stairs:RISE_CM,RUN_CM,COUNT[,X0], rough:AMP_CM[,WAVELENGTH_M[,SEED]]; X0 m ahead of the
    start along its heading); empty = the flat floor. The plant only: the controller walks
    blind."""

    def validate(self) -> None:
        """Check positive times, a non-negative seed and perturbation scales, the terrain."""
        require(bool(self.robot), "robot", "must not be empty")
        positive(self.timestep, "timestep")
        positive(self.duration, "duration")
        require(self.seed >= 0, "seed", f"must be >= 0, got {self.seed}")
        nonnegative(self.init_q_std, "init_q_std")
        nonnegative(self.init_v_std, "init_v_std")
        try:
            parse_specs(self.terrain)
        except TerrainError as exc:
            raise FieldValueError("terrain", str(exc)) from None


@dataclasses.dataclass(frozen=True, slots=True)
class Config(Section):
    """The whole run configuration; build with :func:`load_config`, pass explicitly."""

    horizon: HorizonConfig = dataclasses.field(default_factory=HorizonConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    target: TargetConfig = dataclasses.field(default_factory=TargetConfig)
    cost: CostConfig = dataclasses.field(default_factory=CostConfig)
    constraints: ConstraintsConfig = dataclasses.field(default_factory=ConstraintsConfig)
    solver: SolverOptions = dataclasses.field(default_factory=SolverOptions)
    """acados SQP options, Appendix B (:class:`cfmpc.solver.SolverOptions`)."""
    controller: ControllerConfig = dataclasses.field(default_factory=ControllerConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)

    def validate(self) -> None:
        """Cross-section checks: clearance <= h_max, approach fits the swing, period / timestep,
        horizon steps / timestep, the command within the gait's reach."""
        require(
            self.gait.swing_height <= self.constraints.h_max,
            "gait.swing_height",
            f"{self.gait.swing_height!r} m exceeds constraints.h_max = "
            f"{self.constraints.h_max!r} m",
        )
        window = self.gait.approach_steps * self.horizon.dt_wb
        require(
            window <= self.gait.swing_time + 1e-12,
            "gait.approach_steps",
            f"approach window {window!r} s (approach_steps * horizon.dt_wb) exceeds the swing "
            f"time {self.gait.swing_time!r} s",
        )
        ratio = self.controller.period / self.sim.timestep
        require(
            abs(ratio - round(ratio)) <= INT_TOL * max(ratio, 1.0) and round(ratio) >= 1,
            "sim.timestep",
            f"control period 1/controller.rate_hz = {self.controller.period!r} s is not an "
            f"integer multiple of {self.sim.timestep!r} s",
        )
        self._check_horizon_steps()
        self._check_reach()

    def _check_horizon_steps(self) -> None:
        """Each horizon step spans at least one physics step (``sim.timestep``): the loop holds a
        torque for whole physics steps, so a shorter whole-body step predicts motion the plant
        never resolves. A step need not be a multiple of the physics step or of the control
        period: the node times are sampled where they fall, the loop never steps by them. The
        SRB step counts only when there are SRB stages (alpha < 1)."""
        ts, h = self.sim.timestep, self.horizon
        steps = [("dt_wb", h.dt_wb)] + ([("dt_srb", h.dt_srb)] if h.n_srb else [])
        for name, dt in steps:
            require(
                dt >= ts * (1.0 - INT_TOL),
                f"horizon.{name}",
                f"{dt!r} s is shorter than the physics step sim.timestep = {ts!r} s (a horizon "
                "step spans at least one physics step)",
            )

    def _check_reach(self) -> None:
        """The command is within what the walking gait can reach: in the base frame a standing
        foot moves at -(v + wz x p) (p: its position, taken at the centre of its reachability box
        ``constraints.reach_<side>``) for the whole ``gait.stance_time``, and it must stay in
        the box, so that travel must fit in the box's extent along x and y. The check names the
        velocity component at fault (``target.wz`` when the linear command alone would fit) and
        its reachable range with the other components as commanded. The stand gait never
        lifts a foot: its command only shapes the base references."""
        if self.gait.kind != "walk":
            return
        t, c = self.gait.stance_time, self.target
        for axis, key, value in ((0, "vx", c.vx), (1, "vy", c.vy)):
            # per foot: the box extent along the axis and the yaw rate's lever arm (the foot's
            # speed relative to the base along the axis is value + wz * arm)
            feet = []
            for side in ("left", "right"):
                box = getattr(self.constraints, f"reach_{side}")
                centre = [0.5 * (lo + up) for lo, up in zip(box.lower, box.upper, strict=True)]
                arm = -centre[1] if axis == 0 else centre[0]
                feet.append((side, box.upper[axis] - box.lower[axis], arm))
            for side, extent, arm in feet:
                travel = abs(value + c.wz * arm) * t
                if travel <= extent * (1.0 + INT_TOL):
                    continue
                blame_wz = all(abs(value) * t <= e and a != 0.0 for _, e, a in feet)
                lo, hi = -math.inf, math.inf
                for _, e, a in feet:  # the blamed component's range, both feet
                    r = e / t
                    if blame_wz:
                        ends = sorted(((-r - value) / a, (r - value) / a))
                    else:
                        ends = [-r - c.wz * a, r - c.wz * a]
                    lo, hi = max(lo, ends[0]), min(hi, ends[1])
                name, unit, got = ("wz", "rad/s", c.wz) if blame_wz else (key, "m/s", value)
                raise FieldValueError(
                    f"target.{name}",
                    f"{got!r} {unit} is beyond the gait's reach: a standing foot would move "
                    f"{travel:.3g} m along {'xy'[axis]} relative to the base in gait.stance_time "
                    f"= {t!r} s, more than the {extent:.3g} m of constraints.reach_{side} "
                    f"(reachable: target.{name} in [{lo:.3g}, {hi:.3g}] {unit} with the other "
                    "components as commanded)",
                )

    def replace_dotted(self, overrides: Mapping[str, object], where: str = "overrides") -> Config:
        """A new validated config with dotted keys replaced, e.g. ``{"horizon.alpha": 0.3}``."""
        return replace_dotted(self, overrides, where)



def robot_overrides(robot: str) -> tuple[str, Mapping[str, object]]:
    """The ``[config]`` table of robot ``robot``'s robot.toml and its source name for errors.

    ``robot`` is a bundled robot name or a folder, as ``sim.robot``. A folder without a
    robot.toml gives no overrides (loading the robot reports it); a malformed robot.toml raises
    :class:`~cfmpc.errors.RobotError`.
    """
    folder = resolve_robot_folder(robot)
    if not folder.is_dir():
        parse_description(folder)  # raises the RobotError "robot folder: not found"
    if not (folder / TOML_NAME).is_file():
        return "", _NO_OVERRIDES
    desc = parse_description(folder)
    return f"{desc.toml_path} [config]", desc.config


def _robot_name(cfg: Config, overrides: Mapping[str, object]) -> str:
    name = overrides.get("sim.robot")
    sim = overrides.get("sim")
    if name is None and isinstance(sim, Mapping):
        name = sim.get("robot")
    return name if isinstance(name, str) and name else cfg.sim.robot


def load_config(
    path: str | Path | None = None,
    overrides: Mapping[str, object] = _NO_OVERRIDES,
    *,
    robot_tuning: bool = True,
    overrides_source: str | None = None,
) -> Config:
    """Load a :class:`Config`: built-in defaults < config file < robot tuning < ``overrides``.

    ``path`` (default ``configs/paper.toml``) may also be a bare name found in
    :data:`CONFIG_DIR` (``"paper"``); keys missing from the file take the dataclass defaults
    (which equal paper.toml). The robot is ``overrides["sim.robot"]`` if given, else the file's
    ``sim.robot``; its robot.toml ``[config]`` table (values that scale with the robot: gait
    timing, swing height, base height, reachability boxes...) is applied next unless
    ``robot_tuning`` is false, then ``overrides`` (the command line), which win over both.
    Errors name the file and dotted key (``overrides_source`` names the overrides).
    """
    if path is None:
        file = DEFAULT_CONFIG
    else:
        file = Path(path)
        if not file.exists() and file.suffix == "" and (CONFIG_DIR / f"{file}.toml").exists():
            file = CONFIG_DIR / f"{file}.toml"
    if not file.exists():
        raise ConfigError(f"{file}: config file not found")
    cfg = from_mapping(Config, read_toml(file), str(file))
    if robot_tuning:
        robot = _robot_name(cfg, overrides)
        named_by = str(file) if robot == cfg.sim.robot else overrides_source or "overrides"
        try:
            where, tuned = robot_overrides(robot)
        except RobotError as exc:
            raise ConfigError(f"{named_by}: sim.robot = {robot!r}: {exc}") from exc
        if tuned:
            cfg = replace_dotted(cfg, tuned, where)
    if overrides:
        cfg = replace_dotted(cfg, overrides, overrides_source or f"{file} (overrides)")
    return cfg


