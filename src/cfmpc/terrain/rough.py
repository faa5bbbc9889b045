"""The height field of a ``rough`` spec (:class:`HeightGrid`) and its surface as MuJoCo sees it.

Heights: random values uniform in [-1, 1] on a square lattice of spacing WAVELENGTH_M (seeded
by SEED), interpolated between lattice nodes with a smoothstep in each direction (C1), times
a weight that is 0 within :data:`FLAT_RADIUS` of the start and rises (smoothstep) to 1 over
:data:`RAMP`; the result is scaled so that its largest |height| on the grid is AMP_CM
exactly: the amplitude, so heights lie in [-AMP_CM, AMP_CM] (peak to peak at most twice it).
The grid's nodes are the lattice's subdivided into cells of at most :data:`MAX_CELL`.

The surface is MuJoCo's height field over those nodes: two triangles per cell, split along
the diagonal from the node (row r, column c) to (r + 1, c + 1) (rows along y, columns along
x of the field's frame), heights stored as float32 in [0, 1] (exactly 0 and 1 at the lowest
and highest node, so MuJoCo's own normalisation leaves them unchanged) times the height
range. :meth:`HeightGrid.height` interpolates those triangles, so it is the ground a
straight-down ray hits.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from numpy.typing import NDArray

from cfmpc.terrain.spec import Rough

__all__ = ["FLAT_RADIUS", "RAMP", "MAX_CELL", "BASE", "HeightGrid", "rough_grid"]

#: The field is level (z = 0) within this distance (m) of the start.
FLAT_RADIUS = 0.35
#: Distance (m) over which it rises from level to full roughness.
RAMP = 0.5
#: Largest grid cell (m).
MAX_CELL = 0.05
#: Thickness (m) of the field's base below its lowest point (MuJoCo's hfield size[3]).
BASE = 0.1
_STREAM = 0x7E77  # the random stream of rough fields (with the spec's SEED)


def _smoothstep(s: NDArray[np.float64]) -> NDArray[np.float64]:
    return s * s * (3.0 - 2.0 * s)


@dataclasses.dataclass(frozen=True, eq=False)
class HeightGrid:
    """Heights on a regular grid in the scene frame (x ahead of the start, y to its left).

    u0, v0: scene coordinates (m) of node (row 0, column 0); cell: node spacing (m); data:
    (rows, columns) float32 in [0, 1], rows along y, columns along x; z0 (m): the height of
    data 0; scale (m): the height range (data 1 is z0 + scale)."""

    u0: float
    v0: float
    cell: float
    data: NDArray[np.float32]
    z0: float
    scale: float

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return (int(self.data.shape[0]), int(self.data.shape[1]))

    @property
    def half_size(self) -> tuple[float, float]:
        """Half extents (m) along x and y (MuJoCo's hfield size[0], size[1])."""
        rows, cols = self.shape
        return (0.5 * (cols - 1) * self.cell, 0.5 * (rows - 1) * self.cell)

    @property
    def center(self) -> tuple[float, float]:
        """Scene coordinates (m) of the grid's centre."""
        hx, hy = self.half_size
        return (self.u0 + hx, self.v0 + hy)

    def heights(self) -> NDArray[np.float64]:
        """Node heights (m), (rows, columns)."""
        return self.z0 + self.data.astype(np.float64) * self.scale

    def _cells(
        self, u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.bool_], NDArray[np.intp], NDArray[np.intp], NDArray[np.float64],
               NDArray[np.float64]]:
        rows, cols = self.shape
        a = (u - self.u0) / self.cell
        b = (v - self.v0) / self.cell
        inside = (a >= 0.0) & (a <= cols - 1) & (b >= 0.0) & (b <= rows - 1)
        c = np.clip(np.floor(a), 0, cols - 2).astype(np.intp)
        r = np.clip(np.floor(b), 0, rows - 2).astype(np.intp)
        return inside, r, c, np.clip(a - c, 0.0, 1.0), np.clip(b - r, 0.0, 1.0)

    def _corners(
        self, r: NDArray[np.intp], c: NDArray[np.intp]
    ) -> tuple[NDArray[np.float64], ...]:
        z = self.heights()
        return z[r, c], z[r, c + 1], z[r + 1, c], z[r + 1, c + 1]

    def height(
        self, u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """Surface height (m) at scene points (u, v) (m) and whether each lies on the grid."""
        inside, r, c, fu, fv = self._cells(u, v)
        z00, z10, z01, z11 = self._corners(r, c)
        upper = fv > fu  # the triangle (r, c), (r + 1, c), (r + 1, c + 1)
        z = np.where(upper, z00 + fu * (z11 - z01) + fv * (z01 - z00),
                     z00 + fu * (z10 - z00) + fv * (z11 - z10))
        return z, inside

    def slope(
        self, u: NDArray[np.float64], v: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The surface's gradient (dz/du, dz/dv) (-) at scene points (its triangle's)."""
        _, r, c, fu, fv = self._cells(u, v)
        z00, z10, z01, z11 = self._corners(r, c)
        upper = fv > fu
        du = np.where(upper, z11 - z01, z10 - z00) / self.cell
        dv = np.where(upper, z01 - z00, z11 - z10) / self.cell
        return du, dv


def rough_grid(f: Rough, behind: float, ahead: float, half_width: float) -> HeightGrid:
    """The height grid of ``f`` (module doc) covering at least [-behind, ahead] x
    [-half_width, half_width] (m) of the scene frame (its lattice nodes on the grid)."""
    lam = float(f.wavelength)
    n = max(1, math.ceil(lam / MAX_CELL - 1e-9))
    cell = lam / n
    i0 = -math.ceil(behind / lam - 1e-9)
    i1 = math.ceil(ahead / lam - 1e-9)
    j1 = math.ceil(half_width / lam - 1e-9)
    ni, nj = i1 - i0 + 1, 2 * j1 + 1
    rng = np.random.default_rng([int(f.seed), _STREAM])
    lattice = rng.uniform(-1.0, 1.0, (nj, ni))

    def along(m: int) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
        k = np.arange((m - 1) * n + 1)
        i = np.minimum(k // n, m - 2)
        return i, _smoothstep((k - i * n) / n)

    iu, su = along(ni)
    jv, sv = along(nj)
    cols = lattice[:, iu] * (1.0 - su) + lattice[:, iu + 1] * su  # (nj, columns)
    noise = cols[jv, :] * (1.0 - sv)[:, None] + cols[jv + 1, :] * sv[:, None]
    u = i0 * lam + cell * np.arange(iu.size)
    v = -j1 * lam + cell * np.arange(jv.size)
    r = np.hypot(u[None, :], v[:, None])
    weight = _smoothstep(np.clip((r - FLAT_RADIUS) / RAMP, 0.0, 1.0))
    field = weight * noise
    peak = float(np.max(np.abs(field)))
    amp = f.amp_cm / 100.0
    h = field * (amp / peak) if peak > 0.0 and amp > 0.0 else np.zeros_like(field)
    lo, hi = float(h.min()), float(h.max())
    span = hi - lo
    data = ((h - lo) / span if span > 0.0 else np.zeros_like(h)).astype(np.float32)
    return HeightGrid(u0=float(u[0]), v0=float(v[0]), cell=cell, data=data, z0=lo, scale=span)
