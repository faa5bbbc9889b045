"""Cross-section checks of a run configuration that a single field cannot make: the horizon's
steps against the physics step, the command against the gait's reach, and TOML files that
cannot be read at all (through every reader: config files and robot.toml)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from cfmpc.config import Config, load_config
from cfmpc.configlib import read_toml
from cfmpc.errors import ConfigError, RobotError
from cfmpc.robot import bundled_robots, parse_description, robots_dir

# ---------------------------------------------------------------- reading TOML files


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"\x89PNG\r\n\x1a\n\x00\x00", "not UTF-8 text (byte 0x89 at offset 0)"),
        ("[horizon]\nn = 10\n".encode("utf-16"), "not UTF-8 text (byte 0xff at offset 0)"),
        (b"[horizon\n", "invalid TOML: "),
        (b"a = 1\na = 2\n", "invalid TOML: "),
    ],
)
def test_unreadable_toml_is_one_line_naming_the_file(tmp_path: Path, content: bytes,
                                                     message: str) -> None:
    path = tmp_path / "x.toml"
    path.write_bytes(content)
    for error in (ConfigError, RobotError):
        with pytest.raises(error) as info:
            read_toml(path, error)
        text = str(info.value)
        assert text.startswith(f"{path}: {message}") and "\n" not in text, text
    with pytest.raises(ConfigError, match=rf"^{path}: {message[:12]}"):
        load_config(path)


def test_read_toml_file_errors_and_byte_order_mark(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=rf"^{tmp_path / 'none.toml'}: file not found$"):
        read_toml(tmp_path / "none.toml")
    with pytest.raises(ConfigError, match=rf"^{tmp_path}: cannot read: "):
        read_toml(tmp_path)
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf[horizon]\nn = 12\n")
    assert read_toml(bom) == {"horizon": {"n": 12}}
    assert load_config(bom).horizon.n == 12


def test_binary_robot_toml_is_a_robot_error_naming_it(tmp_path: Path) -> None:
    folder = tmp_path / "heron_bin"
    shutil.copytree(robots_dir() / "heron", folder)
    (folder / "robot.toml").write_bytes(b"\x00\xff" * 64)
    with pytest.raises(RobotError, match=rf"^{folder / 'robot.toml'}: not UTF-8 text"):
        parse_description(folder)
    with pytest.raises(ConfigError, match=r"sim\.robot = .*robot\.toml: not UTF-8 text"):
        load_config(overrides={"sim.robot": str(folder)})


# ---------------------------------------------------------------- horizon steps


@pytest.mark.parametrize(
    ("overrides", "key"),
    [
        ({"horizon.dt_wb": 1e-9}, "horizon.dt_wb"),
        ({"horizon.dt_wb": 0.0009}, "horizon.dt_wb"),
        ({"horizon.dt_srb": 1e-4}, "horizon.dt_srb"),
        ({"sim.timestep": 0.005, "horizon.dt_wb": 0.004}, "horizon.dt_wb"),
    ],
)
def test_a_horizon_step_below_the_physics_step_is_an_error(overrides: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=rf"^overrides: {key}: .* shorter than the physics "
                                          r"step sim\.timestep"):
        Config().replace_dotted(overrides)


def test_horizon_steps_the_loop_can_use() -> None:
    cfg = Config()
    assert cfg.replace_dotted({"horizon.dt_wb": cfg.sim.timestep}).horizon.dt_wb == 0.001
    # neither a multiple of the physics step nor of the control period is needed
    assert cfg.replace_dotted({"horizon.dt_wb": 0.0155}).horizon.dt_wb == 0.0155
    # alpha = 1 has no SRB stage: its dt_srb is not used
    wb_only = cfg.replace_dotted({"horizon.alpha": 1.0, "horizon.dt_srb": 1e-6})
    assert wb_only.horizon.n_srb == 0


# ---------------------------------------------------------------- the command and the gait


@pytest.mark.parametrize(
    ("target", "key", "reachable"),
    [
        ({"vx": 5.0}, "target.vx", "target.vx in [-1.2, 1.2] m/s"),
        ({"vx": -1.3}, "target.vx", "target.vx in [-1.2, 1.2] m/s"),
        ({"vx": 0.0, "vy": 0.5}, "target.vy", "target.vy in [-0.44, 0.44] m/s"),
        ({"vx": 0.0, "wz": 20.0}, "target.wz", "target.wz in [-8.57, 8.57] rad/s"),
        ({"vx": 1.0, "wz": 3.0}, "target.wz", "target.wz in [-1.43, 1.43] rad/s"),
    ],
)
def test_a_command_beyond_the_gaits_reach_names_the_component(
    target: dict, key: str, reachable: str
) -> None:
    over = {f"target.{k}": v for k, v in target.items()}
    with pytest.raises(ConfigError) as info:
        Config().replace_dotted(over)
    text = str(info.value)
    assert text.startswith(f"overrides: {key}: ") and "beyond the gait's reach" in text, text
    assert reachable in text, text


def test_the_reach_bound_follows_the_gait_and_the_boxes() -> None:
    cfg = Config()
    # x extent 0.6 m, stance 0.5 s: 1.2 m/s is reachable, a shorter stance reaches further
    assert cfg.replace_dotted({"target.vx": 1.2}).target.vx == 1.2
    faster = cfg.replace_dotted({"gait.stance_time": 0.4, "gait.double_support_time": 0.08,
                                 "target.vx": 1.4})
    assert faster.target.vx == 1.4
    with pytest.raises(ConfigError, match=r"target\.vx: .*reach_left"):
        cfg.replace_dotted({"target.vx": 1.0, "constraints.reach_left.upper": [0.1, 0.25, -0.45]})
    # the stand gait never lifts a foot: no reach bound
    assert cfg.replace_dotted({"gait.kind": "stand", "target.vx": 5.0}).target.vx == 5.0


#: The largest commands of the robustness suite's command grid (vx m/s, vy m/s, wz rad/s).
SUITE_COMMANDS = ((0.6, 0.0, 0.0), (0.0, 0.2, 0.0), (0.0, 0.0, 0.6), (0.6, 0.2, 0.6),
                  (0.6, -0.2, -0.6), (-0.2, 0.2, -0.6))


@pytest.mark.parametrize("robot", bundled_robots())
def test_every_bundled_robot_reaches_the_paper_command_and_the_suite_commands(robot: str) -> None:
    cfg = load_config(overrides={"sim.robot": robot})
    for vx, vy, wz in SUITE_COMMANDS:
        cfg.replace_dotted({"target.vx": vx, "target.vy": vy, "target.wz": wz})
