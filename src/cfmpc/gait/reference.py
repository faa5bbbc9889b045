"""Gait references sampled on the MPC's non-uniform node times, once per control tick.

For a tick at ``t0`` the ``n + 1`` node times are ``t0 + HorizonConfig.node_times()``: WB nodes
``t0 + k dt_wb`` (``k = 0..n_wb``), then SRB nodes every ``dt_srb``. Row ``n_wb`` is the
transition node: it is both the WB terminal node ``x_wb,N_wb`` (cost ``L_t``, constraints
``h_t``) and the SRB initial node ``x_srb,0`` (whose input acts over the first SRB interval).

Contact flag of a stage spanning a contact change: the flag of a node is the schedule's contact
at the node's START time ``t_k`` (the interval ``[t_k, t_k + dt_k)`` is governed by the input
``u_k``, which forward Euler holds constant over it). With the half-open schedule intervals, a
stage starting exactly at a touchdown is a contact stage; one starting exactly at a lift-off is
a swing stage.

Approach flags: a foot is in approach at WB node ``k`` (rows ``0..n_wb``, the transition node
included since ``L_t`` reuses the WB terms) iff it is in swing at ``t_k`` and touches down
within ``approach_steps * dt_wb`` after ``t_k``, i.e. ``t_k in [t_td - window, t_td)``. With one
step this is exactly one WB node per touchdown. SRB rows are never approach rows.

Base references: velocity ``(vx, vy, 0, 0, 0, wz)`` in the base frame at every node; height
``target.base_height`` (or the robot's standing height); yaw ``wz (t_k - t0)`` and planar
position (unicycle integration of the commanded velocity) relative to the base at ``t0``.
"""

from __future__ import annotations

import dataclasses
import enum

import casadi as ca
import numpy as np

from cfmpc.errors import ConfigError
from cfmpc.gait.config import GaitConfig, HorizonConfig, TargetConfig
from cfmpc.gait.schedule import EVENT_TOL, ContactSchedule
from cfmpc.gait.swing import swing_arc, swing_arc_sx

__all__ = ["NodeKind", "GaitReference", "HorizonSampler"]


class NodeKind(enum.IntEnum):
    """Role of a horizon row."""

    WB = 0
    """Whole-body stage node ``x_wb,k``, ``k < n_wb`` (has an input)."""
    TRANSITION = 1
    """``x_wb,N_wb`` = time of ``x_srb,0``; with ``n_srb = 0`` it is the final node."""
    SRB = 2
    """SRB stage node ``x_srb,j``, ``0 < j < n_srb``."""
    TERMINAL = 3
    """Final SRB node ``x_srb,N_srb`` (terminal cost ``L_f``)."""


@dataclasses.dataclass(frozen=True, slots=True)
class GaitReference:
    """References on the ``n + 1`` horizon rows (rows: nodes; feet: 0 = left, 1 = right).

    ``dt``, ``kind`` and the ``base_*`` arrays are read-only and shared between ticks.
    """

    t: np.ndarray
    """Absolute node times (s), ``(n+1,)``."""
    dt: np.ndarray
    """Length of the interval starting at each node (s), ``(n+1,)``; 0 at the last node."""
    kind: np.ndarray
    """:class:`NodeKind` codes, int8 ``(n+1,)``."""
    contact: np.ndarray
    """Contact flags c_{i,k} at the node start times, bool ``(n+1, 2)``."""
    swing_phase: np.ndarray
    """Phase in swing s in [0, 1] (0 for feet in contact), ``(n+1, 2)``."""
    foot_height: np.ndarray
    """Foot height reference h_ref (m), 0 in contact, ``(n+1, 2)``."""
    foot_vz: np.ndarray
    """Vertical foot velocity reference dh_ref/dt (m/s), 0 in contact, ``(n+1, 2)``."""
    approach: np.ndarray
    """Swing foot within the approach window before touchdown (WB rows only), bool ``(n+1, 2)``."""
    time_to_touchdown: np.ndarray
    """Time from the node to the foot's next touchdown (s), ``(n+1, 2)``."""
    base_vel: np.ndarray
    """Base velocity reference (vx, vy, vz, wx, wy, wz), base frame (m/s, rad/s), ``(n+1, 6)``."""
    base_height: np.ndarray
    """Base height reference (m), ``(n+1,)``."""
    base_yaw: np.ndarray
    """Yaw reference relative to the yaw at t0 (rad), ``(n+1,)``."""
    base_xy: np.ndarray
    """Planar position relative to the base at t0, in its heading frame (m), ``(n+1, 2)``."""


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.flags.writeable = False
    return a


class HorizonSampler:
    """Samples :class:`GaitReference` on a fixed horizon; :meth:`sample` is called every tick."""

    def __init__(
        self,
        schedule: ContactSchedule,
        horizon: HorizonConfig,
        target: TargetConfig,
        *,
        swing_height: float,
        approach_steps: int = 1,
        standing_height: float | None = None,
    ) -> None:
        """``swing_height``: arc clearance (m); ``standing_height``: base height used when
        ``target.base_height`` is None (m)."""
        height = target.base_height if target.base_height is not None else standing_height
        if height is None:
            raise ConfigError(
                "target.base_height: not set, and no standing height of the robot was given"
            )
        self.schedule = schedule
        self.horizon = horizon
        self.swing_height = float(swing_height)
        self.approach_window = approach_steps * horizon.dt_wb + EVENT_TOL
        """Approach window before touchdown (s)."""
        n_wb, n = horizon.n_wb, horizon.n
        self._offsets = _frozen(horizon.node_times())
        self._dt = _frozen(horizon.node_dt())
        kind = np.full(n + 1, NodeKind.SRB, dtype=np.int8)
        kind[:n_wb] = NodeKind.WB
        kind[n_wb] = NodeKind.TRANSITION
        if horizon.n_srb > 0:
            kind[n] = NodeKind.TERMINAL
        self._kind = _frozen(kind)
        self._wb_rows = _frozen((kind <= NodeKind.TRANSITION)[:, None])
        self._base_height = _frozen(np.full(n + 1, float(height)))
        self.set_target(target.vx, target.vy, target.wz)

    @property
    def target(self) -> tuple[float, float, float]:
        """Commanded base velocity (vx, vy in m/s, base frame; wz in rad/s)."""
        return self._target

    def set_target(self, vx: float, vy: float, wz: float) -> None:
        """Command a new base velocity (vx, vy in m/s, base frame; wz in rad/s) from the next
        :meth:`sample` on (the config's ``target`` is the initial command)."""
        vx, vy, wz = float(vx), float(vy), float(wz)
        for name, value in (("vx", vx), ("vy", vy), ("wz", wz)):
            if not np.isfinite(value):
                raise ConfigError(f"target.{name}: must be finite, got {value!r}")
        self._target = (vx, vy, wz)
        n = self.horizon.n
        vel = np.array([vx, vy, 0.0, 0.0, 0.0, wz])
        self._base_vel = _frozen(np.tile(vel, (n + 1, 1)))
        tau = self._offsets
        self._base_yaw = _frozen(wz * tau)
        if abs(wz) > 1e-9:
            sin, cos1 = np.sin(wz * tau), 1.0 - np.cos(wz * tau)
            x = (vx * sin - vy * cos1) / wz
            y = (vx * cos1 + vy * sin) / wz
        else:
            x, y = vx * tau, vy * tau
        self._base_xy = _frozen(np.stack([x, y], axis=1))

    @classmethod
    def from_config(cls, gait: GaitConfig, horizon: HorizonConfig, target: TargetConfig, *,
                    standing_height: float | None = None) -> HorizonSampler:
        """Sampler of the gait layer's config sections; ``standing_height`` (m) as in
        __init__."""
        return cls(
            ContactSchedule.from_config(gait),
            horizon,
            target,
            swing_height=gait.swing_height,
            approach_steps=gait.approach_steps,
            standing_height=standing_height,
        )

    def node_times(self, t0: float) -> np.ndarray:
        """Absolute node times of a tick at ``t0`` (s), ``(n+1,)``."""
        return t0 + self._offsets

    def commanded(self, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                            np.ndarray]:
        """The node times of a tick at ``t0`` and the references the command fixes: (t,
        base_vel, base_height, base_xy, base_yaw), as in :meth:`sample` (no schedule)."""
        return (self.node_times(t0), self._base_vel, self._base_height, self._base_xy,
                self._base_yaw)

    def sample_sx(self, t: ca.SX) -> dict[str, ca.SX]:
        """The schedule part of :meth:`sample` for symbolic node times ``t`` ((n+1) x 1):
        contact and approach (1.0 / 0.0), swing_phase, foot_height, foot_vz and
        time_to_touchdown, each (n+1) x 2, the same operations as :meth:`sample`."""
        contact, phase, ttd = self.schedule.state_sx(t)
        h, vz = swing_arc_sx(phase, self.swing_height, self.schedule.swing_time)
        wb = ca.DM(np.repeat(self._wb_rows.astype(float), 2, axis=1))
        approach = ca.if_else(ttd <= self.approach_window, 1.0, 0.0) * wb * (1.0 - contact)
        return {"contact": contact, "approach": approach, "swing_phase": phase,
                "foot_height": h, "foot_vz": vz, "time_to_touchdown": ttd}

    def sample(self, t0: float) -> GaitReference:
        """All references for the tick at time ``t0`` (s)."""
        t = t0 + self._offsets
        st = self.schedule.state(t)
        h, vz = swing_arc(st.swing_phase, self.swing_height, self.schedule.swing_time)
        approach = self._wb_rows & ~st.contact & (st.time_to_touchdown <= self.approach_window)
        return GaitReference(
            t=t,
            dt=self._dt,
            kind=self._kind,
            contact=st.contact,
            swing_phase=st.swing_phase,
            foot_height=h,
            foot_vz=vz,
            approach=approach,
            time_to_touchdown=st.time_to_touchdown,
            base_vel=self._base_vel,
            base_height=self._base_height,
            base_yaw=self._base_yaw,
            base_xy=self._base_xy,
        )
