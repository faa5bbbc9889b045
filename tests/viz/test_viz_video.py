"""Videos: `cfmpc walk --video` writes a playable MP4, `cfmpc replay` reproduces it, overlays
appear where the plan is, options and GL backend selection fail with one clear line."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from cfmpc.cli import main
from cfmpc.sim import StandController, load_log, simulate
from cfmpc.viz import render as render_mod
from cfmpc.viz.overlay import _contact_runs
from cfmpc.viz.render import CameraView, RenderError, gl_backend
from cfmpc.viz.video import LogFrames, VideoError, VideoOptions, frame_ticks, render_log

pytestmark = pytest.mark.slow  # renders videos (software OpenGL)


def frames_of(path) -> tuple[dict, Iterator[np.ndarray]]:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return meta, (np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen)


def test_walk_video_is_playable(walk_video):
    assert walk_video.code == 0, walk_video.stdout
    assert "video: " in walk_video.stdout and "ms/frame" in walk_video.stdout
    meta, frames = frames_of(walk_video.video)
    assert tuple(meta["size"]) == (1280, 720) and meta["fps"] == pytest.approx(30.0)
    n, prev, first = 0, None, None
    for img in frames:
        n += 1
        assert img.std() > 20.0, f"frame {n} is blank"  # sky, floor, robot, overlays
        cur = img.astype(np.int16)
        if first is None:
            first = cur
        if prev is not None:  # the robot walks: every frame differs from the one before
            changed = (np.abs(cur - prev).max(axis=-1) > 16).mean()
            assert changed > 0.002, f"frame {n} is (nearly) frame {n - 1}: {changed:.4f}"
        prev = cur
    assert n == 60  # 2 s at 30 fps
    assert prev is not None and first is not None
    assert np.abs(prev - first).mean() > 5.0


def test_replay_reproduces_the_walk_video(walk_video, tmp_path, capsys):
    again = tmp_path / "replay.mp4"
    assert main(["replay", str(walk_video.out), "--video", str(again), "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "60 frames, 1280x720" in out
    (_, a), (_, b) = frames_of(walk_video.video), frames_of(again)
    n = 0
    for fa, fb in zip(a, b, strict=True):
        np.testing.assert_array_equal(fa, fb, err_msg=f"frame {n}")
        n += 1
    assert n == 60


def test_replay_span_speed_and_camera(walk_video, tmp_path, capsys):
    gif = tmp_path / "part.gif"
    args = ["replay", str(walk_video.out / "log.npz"), "--video", str(gif), "--size", "320x180",
            "--from", "0.5", "--to", "1.5", "--speed", "2", "--fps", "10", "--camera", "side",
            "--quiet"]
    assert main(args) == 0
    from PIL import Image

    with Image.open(gif) as img:
        assert img.size == (320, 180) and img.n_frames == 5  # 1 s at 2x speed, 10 fps


def test_overlays_are_drawn_at_the_footholds(walk_video):
    log = load_log(walk_video.out)
    frames = LogFrames(log, VideoOptions())
    try:
        f = 40
        with_ov = frames.render(f, overlays=True).astype(int)
        without = frames.render(f, overlays=False).astype(int)
        geo = frames.overlay.from_log(log, int(frames.ticks[f]))
        holds = [geo.srb_feet[run, s].mean(axis=0)
                 for s in range(2) for run in _contact_runs(geo.srb_contact[:, s])]
        assert holds, "no planned contact in the SRB phase"
        pix = frames.project(np.array(holds))
    finally:
        frames.close()

    def magenta(img: np.ndarray, col: float, row: float) -> float:
        c, r = round(col), round(row)
        patch = img[r - 2 : r + 3, c - 2 : c + 3]
        return float(((patch[..., 0] + patch[..., 2]) / 2 - patch[..., 1]).mean())

    gains = [magenta(with_ov, c, r) - magenta(without, c, r) for c, r in pix]
    assert min(gains) > 20.0 and max(gains) > 80.0, gains
    assert all(magenta(without, c, r) < 40.0 for c, r in pix)
    # far from every overlay (sky at the top right) nothing changes
    np.testing.assert_array_equal(with_ov[:100, 1100:], without[:100, 1100:])


@pytest.fixture(scope="module")
def stand_log(robot, base_cfg):
    return simulate(robot, StandController(robot), base_cfg.replace_dotted({"sim.duration": 0.5}))


def test_frame_times_and_ticks(stand_log):
    times, ticks = frame_ticks(stand_log, VideoOptions())
    assert times.size == 15 and ticks.tolist() == [math.floor(t * 100 + 1e-6) for t in times]
    times, ticks = frame_ticks(stand_log, VideoOptions(speed=2.0, t_from=0.1, t_to=0.4))
    np.testing.assert_allclose(times, 0.1 + np.arange(5) / 15.0)
    assert ticks[0] == 10 and ticks[-1] == 36
    with pytest.raises(VideoError, match="--from/--to"):
        frame_ticks(stand_log, VideoOptions(t_from=0.6))


@pytest.mark.parametrize(
    ("kwargs", "flag"),
    [
        ({"fps": 0.0}, "--fps"),
        ({"width": 1281}, "--size"),
        ({"speed": -1.0}, "--speed"),
        ({"t_from": 2.0, "t_to": 1.0}, "--from/--to"),
        ({"camera": "nowhere"}, "--camera"),
    ],
)
def test_bad_video_options_name_the_flag(kwargs, flag):
    with pytest.raises(VideoError, match=flag):
        VideoOptions(**kwargs)


def test_camera_views():
    assert CameraView.parse("side").azimuth == 90.0
    assert CameraView.parse("30, -20, 3") == CameraView(30.0, -20.0, 3.0)
    with pytest.raises(RenderError, match="--camera '1,2'"):
        CameraView.parse("1,2")


def test_bad_video_file_exits_2_before_the_run(tmp_path, capsys):
    code = main(["walk", "--duration", "5", "--video", str(tmp_path / "x.avi"),
                 "--out", str(tmp_path / "w")])
    err = capsys.readouterr().err.strip()
    assert code == 2 and err.count("\n") == 0 and "--video" in err and ".avi" in err
    assert not (tmp_path / "w").exists()


def test_replay_of_a_missing_log_exits_2(tmp_path, capsys):
    assert main(["replay", str(tmp_path / "none"), "--video", str(tmp_path / "v.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cfmpc replay: error:") and "not found" in err


def test_gl_backend_falls_back_to_osmesa(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render_mod, "_chosen", None)
    tried: list[str] = []

    def probe(name: str) -> str | None:
        tried.append(name)
        return "no EGL device" if name == "egl" else None

    assert gl_backend(probe) == "osmesa" and tried == ["egl", "osmesa"]


def test_gl_backend_error_names_both_backends(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(render_mod, "_chosen", None)
    with pytest.raises(RenderError) as err:
        gl_backend(lambda name: f"{name} missing")
    text = str(err.value)
    assert "\n" not in text and "MUJOCO_GL=egl: egl missing" in text
    assert "MUJOCO_GL=osmesa: osmesa missing" in text and "libosmesa6" in text


def test_gl_backend_respects_mujoco_gl(monkeypatch):
    monkeypatch.setattr(render_mod, "_chosen", None)
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert gl_backend(lambda name: pytest.fail("no probe when MUJOCO_GL is set")) == "osmesa"
    monkeypatch.setenv("MUJOCO_GL", "disable")
    with pytest.raises(RenderError, match="MUJOCO_GL=disable"):
        gl_backend()


def test_this_machine_renders_headless():
    """EGL (or OSMesa) works here without a display: the probe of the real child process."""
    assert render_mod.probe_backend("egl") is None or render_mod.probe_backend("osmesa") is None


def test_gif_of_a_stand_log(stand_log, tmp_path):
    from PIL import Image

    stats = render_log(stand_log, tmp_path / "s.gif", VideoOptions(width=96, height=64, fps=10))
    assert stats.frames == 5 and stats.bytes > 0 and stats.render_ms_per_frame > 0
    with Image.open(tmp_path / "s.gif") as img:
        assert img.size == (96, 64) and img.n_frames == 5
    assert not list(tmp_path.glob(".*partial*"))


def test_mp4_without_the_video_extra_is_one_clear_error(monkeypatch, tmp_path):
    import sys

    from cfmpc.viz.video import check_output

    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # import fails
    with pytest.raises(VideoError, match=r"pip install 'cfmpc\[video\]'"):
        check_output(tmp_path / "a.mp4")
    assert check_output(tmp_path / "a.gif").suffix == ".gif"  # Pillow only
