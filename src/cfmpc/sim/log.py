"""Per-tick run log in memory: recorded by the loop (:class:`LogRecorder`), a :class:`RunLog`.

One row per control tick, taken at the tick start (the state the controller saw):

==================  ============  ==========================================================
field               shape         meaning (units)
==================  ============  ==========================================================
t                   (n,)          simulated time of the tick (s)
q, v                (n, nq/nv)    Pinocchio state (m, rad; m/s, rad/s, base twist in base)
qpos, qvel          (n, nq/nv)    MuJoCo state (base linear velocity in world)
tau_cmd             (n, nj)       controller torques, joint order (N m)
tau                 (n, nj)       joint torques applied after clipping to ctrlrange (N m)
ctrl                (n, nu)       actuator controls applied, actuator order (N m for motors)
clipped             (n,)          any control clipped this tick
t_apply             (n,)          time the tick's torque started acting (s); = t unless realtime
contact_force       (n, 2, 3)     floor force on each foot (left, right), world frame (N)
foot_height         (n, 2)        sole site heights (m)
push_force          (n, 3)        external base force at the tick start, world (N)
solve_s             (n,)          the controller's reported step time (s)
step_s              (n,)          step time measured by the loop's clock (s)
sqp_iter, cost      (n,)          SQP iterations (-), NLP cost (-)
status, ok          (n,)          solver status (-), False = fallback used
fallback            (n,)          fallback reason, "" for none
contact_plan        (n, 2)        planned contact now (left, right)
command             (n, 3)        commanded base velocity vx, vy (m/s, base frame), wz (rad/s)
timing[k]           (n,)          solve-time breakdown (s), NaN where a tick lacks key k
predicted[k]        (n, ...)      predicted trajectories; NaN where a tick lacks k
stats[k]            (n, ...)      solver statistics (e.g. qp_iter: HPIPM iterations of each SQP
                                  iteration); NaN where a tick lacks k
final_qpos/qvel     (nq,)/(nv,)   MuJoCo state where the run stopped (at meta["t_end"])
==================  ============  ==========================================================

``meta`` (JSON) holds the config, robot, versions, command line and the outcome:
``outcome`` in {"completed", "fell", "error", "failed", "interrupted", "truncated"},
``reason``, ``t_end`` (s), ``fall_time_s``, ``fall_reason``, wall times (s), ``live_events``
(commands of a live input: time, kind and value). ``command`` is optional in the file: logs
written before it existed load with the constant ``meta["target_velocity"]``. With a sensor
model (:class:`cfmpc.sim.plant.Plant`), ``q`` / ``v`` are the measurement the controller
received and ``qpos`` / ``qvel`` the true MuJoCo state.

Its files (one ``.npz`` plus ``meta.json``, and the chunks written as the run goes:
``LogRecorder(chunk_dir=...)`` writes every ``chunk_ticks`` ticks one file
``chunk-NNNNN.npz``, to a temporary name then renamed, so a chunk is always whole):
:mod:`cfmpc.sim.logfile`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cfmpc.errors import CfmpcError
from cfmpc.sim.types import TickResult

__all__ = [
    "FORMAT",
    "CHUNK_TICKS",
    "CHUNK_GLOB",
    "ARRAY_FIELDS",
    "TICK_FIELDS",
    "LogError",
    "RunLog",
    "LogRecorder",
    "json_safe",
]

#: Log format tag stored in ``meta["format"]``.
FORMAT = "cfmpc-runlog/1"
#: Ticks per chunk by default (1 s at 100 Hz).
CHUNK_TICKS = 100
#: The chunk files of a chunk folder, in tick order when sorted by name.
CHUNK_GLOB = "chunk-*.npz"

_TIMING = "timing."
_PRED = "predicted."
_STATS = "stats."


class LogError(CfmpcError):
    """A run log file is missing, unreadable or not a cfmpc run log."""


Array = NDArray[Any]


@dataclass(eq=False)
class RunLog:
    """A run's per-tick arrays (see the module table) and its metadata."""

    meta: dict[str, Any]
    t: Array
    q: Array
    v: Array
    qpos: Array
    qvel: Array
    tau_cmd: Array
    tau: Array
    ctrl: Array
    clipped: Array
    t_apply: Array
    contact_force: Array
    foot_height: Array
    push_force: Array
    solve_s: Array
    step_s: Array
    sqp_iter: Array
    cost: Array
    status: Array
    ok: Array
    fallback: Array
    contact_plan: Array
    final_qpos: Array
    final_qvel: Array
    timing: dict[str, Array] = field(default_factory=dict)
    predicted: dict[str, Array] = field(default_factory=dict)
    stats: dict[str, Array] = field(default_factory=dict)
    command: Array | None = None

    def __post_init__(self) -> None:
        n = int(np.shape(self.t)[0])
        if self.command is None or np.shape(self.command) != (n, 3):
            target = self.meta.get("target_velocity") or [math.nan] * 3
            self.command = np.tile(np.asarray(target, dtype=float), (n, 1))

    @property
    def n_ticks(self) -> int:
        """Number of logged ticks (-)."""
        return int(self.t.shape[0])

    @property
    def t_end(self) -> float:
        """Simulated time where the run stopped (s)."""
        return float(self.meta.get("t_end", self.t[-1] if self.n_ticks else 0.0))

    @property
    def outcome(self) -> str:
        """Run outcome: completed, fell, error, failed, interrupted or truncated."""
        return str(self.meta.get("outcome", "unknown"))

    @property
    def reason(self) -> str | None:
        """Why the run stopped early, None when it completed."""
        return self.meta.get("reason")

    @property
    def fell(self) -> bool:
        """Whether the robot fell."""
        return self.outcome == "fell"

    def arrays(self) -> dict[str, Array]:
        """Every array by its name in the ``.npz`` (``timing.K``, ``predicted.K``,
        ``stats.K`` for the dicts' entries); the meta is not included."""
        out: dict[str, Array] = {name: getattr(self, name) for name in ARRAY_FIELDS}
        out["command"] = self.command
        out.update({_TIMING + k: v for k, v in self.timing.items()})
        out.update({_PRED + k: v for k, v in self.predicted.items()})
        out.update({_STATS + k: v for k, v in self.stats.items()})
        return out

    @classmethod
    def from_arrays(cls, meta: dict[str, Any], data: Mapping[str, Array]) -> RunLog:
        """The log of :meth:`arrays` (every name of :data:`ARRAY_FIELDS` present) and meta."""
        return cls(
            meta=meta,
            timing={k[len(_TIMING) :]: v for k, v in data.items() if k.startswith(_TIMING)},
            predicted={k[len(_PRED) :]: v for k, v in data.items() if k.startswith(_PRED)},
            stats={k[len(_STATS) :]: v for k, v in data.items() if k.startswith(_STATS)},
            command=data.get("command"),
            **{name: data[name] for name in ARRAY_FIELDS},
        )


#: The per-tick arrays (and the final state) of a log, always in its file.
ARRAY_FIELDS = tuple(
    f.name for f in fields(RunLog)
    if f.name not in ("meta", "timing", "predicted", "stats", "command")
)
#: The per-tick arrays: one row per tick.
TICK_FIELDS = tuple(n for n in ARRAY_FIELDS if not n.startswith("final_"))


def json_safe(obj: Any) -> Any:
    """Plain JSON data from numpy scalars / arrays, tuples, Paths; NaN and inf become None."""
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist())
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


# ---------------------------------------------------------------------------------------------
# recording


def _shape(val: Any) -> tuple[int, ...]:
    if isinstance(val, np.ndarray):
        return val.shape
    if isinstance(val, float | int):
        return ()
    return np.shape(val)


def _stack_dicts(rows: list[dict[str, Any]]) -> dict[str, Array]:
    """Stack per-tick dicts of arrays; a key missing or mis-shaped in a tick is NaN there."""
    shapes: dict[str, tuple[int, ...]] = {}
    for row in rows:
        for k, val in row.items():
            if k not in shapes:
                shapes[k] = _shape(val)
    out: dict[str, Array] = {}
    for k, shape in shapes.items():
        vals = [row.get(k) for row in rows]
        if all(v is not None and _shape(v) == shape for v in vals):
            out[k] = np.array(vals, dtype=float).reshape((len(rows),) + shape)
            continue
        arr = np.full((len(rows),) + shape, np.nan)
        for i, val in enumerate(vals):
            if val is not None and _shape(val) == shape:
                arr[i] = val
        out[k] = arr
    return out


class LogRecorder:
    """Collects ticks in lists (cheap appends) and builds a :class:`RunLog`.

    chunk_dir: write every ``chunk_ticks`` new ticks to ``chunk_dir/chunk-NNNNN.npz`` as they
    come (see the module doc); a chunk that cannot be written stops the chunking and is
    noted in ``meta["log_chunks_error"]``, the run goes on.
    """

    def __init__(self, *, nq: int, nv: int, nq_mj: int, nj: int, nu: int, meta: dict[str, Any],
                 chunk_dir: str | Path | None = None, chunk_ticks: int = CHUNK_TICKS):
        self.sizes = {"nq": nq, "nv": nv, "nq_mj": nq_mj, "nj": nj, "nu": nu}
        self.meta = meta
        self.chunk_dir = Path(chunk_dir) if chunk_dir is not None else None
        self.chunk_ticks = max(1, int(chunk_ticks))
        self._flushed = 0
        self._chunks = 0
        self._rows: dict[str, list[Any]] = {name: [] for name in TICK_FIELDS}
        self._timing: list[dict[str, float]] = []
        self._command: list[Array] = []
        self._predicted: list[dict[str, Any]] = []
        self._stats: list[dict[str, Any]] = []
        self.final_qpos = np.full(nq_mj, np.nan)
        self.final_qvel = np.full(nv, np.nan)

    def __len__(self) -> int:
        return len(self._rows["t"])

    def add(
        self,
        *,
        t: float,
        q: Array,
        v: Array,
        qpos: Array,
        qvel: Array,
        tau_cmd: Array,
        tau: Array,
        ctrl: Array,
        clipped: bool,
        t_apply: float,
        contact_force: Array,
        foot_height: Array,
        push_force: Array,
        step_s: float,
        result: TickResult,
        command: Array | None = None,
    ) -> None:
        """Append one tick (arrays are copied); command: (vx, vy, wz), default the meta's
        ``target_velocity``."""
        r = self._rows
        r["t"].append(t)
        r["q"].append(np.array(q, dtype=float))
        r["v"].append(np.array(v, dtype=float))
        r["qpos"].append(np.array(qpos, dtype=float))
        r["qvel"].append(np.array(qvel, dtype=float))
        r["tau_cmd"].append(np.array(tau_cmd, dtype=float))
        r["tau"].append(np.array(tau, dtype=float))
        r["ctrl"].append(np.array(ctrl, dtype=float))
        r["clipped"].append(bool(clipped))
        r["t_apply"].append(t_apply)
        r["contact_force"].append(np.array(contact_force, dtype=float))
        r["foot_height"].append(np.array(foot_height, dtype=float))
        r["push_force"].append(np.array(push_force, dtype=float))
        r["solve_s"].append(float(result.solve_s))
        r["step_s"].append(step_s)
        r["sqp_iter"].append(int(result.sqp_iter))
        r["cost"].append(float(result.cost))
        r["status"].append(int(result.status))
        r["ok"].append(bool(result.ok))
        r["fallback"].append(result.fallback or "")
        r["contact_plan"].append(np.asarray(result.contact_plan, dtype=bool).reshape(2))
        self._timing.append({k: float(x) for k, x in (result.timing or {}).items()})
        self._predicted.append(
            {k: np.array(x, dtype=float) for k, x in (result.predicted or {}).items()}
        )
        self._stats.append({k: np.array(x, dtype=float) for k, x in (result.stats or {}).items()})
        if command is None:
            command = self.meta.get("target_velocity") or [math.nan] * 3
        self._command.append(np.array(command, dtype=float).reshape(3))
        if self.chunk_dir is not None and len(self) - self._flushed >= self.chunk_ticks:
            self.flush_chunk()

    def flush_chunk(self) -> Path | None:
        """Write the ticks not yet in a chunk as the next chunk file; its path (None if there
        was nothing to write or chunking is off)."""
        if self.chunk_dir is None or len(self) == self._flushed:
            return None
        part = self._build(self._flushed, len(self))
        path = self.chunk_dir / f"chunk-{self._chunks:05d}.npz"
        tmp = self.chunk_dir / f"chunk-{self._chunks:05d}.tmp"
        try:
            with open(tmp, "wb") as fh:
                np.savez(fh, **part.arrays())
            os.replace(tmp, path)
        except OSError as exc:
            self.meta["log_chunks_error"] = f"{path}: {exc}"
            self.chunk_dir = None
            return None
        self._flushed = len(self)
        self._chunks += 1
        return path

    def build(self) -> RunLog:
        """The log so far (safe to call at any point, also with no ticks)."""
        return self._build(0, len(self))

    def _build(self, i0: int, i1: int) -> RunLog:
        """A log of ticks [i0, i1)."""
        s = self.sizes
        empty = {
            "q": (0, s["nq"]),
            "v": (0, s["nv"]),
            "qpos": (0, s["nq_mj"]),
            "qvel": (0, s["nv"]),
            "tau_cmd": (0, s["nj"]),
            "tau": (0, s["nj"]),
            "ctrl": (0, s["nu"]),
            "contact_force": (0, 2, 3),
            "foot_height": (0, 2),
            "push_force": (0, 3),
            "contact_plan": (0, 2),
        }
        dtypes = {
            "clipped": bool,
            "ok": bool,
            "contact_plan": bool,
            "sqp_iter": np.int64,
            "status": np.int64,
            "fallback": str,
        }
        arrays: dict[str, Array] = {}
        for name, all_rows in self._rows.items():
            rows = all_rows[i0:i1]
            dt = dtypes.get(name, float)
            if rows:
                arrays[name] = np.array(rows, dtype=dt)
            else:
                arrays[name] = np.zeros(empty.get(name, (0,)), dtype=dt)
        return RunLog(
            meta=dict(self.meta),
            final_qpos=self.final_qpos.copy(),
            final_qvel=self.final_qvel.copy(),
            timing=_stack_dicts(self._timing[i0:i1]),
            predicted=_stack_dicts(self._predicted[i0:i1]),
            stats=_stack_dicts(self._stats[i0:i1]),
            command=np.array(self._command[i0:i1]).reshape(-1, 3),
            **arrays,
        )
