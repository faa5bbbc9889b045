"""Turn a URDF biped into a cfmpc robot folder: robot.xml (MJCF), robot.toml and SOURCE.md.

    report = import_urdf(ImportOptions(urdf=path, out=Path("robots/g1"), keep=("*_hip_*", ...)))

Modules: parse.py (1), structure.py (2), geometry.py (4), keyframe.py (5), writer.py (3, 6),
importer.py (the steps in order), common.py (options, report, errors).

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

from cfmpc.robot.urdf.common import SOURCE_NAME, ImportOptions, ImportReport
from cfmpc.robot.urdf.importer import import_urdf
from cfmpc.robot.urdf.parse import resolve_urdf
from cfmpc.robot.urdf.writer import CONFIG_MARK

__all__ = ["ImportOptions", "ImportReport", "import_urdf", "resolve_urdf", "SOURCE_NAME",
           "CONFIG_MARK"]
