"""Turn a URDF biped into a cfmpc robot folder: robot.xml (MJCF), robot.toml and SOURCE.md.

    report = import_urdf(ImportOptions(urdf=path, out=Path("robots/g1"), keep=("*_hip_*", ...)))

What it does, in order (units: m, kg, rad, N m, s):

1. Reads the URDF into Pinocchio with a free-flyer base (a `floating` joint from a "world" link,
   if any, is dropped: its child is the base). Joints not kept are locked at their nominal value
   (0 clamped into their range) with `pinocchio.buildReducedModel`, which merges the inertia of
   every body they carry into the parent body.
2. Requires the kept joints to form two serial revolute chains from the base (the legs); the
   chain ending at positive y is the left leg, its last body the foot.
3. Writes one MJCF body per kept joint with an explicit <inertial> (full inertia), the hinge
   axis, position limits, torque limits from the URDF effort (joint `actuatorfrcrange` and the
   `ctrlrange` of a gear-1 motor), the URDF damping (or `damping`) and `armature`.
4. Collision geometry is primitive: each URDF box, sphere or cylinder is kept, each mesh becomes
   the box of its vertices' extents (binary or ASCII STL; on a leg, without the vertices beyond
   the next joint, so a shank box ends at the ankle). Each foot's collision geometry is
   replaced by one box: its footprint is the rectangle around the lowest contact points, its
   bottom face the sole; the sole site sits at the centre, four corner sites at the corners.
   Legs collide with the floor and with the other leg; the base body with the floor only.
5. The standing keyframe is solved for: base upright, both soles flat on z = 0 at the lateral
   offset they have with straight legs (plus `foot_spread` outwards), the knees bent by
   `knee_bend` on average, the CoM above the middle of the soles (Gauss-Newton on Pinocchio
   frame placements, to 1e-12). Hip sites are put on the base above the standing soles.
6. robot.toml names the parts and carries the URDF velocity limits; SOURCE.md names the source
   file, package version, license and the command that regenerates the folder.

Everything the conversion cannot do (continuous or prismatic leg joints, closed chains, meshes
other than STL, a foot with no collision geometry) raises `RobotError` naming the URDF item.
"""

from __future__ import annotations

import fnmatch
import importlib.metadata
import math
import re
import struct
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from cfmpc.errors import RobotError
from cfmpc.robot.description import SIDES, TOML_NAME, XML_NAME

__all__ = ["ImportOptions", "ImportReport", "import_urdf", "resolve_urdf", "SOURCE_NAME"]

SOURCE_NAME = "SOURCE.md"
_SOLVE_TOL = 1e-12
_NAME_TAKEN = "name {!r} is already used in the URDF"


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


def _err(path: Path, item: str, problem: str) -> RobotError:
    return RobotError(f"{path}: {item}: {problem}")


# ------------------------------------------------------------------------------------------
# URDF reading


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


def _floats(text: str | None, n: int, default: float = 0.0) -> NDArray[np.float64]:
    if text is None:
        return np.full(n, default)
    vals = [float(x) for x in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return np.array(vals)


def _rpy(rpy: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.asarray(pin.rpy.rpyToMatrix(float(rpy[0]), float(rpy[1]), float(rpy[2])))


def _origin(el: ET.Element | None) -> pin.SE3:
    if el is None:
        return pin.SE3.Identity()
    return pin.SE3(_rpy(_floats(el.get("rpy"), 3)), _floats(el.get("xyz"), 3))


@dataclass
class _Urdf:
    root: ET.Element
    xml_text: str  # cleaned URDF for Pinocchio (no floating joint, no world link)
    base: str
    child_of_joint: dict[str, str]
    collisions: dict[str, list[ET.Element]]


def _read_urdf(path: Path) -> _Urdf:
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise _err(path, "syntax", " ".join(str(exc).split())) from None
    if root.tag != "robot":
        raise _err(path, f"<{root.tag}>", "root element must be <robot>")
    links = {ln.get("name", ""): ln for ln in root.findall("link")}
    joints = root.findall("joint")
    children = set()
    for j in joints:
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise _err(path, f"joint {j.get('name')!r}", "needs <parent> and <child>")
        children.add(child.get("link"))
    roots = [n for n in links if n not in children]
    if len(roots) != 1:
        raise _err(path, "links", f"expected one root link, got {roots}")
    base = roots[0]
    for j in list(joints):
        if j.get("type") == "floating":
            if j.find("parent").get("link") != base:  # type: ignore[union-attr]
                raise _err(path, f"joint {j.get('name')!r}", "a floating joint below the root")
            root.remove(j)
            world = links.pop(base)
            if len(world.findall("inertial")) and world.find("inertial/mass") is not None:
                mass = float(world.find("inertial/mass").get("value", "0"))  # type: ignore
                if mass > 0:
                    raise _err(path, f"link {base!r}", "world link with mass")
            root.remove(world)
            base = j.find("child").get("link")  # type: ignore[union-attr]
    child_of_joint = {
        j.get("name", ""): j.find("child").get("link", "")  # type: ignore[union-attr]
        for j in root.findall("joint")
    }
    collisions = {name: ln.findall("collision") for name, ln in links.items()}
    return _Urdf(root, ET.tostring(root, encoding="unicode"), base, child_of_joint, collisions)


def _stl_vertices(path: Path) -> NDArray[np.float64]:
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


def _mesh_path(urdf: Path, filename: str, packages: dict[str, Path]) -> Path:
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
class _Prim:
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


def _primitives(
    urdf: Path,
    link: str,
    elements: list[ET.Element],
    placement: pin.SE3,
    packages: dict[str, Path],
    segment: NDArray[np.float64] | None = None,
) -> list[_Prim]:
    """Primitives of a link's <collision> elements in the body frame; a mesh becomes the box of
    its vertices, leaving out those beyond the body's next joint along `segment` (the vector
    from the body origin to that joint, body frame) so a limb box ends at the next joint."""
    out: list[_Prim] = []
    for i, col in enumerate(elements):
        item = f"link {link!r} collision #{i}"
        pose = placement * _origin(col.find("origin"))
        geo = col.find("geometry")
        shape = geo[0] if geo is not None and len(geo) else None
        try:
            if shape is None:
                raise ValueError("no geometry")
            if shape.tag == "box":
                out.append(_Prim("box", _floats(shape.get("size"), 3) / 2, pose))
            elif shape.tag == "sphere":
                out.append(_Prim("sphere", np.array([float(shape.get("radius", "nan"))]), pose))
            elif shape.tag == "cylinder":
                r, length = float(shape.get("radius", "nan")), float(shape.get("length", "nan"))
                out.append(_Prim("cylinder", np.array([r, length / 2]), pose))
            elif shape.tag == "mesh":
                file = _mesh_path(urdf, shape.get("filename", ""), packages)
                if file.suffix.lower() != ".stl":
                    raise ValueError(f"mesh {file.name}: only STL meshes are read")
                verts = _stl_vertices(file) * _floats(shape.get("scale"), 3, 1.0)
                if segment is not None and np.linalg.norm(segment) > 0.05:
                    length = float(np.linalg.norm(segment))
                    along = (verts @ pose.rotation.T + pose.translation) @ (segment / length)
                    if np.count_nonzero(along <= length) >= 3:
                        verts = verts[along <= length]
                lo, hi = verts.min(axis=0), verts.max(axis=0)
                centre = pin.SE3(np.eye(3), (lo + hi) / 2)
                out.append(_Prim("box", np.maximum((hi - lo) / 2, 1e-3), pose * centre))
            else:
                raise ValueError(f"unsupported geometry <{shape.tag}>")
        except (ValueError, OSError) as exc:
            raise _err(urdf, item, " ".join(str(exc).split())) from None
    return out


# ------------------------------------------------------------------------------------------
# model reduction and structure


def _match(name: str, patterns: Sequence[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, p) for p in patterns)


def _reduce(opts: ImportOptions, urdf: _Urdf) -> tuple[pin.Model, tuple[str, ...], pin.Model]:
    try:
        full = pin.buildModelFromXML(urdf.xml_text, pin.JointModelFreeFlyer())
    except Exception as exc:  # Pinocchio raises ValueError/RuntimeError with its own message
        raise _err(opts.urdf, "Pinocchio", " ".join(str(exc).split())) from None
    if isinstance(full, tuple):
        full = full[0]
    names = list(full.names)[2:]
    if opts.keep:
        kept = [n for n in names if _match(n, opts.keep)]
    else:
        kept = [n for n in names if not _match(n, opts.lock)]
    for n in names:
        if opts.keep and opts.lock and _match(n, opts.keep) and _match(n, opts.lock):
            raise _err(opts.urdf, f"joint {n!r}", "matches both --keep and --lock")
    for pattern in opts.keep:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
            raise _err(opts.urdf, f"--keep {pattern!r}", "matches no joint")
    for pattern in opts.lock:
        if not any(fnmatch.fnmatchcase(n, pattern) for n in names):
            raise _err(opts.urdf, f"--lock {pattern!r}", "matches no joint")
    locked = [n for n in names if n not in kept]
    q_ref = pin.neutral(full)
    for n in locked:
        j = full.getJointId(n)
        iq, nq = full.idx_qs[j], full.nqs[j]
        if nq == 1:
            lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
            q_ref[iq] = min(max(0.0, lo), hi) if lo <= hi else 0.0
    for n in kept:
        j = full.getJointId(n)
        if full.nqs[j] != 1 or full.nvs[j] != 1 or "Prismatic" in full.joints[j].shortname():
            raise _err(opts.urdf, f"joint {n!r}", "kept joints must be revolute with limits")
    lock_ids = [full.getJointId(n) for n in locked]
    reduced = pin.buildReducedModel(full, lock_ids, q_ref) if lock_ids else full.copy()
    if isinstance(reduced, tuple):
        reduced = reduced[0]
    return reduced, tuple(locked), full


def _legs(path: Path, model: pin.Model) -> dict[str, list[int]]:
    children: dict[int, list[int]] = {j: [] for j in range(model.njoints)}
    for j in range(2, model.njoints):
        children[int(model.parents[j])].append(j)
    chains: list[list[int]] = []
    for start in children[1]:
        chain = [start]
        while children[chain[-1]]:
            if len(children[chain[-1]]) != 1:
                raise _err(path, f"joint {model.names[chain[-1]]!r}", "a kept leg branches")
            chain.append(children[chain[-1]][0])
        chains.append(chain)
    if len(chains) != 2:
        raise _err(
            path,
            "kept joints",
            f"expected two legs from the base, got {len(chains)} chains: "
            f"{[[model.names[j] for j in c] for c in chains]}",
        )
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    ys = [float(data.oMi[c[-1]].translation[1]) for c in chains]
    if ys[0] * ys[1] >= 0:
        raise _err(
            path,
            "kept joints",
            f"the two chains end at y = {ys[0]:.3f} and {ys[1]:.3f} m: expected one leg on "
            "each side of the base",
        )
    left, right = (chains[0], chains[1]) if ys[0] > ys[1] else (chains[1], chains[0])
    return {"left": left, "right": right}


def _axis(model: pin.Model, j: int) -> NDArray[np.float64]:
    data = model.createData()
    pin.forwardKinematics(model, data, pin.neutral(model))
    s = np.asarray(data.joints[j].S).reshape(6)
    axis = s[3:6]
    if np.linalg.norm(s[0:3]) > 1e-12 or abs(np.linalg.norm(axis) - 1.0) > 1e-9:
        raise RobotError(f"joint {model.names[j]!r}: not a revolute joint")
    return axis


# ------------------------------------------------------------------------------------------
# standing keyframe


def _knee_index(path: Path, model: pin.Model, chain: list[int]) -> int:
    """The knee: the chain joint whose axis is along y with the largest upper limit travel."""
    best, best_span = -1, -1.0
    for j in chain[1:-1]:
        ax = _axis(model, j)
        if abs(ax[1]) > 0.9:
            iq = model.idx_qs[j]
            lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            span = max(hi, -lo)
            if abs(lo) < 0.2 or abs(hi) < 0.2:  # knees bend one way only
                span += 10.0
            if span > best_span:
                best, best_span = j, span
    if best < 0:
        raise _err(path, "legs", "no knee (a pitch joint between hip and ankle) found")
    return best


def _solve_stance(
    path: Path,
    model: pin.Model,
    legs: dict[str, list[int]],
    soles: dict[str, pin.SE3],
    knee_bend: float,
    spread: float,
) -> NDArray[np.float64]:
    """Pinocchio q with both soles flat on z = 0, knees at knee_bend, CoM over the soles."""
    data = model.createData()
    q0 = pin.neutral(model)
    pin.forwardKinematics(model, data, q0)
    y_target = {}
    for s in SIDES:
        y = float((data.oMi[legs[s][-1]] * soles[s]).translation[1])
        y_target[s] = y + math.copysign(spread, y)
    knees = {s: _knee_index(path, model, legs[s]) for s in SIDES}
    sign = {}
    for s in SIDES:
        iq = model.idx_qs[knees[s]]
        sign[s] = 1.0 if model.upperPositionLimit[iq] > -model.lowerPositionLimit[iq] else -1.0
    leg_q = np.array([model.idx_qs[j] for s in SIDES for j in legs[s]])

    # unknowns: base height h, sole x (shared), 12 leg joints
    def q_of(x: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q0.copy()
        q[2] = x[0]
        q[leg_q] = x[2:]
        return q

    def residual(x: NDArray[np.float64]) -> NDArray[np.float64]:
        q = q_of(x)
        pin.forwardKinematics(model, data, q)
        res = []
        for s in SIDES:
            m = data.oMi[legs[s][-1]] * soles[s]
            res.append(m.translation - np.array([x[1], y_target[s], 0.0]))
            res.append(pin.log3(m.rotation))
        bend = sum(sign[s] * q[model.idx_qs[knees[s]]] for s in SIDES) / 2
        res.append([bend - knee_bend])
        com = pin.centerOfMass(model, data, q)
        res.append([com[0] - x[1]])
        return np.concatenate([np.ravel(r) for r in res])

    x = np.zeros(2 + len(leg_q))
    pin.forwardKinematics(model, data, q0)
    x[0] = -min(float((data.oMi[legs[s][-1]] * soles[s]).translation[2]) for s in SIDES)
    for s in SIDES:  # start from a bent-knee guess: hip and ankle pitch share the knee angle
        iq = model.idx_qs[knees[s]]
        x[2 + list(leg_q).index(iq)] = sign[s] * knee_bend
    for _ in range(100):
        r = residual(x)
        if np.max(np.abs(r)) < _SOLVE_TOL:
            break
        jac = np.empty((r.size, x.size))
        eps = 1e-7
        for i in range(x.size):
            dx = np.zeros(x.size)
            dx[i] = eps
            jac[:, i] = (residual(x + dx) - residual(x - dx)) / (2 * eps)
        step = np.linalg.lstsq(jac, -r, rcond=None)[0]
        x = x + step
    r = residual(x)
    if np.max(np.abs(r)) > 1e-10:
        raise _err(path, "standing keyframe", f"not found (residual {np.max(np.abs(r)):.1e})")
    q = q_of(x)
    for j in range(2, model.njoints):
        iq = model.idx_qs[j]
        if not model.lowerPositionLimit[iq] <= q[iq] <= model.upperPositionLimit[iq]:
            raise _err(
                path,
                "standing keyframe",
                f"joint {model.names[j]!r} = {q[iq]:.3f} rad is out of range (try another "
                "--knee-bend)",
            )
    return q


# ------------------------------------------------------------------------------------------
# MJCF writing


def _num(x: float) -> str:
    x = float(x)
    if x == 0.0:
        return "0"
    text = repr(round(x, 12))
    return text[:-2] if text.endswith(".0") else text


def _vec(v: Sequence[float] | NDArray[np.float64]) -> str:
    return " ".join(_num(x) for x in v)


def _quat(r: NDArray[np.float64]) -> str | None:
    if np.allclose(r, np.eye(3), atol=1e-12):
        return None
    q = pin.Quaternion(r)
    q.normalize()
    return _vec([q.w, q.x, q.y, q.z])


def _pose_attrs(m: pin.SE3) -> str:
    out = f'pos="{_vec(m.translation)}"'
    quat = _quat(m.rotation)
    return out + (f' quat="{quat}"' if quat else "")


def _inertial(inertia: pin.Inertia) -> str:
    i = np.asarray(inertia.inertia)
    full = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    return (
        f'<inertial pos="{_vec(inertia.lever)}" mass="{_num(inertia.mass)}" '
        f'fullinertia="{_vec(full)}"/>'
    )


def _geom_xml(name: str, p: _Prim, cls: str | None, rgba: str | None = None) -> str:
    size = _vec(p.size)
    attrs = f'name="{name}" type="{p.kind}" size="{size}" {_pose_attrs(p.pose)}'
    if cls:
        attrs += f' class="{cls}"'
    if rgba:
        attrs += f' rgba="{rgba}"'
    return f"<geom {attrs}/>"


# ------------------------------------------------------------------------------------------
# the import


def import_urdf(opts: ImportOptions) -> ImportReport:
    """Convert `opts.urdf` into the robot folder `opts.out` (created or overwritten)."""
    path = opts.urdf
    if not path.is_file():
        raise _err(path, "URDF", "file not found")
    checks = (
        ("--knee-bend", opts.knee_bend, 0.0 < opts.knee_bend < math.pi, "in (0, pi) rad"),
        ("--foot-thickness", opts.foot_thickness, opts.foot_thickness > 0.0, "> 0 m"),
        ("--foot-spread", opts.foot_spread, math.isfinite(opts.foot_spread), "finite"),
        ("--armature", opts.armature, opts.armature >= 0.0, ">= 0 kg m^2"),
        ("--damping", opts.damping, opts.damping is None or opts.damping >= 0.0, ">= 0"),
    )
    for flag, value, ok, need in checks:
        if not ok:
            raise _err(path, flag, f"must be {need}, got {value!r}")
    packages = {name: Path(folder) for name, folder in opts.package_dirs}
    urdf = _read_urdf(path)
    model, locked, _full = _reduce(opts, urdf)
    legs = _legs(path, model)
    joint_side = {j: s for s in SIDES for j in legs[s]}
    order = [j for j in range(2, model.njoints)]
    names = [model.names[j] for j in order]
    used = set(urdf.child_of_joint.values()) | set(urdf.child_of_joint) | {urdf.base}

    # every URDF link's collision geometry, in the frame of the reduced body that carries it;
    # leg bodies' mesh boxes end at the next leg joint
    segment = {
        j: np.asarray(model.jointPlacements[c].translation)
        for s in SIDES
        for j, c in zip(legs[s][:-1], legs[s][1:], strict=True)
    }
    prims: dict[int, list[_Prim]] = {j: [] for j in range(1, model.njoints)}
    for link, elements in urdf.collisions.items():
        if not elements or not model.existFrame(link, pin.FrameType.BODY):
            continue
        frame = model.frames[model.getFrameId(link, pin.FrameType.BODY)]
        j = int(frame.parentJoint)
        prims[j].extend(
            _primitives(path, link, elements, frame.placement, packages, segment.get(j))
        )

    # feet: one box under the lowest contact points of each foot's collision geometry
    feet: dict[str, dict[str, object]] = {}
    for s in SIDES:
        j = legs[s][-1]
        link = urdf.child_of_joint[model.names[j]]
        if not prims[j]:
            raise _err(path, f"link {link!r}", f"the {s} foot has no collision geometry")
        contacts = np.vstack([p.contact_points() for p in prims[j]])
        z0 = float(contacts[:, 2].min())
        low = contacts[np.abs(contacts[:, 2] - z0) < 0.005]
        lo, hi = low[:, :2].min(axis=0), low[:, :2].max(axis=0)
        if np.any(hi - lo < 0.02):
            raise _err(path, f"link {link!r}", f"foot footprint {hi - lo} m is too small")
        half = np.array([(hi - lo)[0] / 2, (hi - lo)[1] / 2, opts.foot_thickness / 2])
        centre = np.array([(lo + hi)[0] / 2, (lo + hi)[1] / 2, z0 + half[2]])
        prims[j] = [_Prim("box", half, pin.SE3(np.eye(3), centre))]
        feet[s] = {
            "body": link,
            "sole": pin.SE3(np.eye(3), np.array([centre[0], centre[1], z0])),
            "half": half,
        }
        for nm in (f"{s}_foot", f"{s}_sole"):
            if nm in used:
                raise _err(path, nm, _NAME_TAKEN.format(nm))

    q_stand = _solve_stance(
        path, model, legs, {s: feet[s]["sole"] for s in SIDES}, opts.knee_bend, opts.foot_spread
    )  # type: ignore[arg-type]
    data = model.createData()
    pin.forwardKinematics(model, data, q_stand)
    base_m = data.oMi[1]
    hips: dict[str, NDArray[np.float64]] = {}
    for s in SIDES:
        sole_w = data.oMi[legs[s][-1]] * feet[s]["sole"]  # type: ignore[operator]
        first = base_m.inverse() * data.oMi[legs[s][0]]
        hip_b = base_m.inverse().act(sole_w.translation)
        hips[s] = np.array([hip_b[0], hip_b[1], first.translation[2]])

    # ---------------------------------------------------------------- robot.xml
    name = opts.name or opts.out.name
    damping = [
        float(opts.damping if opts.damping is not None else model.damping[model.idx_vs[j]])
        for j in order
    ]
    lines: list[str] = []
    w = lines.append
    w("<!--")
    w(f"  {name}: generated by `cfmpc import-urdf` from {path.name}; see {SOURCE_NAME}.")
    w("  Do not edit by hand: regenerate with the command in SOURCE.md. Units: m, kg, rad, N m, s.")
    w(f"  Kept joints: {len(order)} (legs); locked at their nominal value: {len(locked)}, their")
    w("  bodies' inertia merged into the parent. Collision geometry is primitive (boxes from mesh")
    w("  extents, foot boxes from the foot's lowest contact points).")
    w("-->")
    w(f'<mujoco model="{name}">')
    w('  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>')
    w('  <option timestep="0.001" gravity="0 0 -9.81" integrator="implicitfast"/>')
    w("  <default>")
    w('    <joint type="hinge" limited="true" actuatorfrclimited="true"/>')
    w('    <motor ctrllimited="true" gear="1"/>')
    w('    <geom contype="8" conaffinity="1" friction="1.0 0.02 0.0001" rgba="0.55 0.6 0.65 1"/>')
    w('    <site group="3" size="0.005"/>')
    w("    <!-- legs collide with the floor and the other leg, not with themselves -->")
    w('    <default class="left_leg"><geom contype="2" conaffinity="5" rgba="0.25 0.45 0.7 1"/>')
    w("    </default>")
    w('    <default class="right_leg"><geom contype="4" conaffinity="3" rgba="0.7 0.35 0.25 1"/>')
    w("    </default>")
    w("  </default>")
    w("  <worldbody>")

    def body_lines(j: int, indent: str) -> None:
        link = urdf.base if j == 1 else urdf.child_of_joint[model.names[j]]
        side = joint_side.get(j)
        cls = f"{side}_leg" if side else None
        if j == 1:
            w(f'{indent}<body name="{link}" pos="{_vec(q_stand[0:3])}">')
            w(f'{indent}  <freejoint name="root"/>')
        else:
            w(f'{indent}<body name="{link}" {_pose_attrs(model.jointPlacements[j])}>')
        w(f"{indent}  {_inertial(model.inertias[j])}")
        if j > 1:
            jn = model.names[j]
            iv, iq = model.idx_vs[j], model.idx_qs[j]
            eff = float(model.effortLimit[iv])
            if not eff > 0:
                raise _err(path, f"joint {jn!r}", "needs a positive effort limit (torque)")
            lo, hi = model.lowerPositionLimit[iq], model.upperPositionLimit[iq]
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise _err(path, f"joint {jn!r}", "needs finite position limits")
            w(
                f'{indent}  <joint name="{jn}" axis="{_vec(_axis(model, j))}" '
                f'range="{_num(lo)} {_num(hi)}" actuatorfrcrange="{_num(-eff)} {_num(eff)}" '
                f'armature="{_num(opts.armature)}" damping="{_num(damping[order.index(j)])}"/>'
            )
        for k, p in enumerate(prims[j]):
            foot = side is not None and j == legs[side][-1]
            gname = f"{side}_foot" if foot else f"{link}_{k}"
            w(f"{indent}  {_geom_xml(gname, p, cls)}")
        if j == 1:
            for s in SIDES:
                w(f'{indent}  <site name="{s}_hip" pos="{_vec(hips[s])}"/>')
        if side is not None and j == legs[side][-1]:
            sole = feet[side]["sole"].translation  # type: ignore[union-attr]
            a, b = feet[side]["half"][0], feet[side]["half"][1]  # type: ignore[index]
            w(f'{indent}  <site name="{side}_sole" pos="{_vec(sole)}"/>')
            for tag, sx, sy in (("fl", 1, 1), ("fr", 1, -1), ("rr", -1, -1), ("rl", -1, 1)):
                pos = sole + np.array([sx * a, sy * b, 0.0])
                w(f'{indent}  <site name="{side}_sole_{tag}" pos="{_vec(pos)}"/>')
        for c in range(2, model.njoints):
            if model.parents[c] == j:
                body_lines(c, indent + "  ")
        w(f"{indent}</body>")

    body_lines(1, "    ")
    w("  </worldbody>")
    w("  <actuator>")
    for j in order:
        jn = model.names[j]
        eff = float(model.effortLimit[model.idx_vs[j]])
        w(f'    <motor name="{jn}" joint="{jn}" ctrlrange="{_num(-eff)} {_num(eff)}"/>')
    w("  </actuator>")
    w("  <keyframe>")
    qpos = np.concatenate([q_stand[0:3], [q_stand[6]], q_stand[3:6], q_stand[7:]])
    w(f'    <key name="stand" qpos="{_vec(qpos)}"/>')
    w("  </keyframe>")
    w("</mujoco>")

    # ---------------------------------------------------------------- robot.toml
    t: list[str] = []
    a = t.append
    a(f"# {name}: cfmpc's description of robot.xml, generated by `cfmpc import-urdf` from")
    a(f"# {path.name} (see {SOURCE_NAME}). Masses, inertias, ranges, torque limits, foot size and")
    a("# the standing posture live in robot.xml. Hand-tuned run settings ([config] tables) go")
    a("# after the run-configuration marker at the end; re-running the import keeps them.")
    a("")
    a(f'base = "{urdf.base}"')
    a('nominal_posture = "stand"')
    a("")
    a("# Every hinge joint, in MJCF (= Pinocchio) order.")
    a("joints = [")
    for nm in names:
        a(f'    "{nm}",')
    a("]")
    a("")
    a("[joint_max_velocity]        # rad/s, the URDF's <limit velocity>")
    for j in order:
        vel = float(model.velocityLimit[model.idx_vs[j]])
        if not (math.isfinite(vel) and vel > 0):
            raise _err(path, f"joint {model.names[j]!r}", "needs a positive velocity limit")
        a(f"{model.names[j]} = {_num(vel)}")
    for s in SIDES:
        a("")
        a(f"[sides.{s}]")
        a(f'foot = "{feet[s]["body"]}"')
        a(f'foot_geom = "{s}_foot"')
        a(f'sole = "{s}_sole"')
        a(f'corners = ["{s}_sole_fl", "{s}_sole_fr", "{s}_sole_rr", "{s}_sole_rl"]')
        a(f'hip = "{s}_hip"')

    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    (out / XML_NAME).write_text("\n".join(lines) + "\n")
    toml_path = out / TOML_NAME
    tuning = _existing_config(toml_path)
    (out / TOML_NAME).write_text("\n".join(t) + "\n" + tuning)
    (out / SOURCE_NAME).write_text(_source_md(opts, name, names, locked))
    half = feet["left"]["half"]
    return ImportReport(
        folder=out,
        joints=tuple(names),
        locked=locked,
        mass=float(sum(model.inertias[j].mass for j in range(model.njoints))),
        base_height=float(q_stand[2]),
        foot_size=(float(2 * half[0]), float(2 * half[1])),  # type: ignore[index]
        keyframe=tuple(float(x) for x in qpos),
    )


_CONFIG_MARK = "# ---- run configuration for this robot"


def _existing_config(toml_path: Path) -> str:
    """The hand-written tail of an existing robot.toml (from the config marker on), if any."""
    if not toml_path.is_file():
        return ""
    text = toml_path.read_text()
    i = text.find(_CONFIG_MARK)
    return "\n" + text[i:] if i >= 0 else ""


def _source_md(opts: ImportOptions, name: str, joints: list[str], locked: tuple[str, ...]) -> str:
    lines = [
        f"# {name}: source",
        "",
        f"Generated by `cfmpc import-urdf` from `{opts.urdf.name}`.",
        "",
        "Source:",
        "",
        opts.source.strip() or "(not stated)",
        "",
        "Changes made by the import: the joints below are locked at their nominal value (0, or the",
        "nearest limit) and the inertia of the bodies they carry is merged into the parent body;",
        "a free joint replaces the base; collision geometry is replaced by primitives (mesh ->",
        "box of its extents, on a leg cut at the next joint; each foot -> one box under its",
        "lowest contact points); a standing keyframe, sole/corner/hip sites and torque motors",
        "are added.",
        "",
        "Regenerate (robot.toml keeps everything from its run-configuration marker on):",
        "",
        "```",
        opts.command.strip() or "cfmpc import-urdf ...",
        "```",
        "",
        f"Kept joints ({len(joints)}): " + ", ".join(f"`{j}`" for j in joints),
        "",
        f"Locked joints ({len(locked)}): " + (", ".join(f"`{j}`" for j in locked) or "none"),
        "",
    ]
    return "\n".join(lines)
