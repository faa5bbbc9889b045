"""The report of a suite from its results rows (:func:`build_report`): per family the tables of
success rates and limits, the issue's goals; written as ``report.json``, ``report.md`` and
``plots/*.png`` (:func:`write_report`) and read back (:func:`load_report`)."""

from __future__ import annotations

import json
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from cfmpc.config import Config, config_hash, to_dict
from cfmpc.experiments.robustness.markdown import (
    fmt,
    limit_text,
    render_markdown,
    terrain_limit_text,
)
from cfmpc.experiments.robustness.plots import plot_report
from cfmpc.experiments.robustness.rounds import (
    bisect_limit,
    bisect_next,
    plan_round,
    push_histories,
    succeeded,
    terrain_history,
    terrain_runs,
)
from cfmpc.experiments.robustness.scenarios import terrain_spec
from cfmpc.experiments.robustness.suites import (
    PUSH_DURATION,
    LevelSet,
    PushSet,
    RobustnessError,
    Suite,
    TerrainLimit,
)
from cfmpc.experiments.sweep.results import latest_rows, row_key
from cfmpc.sim.log import json_safe
from cfmpc.sim.perturb import NOISE_SOURCES, NOMINAL_NOISE

__all__ = ["REPORT_FORMAT", "REPORT_FILE", "build_report", "write_report", "load_report"]

#: Format tag of report.json.
REPORT_FORMAT = "cfmpc-robustness/1"
REPORT_FILE = "report.json"
_MD_FILE = "report.md"


def _severity_order(s: LevelSet) -> tuple[list[float], list[float]]:
    """Levels on each side of the nominal, from mildest to most severe: (above, below)."""
    above = sorted(x for x in s.levels if x > s.nominal)
    below = sorted((x for x in s.levels if x < s.nominal), reverse=True)
    return above, below


def _side_limit(levels: list[float], ok: Mapping[float, bool]) -> tuple[float | None, float | None]:
    """(most severe level with every milder level of the side succeeding, first failing)."""
    last = None
    for x in levels:
        if x not in ok:
            return last, None
        if not ok[x]:
            return last, x
        last = x
    return last, None


def _run_entry(r: Mapping[str, Any]) -> dict[str, Any]:
    extra = r.get("extra") or {}
    return {
        "seed": r.get("seed"),
        "status": r.get("status"),
        "success": succeeded(r),
        "fall_time_s": extra.get("fall_time_s", r.get("fall_time_s")),
        "stop_time_s": extra.get("stop_time_s"),
        "reason": extra.get("reason") or r.get("error") or r.get("fall_reason"),
        "velocity_rmse_mps": r.get("velocity_rmse_mps"),
        "height_rmse_m": r.get("height_rmse_m"),
        "fallbacks": r.get("fallbacks"),
        "max_penetration_m": extra.get("max_penetration_m"),
        "mass_kg": extra.get("mass_kg"),
    }


def _level_set_report(s: LevelSet, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    mine = [r for r in rows if (r.get("params") or {}).get("set") == s.name
            and (r.get("params") or {}).get("family") == s.family]
    levels = []
    ok: dict[float, bool] = {}
    for x in s.levels:
        runs = [_run_entry(r) for r in mine if float(r["params"]["level"]) == float(x)]
        runs.sort(key=lambda e: e["seed"] or 0)
        good = [e for e in runs if e["status"] != "error"]
        n_ok = sum(1 for e in good if e["success"])
        entry = {
            "level": float(x),
            "runs": len(good),
            "errors": len(runs) - len(good),
            "successes": n_ok,
            "rate": (n_ok / len(good)) if good else None,
            "fall_times_s": [e["stop_time_s"] for e in good if not e["success"]],
            "reasons": sorted({str(e["reason"]) for e in good if not e["success"]}),
            "velocity_rmse_mps": _mean([e["velocity_rmse_mps"] for e in good]),
            "height_rmse_m": _mean([e["height_rmse_m"] for e in good]),
            "max_penetration_m": _max([e["max_penetration_m"] for e in good]),
            "complete": len(good) >= s.seeds,
        }
        levels.append(entry)
        if entry["complete"]:
            ok[float(x)] = n_ok == len(good)
    above, below = _severity_order(s)
    hi, hi_fail = _side_limit(above, ok)
    lo, lo_fail = _side_limit(below, ok)
    goal_met = None
    if s.goal is not None:  # judged only when the goal's ends (other than nominal) were run
        inside = [x for x in s.levels if s.goal[0] - 1e-9 <= x <= s.goal[1] + 1e-9]
        ends = [g for g in s.goal if abs(g - s.nominal) > 1e-9]
        tested = all(any(abs(g - x) <= 1e-9 for x in s.levels) for g in ends)
        if tested and all(float(x) in ok for x in inside):
            goal_met = all(ok[float(x)] for x in inside)
    return {
        "name": s.name, "family": s.family, "key": s.key, "unit": s.unit,
        "nominal": s.nominal, "seeds": s.seeds, "duration_s": s.duration,
        "stochastic": s.stochastic, "description": s.description,
        "goal": list(s.goal) if s.goal else None, "goal_met": goal_met,
        "levels": levels,
        "limit_above": hi, "first_fail_above": hi_fail,
        "limit_below": lo, "first_fail_below": lo_fail,
        "has_above": bool(above), "has_below": bool(below),
    }


def _mean(xs: Sequence[Any]) -> float | None:
    v = [float(x) for x in xs if x is not None]
    return sum(v) / len(v) if v else None


def _max(xs: Sequence[Any]) -> float | None:
    v = [float(x) for x in xs if x is not None]
    return max(v) if v else None


def _push_report(ps: PushSet, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    hist = push_histories(rows)
    by_key: dict[tuple[float, str, float], Mapping[str, Any]] = {}
    for r in rows:
        p = r.get("params") or {}
        if p.get("family") == "pushes":
            by_key[(float(p["direction_deg"]), str(p["phase"]), float(p["impulse_Ns"]))] = r
    table = []
    for phase in ps.phases:
        for d in ps.directions:
            h = sorted(hist.get((float(d), phase), []))
            lo, hi = bisect_limit(h)
            done = bisect_next(h, ps.start, ps.cap, ps.resolution) is None
            fall_after = None
            if hi is not None:
                r = by_key.get((float(d), phase, hi))
                extra = (r or {}).get("extra") or {}
                if extra.get("stop_time_s") is not None and extra.get("push_start_s") is not None:
                    fall_after = float(extra["stop_time_s"]) - float(extra["push_start_s"])
            table.append({
                "direction_deg": float(d), "phase": phase, "limit_Ns": lo,
                "first_fail_Ns": hi, "runs": len(h), "complete": done,
                "capped": hi is None and done, "fall_after_push_s": fall_after,
                "tried": [[j, ok] for j, ok in h],
            })
    limits = [e["limit_Ns"] for e in table if e["complete"]]
    goal_met = None
    if ps.goal is not None and table and all(e["complete"] for e in table):
        goal_met = all(e["limit_Ns"] >= ps.goal - 1e-9 for e in table)
    return {
        "directions_deg": list(ps.directions), "phases": list(ps.phases),
        "duration_s": PUSH_DURATION, "start_Ns": ps.start, "cap_Ns": ps.cap,
        "resolution_Ns": ps.resolution, "goal_Ns": ps.goal, "goal_met": goal_met,
        "min_limit_Ns": min(limits) if limits else None,
        "table": table,
    }


def _terrain_report(t: TerrainLimit, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """A terrain limit: its bisection, the runs at the first failing size, the goal."""
    mine = [r for r in rows if (r.get("params") or {}).get("set") == t.name
            and (r.get("params") or {}).get("family") == t.family]
    runs = terrain_runs(t, mine)
    hist = terrain_history(runs, t.seeds)
    lo, hi = bisect_limit(hist)
    done = len(hist) == len(runs) and bisect_next(hist, t.start, t.cap, t.resolution) is None

    def at(size: float | None) -> list[dict[str, Any]]:
        return [_run_entry(r) | {"mean_speed_mps": r.get("mean_speed_mps")} for r in mine
                if size is not None and float(r["params"]["size"]) == size]

    fails = [e for e in at(hi) if e["status"] != "error" and not e["success"]]
    held = [e["mean_speed_mps"] for e in at(lo) if e["mean_speed_mps"] is not None]
    goal_met = None
    if t.goal is not None and done:
        goal_met = lo >= t.goal - 1e-9
    return {
        "name": t.name, "kind": t.kind, "family": t.family, "unit": t.unit,
        "direction": "down" if t.sign < 0 else ("amplitude" if t.kind == "rough" else "up"),
        "seeds": t.seeds, "duration_s": t.duration, "description": t.description,
        "start": t.start, "cap": t.cap, "resolution": t.resolution,
        "limit": lo, "first_fail": hi, "complete": done, "capped": hi is None and done,
        "runs": sum(len(by) for by in runs.values()),
        "errors": sum(1 for r in mine if r.get("status") == "error"),
        "tried": [[size, ok] for size, ok in hist],
        "fall_times_s": sorted(e["stop_time_s"] for e in fails if e["stop_time_s"] is not None),
        "reasons": sorted({str(e["reason"]) for e in fails}),
        "min_speed_at_limit_mps": min(held) if held else None,
        "example_spec": terrain_spec(t, hi if hi is not None else (lo or t.start), 0),
        "goal": t.goal, "goal_met": goal_met,
    }


def _command_report(suite: Suite, rows: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    by_name = {(r.get("params") or {}).get("command"): r for r in rows
               if (r.get("params") or {}).get("family") == "commands"}
    table = []
    for c in suite.commands:
        r = by_name.get(c.name)
        if r is None:
            table.append({"name": c.name, "kind": c.kind, "duration_s": c.duration,
                          "done": False})
            continue
        extra = r.get("extra") or {}
        segs = extra.get("tracking") or []  # segments of >= 3 gait cycles (not the start)
        table.append({
            "name": c.name, "kind": c.kind, "duration_s": c.duration, "done": True,
            "status": r.get("status"), "success": succeeded(r),
            "stop_time_s": extra.get("stop_time_s"), "reason": extra.get("reason"),
            "segments": segs,
            "tracked": all(all(s["ok"]) for s in segs) if segs else None,
        })
    done = [e for e in table if e["done"]]
    step_grid = [e for e in done if e["kind"] == "step"]
    return {
        "table": table,
        "all_succeeded": all(e["success"] for e in done) if done else None,
        "all_tracked": all(bool(e["tracked"]) for e in step_grid) if step_grid else None,
        "step_duration_s": max((e["duration_s"] for e in step_grid), default=None),
    }


def build_report(
    suite: Suite, base: Config, rows: Sequence[Mapping[str, Any]], *,
    command: str = "", wall_s: float | None = None,
) -> dict[str, Any]:
    """The report of a suite from its results rows (JSON-ready): per family the tables of
    success rates and limits, and the issue's goals with their measured figures."""
    keys = {t.key for t in plan_round(suite, base, rows)}  # the suite as defined now
    mine = [r for r in latest_rows(rows) if row_key(r) in keys]
    families: dict[str, Any] = {}
    if suite.pushes is not None:
        families["pushes"] = _push_report(suite.pushes, mine)
    for fam in ("mismatch", "latency", "contact"):
        sets = [_level_set_report(s, mine) for s in suite.levels if s.family == fam]
        limits = [_terrain_report(t, mine) for t in suite.terrain if t.family == fam]
        if sets or limits:
            families[fam] = {"sets": sets} | ({"limits": limits} if limits else {})
    if suite.commands:
        families["commands"] = _command_report(suite, mine)
    errors = [r for r in mine if r.get("status") == "error"]
    hosts = sorted({str(r.get("host")) for r in mine if r.get("host")})
    report = {
        "format": REPORT_FORMAT,
        "suite": suite.name,
        "description": suite.description,
        "command": command,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "robot": base.sim.robot,
        "config_hash": config_hash(base),
        "config": {"controller.realtime": base.controller.realtime,
                   "controller.rate_hz": base.controller.rate_hz,
                   "controller.fallback": base.controller.fallback,
                   "target": [base.target.vx, base.target.vy, base.target.wz],
                   "horizon": to_dict(base.horizon), "solver.max_iter": base.solver.max_iter,
                   "constraints.mu": base.constraints.mu},
        "runs": len(mine),
        "errors": len(errors),
        "error_examples": sorted({str(r.get("error")) for r in errors})[:5],
        "hosts": hosts,
        "run_wall_s": sum(float(r.get("wall_s") or 0.0) for r in mine),
        "span_s": _span(mine),
        "wall_s": wall_s,
        "noise_levels": to_dict(NOMINAL_NOISE),
        "noise_sources": dict(NOISE_SOURCES),
        "families": families,
    }
    report["goals"] = _goals(report)
    return json_safe(report)


def _span(rows: Sequence[Mapping[str, Any]]) -> float | None:
    """Wall time (s) from the first run's start to the last run's end (over every call)."""
    from datetime import datetime

    ends, starts = [], []
    for r in rows:
        try:
            end = datetime.fromisoformat(str(r["finished_at"])).timestamp()
        except (KeyError, ValueError):
            continue
        ends.append(end)
        starts.append(end - float(r.get("wall_s") or 0.0))
    return max(ends) - min(starts) if ends else None


def _goals(report: Mapping[str, Any]) -> list[dict[str, Any]]:
    fam = report["families"]
    out: list[dict[str, Any]] = []

    def find(family: str, name: str) -> Mapping[str, Any] | None:
        for s in (fam.get(family) or {}).get("sets", []):
            if s["name"] == name:
                return s
        return None

    if "pushes" in fam:
        p = fam["pushes"]
        out.append({"goal": f"pushes of {p['goal_Ns']:g} N s recovered in every direction and "
                    "phase", "met": p["goal_met"],
                    "measured": f"smallest limit {fmt(p['min_limit_Ns'], 'g')} N s over "
                    f"{len(p['table'])} direction/phase pairs ("
                    f"{sum(1 for e in p['table'] if e['limit_Ns'] < (p['goal_Ns'] or 0))} below "
                    f"{fmt(p['goal_Ns'], 'g')} N s; 0 = the first impulse tried already fell)"})
    if "commands" in fam:
        c = fam["commands"]
        bad = [f"{e['name']} ({_components_off(e)})" for e in c["table"]
               if e.get("done") and e["kind"] == "step" and not e.get("tracked")]
        out.append({"goal": "every commanded velocity component of the grid tracked within "
                    "10 % (or 0.02 m/s, 0.03 rad/s) in steady walking",
                    "met": c["all_tracked"],
                    "measured": "all within" if not bad else "outside: " + "; ".join(bad)})
        fails = [e["name"] for e in c["table"] if e.get("done") and not e["success"]]
        out.append({"goal": f"{fmt(c['step_duration_s'], 'g')} s walks at every command of "
                    "the grid succeed", "met": c["all_succeeded"],
                    "measured": "all completed" if not fails else "fell: " + ", ".join(fails)})
    for t in (fam.get("contact") or {}).get("limits", []):
        if t["goal"] is None:
            continue
        out.append({"goal": f"{t['name'].replace('_', ' ')} of {t['goal']:g} {t['unit']} walked "
                    f"blind ({t['duration_s']:g} s, {t['seeds']} start place"
                    f"{'s' if t['seeds'] > 1 else ''})",
                    "met": t["goal_met"], "measured": terrain_limit_text(t)})
    for family, name, text in (
        ("mismatch", "payload", "mass x0.85..x1.25 all succeed"),
        ("latency", "state_delay", "10 ms of state delay succeeds"),
        ("contact", "friction", "friction down to 0.5 succeeds"),
        ("mismatch", "torque_scale", "torque constant x0.9..x1.1 succeeds"),
    ):
        s = find(family, name)
        if s is None:
            continue
        out.append({"goal": text, "met": s["goal_met"], "measured": limit_text(s)})
    return out


def _components_off(e: Mapping[str, Any]) -> str:
    names = ("vx", "vy", "wz")
    parts = []
    for s in e.get("segments") or []:
        for k in range(3):
            if not s["ok"][k]:
                parts.append(f"{names[k]} {s['steady'][k]:+.3f} vs {s['command'][k]:+.2f}")
    return ", ".join(parts) or "fell before steady walking"


def write_report(report: Mapping[str, Any], out: str | Path) -> list[Path]:
    """``report.json``, ``report.md`` and ``plots/*.png`` into ``out``; the paths."""
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    js = folder / REPORT_FILE
    js.write_text(json.dumps(json_safe(dict(report)), indent=2, allow_nan=False) + "\n")
    md = folder / _MD_FILE
    md.write_text(render_markdown(report))
    return [js, md, *plot_report(report, folder / "plots")]


def load_report(path: str | Path) -> dict[str, Any]:
    """A report from ``report.json`` or its folder; RobustnessError naming the file."""
    p = Path(path)
    if p.is_dir():
        p = p / REPORT_FILE
    try:
        data = json.loads(p.read_text())
    except FileNotFoundError:
        raise RobustnessError(f"{p}: robustness report not found") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise RobustnessError(f"{p}: cannot read the robustness report: {exc}") from None
    if not isinstance(data, dict) or data.get("format") != REPORT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise RobustnessError(f"{p}: format: expected {REPORT_FORMAT!r}, got {got!r}")
    for key in ("suite", "families", "goals"):
        if key not in data:
            raise RobustnessError(f"{p}: {key}: missing")
    return data
