"""Run-configuration precedence: built-in defaults < config file < robot.toml [config] <
command line; a robot's tuning errors name its robot.toml and the key."""

from __future__ import annotations

import shutil

import pytest

from cfmpc.config import DEFAULT_CONFIG, Config, default_robot, load_config, robot_overrides
from cfmpc.errors import ConfigError
from cfmpc.robot import bundled_robots, robots_dir


@pytest.fixture
def tuned(tmp_path):
    """A copy of the default robot whose robot.toml sets swing height and base height."""
    folder = tmp_path / "tuned"
    shutil.copytree(robots_dir() / default_robot(), folder)
    toml = folder / "robot.toml"
    toml.write_text(
        toml.read_text()
        + "\n[config.gait]\nswing_height = 0.05\n[config.target]\nbase_height = 0.70\n"
    )
    return folder


def test_default_robot_is_named_by_the_default_config_file():
    assert Config().sim.robot == default_robot()
    assert f'robot = "{default_robot()}"' in DEFAULT_CONFIG.read_text()


def test_robot_tuning_sits_between_the_file_and_the_command_line(tuned, tmp_path):
    plain = load_config()
    assert plain.gait.swing_height == 0.03  # the file (paper.toml)
    cfg = load_config(overrides={"sim.robot": str(tuned)})
    assert cfg.gait.swing_height == 0.05 and cfg.target.base_height == 0.70  # robot > file
    assert cfg.gait.stance_time == plain.gait.stance_time  # untouched keys keep the file's
    cli = load_config(overrides={"sim.robot": str(tuned), "gait.swing_height": 0.04})
    assert cli.gait.swing_height == 0.04 and cli.target.base_height == 0.70  # command line wins
    off = load_config(overrides={"sim.robot": str(tuned)}, robot_tuning=False)
    assert off.gait.swing_height == 0.03


def test_robot_named_in_the_config_file_brings_its_tuning(tuned, tmp_path):
    cfg_file = tmp_path / "mine.toml"
    cfg_file.write_text(
        f'[gait]\nswing_height = 0.02\nstance_time = 0.6\n[sim]\nrobot = "{tuned}"\n'
    )
    cfg = load_config(cfg_file)
    assert cfg.gait.swing_height == 0.05  # robot tuning above the config file
    assert cfg.gait.stance_time == 0.6  # the file's own value where the robot says nothing


def test_bad_tuning_key_names_the_robot_file_and_key(tuned):
    toml = tuned / "robot.toml"
    toml.write_text(toml.read_text() + "[config.horizon]\nalfa = 0.5\n")
    with pytest.raises(ConfigError) as exc:
        load_config(overrides={"sim.robot": str(tuned)})
    msg = str(exc.value)
    assert str(toml) in msg and "horizon.alfa: unknown key" in msg and "horizon.alpha" in msg


def test_bad_tuning_value_names_the_robot_file_and_key(tuned):
    toml = tuned / "robot.toml"
    toml.write_text(toml.read_text().replace("swing_height = 0.05", "swing_height = -1.0"))
    with pytest.raises(ConfigError, match=r"robot\.toml \[config\]: gait\.swing_height: must be"):
        load_config(overrides={"sim.robot": str(tuned)})


def test_tuning_cannot_name_another_robot(tuned):
    toml = tuned / "robot.toml"
    toml.write_text(toml.read_text() + '[config.sim]\nrobot = "other"\n')
    with pytest.raises(ConfigError, match=r"config\.sim\.robot: a robot cannot name"):
        load_config(overrides={"sim.robot": str(tuned)})


@pytest.mark.parametrize("name", bundled_robots())
def test_every_bundled_robot_tuning_loads(name):
    where, tuned = robot_overrides(name)
    cfg = load_config(overrides={"sim.robot": name})
    assert cfg.sim.robot == name
    if tuned:
        assert where.endswith("robot.toml [config]")
        reach = tuned.get("constraints", {}).get("reach_left")
        if reach:
            assert cfg.constraints.reach_left.lower == tuple(reach["lower"])


def test_default_robot_has_no_tuning():
    """The paper's values in configs/paper.toml are the default robot's own."""
    assert robot_overrides(default_robot())[1] == {}
