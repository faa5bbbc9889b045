"""MuJoCo closed-loop simulation of a torque controller, its run log and the walk driver.

    from cfmpc.sim import simulate, StandController, load_log
    log = simulate(robot, StandController(robot), cfg, out_dir="out/stand")
    plant = Plant(robot, Perturbation(payload_ratio=1.2, state_delay=0.01), cfg.sim.timestep)
    log = simulate(robot, controller, cfg, plant=plant)   # perturbed in the simulator only

:mod:`cfmpc.sim.types` (TickResult, ControllerLike, Push) imports numpy only.
"""

from cfmpc.sim.baseline import StandController, ZeroTorqueController
from cfmpc.sim.checks import FALL_BAND
from cfmpc.sim.log import LogError, RunLog
from cfmpc.sim.logfile import load_log, save_log
from cfmpc.sim.loop import Simulation, simulate
from cfmpc.sim.perturb import NOMINAL_NOISE, Perturbation, SensorNoise
from cfmpc.sim.plant import Plant, plant_for
from cfmpc.sim.state import foot_contact_forces, initial_state, target_base_height
from cfmpc.sim.terrain import log_terrain
from cfmpc.sim.types import (
    ControllerLike,
    LiveCommand,
    LiveInput,
    Push,
    SimError,
    TickCallback,
    TickInfo,
    TickObserver,
    TickResult,
)
from cfmpc.sim.walk import (
    WalkResult,
    load_controller_factory,
    run_walk,
)
from cfmpc.terrain import Terrain

__all__ = [
    "FALL_BAND",
    "NOMINAL_NOISE",
    "ControllerLike",
    "LiveCommand",
    "LiveInput",
    "LogError",
    "Perturbation",
    "Plant",
    "Push",
    "RunLog",
    "SensorNoise",
    "SimError",
    "Simulation",
    "StandController",
    "TickCallback",
    "TickInfo",
    "TickObserver",
    "TickResult",
    "Terrain",
    "WalkResult",
    "ZeroTorqueController",
    "foot_contact_forces",
    "initial_state",
    "load_controller_factory",
    "load_log",
    "log_terrain",
    "plant_for",
    "run_walk",
    "save_log",
    "simulate",
    "target_base_height",
]
