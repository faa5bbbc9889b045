"""`robot.toml`: what the controller needs to know about a robot beyond its MJCF.

A robot folder holds `robot.xml` (MJCF, the single source of masses, inertias, geometry, joint
ranges, torque limits, armature, damping and keyframes) and `robot.toml`, which only names
things and adds what MJCF has no field for (joint velocity limits). Example::

    base = "pelvis"                 # body carrying the <freejoint>
    nominal_posture = "stand"       # keyframe in robot.xml
    joints = ["left_hip_yaw", ...]  # every hinge joint, in MJCF order

    [joint_max_velocity]            # rad/s, one entry per joint
    left_hip_yaw = 12.0

    [sides.left]                    # and [sides.right]
    foot = "left_foot"              # body
    foot_geom = "left_foot"         # box geom of the foot body; its bottom face is the sole
    sole = "left_sole"              # site at the sole centre, z up, x forward
    corners = ["left_sole_fl", "left_sole_fr", "left_sole_rr", "left_sole_rl"]  # sites
    hip = "left_hip"                # site or body: hip centre for the foot-hip distance

    [config.gait]                   # optional: run-configuration values tuned for this robot
    swing_height = 0.05             # (any config section; see cfmpc.config.load_config)

Every key but `config` is required; unknown keys are errors. `config` is kept as a plain table
here and checked key by key by the config loader, which applies it above the config file and
below the command line. Errors are `RobotError("<file>: <item>: ...")`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

from cfmpc.configlib import read_toml
from cfmpc.errors import RobotError
from cfmpc.resources import ROBOTS, data_dir

__all__ = [
    "FLOOR_NAME",
    "SIDES",
    "TOML_NAME",
    "XML_NAME",
    "RobotDescription",
    "SideDescription",
    "bundled_robots",
    "parse_description",
    "resolve_robot_folder",
    "robot_error",
    "robots_dir",
]

SIDES: tuple[str, str] = ("left", "right")
TOML_NAME = "robot.toml"
XML_NAME = "robot.xml"
#: The plane geom the loader adds to the MuJoCo model (a name robot.xml may not use).
FLOOR_NAME = "floor"

_TOP_KEYS = ("base", "nominal_posture", "joints", "joint_max_velocity", "sides")
_OPTIONAL_KEYS = ("config",)
_SIDE_KEYS = ("foot", "foot_geom", "sole", "corners", "hip")
_N_CORNERS = 4


def robots_dir() -> Path:
    """The bundled robots folder (`robots/` of the repository, `cfmpc/robots` when installed)."""
    return data_dir(ROBOTS)


def bundled_robots() -> tuple[str, ...]:
    """Names of the bundled robots (folders of `robots_dir()` holding a robot.toml), sorted."""
    return tuple(
        sorted(p.name for p in robots_dir().iterdir() if (p / "robot.toml").is_file())
    )


def resolve_robot_folder(name_or_path: str | Path) -> Path:
    """A folder from a bundled robot name or a path.

    A plain string name without a path separator (a bundled robot's name) means
    `robots_dir() / name`; anything else (a `Path`, or a string with "/") is a robot folder,
    or a file inside one.
    """
    if (
        isinstance(name_or_path, str)
        and "/" not in name_or_path
        and name_or_path not in (".", "..")
    ):
        return robots_dir() / name_or_path
    p = Path(name_or_path)
    if p.is_file():
        return p.parent
    return p


def robot_error(path: Path | str, item: str, problem: str) -> RobotError:
    """A RobotError with the message `<path>: <item>: <problem>`."""
    return RobotError(f"{path}: {item}: {problem}")


@dataclass(frozen=True)
class SideDescription:
    """Names of one leg's end: foot body and geom, sole and corner sites, hip frame."""

    foot: str
    foot_geom: str
    sole: str
    corners: tuple[str, str, str, str]
    hip: str


@dataclass(frozen=True)
class RobotDescription:
    """Parsed and type-checked robot.toml (names are checked against the MJCF by the loader)."""

    name: str
    folder: Path
    toml_path: Path
    xml_path: Path
    base: str
    nominal_posture: str
    joints: tuple[str, ...]
    joint_max_velocity: tuple[float, ...]  # rad/s, in `joints` order
    sides: Mapping[str, SideDescription]
    config: Mapping[str, Any]  # the optional [config] table (run-config overrides), as read


def _frozen(value: Any) -> Any:
    if isinstance(value, dict):
        return MappingProxyType({k: _frozen(v) for k, v in value.items()})
    if isinstance(value, list):
        return tuple(_frozen(v) for v in value)
    return value


def _check_keys(
    path: Path,
    where: str,
    table: Mapping[str, Any],
    keys: tuple[str, ...],
    optional: tuple[str, ...] = (),
) -> None:
    for key in table:
        if key not in keys and key not in optional:
            item = f"{where}.{key}" if where else key
            known = ", ".join(keys + optional)
            raise robot_error(path, item, f"unknown key (expected one of: {known})")
    for key in keys:
        if key not in table:
            item = f"{where}.{key}" if where else key
            raise robot_error(path, item, "missing")


def _name(path: Path, item: str, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise robot_error(path, item, f"expected a non-empty string, got {value!r}")
    return value


def _names(path: Path, item: str, value: Any, count: int | None = None) -> tuple[str, ...]:
    if not isinstance(value, list) or not value:
        raise robot_error(path, item, f"expected a non-empty list of strings, got {value!r}")
    names = tuple(_name(path, f"{item}[{i}]", v) for i, v in enumerate(value))
    if count is not None and len(names) != count:
        raise robot_error(path, item, f"expected {count} names, got {len(names)}")
    seen: set[str] = set()
    for i, n in enumerate(names):
        if n in seen:
            raise robot_error(path, f"{item}[{i}]", f"duplicate name {n!r}")
        seen.add(n)
    return names


def _table(path: Path, item: str, value: Any) -> Mapping[str, Any]:
    if not isinstance(value, dict):
        raise robot_error(path, item, f"expected a table, got {value!r}")
    return value


def parse_description(folder: Path | str) -> RobotDescription:
    """Read and type-check `<folder>/robot.toml`; raise RobotError naming the file and key."""
    folder = Path(folder)
    toml_path = folder / TOML_NAME
    xml_path = folder / XML_NAME
    if not folder.is_dir():
        hint = ""
        if folder.parent == robots_dir():
            hint = f" (bundled robots: {', '.join(bundled_robots())})"
        raise robot_error(folder, "robot folder", "not found" + hint)
    for p in (toml_path, xml_path):
        if not p.is_file():
            raise robot_error(p, p.name, "file not found")
    raw = read_toml(toml_path, RobotError)

    _check_keys(toml_path, "", raw, _TOP_KEYS, _OPTIONAL_KEYS)
    config = _table(toml_path, "config", raw.get("config", {}))
    if isinstance(config.get("sim"), dict) and "robot" in config["sim"]:
        raise robot_error(toml_path, "config.sim.robot", "a robot cannot name another robot")
    base = _name(toml_path, "base", raw["base"])
    posture = _name(toml_path, "nominal_posture", raw["nominal_posture"])
    joints = _names(toml_path, "joints", raw["joints"])

    vmax_table = _table(toml_path, "joint_max_velocity", raw["joint_max_velocity"])
    _check_keys(toml_path, "joint_max_velocity", vmax_table, joints)
    vmax: list[float] = []
    for j in joints:
        val = vmax_table[j]
        ok = isinstance(val, int | float) and not isinstance(val, bool)
        if not ok or not math.isfinite(val) or val <= 0:
            raise robot_error(
                toml_path, f"joint_max_velocity.{j}", f"expected a positive number, got {val!r}"
            )
        vmax.append(float(val))

    sides_table = _table(toml_path, "sides", raw["sides"])
    _check_keys(toml_path, "sides", sides_table, SIDES)
    sides: dict[str, SideDescription] = {}
    for side in SIDES:
        where = f"sides.{side}"
        t = _table(toml_path, where, sides_table[side])
        _check_keys(toml_path, where, t, _SIDE_KEYS)
        corners = _names(toml_path, f"{where}.corners", t["corners"], _N_CORNERS)
        sides[side] = SideDescription(
            foot=_name(toml_path, f"{where}.foot", t["foot"]),
            foot_geom=_name(toml_path, f"{where}.foot_geom", t["foot_geom"]),
            sole=_name(toml_path, f"{where}.sole", t["sole"]),
            corners=(corners[0], corners[1], corners[2], corners[3]),
            hip=_name(toml_path, f"{where}.hip", t["hip"]),
        )
    return RobotDescription(
        name=folder.resolve().name,
        folder=folder,
        toml_path=toml_path,
        xml_path=xml_path,
        base=base,
        nominal_posture=posture,
        joints=joints,
        joint_max_velocity=tuple(vmax),
        sides=MappingProxyType(sides),
        config=_frozen(config),
    )
