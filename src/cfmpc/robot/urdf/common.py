"""What the URDF import takes and reports, its error form, and the file it names."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from cfmpc.errors import RobotError

__all__ = ["ImportOptions", "ImportReport", "SOURCE_NAME", "urdf_error"]

SOURCE_NAME = "SOURCE.md"


@dataclass(frozen=True)
class ImportOptions:
    """What to import and how. Patterns are shell-style (fnmatch) joint-name patterns."""

    urdf: Path
    out: Path
    keep: tuple[str, ...] = ()  # joints kept (the 12 leg joints); others locked
    lock: tuple[str, ...] = ()  # joints locked (used when `keep` is empty)
    knee_bend: float = 0.6  # knee angle of the standing keyframe (rad)
    foot_spread: float = 0.0  # soles this much further out than with straight legs (m)
    foot_thickness: float = 0.02  # height of the foot boxes (m)
    armature: float = 0.0  # rotor inertia added to every kept joint (kg m^2)
    damping: float | None = None  # joint damping (N m s/rad); None: the URDF's <dynamics>
    package_dirs: tuple[tuple[str, Path], ...] = ()  # package:// name -> folder
    source: str = ""  # provenance text for SOURCE.md (package, version, license)
    command: str = ""  # the command line that produced the folder, for SOURCE.md
    name: str = ""  # model name in robot.xml; default: the output folder name


@dataclass(frozen=True)
class ImportReport:
    """Figures of the imported robot."""

    folder: Path
    joints: tuple[str, ...]
    locked: tuple[str, ...]
    mass: float  # kg
    base_height: float  # m, standing keyframe
    foot_size: tuple[float, float]  # (length, width), m
    keyframe: tuple[float, ...] = field(default=())  # MuJoCo qpos


def urdf_error(path: Path, item: str, problem: str) -> RobotError:
    """RobotError("<path>: <item>: <problem>")."""
    return RobotError(f"{path}: {item}: {problem}")
