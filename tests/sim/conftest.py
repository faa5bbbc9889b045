"""Fixtures for the simulation tests: the default config, a control recorder, a walk with a
video (the robot, heron, comes from tests/conftest.py)."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import mujoco
import pytest
from sim_helpers import ControlRecorder

from cfmpc.config import Config, load_config
from cfmpc.robot import Robot


@pytest.fixture(scope="session")
def base_cfg() -> Config:
    return load_config()


@pytest.fixture
def control_recorder(robot: Robot) -> Iterator[ControlRecorder]:
    rec = ControlRecorder(0.001, robot.mj_base_body_id)
    mujoco.set_mjcb_control(rec)
    try:
        yield rec
    finally:
        mujoco.set_mjcb_control(None)


@dataclass
class WalkVideo:
    """`cfmpc walk --duration 2 --video` run once: its folder, video, stdout, exit code."""

    out: Path
    video: Path
    stdout: str
    code: int


@pytest.fixture(scope="session")
def walk_video(tmp_path_factory: pytest.TempPathFactory) -> WalkVideo:
    pytest.importorskip("imageio_ffmpeg", reason="the optional extra 'video' is not installed")
    from cfmpc.cli import main

    root = tmp_path_factory.mktemp("walk_video")
    out, video = root / "walk", root / "walk.mp4"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["walk", "--duration", "2", "--video", str(video), "--out", str(out),
                     "--no-plots", "--quiet"])
    return WalkVideo(out, video, buf.getvalue(), code)
