"""`cfmpc check-robot`, `cfmpc robots`, `cfmpc import-urdf`."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Mapping
from pathlib import Path

from cfmpc.cli.common import positive_int, usage_error
from cfmpc.errors import CfmpcError

__all__ = [
    "add_check_robot",
    "cmd_check_robot",
    "add_robots",
    "cmd_robots",
    "add_import_urdf",
    "cmd_import_urdf",
]

#: Largest accepted disagreement between MuJoCo, Pinocchio and CasADi (check-robot).
TOL = 1e-9


# ---------------------------------------------------------------------------------------------
# check-robot



def add_check_robot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check-robot",
        help="load a robot, print its figures and check MuJoCo against Pinocchio",
        description="Load a robot folder (robot.xml + robot.toml), print its figures and the "
        "worst disagreement between MuJoCo, Pinocchio and the CasADi kinematics over seeded "
        f"random states. Exit 1 if any exceeds {TOL:g}, 2 if the robot is malformed.",
    )
    p.add_argument(
        "robot",
        nargs="?",
        default=None,
        help="bundled robot name or robot folder path (with a '/'); default: sim.robot of the "
        "default config",
    )
    p.add_argument("--samples", type=positive_int, default=20, help="random states (default: 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.set_defaults(func=cmd_check_robot)


def _verdict(err: float, tol: float) -> str:
    return "ok" if err <= tol else f"FAIL (> {tol:g})"


def _print_errors(title: str, errors: Mapping[str, float], tol: float) -> bool:
    print(title)
    ok = True
    width = max(len(k) for k in errors)
    for key, err in errors.items():
        print(f"  {key:<{width}}  {err:9.2e}  {_verdict(err, tol)}")
        ok = ok and err <= tol
    return ok


def cmd_check_robot(args: argparse.Namespace) -> int:
    """`cfmpc check-robot [ROBOT]`: figures and model agreement; exit 0 / 1 (mismatch) / 2."""
    prog = "cfmpc check-robot"
    try:
        if args.robot is None:
            from cfmpc.config import default_robot

            args.robot = default_robot()
        return _check_robot(args.robot, args.samples, args.seed)
    except CfmpcError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # never a traceback for a malformed robot
        if os.environ.get("CFMPC_TRACEBACK"):
            raise
        print(
            f"{prog}: error: {args.robot}: internal error: {type(exc).__name__}: {exc} "
            "(set CFMPC_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 2


def _check_robot(name: str, samples: int, seed: int) -> int:

    from cfmpc.robot import load_robot
    from cfmpc.robot.check import compare_with_mujoco, robot_figures

    robot = load_robot(name)
    fig = robot_figures(robot)
    desc = robot.desc
    print(f"robot {robot.name}: {desc.folder.resolve()}")
    print(f"  DoF: nq {robot.nq}, nv {robot.nv}, {robot.nj} joints, {robot.nu} actuators")
    print(f"  mass: {fig.mass:.3f} kg")
    print(f"  height: {fig.height:.4f} m (in {desc.nominal_posture!r})")
    print(f"  standing base height: {fig.base_height:.4f} m")
    for s in robot.sides:
        length, width = robot.foot_size[s]
        x, y, z = fig.sole_in_base[s]
        print(
            f"  {s} foot: {length:.3f} x {width:.3f} m, friction {robot.foot_friction[s]:g}; "
            f"sole at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m in the base frame"
        )
    print(
        f"  {desc.nominal_posture!r}: soles at |z| <= {fig.sole_height_error:.1e} m, "
        f"tilt <= {fig.sole_tilt_error:.1e} rad; CoM {fig.com_margin:.3f} m inside the "
        "support box"
    )
    print("  joint         range [rad]        torque [N m]  velocity [rad/s]  armature  damping")
    for j, jn in enumerate(robot.joint_names):
        print(
            f"    {jn:<18} [{robot.q_min[j]:+.2f}, {robot.q_max[j]:+.2f}]  "
            f"[{robot.tau_min[j]:+5.0f}, {robot.tau_max[j]:+4.0f}]  {robot.v_max[j]:6.1f}"
            f"  {robot.armature[6 + j]:8.3f}  {robot.damping[6 + j]:7.2f}"
        )

    ok = fig.sole_height_error <= 1e-6 and fig.sole_tilt_error <= 1e-6 and fig.com_margin > 0
    if not ok:
        print(
            f"  FAIL: {desc.nominal_posture!r} must have both soles flat on z = 0 and the "
            "CoM above the support box"
        )
    errors = compare_with_mujoco(robot, samples, seed)
    ok &= _print_errors(
        f"MuJoCo vs Pinocchio, worst abs error over {samples} random states (seed {seed}):",
        errors,
        TOL,
    )
    from cfmpc.kinematics import max_error_vs_pinocchio

    ok &= _print_errors(
        f"CasADi vs Pinocchio kinematics, worst abs error ({samples} states):",
        max_error_vs_pinocchio(robot, samples, seed),
        TOL,
    )
    print("result: " + ("OK" if ok else "FAIL"))
    return 0 if ok else 1


# ---------------------------------------------------------------------------------------------
# robots


def add_robots(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the installed robots: name, DoF, mass, height",
        description="Load every robot shipped with cfmpc and print its name, joints (DoF), "
        "mass (kg), standing height and base height (m), and folder. Exit 2 if one is "
        "malformed.",
    )
    p.set_defaults(func=cmd_robots)


def cmd_robots(args: argparse.Namespace) -> int:
    """`cfmpc robots`: one line per bundled robot; exit 0, or 2 with one line for a bad one."""
    from cfmpc.robot import bundled_robots, load_robot, robots_dir
    from cfmpc.robot.check import robot_figures

    try:
        names = bundled_robots()
        print(f"robots in {robots_dir()}:")
        print(f"  {'name':<10} {'DoF':>4} {'nv':>4} {'mass kg':>8} {'height m':>9} {'base m':>7}")
        for name in names:
            robot = load_robot(name)
            fig = robot_figures(robot)
            print(
                f"  {name:<10} {robot.nj:>4} {robot.nv:>4} {fig.mass:>8.2f} "
                f"{fig.height:>9.3f} {fig.base_height:>7.3f}"
            )
    except CfmpcError as exc:
        return usage_error("cfmpc robots", exc)
    return 0


# ---------------------------------------------------------------------------------------------
# import-urdf


def add_import_urdf(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import-urdf",
        help="turn a URDF biped into a cfmpc robot folder (robot.xml, robot.toml, SOURCE.md)",
        description="Lock every joint but the legs at its nominal value (merging the inertia of "
        "what they carry into the parent), write an MJCF with explicit inertials, a free-joint "
        "base, torque motors from the URDF effort, primitive collision geometry, box feet with "
        "sole and corner sites and a solved standing keyframe, and a robot.toml. Exit 0, or 2 "
        "with one line naming the file and item at fault. Patterns are shell-style.",
    )
    p.add_argument("urdf", help="URDF file, or DIST::FILE: a file of an installed distribution")
    p.add_argument("--out", required=True, metavar="DIR", help="robot folder to write")
    p.add_argument("--keep", nargs="+", default=[], metavar="JOINT",
                   help="joints (patterns) to keep: the 12 leg joints; all others are locked")
    p.add_argument("--lock", nargs="+", default=[], metavar="JOINT",
                   help="joints (patterns) to lock (when --keep is not given)")
    p.add_argument("--knee-bend", type=float, default=0.6,
                   help="mean knee angle of the standing keyframe (rad, default 0.6)")
    p.add_argument("--foot-spread", type=float, default=0.0,
                   help="standing soles this much further out than with straight legs (m)")
    p.add_argument("--foot-thickness", type=float, default=0.02,
                   help="height of the foot boxes (m, default 0.02)")
    p.add_argument("--armature", type=float, default=0.0,
                   help="rotor inertia of every kept joint (kg m^2, default 0)")
    p.add_argument("--damping", type=float, default=None,
                   help="joint damping (N m s/rad; default: the URDF's <dynamics damping>)")
    p.add_argument("--package-dir", action="append", default=[], metavar="NAME=DIR",
                   help="folder of a package:// name (default: a parent folder of that name)")
    p.add_argument("--note", default="", help="extra provenance note for SOURCE.md (markdown)")
    p.set_defaults(func=cmd_import_urdf)


def cmd_import_urdf(args: argparse.Namespace) -> int:
    """`cfmpc import-urdf URDF --out DIR [...]`: exit 0, or 2 with one line for bad input."""
    import shlex

    from cfmpc.robot.urdf import ImportOptions, import_urdf, resolve_urdf

    prog = "cfmpc import-urdf"
    try:
        packages = []
        for item in args.package_dir:
            pkg, sep, folder = item.partition("=")
            if not sep or not pkg:
                raise CfmpcError(f"--package-dir: expected NAME=DIR, got {item!r}")
            packages.append((pkg, Path(folder)))
        command = "cfmpc " + " ".join(shlex.quote(a) for a in args.argv)
        urdf, provenance = resolve_urdf(args.urdf)
        if args.note:
            provenance += "\n- Note: " + args.note
        opts = ImportOptions(
            urdf=urdf,
            out=Path(args.out),
            keep=tuple(args.keep),
            lock=tuple(args.lock),
            knee_bend=args.knee_bend,
            foot_spread=args.foot_spread,
            foot_thickness=args.foot_thickness,
            armature=args.armature,
            damping=args.damping,
            package_dirs=tuple(packages),
            source=provenance,
            command=command,
        )
        report = import_urdf(opts)
    except CfmpcError as exc:
        return usage_error(prog, exc)
    length, width = report.foot_size
    print(
        f"{prog}: wrote {report.folder}: {len(report.joints)} joints, {len(report.locked)} "
        f"locked, {report.mass:.3f} kg, standing base height {report.base_height:.4f} m, feet "
        f"{length:.3f} x {width:.3f} m"
    )
    print(f"  check it with: cfmpc check-robot {report.folder}")
    return 0
