"""Collision geometry as primitives: URDF boxes, spheres and cylinders kept, STL meshes as the
boxes of their vertices (on a leg, cut at the next joint), each foot as one box."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.robot.description import SIDES
from cfmpc.robot.urdf.common import urdf_error
from cfmpc.robot.urdf.parse import UrdfData, floats, origin

__all__ = ["Prim", "primitives", "collision_prims", "foot_boxes", "NAME_TAKEN"]

NAME_TAKEN = "name {!r} is already used in the URDF"


def stl_vertices(path: Path) -> NDArray[np.float64]:
    """The vertices (n, 3) of a binary or ASCII STL file."""
    data = path.read_bytes()
    if len(data) >= 84:
        (n,) = struct.unpack_from("<I", data, 80)
        if len(data) == 84 + 50 * n:
            rec = np.frombuffer(data, dtype=np.uint8, offset=84).reshape(n, 50)
            tri = rec[:, 12:48].copy().view("<f4").reshape(n * 3, 3)
            return tri.astype(np.float64)
    text = data.decode("ascii", errors="replace")
    pts = [
        [float(v) for v in line.split()[1:4]]
        for line in text.splitlines()
        if line.strip().startswith("vertex")
    ]
    if not pts:
        raise ValueError("neither a binary nor an ASCII STL file")
    return np.array(pts)


def mesh_path(urdf: Path, filename: str, packages: dict[str, Path]) -> Path:
    """The file of a mesh ``filename`` (package://, file:// or relative to the URDF)."""
    if filename.startswith("package://"):
        pkg, _, rest = filename[len("package://") :].partition("/")
        if pkg in packages:
            return packages[pkg] / rest
        for parent in urdf.resolve().parents:
            if parent.name == pkg:
                return parent / rest
        raise FileNotFoundError(f"package {pkg!r} not found above the URDF (use --package-dir)")
    if filename.startswith("file://"):
        return Path(filename[len("file://") :])
    p = Path(filename)
    return p if p.is_absolute() else urdf.parent / p


@dataclass
class Prim:
    """A primitive in a body frame: kind box/sphere/cylinder, size as in MJCF, pose."""

    kind: str
    size: NDArray[np.float64]
    pose: pin.SE3  # geom frame in the body frame

    def points(self) -> NDArray[np.float64]:
        """Points spanning the geom, in the body frame (box corners, sphere/cylinder extremes)."""
        if self.kind == "box":
            s = self.size
        elif self.kind == "sphere":
            s = np.full(3, self.size[0])
        else:
            s = np.array([self.size[0], self.size[0], self.size[1]])
        signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)])
        local = signs * s
        return (self.pose.rotation @ local.T).T + self.pose.translation

    def contact_points(self) -> NDArray[np.float64]:
        """Lowest points of the geom when its body frame is level (z up), body frame."""
        if self.kind == "sphere":
            c = self.pose.translation
            return np.array([[c[0], c[1], c[2] - self.size[0]]])
        pts = self.points()
        return pts[np.isclose(pts[:, 2], pts[:, 2].min(), atol=1e-9)]


def primitives(
    urdf: Path,
    link: str,
    elements: list[ET.Element],
    placement: pin.SE3,
    packages: dict[str, Path],
    segment: NDArray[np.float64] | None = None,
) -> list[Prim]:
    """Primitives of a link's <collision> elements in the body frame; a mesh becomes the box of
    its vertices, leaving out those beyond the body's next joint along `segment` (the vector
    from the body origin to that joint, body frame) so a limb box ends at the next joint."""
    out: list[Prim] = []
    for i, col in enumerate(elements):
        item = f"link {link!r} collision #{i}"
        pose = placement * origin(col.find("origin"))
        geo = col.find("geometry")
        shape = geo[0] if geo is not None and len(geo) else None
        try:
            if shape is None:
                raise ValueError("no geometry")
            if shape.tag == "box":
                out.append(Prim("box", floats(shape.get("size"), 3) / 2, pose))
            elif shape.tag == "sphere":
                out.append(Prim("sphere", np.array([float(shape.get("radius", "nan"))]), pose))
            elif shape.tag == "cylinder":
                r, length = float(shape.get("radius", "nan")), float(shape.get("length", "nan"))
                out.append(Prim("cylinder", np.array([r, length / 2]), pose))
            elif shape.tag == "mesh":
                file = mesh_path(urdf, shape.get("filename", ""), packages)
                if file.suffix.lower() != ".stl":
                    raise ValueError(f"mesh {file.name}: only STL meshes are read")
                verts = stl_vertices(file) * floats(shape.get("scale"), 3, 1.0)
                if segment is not None and np.linalg.norm(segment) > 0.05:
                    length = float(np.linalg.norm(segment))
                    along = (verts @ pose.rotation.T + pose.translation) @ (segment / length)
                    if np.count_nonzero(along <= length) >= 3:
                        verts = verts[along <= length]
                lo, hi = verts.min(axis=0), verts.max(axis=0)
                centre = pin.SE3(np.eye(3), (lo + hi) / 2)
                out.append(Prim("box", np.maximum((hi - lo) / 2, 1e-3), pose * centre))
            else:
                raise ValueError(f"unsupported geometry <{shape.tag}>")
        except (ValueError, OSError) as exc:
            raise urdf_error(urdf, item, " ".join(str(exc).split())) from None
    return out


@dataclass(frozen=True)
class Foot:
    """One foot: its URDF link, the sole frame (centre of the box's bottom face) and the box's
    half sizes (m), in the foot body's frame."""

    body: str
    sole: pin.SE3
    half: NDArray[np.float64]


def collision_prims(path: Path, urdf: UrdfData, model: pin.Model, legs: dict[str, list[int]],
                    packages: dict[str, Path]) -> dict[int, list[Prim]]:
    """Every URDF link's collision geometry, in the frame of the reduced body that carries it
    (by joint index); leg bodies' mesh boxes end at the next leg joint."""
    segment = {
        j: np.asarray(model.jointPlacements[c].translation)
        for s in SIDES
        for j, c in zip(legs[s][:-1], legs[s][1:], strict=True)
    }
    prims: dict[int, list[Prim]] = {j: [] for j in range(1, model.njoints)}
    for link, elements in urdf.collisions.items():
        if not elements or not model.existFrame(link, pin.FrameType.BODY):
            continue
        frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
        j = int(frame.parentJoint)
        prims[j].extend(
            primitives(path, link, elements, frame.placement, packages, segment.get(j))
        )
    return prims


def foot_boxes(path: Path, urdf: UrdfData, model: pin.Model, legs: dict[str, list[int]],
               prims: dict[int, list[Prim]], thickness: float) -> dict[str, Foot]:
    """Each foot: one box of height ``thickness`` (m) under the lowest contact points of the
    foot body's collision geometry, which it replaces in ``prims``."""
    used = set(urdf.child_of_joint.values()) | set(urdf.child_of_joint) | {urdf.base}
    feet: dict[str, Foot] = {}
    for s in SIDES:
        j = legs[s][-1]
        link = urdf.child_of_joint[model.names[j]]
        if not prims[j]:
            raise urdf_error(path, f"link {link!r}", f"the {s} foot has no collision geometry")
        contacts = np.vstack([p.contact_points() for p in prims[j]])
        z0 = float(contacts[:, 2].min())
        low = contacts[np.abs(contacts[:, 2] - z0) < 0.005]
        lo, hi = low[:, :2].min(axis=0), low[:, :2].max(axis=0)
        if np.any(hi - lo < 0.02):
            raise urdf_error(path, f"link {link!r}", f"foot footprint {hi - lo} m is too small")
        half = np.array([(hi - lo)[0] / 2, (hi - lo)[1] / 2, thickness / 2])
        centre = np.array([(lo + hi)[0] / 2, (lo + hi)[1] / 2, z0 + half[2]])
        prims[j] = [Prim("box", half, pin.SE3(np.eye(3), centre))]
        feet[s] = Foot(link, pin.SE3(np.eye(3), np.array([centre[0], centre[1], z0])), half)
        for nm in (f"{s}_foot", f"{s}_sole"):
            if nm in used:
                raise urdf_error(path, nm, NAME_TAKEN.format(nm))
    return feet
