"""The terrain in pictures: a run's scene round-trips through its log into the replay's model
(the same geoms and height field as the simulated plant), the video draws it and its camera
follows the ground."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from cfmpc.cli import main
from cfmpc.sim import StandController, load_log, run_walk
from cfmpc.sim.plant import plant_for
from cfmpc.sim.terrain import TERRAIN_BODY, log_terrain
from cfmpc.terrain import Terrain
from cfmpc.viz.render import render_model


def _stand(robot, cfg):
    return StandController(robot)


def _walk(robot, base_cfg, out, specs):
    cfg = base_cfg.replace_dotted({"sim.duration": 0.05, "sim.terrain": list(specs)})
    return run_walk(cfg, out_dir=out, controller_factory=_stand, robot=robot)


def _terrain_geoms(m: mujoco.MjModel) -> list[tuple]:
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, TERRAIN_BODY)
    return [(int(m.geom_type[g]), m.geom_pos[g].tolist(), m.geom_quat[g].tolist(),
             m.geom_size[g].tolist(), int(m.geom_dataid[g]))
            for g in range(m.ngeom) if int(m.geom_bodyid[g]) == body]


@pytest.mark.parametrize("specs", [("stairs:-5,25,6",), ("slope:5,0.55", "step:2,3"),
                                   ("rough:2,0.4,3",)])
def test_the_scene_round_trips_through_the_log_into_the_replay_model(robot, base_cfg, tmp_path,
                                                                     specs):
    res = _walk(robot, base_cfg, tmp_path, specs)
    plant = res.log.meta["plant"]
    log = load_log(tmp_path)
    terrain = log_terrain(log.meta)
    assert terrain == Terrain(specs) and log.meta["plant"] == plant
    replay = render_model(robot, 320, 240, terrain=terrain)
    sim = plant_for(robot, base_cfg.replace_dotted({"sim.terrain": list(specs)})).model
    geoms = _terrain_geoms(sim)
    assert geoms and _terrain_geoms(replay) == geoms
    floor = robot.mj_floor_geom_id
    np.testing.assert_array_equal(replay.geom_pos[floor], sim.geom_pos[floor])
    assert replay.nhfield == sim.nhfield == (1 if specs[0].startswith("rough") else 0)
    np.testing.assert_array_equal(replay.hfield_data, sim.hfield_data)
    np.testing.assert_array_equal(replay.hfield_size, sim.hfield_size)
    # the picture's ground carries its checker, the robot keeps its ids
    assert replay.nbody == robot.mj_model.nbody + 1 and replay.nq == robot.mj_model.nq


def test_a_flat_log_replays_on_the_flat_floor(robot, base_cfg, tmp_path):
    res = _walk(robot, base_cfg, tmp_path, ())
    assert log_terrain(load_log(tmp_path).meta).flat
    m = render_model(robot, 320, 240, terrain=log_terrain(res.log.meta))
    assert m.nbody == robot.mj_model.nbody and m.ngeom == robot.mj_model.ngeom


@pytest.mark.slow
def test_the_video_draws_the_terrain_and_follows_the_ground(robot, base_cfg, tmp_path):
    pytest.importorskip("PIL")
    from cfmpc.viz.video import LogFrames, VideoOptions

    opts = VideoOptions(width=320, height=180, fps=10, overlays=False)
    flat = _walk(robot, base_cfg, tmp_path / "flat", ())
    stairs = _walk(robot, base_cfg, tmp_path / "stairs", ("stairs:10,25,4,0.3",))
    a = LogFrames(load_log(tmp_path / "flat"), opts, robot=robot)
    b = LogFrames(load_log(tmp_path / "stairs"), opts, robot=robot)
    try:
        assert _terrain_geoms(b.model) == _terrain_geoms(
            render_model(robot, terrain=log_terrain(stairs.log.meta)))
        img_a, img_b = a.render(0).astype(float), b.render(0).astype(float)
        assert np.abs(img_a - img_b).mean() > 2.0  # the stairs are in the picture
        np.testing.assert_allclose(b._ground, b.terrain.height(b._lookat[:, 0],
                                                              b._lookat[:, 1]))
    finally:
        a.close()
        b.close()
    gif = tmp_path / "stairs.gif"
    assert main(["replay", str(tmp_path / "stairs"), "--video", str(gif), "--size", "96x64",
                 "--fps", "10", "--quiet"]) == 0
    assert gif.stat().st_size > 0 and flat.log.outcome == "completed"


def test_the_viewer_shows_the_simulated_terrain_and_looks_above_its_ground(robot, base_cfg):
    import contextlib

    from cfmpc.viz.render import CAMERAS, aim_camera
    from cfmpc.viz.viewer import InteractiveViewer

    windows = []

    class Window:
        def __init__(self, model, data, key_callback) -> None:
            self.model = model
            self.user_scn = mujoco.MjvScene(model, maxgeom=1000)
            self.cam = mujoco.MjvCamera()
            windows.append(self)

        def lock(self):
            return contextlib.nullcontext()

        def sync(self) -> None:
            pass

        def is_running(self) -> bool:
            return True

        def set_texts(self, texts) -> None:
            pass

        def close(self) -> None:
            pass

    cfg = base_cfg.replace_dotted({"sim.duration": 0.05, "sim.terrain": ["stairs:-5,25,3,0.3"]})
    viewer = InteractiveViewer(robot, cfg, pace=False, launch=Window)
    assert viewer.terrain == Terrain(cfg.sim.terrain)
    res = run_walk(cfg, controller_factory=_stand, robot=robot, observers=[viewer], live=viewer)
    viewer.close()
    assert res.log.outcome == "completed" and len(windows) == 1
    assert _terrain_geoms(windows[0].model) == _terrain_geoms(plant_for(robot, cfg).model) != []
    track = CAMERAS["track"]
    assert windows[0].cam.lookat[2] == pytest.approx(track.height + viewer.ground)
    cam = mujoco.MjvCamera()
    aim_camera(cam, track, (1.0, 2.0), ground=-0.15)  # the look-at point follows the ground
    np.testing.assert_allclose(cam.lookat, [1.0, 2.0, track.height - 0.15])
