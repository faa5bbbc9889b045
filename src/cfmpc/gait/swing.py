"""Swing-foot height arc and its time derivative.

``h(s) = 64 H (s (1 - s))^3`` for the phase in swing ``s in [0, 1]``: a degree-6 polynomial,
symmetric about mid-swing, with ``h(0) = h(1) = 0``, apex ``h(1/2) = H`` (the clearance) and
``h'(0) = h'(1) = 0`` (also ``h''`` = 0 at both ends, so the vertical velocity AND acceleration
references vanish at lift-off and touchdown). With swing duration ``T``:
``dh/dt = h'(s) / T = 192 H (s (1 - s))^2 (1 - 2 s) / T``.

Between a lift-off height ``z0`` and a landing height ``z1`` (uneven ground), the arc rides on
the smooth step ``z0 + (z1 - z0) b(s)``, ``b(s) = s^3 (10 - 15 s + 6 s^2)`` (zero velocity
and acceleration at both ends), with the apex raised to ``H + |z1 - z0| / 2``: at mid-swing
the foot is ``H`` above the higher of the two heights.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

__all__ = ["swing_height", "swing_arc", "swing_arc_sx", "swing_arc_between_sx"]


def _arc(s, clearance: float, swing_time: float):
    """(h, vz) of a phase already clipped to [0, 1]: numpy arrays or CasADi SX alike."""
    b = s * (1.0 - s)
    b2 = b * b
    return (64.0 * clearance) * b2 * b, (192.0 * clearance / swing_time) * b2 * (1.0 - 2.0 * s)


def swing_height(s: np.ndarray | float, clearance: float) -> np.ndarray:
    """Foot height ``h(s)`` (m) for the swing phase ``s`` in [0, 1] and apex ``clearance`` (m)."""
    return _arc(np.clip(np.asarray(s, dtype=float), 0.0, 1.0), clearance, 1.0)[0]


def swing_arc(
    s: np.ndarray | float, clearance: float, swing_time: float
) -> tuple[np.ndarray, np.ndarray]:
    """Height (m) and vertical velocity (m/s) references at swing phase ``s`` in [0, 1].

    ``clearance``: apex height (m); ``swing_time``: swing duration (s).
    """
    return _arc(np.clip(np.asarray(s, dtype=float), 0.0, 1.0), clearance, swing_time)


def swing_arc_sx(s: ca.SX, clearance: float, swing_time: float) -> tuple[ca.SX, ca.SX]:
    """:func:`swing_arc` of a symbolic phase (the same operations)."""
    return _arc(ca.fmin(ca.fmax(s, 0.0), 1.0), clearance, swing_time)


def swing_arc_between_sx(s: ca.SX, z0: ca.SX, z1: ca.SX, clearance: float, swing_time: float
                         ) -> tuple[ca.SX, ca.SX]:
    """Height (m) and vertical velocity (m/s) of the arc from height z0 at lift-off to z1 at
    touchdown (module doc); with z0 = z1 = 0 the values of :func:`swing_arc_sx`."""
    s = ca.fmin(ca.fmax(s, 0.0), 1.0)
    rise = z1 - z0
    h, vz = _arc(s, clearance + 0.5 * ca.fabs(rise), swing_time)
    s2 = s * s
    step = s2 * s * (10.0 - 15.0 * s + 6.0 * s2)
    dstep = 30.0 * s2 * (1.0 - s) * (1.0 - s)
    return z0 + rise * step + h, rise * dstep / swing_time + vz
