"""The import itself: a URDF biped -> a cfmpc robot folder (the steps: :mod:`cfmpc.robot.urdf`)."""

from __future__ import annotations

import math
from pathlib import Path

from cfmpc.robot.conventions import pin_to_mj_qpos
from cfmpc.robot.description import SIDES, TOML_NAME, XML_NAME
from cfmpc.robot.urdf.common import SOURCE_NAME, ImportOptions, ImportReport, urdf_error
from cfmpc.robot.urdf.geometry import collision_prims, foot_boxes
from cfmpc.robot.urdf.keyframe import hip_sites, solve_stance
from cfmpc.robot.urdf.parse import read_urdf
from cfmpc.robot.urdf.structure import leg_chains, reduce_model
from cfmpc.robot.urdf.writer import Conversion, existing_config, robot_toml, robot_xml, source_md

__all__ = ["import_urdf"]


def _check_options(opts: ImportOptions) -> None:
    path = opts.urdf
    if not path.is_file():
        raise urdf_error(path, "URDF", "file not found")
    checks = (
        ("--knee-bend", opts.knee_bend, 0.0 < opts.knee_bend < math.pi, "in (0, pi) rad"),
        ("--foot-thickness", opts.foot_thickness, opts.foot_thickness > 0.0, "> 0 m"),
        ("--foot-spread", opts.foot_spread, math.isfinite(opts.foot_spread), "finite"),
        ("--armature", opts.armature, opts.armature >= 0.0, ">= 0 kg m^2"),
        ("--damping", opts.damping, opts.damping is None or opts.damping >= 0.0, ">= 0"),
    )
    for flag, value, ok, need in checks:
        if not ok:
            raise urdf_error(path, flag, f"must be {need}, got {value!r}")


def import_urdf(opts: ImportOptions) -> ImportReport:
    """Convert `opts.urdf` into the robot folder `opts.out` (created or overwritten)."""
    _check_options(opts)
    path = opts.urdf
    packages = {name: Path(folder) for name, folder in opts.package_dirs}
    urdf = read_urdf(path)
    model, locked = reduce_model(opts, urdf)
    legs = leg_chains(path, model)
    prims = collision_prims(path, urdf, model, legs, packages)
    feet = foot_boxes(path, urdf, model, legs, prims, opts.foot_thickness)
    soles = {s: feet[s].sole for s in SIDES}
    q_stand = solve_stance(path, model, legs, soles, opts.knee_bend, opts.foot_spread)
    hips = hip_sites(model, legs, soles, q_stand)
    c = Conversion(path, urdf, model, locked, legs, prims, feet, hips, q_stand)

    name = opts.name or opts.out.name
    names = [model.names[j] for j in c.order]
    out = opts.out
    out.mkdir(parents=True, exist_ok=True)
    (out / XML_NAME).write_text(robot_xml(c, opts, name))
    tuning = existing_config(out / TOML_NAME)
    (out / TOML_NAME).write_text(robot_toml(c, name) + tuning)
    (out / SOURCE_NAME).write_text(source_md(opts, name, names, locked))
    half = feet["left"].half
    return ImportReport(
        folder=out,
        joints=tuple(names),
        locked=locked,
        mass=float(sum(model.inertias[j].mass for j in range(model.njoints))),
        base_height=float(q_stand[2]),
        foot_size=(float(2 * half[0]), float(2 * half[1])),
        keyframe=tuple(float(x) for x in pin_to_mj_qpos(q_stand)),
    )
