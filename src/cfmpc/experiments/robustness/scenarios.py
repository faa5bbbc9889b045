"""Scenarios -> runs: the perturbation of a level, the start of a push at a gait phase, and
the sweep engine's :class:`~cfmpc.experiments.sweep.tasks.RunTask` of every scenario
(:class:`TaskBuilder`), its ``scenario`` the plain data that
:func:`~cfmpc.experiments.robustness.walk.scenario_walk` plays."""

from __future__ import annotations

import hashlib
import json
import math
from typing import Any

from cfmpc.config import Config, config_hash, to_dict
from cfmpc.experiments.robustness.suites import (
    PHASES,
    PUSH_AFTER,
    PUSH_DURATION,
    PUSH_RECOVERY,
    RobustnessError,
    Suite,
    TerrainLimit,
)
from cfmpc.experiments.sweep.tasks import (
    DEFAULT_INIT_Q_STD,
    DEFAULT_INIT_V_STD,
    RunTask,
    problem_key,
)
from cfmpc.sim.log import json_safe
from cfmpc.sim.perturb import NOMINAL_NOISE, perturbation_from_mapping

__all__ = [
    "TERRAIN_START",
    "TERRAIN_START_STEP",
    "terrain_spec",
    "push_start",
    "rounded",
    "hash_text",
    "TaskBuilder",
]

#: Terrain: the slope or step starts at x = TERRAIN_START + TERRAIN_START_STEP * seed (m), so
#: the seeds put the edge at different places under the footfalls.
TERRAIN_START = 0.30
TERRAIN_START_STEP = 0.06


def _perturbation_of(key: str, level: float, seed: int) -> dict[str, Any]:
    """The full Perturbation mapping (every field explicit, so a changed default is a changed
    scenario) of a level set's ``key`` at ``level`` (units of the set) for ``seed``."""
    p: dict[str, Any] = {"seed": seed}
    start = rounded(TERRAIN_START + TERRAIN_START_STEP * seed)
    if key == "noise_scale":
        p["noise"] = to_dict(NOMINAL_NOISE.scaled(level))
    elif key == "slope_deg":
        p["terrain"] = [f"slope:{float(level)!r},{start!r}"]
    elif key == "step_cm":
        p["terrain"] = [f"step:{float(level)!r},{start!r}"]
    elif key in ("state_delay", "torque_delay"):
        p[key] = level / 1000.0  # ms -> s
    else:
        p[key] = level
    return perturbation_from_mapping(p, f"level set key {key}").to_dict()


def terrain_spec(limit: TerrainLimit, size: float, run: int) -> str:
    """The terrain spec of ``limit`` at ``size`` (its unit, > 0) for its run ``run`` (the
    start place X0 = TERRAIN_START + TERRAIN_START_STEP run; rough: SEED run)."""
    x0 = rounded(TERRAIN_START + TERRAIN_START_STEP * run)
    h = rounded(limit.sign * size)
    if limit.kind == "slope":
        return f"slope:{h!r},{x0!r}"
    if limit.kind == "step":
        return f"step:{h!r},{x0!r}"
    if limit.kind == "stairs":
        return f"stairs:{h!r},{float(limit.run_cm)!r},{int(limit.count)},{x0!r}"
    if limit.kind == "rough":
        return f"rough:{rounded(size)!r},{float(limit.wavelength)!r},{int(run)}"
    raise RobustnessError(f"terrain limit {limit.name}: unknown kind {limit.kind!r}")


def push_start(cfg: Config, phase: str, after: float = PUSH_AFTER) -> float:
    """Start time (s) of a push at ``phase`` (:data:`PHASES`) in the first gait cycle that
    starts after ``after`` (s)."""
    from cfmpc.gait.schedule import LEFT, RIGHT, ContactSchedule

    if phase not in PHASES:
        raise RobustnessError(f"push phase {phase!r}: unknown; known: {', '.join(PHASES)}")
    g = cfg.gait
    if g.kind != "walk":
        raise RobustnessError("pushes at gait phases need gait.kind = 'walk'")
    sched = ContactSchedule.from_config(g)
    lift = sched.first_liftoff()
    cycle, swing = sched.cycle_time, sched.swing_time
    # single support on the left foot = the right foot swings
    if phase.startswith("ss_left"):
        t0 = float(lift[RIGHT])
    elif phase.startswith("ss_right"):
        t0 = float(lift[LEFT])
    else:  # the double support after the right foot's touchdown
        t0 = float(lift[RIGHT]) + swing
    k = max(0, math.ceil((after - t0) / cycle - 1e-9))
    start = t0 + k * cycle
    if phase.endswith("_late"):
        start += max(swing - PUSH_DURATION, 0.0)
    return round(start, 9)


def rounded(x: float) -> float:
    """``x`` as a float rounded to 9 decimals (no -0.0)."""
    return round(float(x), 9) + 0.0


class TaskBuilder:
    """Builds the RunTasks of a suite against one base config."""

    def __init__(self, suite: Suite, base: Config) -> None:
        self.suite = suite
        self.base = base
        self.base_hash = config_hash(base)
        self.sweep = f"robustness-{suite.name}"
        self._index = 0
        self._configs: dict[tuple[Any, ...], tuple[dict[str, Any], str, str, float]] = {}

    def task(self, params: dict[str, Any], scenario: dict[str, Any], *, seed: int,
             repeat: int, duration: float, perturbed_init: bool,
             target: tuple[float, float, float] | None = None) -> RunTask:
        """One run: ``params`` (plus the scenario's hash as ``def``) and ``scenario`` on the
        base config with ``duration`` (s), ``seed``, the default initial perturbation when
        ``perturbed_init`` and the command ``target`` (vx m/s, vy m/s, wz rad/s) if given."""
        # the scenario's own hash joins the results key: a changed definition is a new run
        text = json.dumps(json_safe(scenario), sort_keys=True, separators=(",", ":"))
        params = {**params, "def": hash_text(text)[:8]}
        over: dict[str, Any] = {"sim.duration": rounded(duration), "sim.seed": seed}
        if perturbed_init:
            if self.base.sim.init_q_std == 0.0:
                over["sim.init_q_std"] = DEFAULT_INIT_Q_STD
            if self.base.sim.init_v_std == 0.0:
                over["sim.init_v_std"] = DEFAULT_INIT_V_STD
        if target is not None:
            over.update({"target.vx": target[0], "target.vy": target[1], "target.wz": target[2]})
        key = tuple(sorted(over.items()))
        if key not in self._configs:  # few distinct configs: validate each once
            cfg = self.base.replace_dotted(over, f"robustness scenario {params}")
            self._configs[key] = (to_dict(cfg), config_hash(cfg), problem_key(cfg),
                                  1e3 * cfg.controller.period)
        data, chash, phash, period_ms = self._configs[key]
        self._index += 1
        return RunTask(
            index=self._index, sweep=self.sweep, axes=tuple(params), params=params,
            repeat=repeat, seed=seed, config=data, config_hash=chash, base_hash=self.base_hash,
            problem_hash=phash, period_ms=period_ms, scenario=scenario,
        )

    def level_tasks(self) -> list[RunTask]:
        """Every run of the suite's level sets: levels x seeds."""
        out = []
        seed0 = self.base.sim.seed
        for s in self.suite.levels:
            for level in s.levels:
                for r in range(s.seeds):
                    params = {"family": s.family, "set": s.name, "level": float(level)}
                    scen = {"kind": "level", "family": s.family, "set": s.name, "key": s.key,
                            "level": float(level),
                            "perturbation": _perturbation_of(s.key, level, seed0 + r)}
                    out.append(self.task(params, scen, seed=seed0 + r, repeat=r,
                                         duration=s.duration, perturbed_init=s.seeds > 1))
        return out

    def command_tasks(self) -> list[RunTask]:
        """One run per command profile of the suite."""
        out = []
        for c in self.suite.commands:
            params = {"family": "commands", "set": c.kind, "command": c.name}
            scen = {"kind": "commands", "family": "commands", "set": c.kind, "name": c.name,
                    "segments": [list(s) for s in c.segments], "perturbation": {}}
            first = c.segments[0]
            out.append(self.task(params, scen, seed=self.base.sim.seed, repeat=0,
                                 duration=c.duration, perturbed_init=False,
                                 target=(first[1], first[2], first[3])))
        return out

    def terrain_tasks(self, limit: TerrainLimit, size: float) -> list[RunTask]:
        """The runs of terrain ``limit`` at ``size`` (its unit): one per start place."""
        out = []
        seed0 = self.base.sim.seed
        for r in range(limit.seeds):
            spec = terrain_spec(limit, size, r)
            params = {"family": limit.family, "set": limit.name, "size": float(size)}
            pert = perturbation_from_mapping({"seed": seed0 + r, "terrain": [spec]},
                                             f"terrain limit {limit.name}").to_dict()
            scen = {"kind": "terrain", "family": limit.family, "set": limit.name,
                    "terrain_kind": limit.kind, "size": float(size), "spec": spec,
                    "perturbation": pert}
            out.append(self.task(params, scen, seed=seed0 + r, repeat=r,
                                 duration=limit.duration, perturbed_init=limit.seeds > 1))
        return out

    def push_task(self, direction: float, phase: str, impulse: float) -> RunTask:
        """The run of a push towards ``direction`` (deg) at ``phase`` of ``impulse`` (N s)."""
        ps = self.suite.pushes
        assert ps is not None
        start = push_start(self.base, phase)
        params = {"family": "pushes", "set": "push", "direction_deg": float(direction),
                  "phase": phase, "impulse_Ns": float(impulse)}
        a = math.radians(direction)
        force = impulse / PUSH_DURATION
        scen = {"kind": "push", "family": "pushes", "set": "push",
                "direction_deg": float(direction), "phase": phase, "impulse_Ns": float(impulse),
                "push": {"start": start, "duration": PUSH_DURATION,
                         "force": [rounded(force * math.cos(a)), rounded(force * math.sin(a)),
                                   0.0]},
                "perturbation": {}}
        return self.task(params, scen, seed=self.base.sim.seed, repeat=0,
                         duration=start + PUSH_RECOVERY, perturbed_init=False)


def hash_text(text: str) -> str:
    """The first 10 hex digits of the SHA-256 of ``text``."""
    return hashlib.sha256(text.encode()).hexdigest()[:10]
