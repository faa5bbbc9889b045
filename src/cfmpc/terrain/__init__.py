"""Terrain scenes of the simulated plant: the spec grammar (:mod:`cfmpc.terrain.spec`), the
scene with its height and normal anywhere (:mod:`cfmpc.terrain.scene`) and the height field of
rough ground (:mod:`cfmpc.terrain.rough`). NumPy only; :mod:`cfmpc.sim.terrain` builds the
MuJoCo geoms. The controller never reads a scene: it walks blind.

    from cfmpc.terrain import Terrain
    t = Terrain(("slope:5,0.55", "stairs:5,25,6,3"))
    t.height([0.0, 1.0, 3.6], 0.0)       # m
    t.normal(1.0, 0.0)                   # unit vector, world
"""

from cfmpc.terrain.rough import HeightGrid
from cfmpc.terrain.scene import AHEAD, BEHIND, HALF_WIDTH, Piece, Terrain
from cfmpc.terrain.spec import (
    DEFAULT_WAVELENGTH,
    DEFAULT_X0,
    KINDS,
    USAGE,
    Feature,
    Rough,
    Slope,
    Stairs,
    Step,
    TerrainError,
    parse_spec,
    parse_specs,
)

__all__ = [
    "AHEAD",
    "BEHIND",
    "HALF_WIDTH",
    "DEFAULT_X0",
    "DEFAULT_WAVELENGTH",
    "KINDS",
    "USAGE",
    "Feature",
    "HeightGrid",
    "Piece",
    "Rough",
    "Slope",
    "Stairs",
    "Step",
    "Terrain",
    "TerrainError",
    "parse_spec",
    "parse_specs",
]
