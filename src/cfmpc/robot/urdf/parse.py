"""Reading a URDF: its file (a path or a file of an installed distribution) and its tree."""

from __future__ import annotations

import importlib.metadata
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.errors import RobotError
from cfmpc.robot.urdf.common import urdf_error

__all__ = ["UrdfData", "floats", "origin", "read_urdf", "resolve_urdf"]


def resolve_urdf(spec: str) -> tuple[Path, str]:
    """A URDF path and its provenance, from a path or `DIST::FILE` (a file of an installed
    distribution, e.g. `example-robot-data::robots/g1_description/urdf/g1_29dof_rev_1_0.urdf`).

    The provenance names the distribution, its version and license, the file, and the license
    or copyright lines of the URDF's header and of a README.md next to it.
    """
    dist_name, sep, rel = spec.partition("::")
    notes: list[str] = []
    if not sep:
        path = Path(spec)
        notes.append(f"- File: `{path.name}`")
    else:
        try:
            dist = importlib.metadata.distribution(dist_name)
        except importlib.metadata.PackageNotFoundError:
            raise RobotError(
                f"{spec}: distribution {dist_name!r} is not installed (for the bundled robots: "
                "pip install 'cfmpc[import]')"
            ) from None
        hits = [f for f in dist.files or () if str(f).replace("\\", "/").endswith(rel)]
        if not hits:
            raise RobotError(f"{spec}: no file {rel!r} in {dist_name} {dist.version}")
        path = Path(str(dist.locate_file(hits[0])))
        lic = dist.metadata.get("License-Expression") or dist.metadata.get("License") or "?"
        notes.append(f"- Package: `{dist_name}` {dist.version} from PyPI (package license: {lic})")
        notes.append(f"- File: `{rel}`")
    if path.is_file():
        head = path.read_text(errors="replace")[:4000]
        for line in head.splitlines():
            if re.search(r"licen[cs]e|copyright", line, re.IGNORECASE):
                notes.append(f"- URDF header: {line.strip()}")
        for readme in (path.parent / "README.md", path.parent.parent / "README.md"):
            if readme.is_file():
                for line in readme.read_text(errors="replace").splitlines():
                    if re.match(r"\s*(upstream|license)\s*:", line, re.IGNORECASE):
                        notes.append(f"- {readme.parent.name}/README.md: {line.strip()}")
                break
    return path, "\n".join(notes)


def floats(text: str | None, n: int, default: float = 0.0) -> NDArray[np.float64]:
    """The n numbers of a URDF attribute (all ``default`` when it is absent)."""
    if text is None:
        return np.full(n, default)
    vals = [float(x) for x in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return np.array(vals)


def rpy_matrix(rpy: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation of URDF roll, pitch, yaw angles (rad)."""
    return np.asarray(pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2])))


def origin(el: ET.Element | None) -> pin.SE3:
    """The pose of a URDF <origin> element (identity when absent)."""
    if el is None:
        return pin.SE3.Identity()
    return pin.SE3(rpy_matrix(floats(el.get("rpy"), 3)), floats(el.get("xyz"), 3))


@dataclass
class UrdfData:
    """A read URDF: its tree, the text Pinocchio reads, the base link, each joint's child link
    and each link's <collision> elements."""

    root: ET.Element
    xml_text: str  # cleaned URDF for Pinocchio (no floating joint, no world link)
    base: str
    child_of_joint: dict[str, str]
    collisions: dict[str, list[ET.Element]]


def read_urdf(path: Path) -> UrdfData:
    """Read a URDF; a floating joint from a massless root link is dropped (its child is the
    base)."""
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise urdf_error(path, "syntax", " ".join(str(exc).split())) from None
    if root.tag != "robot":
        raise urdf_error(path, f"<{root.tag}>", "root element must be <robot>")
    links = {ln.get("name", ""): ln for ln in root.findall("link")}
    joints = root.findall("joint")
    children = set()
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise urdf_error(path, f"joint {j.get('name')!r}", "needs <parent> and <child>")
        children.add(child.get("link"))
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise urdf_error(path, "links", f"expected one root link, got {roots}")
    base = roots[0]
    for j in list(joints):
        if j.get("type") == "floating":
            if j.find("parent").get("link") != base:  # type: ignore[union-attr]
                raise urdf_error(path, f"joint {j.get('name')!r}",
                                 "a floating joint below the root")
            root.remove(j)
            world = links.pop(base)
            if len(world.findall("inertial")) and world.find("inertial/mass") is not None:
                mass = float(world.find("inertial/mass").get("value", "0"))  # type: ignore
                if mass > 0:
                    raise urdf_error(path, f"link {base!r}", "world link with mass")
            root.remove(world)
            base = j.find("child").get("link")  # type: ignore[union-attr]
    child_of_joint = {
        j.get("name", ""): j.find("child").get("link", "")  # type: ignore[union-attr]
        for j in root.findall("joint")
    }
    collisions = {name: ln.findall("collision") for name, ln in links.items()}
    return UrdfData(root, ET.tostring(root, encoding="unicode"), base, child_of_joint, collisions)
