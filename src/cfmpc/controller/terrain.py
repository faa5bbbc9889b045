"""The ground under and ahead of the robot, estimated from its footholds (ours).

A foothold is where a sole rests on the ground (its centre; the lowest corner of a sole tilted
against the estimated plane) at an accepted touchdown or a timed-out wait (the measured state's
kinematics; :mod:`cfmpc.controller.events`). The ground is the plane ``z = a + b x + c y``
fitted by weighted least squares to the last ``footholds`` footholds (weight halving with each
older one); with fewer than 3 footholds, or footholds nearly on one line, only the height is
fitted (b = c = 0). Each fit
is blended into the estimate with weight ``filter`` (its slope, and its height at the newest
foothold), and the slope is kept within ``tilt_max``; a sole's tilt on a slope below
``tilt_min`` is 0.

What the references read (:meth:`TerrainEstimate.height`): the plane's height with the
soft-contact band removed: a height in [-depth, rest] (m) counts as the floor z = 0, deeper
ones as ``z + depth``, higher ones as ``z - rest`` (depth: the band a standing foot's support
height is clipped to, the sole's penetration in MuJoCo's soft contact; rest: the height up to
which a sole rests on the floor), so footholds on a flat floor give the flat floor exactly.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TerrainEstimate"]

#: Footholds whose spread across their main line is below this (m) are taken as collinear.
_COLLINEAR_SPREAD = 0.02


class TerrainEstimate:
    """Filtered ground plane from footholds (see the module doc); heights in m."""

    def __init__(self, *, footholds: int, filter: float, tilt_max: float, tilt_min: float,
                 depth: float, rest: float = 0.0) -> None:
        self.capacity = int(footholds)
        self.alpha = float(filter)
        self.slope_max = math.tan(float(tilt_max))
        self.slope_min = math.tan(float(tilt_min))
        self.depth = float(depth)
        self.rest = float(rest)
        self.reset()

    def reset(self) -> None:
        """Forget the footholds: the floor z = 0."""
        self.points = np.zeros((0, 3))
        """Recent footholds, oldest first (world, m)."""
        self.plane = np.zeros(3)
        """Filtered (a, b, c) of z = a + b x + c y."""
        self.fitted = False

    def add(self, p: np.ndarray) -> None:
        """A new foothold (3,) world (m): refit and filter the plane."""
        p = np.asarray(p, dtype=float).reshape(3)
        self.points = np.vstack([self.points, p])[-self.capacity:]
        new = self.fit(self.points)
        if not self.fitted:
            self.plane, self.fitted = new, True
            return
        a = self.alpha
        slope = (1.0 - a) * self.plane[1:] + a * new[1:]
        z_old = self.plane[0] + self.plane[1:] @ p[:2]
        z_new = new[0] + new[1:] @ p[:2]
        z = (1.0 - a) * z_old + a * z_new
        self.plane = np.array([z - slope @ p[:2], slope[0], slope[1]])

    def fit(self, pts: np.ndarray) -> np.ndarray:
        """(a, b, c) of the weighted least-squares plane of footholds (k, 3), oldest first."""
        k = pts.shape[0]
        w = 0.5 ** np.arange(k - 1, -1, -1, dtype=float)
        zbar = float(w @ pts[:, 2] / w.sum())
        if k < 3:
            return np.array([zbar, 0.0, 0.0])
        xy0 = w @ pts[:, :2] / w.sum()
        d = pts[:, :2] - xy0
        cov = (d * w[:, None]).T @ d / w.sum()
        if float(np.linalg.eigvalsh(cov)[0]) < _COLLINEAR_SPREAD ** 2:
            return np.array([zbar, 0.0, 0.0])
        sw = np.sqrt(w)
        A = np.column_stack([np.ones(k), d]) * sw[:, None]
        sol = np.linalg.lstsq(A, pts[:, 2] * sw, rcond=None)[0]
        slope = sol[1:]
        norm = float(np.hypot(*slope))
        if norm > self.slope_max:
            slope = slope * (self.slope_max / norm)
        return np.array([sol[0] - slope @ xy0, slope[0], slope[1]])

    def raw_height(self, x: float, y: float) -> float:
        """The plane's height at world (x, y) (m)."""
        return float(self.plane[0] + self.plane[1] * x + self.plane[2] * y)

    def height(self, x: float, y: float) -> float:
        """The ground height the references use at (x, y) (m): the soft-contact band removed."""
        z = self.raw_height(x, y)
        return z - min(max(z, -self.depth), self.rest)

    def tilt(self, yaw: float) -> tuple[float, float]:
        """(roll, pitch) (rad) of a sole with this yaw (rad) lying on the plane (ZYX); 0 for a
        slope below ``tilt_min`` (the floor's fitting noise)."""
        b, c = float(self.plane[1]), float(self.plane[2])
        if math.hypot(b, c) < self.slope_min:
            return 0.0, 0.0
        cy, sy = math.cos(yaw), math.sin(yaw)
        along, across = b * cy + c * sy, -b * sy + c * cy  # slope along / across the sole
        return math.atan(across), -math.atan(along)
