"""Broken copies of the heron folder: each raises one RobotError naming the file and item."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import pytest

from cfmpc.errors import RobotError
from cfmpc.robot import load_robot, robots_dir


def _broken(tmp_path: Path, file: str, old: str, new: str, count: int = 1) -> Path:
    folder = tmp_path / "heron_broken"
    if not folder.exists():
        shutil.copytree(robots_dir() / "heron", folder)
    p = folder / file
    text = p.read_text()
    assert text.count(old) >= 1, old
    p.write_text(text.replace(old, new, count))
    return folder


def _raises(folder: Path, file: str, *items: str) -> str:
    with pytest.raises(RobotError) as info:
        load_robot(folder)
    msg = str(info.value)
    assert msg.startswith(str(folder / file) + ": "), msg
    for item in items:
        assert item in msg, msg
    assert "\n" not in msg
    return msg


def test_heron_loads_by_name_and_by_path():
    by_name = load_robot("heron")
    by_path = load_robot(robots_dir() / "heron")
    by_file = load_robot(str(robots_dir() / "heron" / "robot.toml"))
    assert by_name.name == by_path.name == by_file.name == "heron"
    assert by_name.desc == by_path.desc


def test_unknown_robot_name():
    with pytest.raises(RobotError, match="no_such_robot: robot folder: not found"):
        load_robot("no_such_robot")


def test_missing_sole_site(tmp_path):
    folder = _broken(tmp_path, "robot.xml", '<site name="left_sole" ', '<site name="left_sol" ')
    _raises(folder, "robot.toml", "sides.left.sole", "'left_sole'", "not found")


def test_missing_corner_site(tmp_path):
    folder = _broken(tmp_path, "robot.toml", '"right_sole_rr"', '"right_sole_xx"')
    _raises(folder, "robot.toml", "sides.right.corners[2]", "'right_sole_xx'")


def test_missing_hip_frame(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'hip = "left_hip"', 'hip = "left_hipp"')
    _raises(folder, "robot.toml", "sides.left.hip", "'left_hipp'")


def test_missing_foot_body(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'foot = "right_foot"', 'foot = "right_feet"')
    _raises(folder, "robot.toml", "sides.right.foot", "'right_feet'")


def test_body_without_inertial(tmp_path):
    folder = _broken(
        tmp_path,
        "robot.xml",
        '<inertial pos="0 0 0" mass="0.15" diaginertia="0.00004 0.00004 0.00004"/>',
        "",
    )
    _raises(folder, "robot.xml", "body 'left_ankle'", "<inertial>")


def test_joint_missing_from_description(tmp_path):
    folder = _broken(tmp_path, "robot.toml", '"left_knee", ', "")
    _broken(tmp_path, "robot.toml", "left_knee = 15.0\n", "")
    _raises(folder, "robot.toml", "joints", "'left_knee'", "missing")


def test_joint_missing_from_mjcf(tmp_path):
    folder = _broken(tmp_path, "robot.toml", '"right_ankle_roll",', '"right_ankle_roll", "tail",')
    _broken(tmp_path, "robot.toml", "right_ankle_roll = 15.0", "right_ankle_roll = 15.0\ntail = 1")
    _raises(folder, "robot.toml", "joints[12]", "'tail'", "not found")


def test_joint_order(tmp_path):
    folder = _broken(
        tmp_path, "robot.toml", '"left_hip_yaw", "left_hip_roll"', '"left_hip_roll", "left_hip_yaw"'
    )
    _raises(folder, "robot.toml", "joints", "order")


def test_missing_velocity_limit(tmp_path):
    folder = _broken(tmp_path, "robot.toml", "left_knee = 15.0\n", "")
    _raises(folder, "robot.toml", "joint_max_velocity.left_knee", "missing")


def test_bad_velocity_limit(tmp_path):
    folder = _broken(tmp_path, "robot.toml", "left_knee = 15.0", 'left_knee = "fast"')
    _raises(folder, "robot.toml", "joint_max_velocity.left_knee", "positive number")


@pytest.mark.parametrize(
    ("old", "new", "item"),
    [
        ('base = "pelvis"', 'base = "pelvis"\ncolour = "blue"', "colour"),
        ('hip = "right_hip"', 'hip = "right_hip"\ntoe = "x"', "sides.right.toe"),
        ("[sides.right]", "[sides.middle]\nfoot = 1\n[sides.right]", "sides.middle"),
    ],
)
def test_unknown_key(tmp_path, old, new, item):
    folder = _broken(tmp_path, "robot.toml", old, new)
    _raises(folder, "robot.toml", f": {item}: unknown key")


def test_missing_key(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'nominal_posture = "stand"', "")
    _raises(folder, "robot.toml", "nominal_posture: missing")


def test_wrong_type(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'base = "pelvis"', "base = 3")
    _raises(folder, "robot.toml", "base", "string")


def test_toml_syntax(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'base = "pelvis"', "base = ")
    _raises(folder, "robot.toml", "invalid TOML")


def test_bad_keyframe(tmp_path):
    folder = _broken(
        tmp_path, "robot.toml", 'nominal_posture = "stand"', 'nominal_posture = "crouch"'
    )
    _raises(folder, "robot.toml", "nominal_posture", "'crouch'", "not found")


def test_bad_base(tmp_path):
    folder = _broken(tmp_path, "robot.toml", 'base = "pelvis"', 'base = "torso"')
    _raises(folder, "robot.toml", "base", "'torso'")


def test_corners_not_a_rectangle(tmp_path):
    folder = _broken(
        tmp_path,
        "robot.xml",
        '<site name="left_sole_fl" pos="0.12 0.045 -0.06"/>',
        '<site name="left_sole_fl" pos="0.12 0.040 -0.06"/>',
    )
    _raises(folder, "robot.toml", "sides.left.corners", "rectangle")


def test_actuator_range_mismatch(tmp_path):
    folder = _broken(
        tmp_path,
        "robot.xml",
        '<motor name="right_knee" joint="right_knee" class="knee"/>',
        '<motor name="right_knee" joint="right_knee" class="knee" ctrlrange="-90 90"/>',
    )
    _raises(folder, "robot.xml", "actuator 'right_knee'", "actuatorfrcrange")


def test_mjcf_syntax(tmp_path):
    folder = _broken(tmp_path, "robot.xml", "</worldbody>", "</worldbod>")
    _raises(folder, "robot.xml", "syntax")


def test_mjcf_floor_is_reserved(tmp_path):
    folder = _broken(
        tmp_path,
        "robot.xml",
        "<worldbody>",
        '<worldbody>\n<geom name="floor" type="plane" size="0 0 1"/>',
    )
    _raises(folder, "robot.xml", "'floor'", "reserved")


def test_mujoco_compile_error(tmp_path):
    folder = _broken(
        tmp_path, "robot.xml", 'joint="left_knee" class="knee"', 'joint="left_kne" class="knee"'
    )
    msg = _raises(folder, "robot.xml", "MuJoCo")
    assert re.search("left_kne", msg)
