"""Fixtures for the viewing tests: heron, the default config, one `cfmpc walk --video` run."""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass
from pathlib import Path

import pytest

from cfmpc.config import Config, load_config
from cfmpc.robot import Robot, load_robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    return load_robot("heron")


@pytest.fixture(scope="session")
def base_cfg() -> Config:
    return load_config()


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
