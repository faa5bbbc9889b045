"""A robustness report as Markdown (``report.md``): goals, then one table per family."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

__all__ = ["render_markdown", "fmt", "limit_text", "terrain_limit_text"]

def fmt(x: Any, spec: str) -> str:
    """``format(x, spec)``, or "n/a" for None."""
    return "n/a" if x is None else format(x, spec)


def limit_text(s: Mapping[str, Any]) -> str:
    """A level set's limits as text: up to / down to the limit on each side (and where it
    fails), in the set's unit."""
    parts = []
    for side, word in (("above", "up to"), ("below", "down to")):
        if not s[f"has_{side}"]:
            continue
        lim, ff = s[f"limit_{side}"], s[f"first_fail_{side}"]
        if lim is None and ff is not None:
            parts.append(f"fails at the mildest level {ff:g}")
        elif lim is None:
            parts.append(f"{word} n/a (not run)")
        else:
            parts.append(f"{word} {lim:g}" + (f" (fails at {ff:g})" if ff is not None
                                              else " (all tested levels)"))
    return f"{', '.join(parts)} ({s['unit']})"


def terrain_limit_text(t: Mapping[str, Any]) -> str:
    """A terrain limit as text: the largest size walked at every start place, where it fails
    (``>= x``: walked at the cap; "fails at the smallest size" when nothing was walked)."""
    unit = t["unit"]
    if not t["tried"]:
        return "not run"
    lo, hi = t["limit"], t["first_fail"]
    if t["capped"]:
        text = f">= {lo:g} {unit} (walked at the cap)"
    elif lo == 0.0 and hi is not None:
        text = f"0 {unit} (fails at {hi:g} {unit}, the smallest size tried)"
    else:
        text = f"{lo:g} {unit}" + (f" (fails at {hi:g} {unit})" if hi is not None else "")
    return text + ("" if t["complete"] else " (unfinished)")


def _terrain_lines(limits: list[Mapping[str, Any]]) -> list[str]:
    lines = ["", "### Terrain limits", "",
             "Per kind the largest size walked blind at every start place, bisected (from the "
             "start size, doubling up to the cap, then halving the bracket to the resolution). "
             "Falls: the stop times (s) of the runs at the first failing size.", "",
             "| terrain | limit | falls at first fail (s) | slowest walk at the limit (m/s) | "
             "sizes tried (ok / FAIL) | runs | goal |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for t in limits:
        tried = ", ".join(f"{size:g}" + ("" if ok else " FAIL") for size, ok in t["tried"])
        falls = ", ".join(f"{x:.2f}" for x in t["fall_times_s"]) or "-"
        goal = "-"
        if t["goal"] is not None:
            met = {True: "met", False: "**missed**", None: "n/a"}[t["goal_met"]]
            goal = f"{t['goal']:g} {t['unit']}: {met}"
        lines.append(f"| {t['name']} | {terrain_limit_text(t)} | {falls} | "
                     f"{fmt(t['min_speed_at_limit_mps'], '.3f')} | {tried or '-'} | "
                     f"{t['runs']} | {goal} |")
    lines.append("")
    for t in limits:
        lines.append(f"- `{t['name']}`: {t['description']} ({t['seeds']} run"
                     f"{'s' if t['seeds'] > 1 else ''} per size, {t['duration_s']:g} s walks; "
                     f"e.g. `{t['example_spec']}`)."
                     + (f" Stops: {'; '.join(t['reasons'][:2])}." if t["reasons"] else ""))
    return lines


def _success_text(e: Mapping[str, Any]) -> str:
    if not e["runs"]:
        return "not run"
    return f"{e['successes']}/{e['runs']}"


def render_markdown(report: Mapping[str, Any]) -> str:
    """The report as Markdown: goals, then one table per family."""
    lines = [f"# Robustness: suite `{report['suite']}` ({report['robot']})", ""]
    if report.get("command"):
        lines += [f"Command: `{report['command']}`", ""]
    cfg = report["config"]
    wall = report.get("span_s") or report.get("wall_s")
    realtime = "on" if cfg["controller.realtime"] else "off (simulation paused while solving)"
    lines += [
        f"{report['description']}. {report['runs']} runs ({report['errors']} crashed), "
        f"{report['run_wall_s'] / 60.0:.1f} min of run time"
        + (f", {wall / 60.0:.1f} min from the first run's start to the last run's end"
           if wall else "") + f"; created {report['created']}.",
        "",
        f"Controller: the unchanged nominal model, {cfg['controller.rate_hz']:g} Hz, "
        f"realtime {realtime}, fallback "
        f"{cfg['controller.fallback']}, wrench cone mu {cfg['constraints.mu']:g}. A success is "
        "a run that completes its duration with only the feet touching the ground (and the "
        "base within 0.10 m of its height above the ground).",
        "",
        "## Goals",
        "",
        "| goal | met | measured |",
        "| --- | --- | --- |",
    ]
    for g in report["goals"]:
        met = {True: "yes", False: "**no**", None: "n/a"}[g["met"]]
        lines.append(f"| {g['goal']} | {met} | {g['measured']} |")
    fam = report["families"]
    if "pushes" in fam:
        p = fam["pushes"]
        lines += ["", "## Pushes", "",
                  f"Largest recovered impulse (N s) of a {p['duration_s']:g} s push at the "
                  "base, world-horizontal (0 deg = +x, the walking direction; 90 deg = left), "
                  f"bisected from {p['start_Ns']:g} N s (doubling up to {p['cap_Ns']:g}) to "
                  f"{p['resolution_Ns']:g} N s. `>= x` = recovered at the cap. In brackets: "
                  "the smallest impulse that made it fall and the time from the push to the "
                  "fall.", ""]
        dirs = p["directions_deg"]
        lines.append("| phase | " + " | ".join(f"{d:g} deg" for d in dirs) + " |")
        lines.append("| --- |" + " --- |" * len(dirs))
        for phase in p["phases"]:
            cells = []
            for d in dirs:
                e = next(x for x in p["table"] if x["phase"] == phase
                         and x["direction_deg"] == d)
                if not e["runs"]:
                    cells.append("not run")
                    continue
                text = (">= " if e["capped"] else "") + f"{e['limit_Ns']:g}"
                if e["limit_Ns"] == 0.0 and e["first_fail_Ns"] is not None:
                    text = "0"  # not even the smallest impulse tried was recovered
                if e["first_fail_Ns"] is not None:
                    fa = e["fall_after_push_s"]
                    text += f" ({e['first_fail_Ns']:g}" + (
                        f", {fa:.2f} s)" if fa is not None else ")")
                if not e["complete"]:
                    text += " (unfinished)"
                cells.append(text)
            lines.append(f"| {phase} | " + " | ".join(cells) + " |")
    titles = {"mismatch": "Model mismatch", "latency": "Latency and noise",
              "contact": "Contact"}
    for family in ("mismatch", "latency", "contact"):
        if family not in fam:
            continue
        lines += ["", f"## {titles[family]}", ""]
        if family == "latency":
            lv = report["noise_levels"]
            lines += ["Nominal noise (1 sigma, white, per 10 ms tick; `noise` levels are "
                      "multiples): " + ", ".join(f"{k} {v:g}" for k, v in lv.items())
                      + " (rad, rad/s, rad, rad/s, m/s). Sources: "
                      + "; ".join(f"{k}: {v}" for k, v in report["noise_sources"].items()), ""]
        sets = fam[family]["sets"]
        if sets:
            lines += ["| set | level | success | fall / stop times (s) | vel. RMSE (m/s) | "
                      "height RMSE (m) | max sole sink (mm) | limit |",
                      "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for s in sets:
            limit = limit_text(s)
            goal = s["goal"]
            if goal is not None:
                met = {True: "goal met", False: "**goal missed**", None: "goal n/a"}[
                    s["goal_met"]]
                limit += f"; goal {goal[0]:g}..{goal[1]:g}: {met}"
            for i, e in enumerate(s["levels"]):
                falls = ", ".join(f"{t:.2f}" for t in e["fall_times_s"] if t is not None)
                pen = e["max_penetration_m"]
                sink = None if pen is None else 1e3 * pen
                lines.append(
                    f"| {s['name'] if i == 0 else ''} | {e['level']:g} {s['unit']} | "
                    f"{_success_text(e)} | {falls or '-'} | "
                    f"{fmt(e['velocity_rmse_mps'], '.3f')} | {fmt(e['height_rmse_m'], '.4f')}"
                    f" | {fmt(sink, '.1f')} | {limit if i == 0 else ''} |")
        lines.append("")
        for s in sets:
            reasons = sorted({r for e in s["levels"] for r in e["reasons"]})
            extra = f" Stops: {'; '.join(reasons[:3])}." if reasons else ""
            lines.append(f"- `{s['name']}`: {s['description']} ({s['seeds']} seed"
                         f"{'s' if s['seeds'] > 1 else ''}, {s['duration_s']:g} s walks)."
                         + extra)
        if fam[family].get("limits"):
            lines += _terrain_lines(fam[family]["limits"])
    if "commands" in fam:
        c = fam["commands"]
        lines += ["", "## Commands", "",
                  "From standing, the command steps (or ramps over 2 s) at t = 1 s. Steady "
                  "error: mean of the simulated base motion (heading-frame vx, vy; world yaw "
                  "rate wz) over the second half of each constant-command segment, whole "
                  "gait cycles, minus the command; tolerance max(10 %, 0.02 m/s / 0.03 rad/s)."
                  " Settle: from the command change (a ramp's end) until the one-cycle mean "
                  "stays within the tolerance; n/a: never. `*` = outside the tolerance.", "",
                  "| command | result | segment | vx err (m/s) | vy err (m/s) | wz err (rad/s) "
                  "| settle vx / vy / wz (s) |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for e in c["table"]:
            if not e["done"]:
                lines.append(f"| {e['name']} | not run | | | | | |")
                continue
            res = "ok" if e["success"] else f"fell at {fmt(e['stop_time_s'], '.2f')} s"
            res = f"{res}, {e['duration_s']:g} s"
            if not e["segments"]:
                lines.append(f"| {e['name']} | {res} | - | | | | |")
            for i, s in enumerate(e["segments"]):
                errs = [f"{s['error'][k]:+.3f}" + ("" if s["ok"][k] else "*") for k in range(3)]
                settle = " / ".join(fmt(x, ".1f") for x in s["settle_s"])
                cmd = " ".join(f"{x:+.2f}" for x in s["command"])
                lines.append(f"| {e['name'] if i == 0 else ''} | {res if i == 0 else ''} | "
                             f"{cmd} from {s['t_start']:.1f} s | {errs[0]} | {errs[1]} | "
                             f"{errs[2]} | {settle} |")
    if report.get("error_examples"):
        lines += ["", "Crashed runs: " + "; ".join(report["error_examples"])]
    return "\n".join(lines) + "\n"
