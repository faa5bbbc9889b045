"""Per-tick run log: recorded by the loop, saved as one ``.npz`` plus ``meta.json``.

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
``outcome`` in {"completed", "fell", "error", "failed", "interrupted"}, ``reason``,
``t_end`` (s), ``fall_time_s``, ``fall_reason``, wall times (s), ``live_events`` (commands
of a live input: time, kind and value). ``command`` is optional in the file: logs written
before it existed load with the constant ``meta["target_velocity"]``.
"""

from __future__ import annotations

import io
import json
import math
import os
import zipfile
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
    "LOG_FILE",
    "META_FILE",
    "LogError",
    "RunLog",
    "LogRecorder",
    "save_log",
    "load_log",
    "json_safe",
]

#: Log format tag stored in ``meta["format"]``.
FORMAT = "cfmpc-runlog/1"
#: File names inside a run's output directory.
LOG_FILE = "log.npz"
META_FILE = "meta.json"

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
        """Run outcome: completed, fell, error, failed or interrupted."""
        return str(self.meta.get("outcome", "unknown"))

    @property
    def reason(self) -> str | None:
        """Why the run stopped early, None when it completed."""
        return self.meta.get("reason")

    @property
    def fell(self) -> bool:
        """Whether the robot fell."""
        return self.outcome == "fell"


_ARRAY_FIELDS = tuple(
    f.name for f in fields(RunLog)
    if f.name not in ("meta", "timing", "predicted", "stats", "command")
)
_TICK_FIELDS = tuple(n for n in _ARRAY_FIELDS if not n.startswith("final_"))
_OPTIONAL_FIELDS = ("command",)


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


def _stack_dicts(rows: list[dict[str, Any]]) -> dict[str, Array]:
    """Stack per-tick dicts of arrays; a key missing or mis-shaped in a tick is NaN there."""
    shapes: dict[str, tuple[int, ...]] = {}
    for row in rows:
        for k, val in row.items():
            shapes.setdefault(k, np.shape(val))
    out: dict[str, Array] = {}
    for k, shape in shapes.items():
        arr = np.full((len(rows),) + shape, np.nan)
        for i, row in enumerate(rows):
            val = row.get(k)
            if val is not None and np.shape(val) == shape:
                arr[i] = val
        out[k] = arr
    return out


class LogRecorder:
    """Collects ticks in lists (cheap appends) and builds a :class:`RunLog`."""

    def __init__(self, *, nq: int, nv: int, nq_mj: int, nj: int, nu: int, meta: dict[str, Any]):
        self.sizes = {"nq": nq, "nv": nv, "nq_mj": nq_mj, "nj": nj, "nu": nu}
        self.meta = meta
        self._rows: dict[str, list[Any]] = {name: [] for name in _TICK_FIELDS}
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

    def build(self) -> RunLog:
        """The log so far (safe to call at any point, also with no ticks)."""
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
        for name, rows in self._rows.items():
            dt = dtypes.get(name, float)
            if rows:
                arrays[name] = np.array(rows, dtype=dt)
            else:
                arrays[name] = np.zeros(empty.get(name, (0,)), dtype=dt)
        return RunLog(
            meta=dict(self.meta),
            final_qpos=self.final_qpos.copy(),
            final_qvel=self.final_qvel.copy(),
            timing=_stack_dicts(self._timing),
            predicted=_stack_dicts(self._predicted),
            stats=_stack_dicts(self._stats),
            command=np.array(self._command).reshape(-1, 3),
            **arrays,
        )


# ---------------------------------------------------------------------------------------------
# files


def save_log(log: RunLog, out_dir: str | Path) -> Path:
    """Write ``out_dir/log.npz`` (arrays + embedded meta) and ``out_dir/meta.json``.

    Both are written to a temporary name first and renamed, so a crash never leaves a
    half-written log. Returns the ``.npz`` path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    meta = json_safe(dict(log.meta, format=FORMAT))
    meta_text = json.dumps(meta, indent=2, sort_keys=True, allow_nan=False)
    payload: dict[str, Array] = {
        name: getattr(log, name) for name in _ARRAY_FIELDS + _OPTIONAL_FIELDS
    }
    payload.update({_TIMING + k: v for k, v in log.timing.items()})
    payload.update({_PRED + k: v for k, v in log.predicted.items()})
    payload.update({_STATS + k: v for k, v in log.stats.items()})
    payload["meta_json"] = np.array(meta_text)
    npz = out / LOG_FILE
    tmp = out / (LOG_FILE + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez(fh, **payload)
    os.replace(tmp, npz)
    tmp_meta = out / (META_FILE + ".tmp")
    tmp_meta.write_text(meta_text + "\n")
    os.replace(tmp_meta, out / META_FILE)
    return npz


def load_log(path: str | Path) -> RunLog:
    """Read a run log from its ``log.npz`` or from the run's output directory."""
    p = Path(path)
    if p.is_dir():
        p = p / LOG_FILE
    if not p.exists():
        raise LogError(f"{p}: run log not found")
    try:
        with np.load(p, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise LogError(f"{p}: not a readable .npz file: {exc}") from None
    if "meta_json" not in data:
        raise LogError(f"{p}: meta_json: missing (not a cfmpc run log)")
    try:
        meta = json.load(io.StringIO(str(data.pop("meta_json"))))
    except json.JSONDecodeError as exc:
        raise LogError(f"{p}: meta_json: invalid JSON: {exc}") from None
    if meta.get("format") != FORMAT:
        raise LogError(f"{p}: meta_json.format: expected {FORMAT!r}, got {meta.get('format')!r}")
    missing = [name for name in _ARRAY_FIELDS if name not in data]
    if missing:
        raise LogError(f"{p}: missing arrays {missing}")
    timing = {k[len(_TIMING) :]: v for k, v in data.items() if k.startswith(_TIMING)}
    predicted = {k[len(_PRED) :]: v for k, v in data.items() if k.startswith(_PRED)}
    stats = {k[len(_STATS) :]: v for k, v in data.items() if k.startswith(_STATS)}
    return RunLog(
        meta=meta,
        timing=timing,
        predicted=predicted,
        stats=stats,
        command=data.get("command"),
        **{name: data[name] for name in _ARRAY_FIELDS},
    )
