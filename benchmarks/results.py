"""The README's table of current figures: run the commands behind it, then render it.

    python benchmarks/results.py                  # run every figure's command, then render
    python benchmarks/results.py --table-only     # render from the JSON files already there
    python benchmarks/results.py --only walk-5s --out /tmp/r --extra-args "--duration 0.5" \\
        --readme /tmp/r/README.md                 # a smoke run into a scratch folder

`make results` runs the first form. Each figure is one `cfmpc` command writing one JSON file
into the results folder (`--out`, default docs/results); the script adds a ``provenance``
entry to it: {date, machine: {cpu, nproc}, commit, command}, the commit being
``git rev-parse --short HEAD`` (``+dirty`` when the work tree has changes), taken once before
the first command. The robustness row reads an existing suite folder (its report.json and,
when this script ran it, provenance.json); ``--rerun-robustness`` runs the full suite into a
new dated folder first (tens of minutes).

The table goes between the README's marker lines ``<!-- figures:begin -->`` and
``<!-- figures:end -->``; nothing else in the file changes. A file without a ``provenance``
entry (written before this script existed) gets only what can be shown: the date and
commit of the git commit that last wrote the file, the command of the results folder's
README table (or of the file itself), the machine if the file records it; such rows are
marked, and a run of this script replaces them.

Run it on a quiet machine: the tick and solve times depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
BEGIN = "<!-- figures:begin -->"
END = "<!-- figures:end -->"
LEGACY_MARK = "\u2020"  # the dagger of reconstructed provenance
ROBUSTNESS_DIR = "robustness/full-epyc"


class ResultsError(Exception):
    """Bad input or a failed command: one line for the user."""


@dataclass(frozen=True)
class Figure:
    """One row of the table: ``cfmpc ARGS`` writes ``file`` (walk or bench JSON)."""

    key: str
    label: str
    kind: str  # "walk" | "bench" | "robustness"
    file: str  # relative to the results folder
    args: tuple[str, ...] = ()


FIGURES: tuple[Figure, ...] = (
    Figure("walk-5s", "default walk: heron, 0.3 m/s, 5 s", "walk", "walk-5s.json", ("walk",)),
    Figure("walk-20s", "walk, 20 s", "walk", "walk-20s.json", ("walk", "--duration", "20")),
    Figure("walk-omni", "omnidirectional walk: vx 0.2, vy 0.1, wz 0.3, 10 s", "walk",
           "walk-heron-omni-10s.json",
           ("walk", "--duration", "10", "--vx", "0.2", "--vy", "0.1", "--wz", "0.3")),
    Figure("walk-g1-20s", "g1 walk, 20 s", "walk", "walk-g1-20s.json",
           ("walk", "--robot", "g1", "--duration", "20")),
    Figure("walk-talos-20s", "talos walk, 20 s", "walk", "walk-talos-20s.json",
           ("walk", "--robot", "talos", "--duration", "20")),
    Figure("bench-heron", "control tick, heron", "bench", "bench-heron.json",
           ("bench", "--robot", "heron", "--record-duration", "3")),
    Figure("bench-g1", "control tick, g1", "bench", "bench-g1.json",
           ("bench", "--robot", "g1", "--record-duration", "3")),
    Figure("bench-talos", "control tick, talos", "bench", "bench-talos.json",
           ("bench", "--robot", "talos", "--record-duration", "3")),
    Figure("robustness", "robustness, full suite, heron", "robustness",
           f"{ROBUSTNESS_DIR}/report.json", ("robustness", "--suite", "full", "--jobs", "2")),
)


# ---- provenance ----------------------------------------------------------------------------

def _git(args: Sequence[str], cwd: Path) -> str | None:
    try:
        res = subprocess.run(["git", *args], cwd=cwd, capture_output=True, text=True,
                             timeout=60)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return res.stdout.strip() if res.returncode == 0 else None


def commit_id(repo: Path = REPO) -> str:
    """``git rev-parse --short HEAD``, with ``+dirty`` when tracked or untracked files differ."""
    head = _git(["rev-parse", "--short", "HEAD"], repo)
    if not head:
        return "unknown (not a git checkout)"
    status = _git(["status", "--porcelain"], repo)
    return head + ("+dirty" if status else "")


def machine() -> dict[str, Any]:
    """The CPU model (/proc/cpuinfo's model name, else lscpu's) and the usable CPUs (nproc)."""
    cpu = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    if not cpu and shutil.which("lscpu"):
        out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
        for line in out.splitlines():
            if line.startswith("Model name:"):
                cpu = line.split(":", 1)[1].strip()
                break
    nproc = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return {"cpu": cpu or "unknown", "nproc": nproc}


def provenance(command: str, commit: str) -> dict[str, Any]:
    return {
        "date": dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        "machine": machine(),
        "commit": commit,
        "command": command,
    }


# ---- running -------------------------------------------------------------------------------

def _cfmpc() -> str:
    exe = Path(sys.executable).parent / "cfmpc"
    if exe.is_file():
        return str(exe)
    found = shutil.which("cfmpc")
    if found is None:
        raise ResultsError("results: no cfmpc command next to this Python or on PATH "
                           "(make setup)")
    return found


def _shown(path: Path) -> str:
    """A path as the command line shows it: relative to the repository when inside it."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def command_for(fig: Figure, out: Path, logs: Path, extra: Sequence[str]) -> list[str]:
    """The arguments after ``cfmpc`` that produce ``fig``'s file in ``out``."""
    args = list(fig.args)
    if fig.kind == "walk":
        args += ["--out", _shown(logs / fig.key), "--no-plots", "--quiet",
                 "--json", _shown(out / fig.file)]
    elif fig.kind == "bench":
        args += ["--quiet", "--json", _shown(out / fig.file)]
    elif fig.kind == "robustness":
        args += ["--out", _shown((out / fig.file).parent), "--quiet"]
    return args + list(extra)


def run_figure(fig: Figure, out: Path, logs: Path, extra: Sequence[str], commit: str,
               runner: Callable[[list[str]], int] | None = None) -> Path:
    """Run ``fig``'s command, then write its provenance; returns the JSON file."""
    args = command_for(fig, out, logs, extra)
    shown = "cfmpc " + shlex.join(args)
    target = out / fig.file
    target.parent.mkdir(parents=True, exist_ok=True)
    print(f"results: {shown}", flush=True)
    if runner is None:
        rc = subprocess.run([_cfmpc(), *args], cwd=REPO).returncode
    else:
        rc = runner(args)
    # cfmpc walk exits 1 when the robot fell: a finding, recorded like any other
    if rc not in (0, 1) or not target.is_file():
        raise ResultsError(f"results: {shown}: exit {rc}, {_shown(target)} not written")
    prov = provenance(shown, commit)
    if fig.kind == "robustness":
        (target.parent / "provenance.json").write_text(json.dumps(prov, indent=2) + "\n")
    else:
        data = json.loads(target.read_text())
        data["provenance"] = prov
        target.write_text(json.dumps(data, indent=2) + "\n")
    return target


# ---- reading -------------------------------------------------------------------------------

def _legacy_command(results: Path, file: str) -> str | None:
    """The command of ``file`` in the results folder's README table (``NAME`` filled in)."""
    readme = results / "README.md"
    if not readme.is_file():
        return None
    name = Path(file).name
    for line in readme.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not line.lstrip().startswith("|"):
            continue
        cmds = re.findall(r"`([^`]+)`", cells[1])
        if not cmds:
            continue
        for token in re.findall(r"`([^`]+)`", cells[0]):
            pattern = re.escape(token).replace("NAME", "(?P<name>[A-Za-z0-9_.-]+?)")
            m = re.fullmatch(pattern, name)
            if m:
                value = m.groupdict().get("name")
                return cmds[0].replace("NAME", value) if value else cmds[0]
    return None


def _legacy_provenance(results: Path, fig: Figure, data: dict[str, Any]) -> dict[str, Any]:
    """What a file without a provenance entry can prove about itself (see the module doc)."""
    path = results / fig.file
    log = _git(["log", "-1", "--format=%h,%cs", "--", path.name], path.parent)
    commit, date = log.split(",", 1) if log else ("not recorded", "not recorded")
    command = data.get("command") if isinstance(data.get("command"), str) else None
    command = command or _legacy_command(results, fig.file) or "not recorded"
    m = data.get("machine")
    mach = ({"cpu": m.get("cpu", "unknown"), "nproc": m.get("logical_cpus")}
            if isinstance(m, dict) else None)
    created = data.get("created")
    if isinstance(created, str) and created[:10] != date:
        date = f"{created[:10]} (run), {date} (commit)"
    return {"date": date, "machine": mach, "commit": commit, "command": command,
            "legacy": True}


def load_figure(results: Path, fig: Figure) -> tuple[dict[str, Any], dict[str, Any]] | None:
    """(data, provenance) of ``fig`` in ``results``, or None if the file is absent."""
    path = results / fig.file
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ResultsError(f"results: {path}: not a JSON file: {exc}") from None
    prov = data.get("provenance")
    side = path.parent / "provenance.json"
    if prov is None and fig.kind == "robustness" and side.is_file():
        prov = json.loads(side.read_text())
    if not isinstance(prov, dict):
        prov = _legacy_provenance(results, fig, data)
    return data, prov


# ---- rendering -----------------------------------------------------------------------------

def _f(x: Any, fmt: str, scale: float = 1.0, unit: str = "") -> str:
    return "-" if not isinstance(x, int | float) else f"{x * scale:{fmt}}{unit}"


def walk_text(d: dict[str, Any]) -> str:
    solve = d.get("solve_ms") or {}
    return (f"{d.get('outcome', '?')}, {_f(d.get('mean_speed_mps'), '.3f', unit=' m/s')} "
            f"(velocity RMSE {_f(d.get('velocity_rmse_mps'), '.3f', unit=' m/s')}), "
            f"height RMSE {_f(d.get('height_rmse_m'), '.1f', 1e3, ' mm')}, "
            f"median solve {_f(solve.get('median'), '.2f', unit=' ms')}, "
            f"realtime factor {_f(d.get('realtime_factor'), '.2f')}")


def bench_text(d: dict[str, Any]) -> str:
    c = (d.get("variants") or {}).get("cascade") or {}
    return (f"cascade tick median {_f(c.get('median_ms'), '.2f', unit=' ms')}, "
            f"p99 {_f(c.get('p99_ms'), '.2f', unit=' ms')}; whole-body only slower by "
            f"{_f(d.get('speedup_vs_wb_only'), '.2f', unit='x')} (same N) / "
            f"{_f(d.get('speedup_vs_wb_only_same_T'), '.2f', unit='x')} (same horizon T)")


def robustness_text(d: dict[str, Any]) -> str:
    fams = d.get("families") or {}
    pushes = fams.get("pushes") or {}
    limits = [r.get("limit_Ns") for r in pushes.get("table") or []
              if isinstance(r.get("limit_Ns"), int | float)]
    goal = pushes.get("goal_Ns")
    goals = d.get("goals") or []
    met = sum(1 for g in goals if g.get("met"))
    text = f"{d.get('runs', '?')} runs"
    if limits:
        below = sum(1 for x in limits if isinstance(goal, int | float) and x < goal)
        text += (f"; largest recovered push (0.1 s) {min(limits):g}-{max(limits):g} N s, "
                 f"mean {sum(limits) / len(limits):.2f}, {below} of {len(limits)} "
                 f"direction/phase pairs below {goal:g} N s")
    if goals:
        missed = [g.get("goal", "?") for g in goals if not g.get("met")]
        text += f"; {met} of {len(goals)} goals met"
        if missed:
            text += " (missed: " + "; ".join(missed) + ")"
    return text


TEXT: dict[str, Callable[[dict[str, Any]], str]] = {
    "walk": walk_text, "bench": bench_text, "robustness": robustness_text,
}


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ")


def _machine_text(m: Any) -> str:
    if not isinstance(m, dict):
        return "not recorded"
    n = m.get("nproc")
    return f"{m.get('cpu', 'unknown')}, {n} CPUs" if n else str(m.get("cpu", "unknown"))


def dated_robustness(fig: Figure, day: str) -> Figure:
    """``fig`` reading (and run into) the suite folder ``robustness/full-DAY``."""
    return Figure(fig.key, fig.label, fig.kind, f"robustness/full-{day}/report.json", fig.args)


def current_figures(results: Path) -> list[Figure]:
    """FIGURES, the robustness row reading the newest ``robustness/full-YYYY-MM-DD/`` that
    this script ran (it has provenance.json), else :data:`ROBUSTNESS_DIR`."""
    runs = sorted(p.parent.name for p in (results / "robustness").glob("full-*/provenance.json")
                  if re.fullmatch(r"full-\d{4}-\d{2}-\d{2}", p.parent.name)
                  and (p.parent / "report.json").is_file())
    if not runs:
        return list(FIGURES)
    return [dated_robustness(f, runs[-1][len("full-"):]) if f.kind == "robustness" else f
            for f in FIGURES]


def render_table(results: Path, figures: Sequence[Figure] | None = None) -> str:
    """The markdown table (and its footnote when a row's provenance is reconstructed)."""
    figures = current_figures(results) if figures is None else figures
    lines = ["| figure | result | machine | date | commit | command |",
             "| --- | --- | --- | --- | --- | --- |"]
    legacy = False
    for fig in figures:
        loaded = load_figure(results, fig)
        if loaded is None:
            lines.append(f"| {fig.label} | not measured yet (`make results`) | - | - | - | - |")
            continue
        data, prov = loaded
        mark = LEGACY_MARK if prov.get("legacy") else ""
        legacy = legacy or bool(mark)
        date = str(prov.get("date", "not recorded"))
        if not mark:
            date = date[:10]
        lines.append(
            "| " + " | ".join(_cell(x) for x in (
                fig.label + mark,
                TEXT[fig.kind](data),
                _machine_text(prov.get("machine")),
                date,
                str(prov.get("commit", "not recorded")),
                f"`{prov.get('command', 'not recorded')}`",
            )) + " |")
    if legacy:
        lines += ["", f"{LEGACY_MARK} Written before the files recorded their provenance: the "
                  "date and commit are those of the git commit that last wrote the file "
                  "(`git log -1 -- FILE`), the command that of docs/results/README.md (or "
                  "of the file), the machine only where the file names it. `make results` "
                  "reruns these rows with their provenance recorded (the robustness row with "
                  "`--rerun-robustness`)."]
    return "\n".join(lines) + "\n"


def replace_between_markers(text: str, table: str, where: str = "README") -> str:
    """``text`` with the lines between the marker lines replaced by ``table``."""
    lines = text.splitlines(keepends=True)
    begins = [i for i, s in enumerate(lines) if s.strip() == BEGIN]
    ends = [i for i, s in enumerate(lines) if s.strip() == END]
    if len(begins) != 1 or len(ends) != 1 or ends[0] < begins[0]:
        raise ResultsError(f"results: {where}: needs one line {BEGIN} followed by one line "
                           f"{END}")
    b, e = begins[0], ends[0]
    body = table if table.endswith("\n") else table + "\n"
    return "".join(lines[: b + 1]) + body + "".join(lines[e:])


def render_readme(readme: Path, results: Path) -> None:
    try:
        text = readme.read_text()
    except OSError as exc:
        raise ResultsError(f"results: {readme}: cannot read: {exc}") from None
    readme.write_text(replace_between_markers(text, render_table(results), str(readme)))
    print(f"results: table written into {readme}")


# ---- command line --------------------------------------------------------------------------

def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=REPO / "docs" / "results",
                    help="results folder (default docs/results)")
    ap.add_argument("--readme", type=Path, default=REPO / "README.md",
                    help="file whose marked table is rewritten (default README.md)")
    ap.add_argument("--logs", type=Path, default=REPO / "out" / "results",
                    help="where the walks' logs go (default out/results)")
    ap.add_argument("--table-only", action="store_true",
                    help="render from the JSON files there, run nothing")
    ap.add_argument("--only", action="append", default=[], metavar="KEY",
                    help="run only this figure (repeatable): "
                    + ", ".join(f.key for f in FIGURES))
    ap.add_argument("--extra-args", default="", metavar="ARGS",
                    help="appended to every command run (smoke runs: \"--duration 0.5\")")
    ap.add_argument("--rerun-robustness", action="store_true",
                    help="also run the full robustness suite into robustness/full-<date>/ "
                    "(tens of minutes); by default its existing report is read")
    args = ap.parse_args(argv)
    known = {f.key for f in FIGURES}
    try:
        bad = [k for k in args.only if k not in known]
        if bad:
            raise ResultsError(f"results: --only {bad[0]}: unknown figure (one of "
                               f"{', '.join(sorted(known))})")
        if not args.table_only:
            commit = commit_id()
            extra = shlex.split(args.extra_args)
            for fig in FIGURES:
                if args.only and fig.key not in args.only:
                    continue
                if fig.kind == "robustness":
                    if not args.rerun_robustness:
                        if args.only:
                            raise ResultsError("results: --only robustness: reruns the "
                                               "suite only with --rerun-robustness")
                        continue
                    fig = dated_robustness(fig, dt.datetime.now(dt.UTC).date().isoformat())
                run_figure(fig, args.out, args.logs, extra, commit)
        if not args.out.is_dir():
            raise ResultsError(f"results: --out {args.out}: no such folder")
        render_readme(args.readme, args.out)
    except ResultsError as exc:
        print(exc, file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
