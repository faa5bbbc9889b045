"""`cfmpc import-urdf`: the bundled g1 and talos folders are reproduced byte for byte from
example-robot-data, their dynamics equal the full URDF model's with the locked joints at rest,
and bad input gives one line and exit 2."""

from __future__ import annotations

import importlib.metadata
import shlex
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from cfmpc.cli import main
from cfmpc.robot import load_robot, robots_dir
from cfmpc.robot.urdf import CONFIG_MARK, SOURCE_NAME, resolve_urdf

try:
    importlib.metadata.distribution("example-robot-data")
except importlib.metadata.PackageNotFoundError:  # pragma: no cover - `make setup` installs it
    pytest.skip("needs the optional extra: pip install 'cfmpc[import]'", allow_module_level=True)

IMPORTED = ("g1", "talos")


def _command(name: str) -> list[str]:
    """The import command recorded in robots/<name>/SOURCE.md, as argv (without `cfmpc`)."""
    text = (robots_dir() / name / SOURCE_NAME).read_text()
    line = text.split("```\n", 2)[1].strip()
    argv = shlex.split(line)
    assert argv[0] == "cfmpc" and argv[1] == "import-urdf"
    return argv[1:]


def _with_out(argv: list[str], out: Path) -> list[str]:
    i = argv.index("--out")
    return argv[: i + 1] + [str(out)] + argv[i + 2 :]


@pytest.mark.parametrize("name", IMPORTED)
def test_import_reproduces_the_bundled_folder(name, tmp_path, capsys):
    out = tmp_path / name
    assert main(_with_out(_command(name), out)) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    bundled = robots_dir() / name
    assert (out / "robot.xml").read_text() == (bundled / "robot.xml").read_text()
    head = (bundled / "robot.toml").read_text().split(CONFIG_MARK)[0]
    assert (out / "robot.toml").read_text() == head.rstrip("\n") + "\n"
    # SOURCE.md names the package, version and license
    source = (out / SOURCE_NAME).read_text()
    version = importlib.metadata.version("example-robot-data")
    assert f"`example-robot-data` {version}" in source and "license" in source.lower()


def test_regenerating_keeps_the_hand_written_config(tmp_path):
    out = tmp_path / "g1"
    argv = _with_out(_command("g1"), out)
    assert main(argv) == 0
    toml = out / "robot.toml"
    tail = f"\n{CONFIG_MARK} (test)\n[config.gait]\nswing_height = 0.05\n"
    toml.write_text(toml.read_text() + tail)
    assert main(argv) == 0
    assert "swing_height = 0.05" in toml.read_text()
    assert load_robot(out).desc.config["gait"]["swing_height"] == 0.05


@pytest.mark.parametrize("name", IMPORTED)
def test_dynamics_equal_the_full_urdf_with_locked_joints_at_rest(name):
    """M and n of the generated MJCF equal the kept rows/columns of the unreduced URDF model
    (locked joints at their nominal value, at rest): the inertia merge is exact."""
    robot = load_robot(name)
    argv = _command(name)
    urdf, _ = resolve_urdf(argv[1])
    full = pin.buildModelFromUrdf(str(urdf), pin.JointModelFreeFlyer())
    full = full[0] if isinstance(full, tuple) else full
    data = full.createData()
    kept_v = list(range(6)) + [full.idx_vs[full.getJointId(n)] for n in robot.joint_names]
    kept_q = list(range(7)) + [full.idx_qs[full.getJointId(n)] for n in robot.joint_names]
    assert abs(robot.mass - sum(i.mass for i in full.inertias)) < 1e-9
    armature = np.zeros(full.nv)
    armature[kept_v] = robot.armature
    full.armature = armature
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = pin.neutral(full)
        for n in full.names[2:]:
            iq = full.idx_qs[full.getJointId(n)]
            lo, hi = full.lowerPositionLimit[iq], full.upperPositionLimit[iq]
            q[iq] = min(max(0.0, lo), hi)
        q_red = robot.q_stand.copy()
        q_red[7:] = rng.uniform(robot.q_min, robot.q_max)
        quat = rng.normal(size=4)
        q_red[3:7] = quat / np.linalg.norm(quat)
        q[kept_q] = q_red
        v = np.zeros(full.nv)
        v_red = rng.normal(0.0, 1.0, robot.nv)
        v[kept_v] = v_red
        m_full = pin.crba(full, data, q)
        m_full = np.triu(m_full) + np.triu(m_full, 1).T
        n_full = pin.nonLinearEffects(full, data, q, v)
        terms = robot.whole_body_terms(q_red, v_red)
        assert np.abs(terms.M - m_full[np.ix_(kept_v, kept_v)]).max() < 1e-10
        assert np.abs(terms.n - n_full[kept_v]).max() < 1e-9


@pytest.mark.parametrize("name", IMPORTED)
def test_standing_keyframe_soles_flat_and_knees_bent(name):
    robot = load_robot(name)
    d = robot.make_mj_data()
    for s in robot.sides:
        sid = robot.mj_sole_site_ids[s]
        assert abs(d.site_xpos[sid, 2]) < 1e-9
        assert np.allclose(d.site_xmat[sid].reshape(3, 3), np.eye(3), atol=1e-9)
    assert d.ncon == 0 or all(  # only the feet touch the floor
        {int(c.geom1), int(c.geom2)} & set(robot.mj_foot_geom_ids.values()) for c in d.contact
    )
    knees = [i for i, n in enumerate(robot.joint_names) if "knee" in n or "_4_" in n]
    assert len(knees) == 2 and all(robot.q_stand[7 + i] > 0.3 for i in knees)


def test_bad_pattern_one_line_exit_2(capsys):
    argv = _command("g1")
    argv = argv[: argv.index("--keep") + 1] + ["nothing_*"] + ["--out", "/nonexistent/x"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--keep 'nothing_*': matches no joint" in err[0]
    assert "g1_29dof_rev_1_0.urdf" in err[0]


def test_one_leg_is_not_a_biped(tmp_path, capsys):
    argv = _command("g1")
    i = argv.index("--keep")
    one_leg = ["left_hip_*", "left_knee_joint", "left_ankle_*"]
    assert main(argv[: i + 1] + one_leg + ["--out", str(tmp_path / "x")]) == 2
    assert "expected two legs from the base, got 1 chains" in capsys.readouterr().err
    leg_and_arm = one_leg + ["left_shoulder_*", "left_elbow_joint", "left_wrist_*"]
    assert main(argv[: i + 1] + leg_and_arm + ["--out", str(tmp_path / "x")]) == 2
    assert "expected one leg on each side of the base" in capsys.readouterr().err


def test_missing_distribution_names_the_extra(capsys):
    assert main(["import-urdf", "no-such-dist::a.urdf", "--out", "x"]) == 2
    assert "pip install 'cfmpc[import]'" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("flag", "value"), [("--knee-bend", "-0.2"), ("--foot-thickness", "0"), ("--armature", "-1")]
)
def test_bad_option_one_line_exit_2(flag, value, tmp_path, capsys):
    argv = _with_out(_command("g1"), tmp_path / "x") + [flag, value]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"{flag}: must be" in err[0]
    assert not (tmp_path / "x").exists()
