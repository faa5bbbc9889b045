"""A corpus of malformed robots, configs and command lines: each is one error line naming the
file (or flag) and the field, and exit code 2, through the command line.

Cases already asserted elsewhere are not repeated here: the loader messages of broken robot
folders (tests/robot/test_robot_errors.py: missing sole / corner site, hip frame, foot body,
inertial, joints, joint order, velocity limits, unknown keys) and of config files
(tests/test_config.py: unknown keys, wrong types, alpha * N, dt, NaN / inf; the checks across
sections in tests/test_config_checks.py); at the command line `walk` with an unknown config
key, --alpha 1.5, a missing config file, an unknown robot and a malformed --push
(tests/sim/test_sim_walk.py), `sweep` / `plot` errors
(tests/experiments/test_sweep_cli.py), `robustness` errors
(tests/experiments/test_robustness.py), `check-robot` of a broken folder
(tests/robot/test_robot_cli.py), `import-urdf` (tests/robot/test_urdf_import.py), `replay`
(tests/sim/test_sim_video.py) and `bench --log` (tests/experiments/test_bench.py). Every case
here fails before a run starts, so the corpus costs seconds.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import pytest

from cfmpc.cli import main
from cfmpc.robot import robots_dir


@dataclass(frozen=True)
class Case:
    """argv builder (gets a scratch folder), the file / flag the line must name (a path
    relative to the scratch folder, or literal text), and the field it must name."""

    name: str
    build: Callable[[Path], list[str]]
    where: str
    field: str


def _robot(tmp: Path, file: str, old: str, new: str) -> Path:
    folder = tmp / "heron_bad"
    shutil.copytree(robots_dir() / "heron", folder)
    p = folder / file
    text = p.read_text()
    assert old in text, old
    p.write_text(text.replace(old, new, 1))
    return folder


def robot_case(name: str, file: str, old: str, new: str, field: str,
               command: str = "check-robot", named: str | None = None) -> Case:
    def build(tmp: Path) -> list[str]:
        folder = _robot(tmp, file, old, new)
        if command == "check-robot":
            return ["check-robot", str(folder)]
        return ["walk", "--robot", str(folder), "--duration", "0.1", "--out",
                str(tmp / "out"), "--no-plots", "--quiet"]

    return Case(name, build, f"heron_bad/{named or file}", field)


def config_case(name: str, text: str, field: str, command: str = "walk") -> Case:
    def build(tmp: Path) -> list[str]:
        path = tmp / "bad.toml"
        path.write_text(text)
        if command == "walk":
            return ["walk", "--config", str(path), "--duration", "0.1", "--out",
                    str(tmp / "out"), "--no-plots", "--quiet"]
        if command == "sweep":
            return ["sweep", "alpha", "--config", str(path), "--out", str(tmp / "s"),
                    "--quiet", "--dry-run"]
        return ["robustness", "--config", str(path), "--out", str(tmp / "r"), "--dry-run"]

    return Case(name, build, "bad.toml", field)


def line_case(name: str, argv: Callable[[Path], list[str]], where: str, field: str) -> Case:
    return Case(name, argv, where, field)


def flag_case(name: str, flags: list[str], field: str) -> Case:
    """`walk` with ``flags``: the line names the command line and the dotted key."""
    return Case(name, lambda t: ["walk", *flags, "--out", str(t / "o"), "--quiet"],
                "command line", field)


#: The first bytes of a PNG image: not UTF-8 text.
BINARY = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(range(256))


def binary_case(name: str, command: str) -> Case:
    """A binary file where a TOML file is read: a config file (walk, sweep, robustness) or a
    robot's robot.toml (check-robot, walk --robot)."""
    def build(tmp: Path) -> list[str]:
        if command in ("check-robot", "walk --robot"):
            folder = _robot(tmp, "robot.toml", "base", "base")
            (folder / "robot.toml").write_bytes(BINARY)
            if command == "check-robot":
                return ["check-robot", str(folder)]
            return ["walk", "--robot", str(folder), "--out", str(tmp / "o"), "--quiet"]
        argv = config_case(name, "", "", command).build(tmp)  # writes an empty bad.toml
        (tmp / "bad.toml").write_bytes(BINARY)
        return argv

    named = "heron_bad/robot.toml" if command.startswith(("check", "walk --")) else "bad.toml"
    return Case(name, build, named, "not UTF-8 text")


def _no_robot_toml(tmp: Path) -> list[str]:
    folder = _robot(tmp, "robot.toml", "base", "base")
    (folder / "robot.toml").unlink()
    return ["walk", "--robot", str(folder), "--out", str(tmp / "o"), "--quiet"]


def _blocked(tmp: Path) -> Path:
    """A path below a regular file: no folder can be made there."""
    (tmp / "plainfile").write_text("x")
    return tmp / "plainfile" / "out"


def _foreign_csv(tmp: Path) -> list[str]:
    (tmp / "x.csv").write_text("a,b\n1,2\n")
    return ["plot", str(tmp / "x.csv")]


_INERTIAL = '<inertial pos="0 0 -0.10" mass="2.3" diaginertia="0.0186875 0.0186875 0.002875"/>'

CASES = [
    # ---- robots (robot.xml / robot.toml): the file and the element or key
    robot_case("zero mass", "robot.xml", 'mass="2.3"', 'mass="0"', "left_thigh"),
    robot_case("negative inertia", "robot.xml", _INERTIAL,
               _INERTIAL.replace("0.0186875 0.0186875", "-0.0186875 0.0186875"), "left_thigh"),
    robot_case("NaN mass", "robot.xml", 'mass="2.3"', 'mass="nan"', "left_thigh"),
    robot_case("torque limits disagree", "robot.xml", 'ctrlrange="-40 40"',
               'ctrlrange="-40 50"', "actuator 'left_hip_yaw'"),
    robot_case("missing keyframe", "robot.toml", 'nominal_posture = "stand"',
               'nominal_posture = "crouch"', "nominal_posture"),
    robot_case("robot.toml syntax", "robot.toml", 'base = "pelvis"', 'base = "pelvis',
               "invalid TOML"),
    robot_case("missing base key", "robot.toml", 'base = "pelvis"', "", "base"),
    robot_case("joints of the wrong type", "robot.toml", "joints = [", "joints = 3\nold = [",
               "joints"),
    robot_case("negative velocity limit", "robot.toml", "left_knee = 15.0", "left_knee = -1.0",
               "joint_max_velocity.left_knee"),
    robot_case("missing sole site, via walk", "robot.xml", '<site name="left_sole" ',
               '<site name="left_sol" ', "sides.left.sole", command="walk", named="robot.toml"),
    robot_case("zero mass, via walk", "robot.xml", 'mass="2.3"', 'mass="0"', "left_thigh",
               command="walk"),
    # ---- configs: the file and the dotted key
    config_case("NaN weight", "[cost.wb]\nbase_pose = { weight = [nan, 0, 50, 10, 10, 1] }\n",
                "cost.wb.base_pose.weight[0]"),
    config_case("negative dt", "[horizon]\ndt_wb = -0.02\n", "horizon.dt_wb"),
    config_case("alpha * N not an integer", "[horizon]\nn = 10\nalpha = 0.35\n",
                "horizon.alpha"),
    config_case("wrong type", '[horizon]\nn = "ten"\n', "horizon.n"),
    config_case("weight of the wrong length", "[cost.wb]\nbase_vel = { weight = [1, 2] }\n",
                "cost.wb.base_vel"),
    config_case("TOML syntax", "[horizon\nn = 10\n", "line 1"),
    config_case("TOML syntax, via sweep", "[horizon\nn = 10\n", "invalid TOML",
                command="sweep"),
    binary_case("binary config file", "walk"),
    binary_case("binary config file, via sweep", "sweep"),
    binary_case("binary config file, via robustness", "robustness"),
    binary_case("binary robot.toml", "check-robot"),
    binary_case("binary robot.toml, via walk", "walk --robot"),
    config_case("WB step below the physics step", "[horizon]\ndt_wb = 0.0005\n",
                "horizon.dt_wb"),
    config_case("command beyond the gait's reach", "[target]\nvx = 3.0\n", "target.vx"),
    config_case("unknown fallback", '[controller]\nfallback = "pray"\n', "controller.fallback"),
    config_case("zero failure budget", "[controller]\nmax_consecutive_failures = 0\n",
                "controller.max_consecutive_failures"),
    config_case("rate not a multiple of the step", "[controller]\nrate_hz = 70.0\n",
                "sim.timestep"),
    config_case("swing above h_max", "[gait]\nswing_height = 0.2\n", "gait.swing_height"),
    config_case("unknown robot", '[sim]\nrobot = "no_such_robot"\n', "sim.robot"),
    config_case("unknown section", "[simulation]\nduration = 1.0\n", "simulation"),
    config_case("zero duration, via sweep", "[sim]\nduration = 0.0\n", "sim.duration",
                command="sweep"),
    config_case("NaN weight, via robustness",
                "[cost.srb]\nfoot_vel = { weight = [nan] }\n", "cost.srb.foot_vel.weight[0]",
                command="robustness"),
    # ---- command lines: the flag and the value
    line_case("unwritable walk --out",
              lambda t: ["walk", "--duration", "0.1", "--out", str(_blocked(t)), "--quiet"],
              "plainfile/out", "--out"),
    line_case("unwritable walk --json",
              lambda t: ["walk", "--duration", "0.1", "--out", str(t / "o"), "--json",
                         str(_blocked(t) / "s.json"), "--quiet"], "plainfile/out", "--json"),
    line_case("unwritable sweep --out",
              lambda t: ["sweep", "alpha", "--out", str(_blocked(t)), "--quiet"],
              "plainfile/out", "--out"),
    line_case("push with a NaN force",
              lambda t: ["walk", "--push", "1,0.1,nan,0,0", "--out", str(t / "o")],
              "push", "force[0]"),
    line_case("push of negative duration",
              lambda t: ["walk", "--push", "1,-0.1,10,0,0", "--out", str(t / "o")],
              "push", "duration"),
    line_case("NaN velocity flag",
              lambda t: ["walk", "--vx", "nan", "--out", str(t / "o")], "command line",
              "target.vx"),
    line_case("zero rate flag",
              lambda t: ["walk", "--rate", "0", "--out", str(t / "o")], "command line",
              "controller.rate_hz"),
    flag_case("WB step below the physics step flag", ["--dt-wb", "1e-9"], "horizon.dt_wb"),
    flag_case("SRB step below the physics step flag", ["--dt-srb", "1e-5"], "horizon.dt_srb"),
    flag_case("forward command beyond the gait's reach", ["--vx", "5"], "target.vx"),
    flag_case("lateral command beyond the gait's reach", ["--vy", "-1"], "target.vy"),
    flag_case("yaw command beyond the gait's reach", ["--vx", "1", "--wz", "4"], "target.wz"),
    flag_case("negative duration flag", ["--duration", "-1"], "sim.duration"),
    flag_case("NaN duration flag", ["--duration", "nan"], "sim.duration"),
    flag_case("zero horizon flag", ["--n", "0"], "horizon.n"),
    flag_case("alpha above 1 flag", ["--alpha", "2"], "horizon.alpha"),
    flag_case("negative rate flag", ["--rate", "-100"], "controller.rate_hz"),
    flag_case("zero SQP iterations flag", ["--sqp-iters", "0"], "solver.max_iter"),
    line_case("command beyond the gait's reach, via sweep",
              lambda t: ["sweep", "alpha", "--vx", "5", "--out", str(t / "s"), "--quiet",
                         "--dry-run"], "paper.toml (overrides)", "target.vx"),
    line_case("robot folder without robot.toml", _no_robot_toml, "heron_bad/robot.toml",
              "file not found"),
    line_case("negative seed flag",
              lambda t: ["walk", "--seed", "-1", "--out", str(t / "o")], "command line",
              "sim.seed"),
    line_case("plot of a foreign file", lambda t: _foreign_csv(t), "x.csv", "params/config_hash"),
    line_case("plot of a missing log",
              lambda t: ["plot", str(t / "run" / "log.npz")], "run/log.npz", "not found"),
    line_case("replay with a bad --size",
              lambda t: ["replay", str(t / "run"), "--video", str(t / "v.gif"), "--size", "big"],
              "--size", "big"),
]


@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_malformed_input_is_one_line_naming_file_and_field_exit_2(case, tmp_path, capsys):
    argv = case.build(tmp_path)
    code = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2, err
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith(f"cfmpc {argv[0]}: error: "), line
    assert "Traceback" not in line
    where = case.where
    if "/" in where or where.endswith((".toml", ".xml", ".csv", ".npz")):
        where = str(tmp_path / where)
    assert where in line, line
    assert case.field in line, line


def test_the_corpus_is_large_enough():
    assert len(CASES) >= 25
