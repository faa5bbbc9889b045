"""Robot models: one MJCF file feeding MuJoCo and Pinocchio, plus a small robot.toml.

    robot = load_robot(bundled_robots()[0])   # a bundled robot by name, or a folder path
    wb = robot.whole_body_terms(robot.q_stand, np.zeros(robot.nv))   # M, n, B, J_contact
    srb = robot.srb_terms(robot.q_stand)                              # mass, CoM, inertia, g

Pinocchio conventions throughout; `cfmpc.robot.conventions` converts MuJoCo states.
"""

from cfmpc.robot.conventions import (
    StateError,
    mj_to_pin_a,
    mj_to_pin_q,
    mj_to_pin_v,
    pin_to_mj_qacc,
    pin_to_mj_qpos,
    pin_to_mj_qvel,
    quat_wxyz_to_rotation,
    velocity_transform,
)
from cfmpc.robot.description import SIDES, RobotDescription, SideDescription, parse_description
from cfmpc.robot.dynamics import SrbTerms, WholeBodyTerms
from cfmpc.robot.model import (
    FLOOR_NAME,
    Robot,
    bundled_robots,
    load_robot,
    resolve_robot_folder,
    robots_dir,
)

__all__ = [
    "FLOOR_NAME",
    "SIDES",
    "Robot",
    "RobotDescription",
    "SideDescription",
    "SrbTerms",
    "StateError",
    "WholeBodyTerms",
    "bundled_robots",
    "load_robot",
    "mj_to_pin_a",
    "mj_to_pin_q",
    "mj_to_pin_v",
    "parse_description",
    "pin_to_mj_qacc",
    "pin_to_mj_qpos",
    "pin_to_mj_qvel",
    "quat_wxyz_to_rotation",
    "resolve_robot_folder",
    "robots_dir",
    "velocity_transform",
]
