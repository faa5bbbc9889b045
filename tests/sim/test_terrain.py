"""Terrain scenes: the spec grammar and its error lines, composition, the height and normal
queries against the MuJoCo geometry (straight-down rays), the height field's amplitude, level
start and seed, the plant and config wiring, `cfmpc walk --terrain`."""

from __future__ import annotations

import math
import sys
import types

import mujoco
import numpy as np
import pytest

from cfmpc.cli import main
from cfmpc.config import load_config
from cfmpc.errors import ConfigError
from cfmpc.sim import SimError, StandController, load_log, run_walk
from cfmpc.sim.perturb import Perturbation
from cfmpc.sim.plant import Plant, plant_for
from cfmpc.sim.terrain import HFIELD_NAME, TERRAIN_BODY, add_terrain, log_terrain
from cfmpc.terrain import (
    AHEAD,
    DEFAULT_X0,
    Rough,
    Slope,
    Stairs,
    Step,
    Terrain,
    TerrainError,
    parse_spec,
    parse_specs,
)
from cfmpc.terrain.rough import FLAT_RADIUS

# ------------------------------------------------------------------------- grammar


def test_specs_parse_with_their_defaults():
    assert parse_spec("slope:5") == Slope(5.0, DEFAULT_X0)
    assert parse_spec(" slope : -2.5 , 0.4 ") == Slope(-2.5, 0.4)
    assert parse_spec("step:1.5,0.55") == Step(1.5, 0.55)
    assert parse_spec("stairs:5,25,6") == Stairs(5.0, 25.0, 6, DEFAULT_X0)
    assert parse_spec("stairs:-5,30,3,1.2") == Stairs(-5.0, 30.0, 3, 1.2)
    assert parse_spec("rough:1.5") == Rough(1.5, 0.5, 0)
    assert parse_spec("rough:2,0.8,7") == Rough(2.0, 0.8, 7)
    assert parse_spec("STEP:2").text == "STEP:2"  # the kind is case-blind, the text kept


@pytest.mark.parametrize(
    ("spec", "line"),
    [
        ("slope:abc", "slope:abc: DEG: not a number"),
        ("slope:", "slope:: DEG: missing (expected slope:DEG[,X0])"),
        ("slope", "slope: DEG: missing (expected slope:DEG[,X0])"),
        ("slope:30", "slope:30: DEG: must be in (-30, 30) deg, got 30"),
        ("slope:-31,1", "slope:-31,1: DEG: must be in (-30, 30) deg, got -31"),
        ("slope:3,x", "slope:3,x: X0: not a number"),
        ("slope:3,0.1", "slope:3,0.1: X0: must be in [0.2, 20] m ahead of the start, got 0.1"),
        ("slope:3,0.5,2", "slope:3,0.5,2: 3 fields, expected slope:DEG[,X0]"),
        ("step:inf", "step:inf: CM: not a finite number"),
        ("step:nan", "step:nan: CM: not a finite number"),
        ("step:31", "step:31: CM: must be in [-30, 30] cm, got 31"),
        ("stairs:5,25", "stairs:5,25: COUNT: missing (expected stairs:RISE_CM,RUN_CM,COUNT[,X0])"),
        ("stairs:5,,6", "stairs:5,,6: RUN_CM: missing"),
        ("stairs:35,25,6", "stairs:35,25,6: RISE_CM: must be in [-30, 30] cm, got 35"),
        ("stairs:5,8,6", "stairs:5,8,6: RUN_CM: must be >= 10 cm (a tread holds a foot), got 8"),
        ("stairs:5,25,0", "stairs:5,25,0: COUNT: must be in [1, 100], got 0"),
        ("stairs:5,25,2.5", "stairs:5,25,2.5: COUNT: not an integer"),
        ("rough:-1", "rough:-1: AMP_CM: must be in [0, 30] cm, got -1"),
        ("rough:1,0.05", "rough:1,0.05: WAVELENGTH_M: must be in [0.1, 5] m, got 0.05"),
        ("rough:1,0.5,-3", "rough:1,0.5,-3: SEED: must be >= 0, got -3"),
        ("rough:1,0.5,x", "rough:1,0.5,x: SEED: not an integer"),
        ("hill:3", "hill:3: unknown kind 'hill'; known: slope:DEG[,X0], step:CM[,X0], "
                   "stairs:RISE_CM,RUN_CM,COUNT[,X0], rough:AMP_CM[,WAVELENGTH_M[,SEED]]"),
    ],
)
def test_every_malformed_spec_is_one_line_naming_the_spec_and_field(spec, line):
    with pytest.raises(TerrainError) as info:
        parse_spec(spec)
    text = str(info.value)
    assert text.startswith(line) and "\n" not in text


@pytest.mark.parametrize(
    ("specs", "line"),
    [
        (["rough:1", "slope:2"], "rough:1: rough: cannot be combined with slope:2"),
        (["slope:2", "rough:1"], "rough:1: rough: cannot be combined with slope:2"),
        (["step:2,1", "slope:3,1"], "slope:3,1: X0: 1 m is not beyond step:2,1 (at 1 m)"),
        (["stairs:5,25,6", "step:1,1.5"],
         "step:1,1.5: X0: 1.5 m is not beyond the last riser of stairs:5,25,6 (at 1.8 m)"),
    ],
)
def test_specs_that_do_not_compose_are_one_line(specs, line):
    with pytest.raises(TerrainError, match="^" + line.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[")):
        parse_specs(specs)


def test_profile_features_compose_along_the_way_in_x0_order():
    t = Terrain(("stairs:5,25,2,3", "slope:5,0.55"))  # given out of order
    assert [f.kind for f in t.features] == ["slope", "stairs"]
    top = (3.0 - 0.55) * math.tan(math.radians(5.0))
    z = t.height([0.3, 0.55, 2.0, 3.1, 3.3, 10.0], 0.0)
    np.testing.assert_allclose(z, [0.0, 0.0, (2.0 - 0.55) * math.tan(math.radians(5.0)),
                                   top + 0.05, top + 0.10, top + 0.10], atol=1e-12)
    hill = Terrain(("slope:5,1", "slope:-5,3"))
    assert float(hill.height(3.0, 0.0)) == pytest.approx(2.0 * math.tan(math.radians(5.0)))
    assert float(hill.height(5.0, 0.0)) == pytest.approx(0.0, abs=1e-12)


def test_stairs_down_start_on_the_top_landing_and_zero_sizes_are_flat():
    t = Terrain(("stairs:-5,25,6",))
    np.testing.assert_allclose(t.height([0.0, 0.5, 0.6, 0.85, 1.9, 20.0], 1.0),
                               [0.0, 0.0, -0.05, -0.10, -0.30, -0.30], atol=1e-12)
    assert t.floor_z == pytest.approx(-0.30)  # the bottom landing is the floor plane
    assert len(t.boxes) == 6  # the top landing and five treads
    for flat in ((), ("slope:0",), ("step:0,2",), ("stairs:0,25,4",), ("rough:0",)):
        assert Terrain(flat).flat, flat
    assert not Terrain(("step:-1",)).flat


def test_the_scene_is_long_enough_for_a_20_m_walk_and_round_trips():
    for specs in (("slope:5",), ("stairs:5,25,6",), ("rough:1.5",), ("step:-3,0.3",)):
        lo, hi, hw = Terrain(specs).extent
        assert lo <= -3.0 and hi >= 20.0 + 1.0 and hw >= 2.0, specs
    t = Terrain(("slope:3,0.6", "step:2,4"), start=(0.5, -1.0, 0.3))
    assert Terrain.from_dict(t.to_dict()) == t
    with pytest.raises(TerrainError, match=r"^log: expected a table"):
        Terrain.from_dict({"specs": [], "flat": True}, "log")
    with pytest.raises(TerrainError, match=r"^log: slope:99: DEG"):
        Terrain.from_dict({"specs": ["slope:99"]}, "log")


# ------------------------------------------------------------------------- the MuJoCo geometry


def _model(robot, terrain: Terrain) -> tuple[mujoco.MjModel, list[int]]:
    spec = robot.make_mj_spec()
    names = add_terrain(spec, terrain)
    m = spec.compile()
    ids = [robot.mj_floor_geom_id] + [
        mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]
    return m, ids


def _ray_heights(m, xs, ys, ground) -> np.ndarray:
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    out = np.empty(len(xs))
    geom = np.zeros(1, np.int32)
    for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
        dist = mujoco.mj_ray(m, d, np.array([x, y, 30.0]), np.array([0.0, 0.0, -1.0]), None, 1,
                             -1, geom)
        assert int(geom[0]) in ground, (x, y)
        out[k] = 30.0 - dist
    return out


def _samples(t: Terrain, n: int = 400, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """World points over the scene (and a little beyond), away from the robot at the start."""
    rng = np.random.default_rng(seed)
    lo, hi, hw = t.extent
    u = rng.uniform(lo - 1.0, min(hi, 30.0) + 1.0, n)
    v = rng.uniform(-hw - 1.0, hw + 1.0, n)
    keep = np.hypot(u, v) > 1.0
    return t.world(u[keep], v[keep])


SCENES = [
    ("slope:5,0.55",), ("slope:-7,0.3",), ("step:1.5,0.55",), ("step:-3",),
    ("stairs:5,25,6",), ("stairs:-4,30,5,1",), ("slope:4,0.55", "stairs:5,25,6,3"),
    ("slope:6,1", "slope:-6,4", "step:-2,8"), ("rough:1.5",), ("rough:3,0.3,4",),
]


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (1.5, -0.7, 0.6)])
@pytest.mark.parametrize("specs", SCENES)
def test_height_is_where_a_straight_down_ray_meets_the_ground(robot, specs, start):
    t = Terrain(specs, start=start)
    m, ground = _model(robot, t)
    assert m.nbody == robot.mj_model.nbody + 1 and m.body(m.nbody - 1).name == TERRAIN_BODY
    x, y = _samples(t)
    np.testing.assert_allclose(_ray_heights(m, x, y, ground), t.height(x, y), rtol=0, atol=1e-6)


@pytest.mark.parametrize("start", [(0.0, 0.0, 0.0), (1.5, -0.7, 0.6)])
@pytest.mark.parametrize("specs", SCENES)
def test_normal_is_the_plane_through_nearby_ray_hits(robot, specs, start):
    t = Terrain(specs, start=start)
    m, ground = _model(robot, t)
    if t.grid is not None:  # points inside one triangle of each cell (not on an edge)
        rng = np.random.default_rng(1)
        rows, cols = t.grid.shape
        r, c = rng.integers(0, rows - 1, 60), rng.integers(0, cols - 1, 60)
        upper = rng.random(60) < 0.5
        fu, fv = np.where(upper, 0.3, 0.65), np.where(upper, 0.65, 0.3)
        u = t.grid.u0 + (c + fu) * t.grid.cell
        v = t.grid.v0 + (r + fv) * t.grid.cell
        x, y = t.world(u, v)
        e = 1e-3 * t.grid.cell
    else:  # away from the pieces' ends
        x, y = _samples(t, 200)
        u, _ = t.local(x, y)
        ends = np.array([p.u0 for p in t.pieces] + [p.u1 for p in t.pieces])
        far = np.min(np.abs(u[:, None] - ends[None, :]), axis=1) > 0.01
        x, y, e = x[far], y[far], 1e-3
    n = t.normal(x, y)
    z0 = _ray_heights(m, x, y, ground)
    zx = _ray_heights(m, x + e, y, ground)
    zy = _ray_heights(m, x, y + e, ground)
    want = np.stack([-(zx - z0) / e, -(zy - z0) / e, np.ones_like(z0)], axis=1)
    want /= np.linalg.norm(want, axis=1, keepdims=True)
    np.testing.assert_allclose(n, want, rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)


def test_height_and_normal_broadcast_over_arrays():
    t = Terrain(("slope:5,0.55",))
    xs = np.linspace(0.0, 3.0, 12).reshape(3, 4)
    assert t.height(xs, 0.0).shape == (3, 4) and t.normal(xs, 0.2).shape == (3, 4, 3)
    assert t.height(1.0, 0.0).shape == ()
    np.testing.assert_allclose(t.normal(2.0, 0.0), [-math.sin(math.radians(5.0)), 0.0,
                                                    math.cos(math.radians(5.0))], atol=1e-15)


def test_the_slope_and_step_keep_the_robustness_suites_geometry():
    """The surfaces of the former slope / step boxes (start_x 0.30 m, 8 m long)."""
    th = math.radians(2.5)
    x = np.array([-0.5, 0.0, 0.29, 0.31, 1.0, 4.0, 8.0])
    np.testing.assert_allclose(Terrain((f"slope:2.5,{0.3!r}",)).height(x, 0.3),
                               np.where(x < 0.3, 0.0, (x - 0.3) * math.tan(th)), atol=1e-12)
    np.testing.assert_allclose(Terrain(("step:-3.0,0.36",)).height(x, 0.3),
                               np.where(x < 0.36, 0.0, -0.03), atol=1e-15)


# ------------------------------------------------------------------------- the height field


def test_height_field_has_the_amplitude_a_level_start_and_its_seed(robot):
    t = Terrain(("rough:1.5",))
    z = t.grid.heights()
    assert float(np.max(np.abs(z))) == pytest.approx(0.015, abs=1e-9)  # the amplitude
    assert float(np.ptp(z)) > 0.015  # both signs: peak to peak above the amplitude
    u = t.grid.u0 + t.grid.cell * np.arange(z.shape[1])
    v = t.grid.v0 + t.grid.cell * np.arange(z.shape[0])
    near = np.hypot(u[None, :], v[:, None]) <= FLAT_RADIUS
    assert near.sum() > 100 and float(np.max(np.abs(z[near]))) < 1e-8  # level at the start
    again = Terrain(("rough:1.5,0.5,0",))
    np.testing.assert_array_equal(again.grid.data, t.grid.data)
    other = Terrain(("rough:1.5,0.5,1",))
    assert not np.array_equal(other.grid.data, t.grid.data)
    big = Terrain(("rough:3,0.5,1",))  # the amplitude scales the same field
    np.testing.assert_allclose(big.grid.heights(), 2.0 * other.grid.heights(), atol=1e-9)
    m, _ = _model(robot, t)  # MuJoCo keeps the data as given (its 0 and 1 are there)
    hid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_HFIELD, HFIELD_NAME)
    assert (int(m.hfield_nrow[hid]), int(m.hfield_ncol[hid])) == t.grid.shape
    np.testing.assert_array_equal(m.hfield_data.reshape(t.grid.shape), t.grid.data)
    assert t.grid.cell <= 0.05 and t.grid.shape[1] * t.grid.cell >= AHEAD


# ------------------------------------------------------------------------- wiring


def test_the_plant_places_the_scene_at_the_start_and_records_it(robot, base_cfg):
    plant = Plant(robot, Perturbation(terrain=("stairs:5,25,6",)), 0.001)
    assert plant.describe()["terrain"] == {"specs": ["stairs:5,25,6"], "start": [0.0, 0.0, 0.0]}
    assert len(plant.ground_geoms) == 7 and plant.ground_height(0.9, 0.0) == pytest.approx(0.10)
    m = plant.model
    floor = robot.mj_floor_geom_id
    for g in plant.ground_geoms:  # the floor's friction, priority over the feet
        np.testing.assert_array_equal(m.geom_friction[g], m.geom_friction[floor])
        assert m.geom_priority[g] == 1
    assert log_terrain({"plant": plant.describe()}) == plant.terrain
    assert log_terrain({}) == Terrain() and log_terrain({"plant": {"mass_kg": 1}}).flat
    with pytest.raises(SimError, match=r"stairs:5,12,3: RUN_CM: 12 cm is shorter than the sole "
                                       r"of robot 'heron' \(20 cm\)"):
        Plant(robot, Perturbation(terrain=("stairs:5,12,3",)), 0.001)
    cfg = base_cfg.replace_dotted({"sim.terrain": ["step:2"]})
    assert plant_for(robot, base_cfg) is None
    assert plant_for(robot, cfg).terrain.specs == ("step:2",)
    mine = plant_for(robot, cfg, Perturbation(terrain=("slope:3",)))
    assert mine.terrain.specs == ("slope:3",)  # a scenario's own terrain replaces sim.terrain
    assert plant_for(robot, cfg, Perturbation(friction=0.5)).terrain.specs == ("step:2",)


def test_config_and_perturbation_name_sim_terrain_in_one_line(tmp_path):
    bad = tmp_path / "c.toml"
    bad.write_text('[sim]\nterrain = ["slope:5", "slope:abc"]\n')
    with pytest.raises(ConfigError) as info:
        load_config(bad)
    assert str(info.value) == f"{bad}: sim.terrain: slope:abc: DEG: not a number"
    with pytest.raises(ConfigError, match=r"sim.terrain: expected list of str, got int 5"):
        load_config(None, {"sim.terrain": 5})
    cfg = load_config(None, {"sim.terrain": ["slope:5,0.55", "stairs:5,25,6,3"]})
    assert cfg.sim.terrain == ("slope:5,0.55", "stairs:5,25,6,3")
    assert load_config().sim.terrain == ()
    from cfmpc.sim.perturb import perturbation_from_mapping

    with pytest.raises(ConfigError, match=r"^perturbation: terrain: step:x: CM: not a number$"):
        perturbation_from_mapping({"terrain": ["step:x"]})


def _stand(robot, cfg):
    return StandController(robot)


def test_run_walk_simulates_sim_terrain_and_the_summary_names_it(robot, base_cfg, tmp_path):
    cfg = base_cfg.replace_dotted({"sim.duration": 0.1, "sim.terrain": ["step:-2,0.5"]})
    res = run_walk(cfg, out_dir=tmp_path, controller_factory=_stand, robot=robot)
    assert res.summary["terrain"] == ["step:-2,0.5"] and res.log.outcome == "completed"
    assert log_terrain(load_log(tmp_path).meta) == Terrain(("step:-2,0.5",))
    flat = run_walk(base_cfg.replace_dotted({"sim.duration": 0.05}), out_dir=tmp_path / "f",
                    controller_factory=_stand, robot=robot)
    assert flat.summary["terrain"] == [] and "plant" not in flat.log.meta


def _one_error_line(capsys) -> str:
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    return lines[0]


def test_walk_terrain_flag_errors_are_one_line_exit_2(capsys):
    assert main(["walk", "--terrain", "slope:abc"]) == 2
    assert _one_error_line(capsys) == "cfmpc walk: error: --terrain slope:abc: DEG: not a number"
    assert main(["walk", "--terrain", "step:1", "--terrain", "rough:1"]) == 2
    assert _one_error_line(capsys) == ("cfmpc walk: error: --terrain rough:1: rough: cannot be "
                                       "combined with step:1 (a height field stands alone)")
    assert main(["walk", "--terrain", "stairs:5,15,4", "--duration", "1"]) == 2
    assert "stairs:5,15,4: RUN_CM: 15 cm is shorter than the sole" in _one_error_line(capsys)
    assert main(["walk", "--set", "sim.terrain=['step:40']"]) == 2
    assert "sim.terrain: step:40: CM: must be in [-30, 30] cm" in _one_error_line(capsys)


def test_walk_terrain_flag_reaches_the_plant_and_the_summary(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("cfmpc.controller")
    fake.make_controller = _stand  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cfmpc.controller", fake)
    out = tmp_path / "out"
    argv = ["walk", "--duration", "0.1", "--out", str(out), "--no-plots", "--quiet",
            "--terrain", "slope:3,0.6", "--terrain", "step:2,2"]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "terrain: slope:3,0.6 + step:2,2 (the controller walks blind)" in text
    log = load_log(out)
    assert log.meta["config"]["sim"]["terrain"] == ["slope:3,0.6", "step:2,2"]
    assert log.meta["plant"]["terrain"]["specs"] == ["slope:3,0.6", "step:2,2"]
