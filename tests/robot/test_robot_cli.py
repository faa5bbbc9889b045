"""`cfmpc check-robot`: exit 0 on heron, one error line and exit 2 on a broken robot."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest

from cfmpc.cli import main
from cfmpc.robot import robots_dir


def test_check_robot_heron(capsys):
    assert main(["check-robot", "heron", "--samples", "5"]) == 0
    out = capsys.readouterr().out
    for text in (
        "mass: 22.000 kg",
        "standing base height",
        "left foot: 0.200 x 0.090 m",
        "forward_dynamics",
        "result: OK",
    ):
        assert text in out
    assert "CasADi vs Pinocchio kinematics, worst abs error (5 states):" in out
    assert "not available" not in out


def test_check_robot_default_is_heron(capsys):
    assert main(["check-robot", "--samples", "2"]) == 0
    assert "robot heron" in capsys.readouterr().out


def test_no_command_is_usage_error(capsys):
    assert main([]) == 2


@pytest.fixture
def broken(tmp_path):
    folder = tmp_path / "bad"
    shutil.copytree(robots_dir() / "heron", folder)
    toml = folder / "robot.toml"
    toml.write_text(toml.read_text().replace('sole = "left_sole"', 'sole = "left_heel"'))
    return folder


def test_check_robot_broken_one_line_exit_2(broken, capsys):
    assert main(["check-robot", str(broken)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert lines == [
        f"cfmpc check-robot: error: {broken / 'robot.toml'}: sides.left.sole: "
        "site 'left_heel' not found in robot.xml"
    ]
    assert cap.out == ""


def test_check_robot_broken_subprocess_no_traceback(broken):
    res = subprocess.run(
        [sys.executable, "-m", "cfmpc", "check-robot", str(broken)],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert res.returncode == 2
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert res.stderr.startswith("cfmpc check-robot: error: ")


def test_check_robot_missing_robot(capsys):
    assert main(["check-robot", "nonexistent_robot"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cfmpc check-robot: error: ") and "nonexistent_robot" in err


@pytest.mark.parametrize(
    ("name", "mass", "feet"),
    [("g1", "33.341 kg", "0.170 x 0.060 m"), ("talos", "90.272 kg", "0.210 x 0.130 m")],
)
def test_check_robot_imported(name, mass, feet, capsys):
    assert main(["check-robot", name, "--samples", "5"]) == 0
    out = capsys.readouterr().out
    assert f"mass: {mass}" in out and f"left foot: {feet}" in out and "result: OK" in out


def test_robots_lists_every_bundled_robot(capsys):
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()
    rows = {ln.split()[0]: ln.split()[1:] for ln in lines[2:]}
    assert set(rows) >= {"heron", "g1", "talos"}
    assert rows["heron"][:3] == ["12", "18", "22.00"]
    assert rows["g1"][:3] == ["12", "18", "33.34"]
    assert rows["talos"][:3] == ["12", "18", "90.27"]
    assert 1.2 < float(rows["g1"][3]) < 1.4 and 1.6 < float(rows["talos"][3]) < 1.8
