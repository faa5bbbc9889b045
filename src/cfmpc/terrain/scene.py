"""A terrain scene (:class:`Terrain`): the ground of the simulated plant, from its specs and the
robot's start pose, with its height and normal anywhere.

Frames: the *scene frame* has its origin at the start pose's (x, y), x along its heading (the
robot's initial walking direction), y to its left, z up with z = 0 the ground under the
start. World = start (x, y) + Rz(yaw) (scene). Extents (scene frame): x from
-:data:`BEHIND` to at least :data:`AHEAD` (and :data:`RUN_OUT` beyond the last feature),
|y| <= :data:`HALF_WIDTH`: room for a 20 s walk at 1 m/s. Outside them lies the floor plane.

Profiles (slopes, steps, stairs, :func:`cfmpc.terrain.spec.parse_specs`) are a chain of
:class:`Piece` along x; each piece is a box whose top face is the piece (tilted for a slope,
:data:`THICK` thick as a slab; a level piece reaches below the floor) except the level pieces
at the lowest height, which the floor plane itself carries. The floor plane sits at the
lowest height, or :data:`FLOOR_GAP` below it when no level piece lies there (a slope down).
A ``rough`` scene is a MuJoCo height field (:mod:`cfmpc.terrain.rough`) over the extents,
the floor plane at its base.

This module knows no MuJoCo: :mod:`cfmpc.sim.terrain` builds the geoms; the controller never
reads a scene (it walks blind).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cfmpc.terrain.rough import BASE, HeightGrid, rough_grid
from cfmpc.terrain.spec import (
    Feature,
    Rough,
    Slope,
    Stairs,
    Step,
    TerrainError,
    parse_specs,
    profile_end,
)

__all__ = [
    "AHEAD",
    "BEHIND",
    "HALF_WIDTH",
    "RUN_OUT",
    "THICK",
    "FLOOR_GAP",
    "Piece",
    "Terrain",
]

#: The scene reaches at least this far (m) ahead of the start.
AHEAD = 25.0
#: And this far (m) behind it.
BEHIND = 8.0
#: And this far (m) to either side.
HALF_WIDTH = 4.0
#: Level ground (m) beyond the last feature's end (its X0, the last riser of stairs), at least.
RUN_OUT = 5.0
#: Thickness (m) of a slope's slab and depth of a level box below the floor.
THICK = 0.5
#: The floor plane's depth (m) below the lowest point when no level piece lies there.
FLOOR_GAP = 0.05


@dataclasses.dataclass(frozen=True)
class Piece:
    """A stretch of a profile: from u0 to u1 (m, scene x), height z0 (m) at u0, rising at
    ``angle`` (rad, 0 = level)."""

    u0: float
    u1: float
    z0: float
    angle: float = 0.0

    @property
    def grade(self) -> float:
        """Rise per metre (-)."""
        return math.tan(self.angle)

    @property
    def z1(self) -> float:
        """Height (m) at u1."""
        return self.z0 + self.grade * (self.u1 - self.u0)


def _profile(features: Sequence[Feature]) -> list[Piece]:
    """The pieces of a chain of slopes, steps and stairs (ordered by X0)."""
    pieces: list[Piece] = []
    u, z, angle = -BEHIND, 0.0, 0.0
    for f in features:
        here = Piece(u, f.x0, z, angle)
        pieces.append(here)
        z, u, angle = here.z1, f.x0, 0.0
        if isinstance(f, Slope):
            angle = math.radians(f.deg)
        elif isinstance(f, Step):
            z += f.cm / 100.0
        elif isinstance(f, Stairs):
            run, rise = f.run_cm / 100.0, f.rise_cm / 100.0
            for k in range(f.count - 1):
                pieces.append(Piece(f.x0 + k * run, f.x0 + (k + 1) * run, z + (k + 1) * rise))
            u, z = f.last_riser, z + f.count * rise
    end = max(AHEAD, max((profile_end(f) for f in features), default=0.0) + RUN_OUT)
    pieces.append(Piece(u, end, z, angle))
    return [p for p in pieces if p.u1 > p.u0]


def _rotation(yaw: float) -> tuple[float, float]:
    return math.cos(yaw), math.sin(yaw)


@dataclasses.dataclass(frozen=True)
class Terrain:
    """The ground of a run: ``specs`` (:mod:`cfmpc.terrain.spec`; none = the flat floor) placed
    at ``start`` = (x, y, yaw) (m, m, rad), the world pose of the robot's start (module doc).

    Malformed specs raise :class:`~cfmpc.terrain.spec.TerrainError` on construction."""

    specs: tuple[str, ...] = ()
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)
    features: tuple[Feature, ...] = dataclasses.field(init=False, repr=False, compare=False)
    pieces: tuple[Piece, ...] = dataclasses.field(init=False, repr=False, compare=False)
    grid: HeightGrid | None = dataclasses.field(init=False, repr=False, compare=False)
    floor_z: float = dataclasses.field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        specs = (self.specs,) if isinstance(self.specs, str) else tuple(self.specs)
        object.__setattr__(self, "specs", specs)
        start = tuple(float(s) for s in self.start)
        if len(start) != 3 or not all(math.isfinite(s) for s in start):
            raise TerrainError(f"terrain start: expected finite (x, y, yaw), got {self.start!r}")
        object.__setattr__(self, "start", start)
        features = parse_specs(specs)
        object.__setattr__(self, "features", features)
        rough = next((f for f in features if isinstance(f, Rough)), None)
        grid = None
        pieces: tuple[Piece, ...] = ()
        if rough is not None and rough.amp_cm > 0.0:
            grid = rough_grid(rough, BEHIND, AHEAD, HALF_WIDTH)
            floor = grid.z0 - BASE
        elif rough is None:
            pieces = tuple(_profile(features))
            low = min(min(p.z0, p.z1) for p in pieces)
            level = any(p.angle == 0.0 and p.z0 == low for p in pieces)
            floor = low if level else low - FLOOR_GAP
            if all(p.angle == 0.0 and p.z0 == floor for p in pieces):
                pieces = ()  # level everywhere: the floor alone
        else:
            floor = 0.0
        object.__setattr__(self, "grid", grid)
        object.__setattr__(self, "pieces", pieces)
        object.__setattr__(self, "floor_z", float(floor))

    # ------------------------------------------------------------------ description
    @property
    def flat(self) -> bool:
        """Only the floor plane at z = 0 (no spec, or specs of zero size)."""
        return self.grid is None and not self.pieces and self.floor_z == 0.0

    @property
    def boxes(self) -> tuple[Piece, ...]:
        """The pieces drawn as boxes (the others lie on the floor plane)."""
        return tuple(p for p in self.pieces if not (p.angle == 0.0 and p.z0 == self.floor_z))

    @property
    def extent(self) -> tuple[float, float, float]:
        """(x from, x to, half width) (m, scene frame) of the scene's geometry."""
        if self.grid is not None:
            (hx, hy), (cx, _) = self.grid.half_size, self.grid.center
            return (cx - hx, cx + hx, hy)
        end = self.pieces[-1].u1 if self.pieces else AHEAD
        return (-BEHIND, end, HALF_WIDTH)

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON) that :meth:`from_dict` rebuilds the same scene from."""
        return {"specs": list(self.specs), "start": list(self.start)}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "terrain") -> Terrain:
        """The scene of :meth:`to_dict`'s data; TerrainError naming ``where``."""
        if not isinstance(data, Mapping) or set(data) - {"specs", "start"}:
            raise TerrainError(f"{where}: expected a table of specs and start, got {data!r}")
        specs = data.get("specs", [])
        if not isinstance(specs, list | tuple) or not all(isinstance(s, str) for s in specs):
            raise TerrainError(f"{where}.specs: expected a list of spec texts, got {specs!r}")
        try:
            return cls(tuple(specs), tuple(data.get("start", (0.0, 0.0, 0.0))))
        except (TerrainError, TypeError, ValueError) as exc:
            raise TerrainError(f"{where}: {exc}") from None

    # ------------------------------------------------------------------ queries
    def local(self, x: ArrayLike, y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Scene coordinates (u ahead, v left; m) of world points (x, y) (m), broadcast."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        c, s = _rotation(self.start[2])
        dx, dy = xa - self.start[0], ya - self.start[1]
        return c * dx + s * dy, -s * dx + c * dy

    def world(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """World (x, y) (m) of scene points (u, v) (m), broadcast."""
        ua, va = np.broadcast_arrays(np.asarray(u, dtype=float), np.asarray(v, dtype=float))
        c, s = _rotation(self.start[2])
        return self.start[0] + c * ua - s * va, self.start[1] + s * ua + c * va

    def _pieces_at(self, u: NDArray[np.float64]) -> NDArray[np.intp]:
        starts = np.array([p.u0 for p in self.pieces])
        return np.clip(np.searchsorted(starts, u, side="right") - 1, 0, len(self.pieces) - 1)

    def _inside(self, u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.bool_]:
        lo, hi, hw = self.extent
        return (u >= lo) & (u <= hi) & (np.abs(v) <= hw)

    def height(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Ground height (m, world z) at world points (x, y) (m), broadcast (a 0-d array for
        scalars): the top of the scene's geometry, the floor plane outside it."""
        u, v = self.local(x, y)
        if self.grid is not None:
            z, inside = self.grid.height(u, v)
            return np.where(inside, z, self.floor_z)
        if not self.pieces:
            return np.full(u.shape, self.floor_z)
        i = self._pieces_at(u)
        u0 = np.array([p.u0 for p in self.pieces])[i]
        z0 = np.array([p.z0 for p in self.pieces])[i]
        grade = np.array([p.grade for p in self.pieces])[i]
        return np.where(self._inside(u, v), z0 + grade * (u - u0), self.floor_z)

    def normal(self, x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
        """Unit ground normals (..., 3) (world) at world points (x, y) (m), broadcast."""
        u, v = self.local(x, y)
        du = np.zeros(u.shape)
        dv = np.zeros(u.shape)
        if self.grid is not None:
            gu, gv = self.grid.slope(u, v)
            _, inside = self.grid.height(u, v)
            du, dv = np.where(inside, gu, 0.0), np.where(inside, gv, 0.0)
        elif self.pieces:
            grade = np.array([p.grade for p in self.pieces])[self._pieces_at(u)]
            du = np.where(self._inside(u, v), grade, 0.0)
        c, s = _rotation(self.start[2])
        n = np.stack([-(c * du - s * dv), -(s * du + c * dv), np.ones(u.shape)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)

