"""`cfmpc bench`: per-tick controller time on recorded walking states, cascade vs whole-body only.

The states (t, q, v) of a walk (a `cfmpc walk` log, or a fresh walk recorded with the paper's
controller) are replayed through each variant's controller, one solver at a time, in tick order
(so warm starts behave as in closed loop). Variants:

* ``cascade``: the configuration as given (paper: N = 10, alpha = 0.5);
* ``wb_only_same_n``: alpha = 1 with the same N (a shorter horizon in time);
* ``wb_only_same_T``: alpha = 1 with N = T / dt_wb stages, T the cascade's horizon in time.

Per tick the whole ``Controller.step`` is timed (wall clock, s -> reported in ms) and split into:
``lin_terms`` (M, n, B, J and SRB inertia at q0 with the M^-1 solves), ``refs_params`` (the
references, writing the node data, x0 and warm start), the solver's ``acados_lin``, ``qp``,
``reg`` (acados' own times; reg includes the glue's projection), ``glue`` (C glue beyond
acados' time_tot), ``python`` (the solver's Python beyond the glue call) and ``other`` (the
controller after the solve); ``outside_acados`` is the tick minus acados' time_tot. The report
also has each phase's QP dimensions, the HPIPM iterations per QP and the machine (CPU model,
logical CPUs, load averages before and after: ticks of different CPUs do not compare). The
first tick of each variant (cold start) is excluded from the statistics.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cfmpc.config import Config
from cfmpc.errors import ConfigError
from cfmpc.progress import NO_PROGRESS, Progress

__all__ = ["RecordedStates", "bench_variant", "stage_dims", "format_report", "load_states",
           "machine_info", "record_states",
           "run_bench", "variant_configs", "write_json"]

_SPLIT_KEYS = ("lin_terms", "refs_params", "acados_lin", "qp", "reg", "glue", "python", "other")


@dataclass(frozen=True)
class RecordedStates:
    """Times (s) and Pinocchio states of the ticks of a walk."""

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    source: str


def load_states(path: str | Path) -> RecordedStates:
    """States of a `cfmpc walk` log (its folder or log.npz)."""
    from cfmpc.sim.log import load_log

    log = load_log(path)
    n = int(log.n_ticks)
    if n < 2:
        raise ConfigError(f"{path}: the log has {n} ticks; the benchmark needs at least 2")
    return RecordedStates(np.asarray(log.t[:n]), np.asarray(log.q[:n]), np.asarray(log.v[:n]),
                          str(path))


def record_states(robot: Any, cfg: Config, duration: float,
                  progress: Progress = NO_PROGRESS) -> RecordedStates:
    """Walk ``duration`` s with the configured controller and keep its tick states;
    progress: a bar over simulated time."""
    from cfmpc.controller import Controller
    from cfmpc.sim.loop import simulate

    rec_cfg = cfg.replace_dotted({"sim.duration": float(duration)})
    with progress.bar("record walk", total=float(duration), unit="s", decimals=2) as bar:
        callbacks = [progress.sim_time(bar)] if bar.enabled else []
        log = simulate(robot, Controller(robot, rec_cfg), rec_cfg, callbacks=callbacks)
    n = int(log.n_ticks)
    return RecordedStates(np.asarray(log.t[:n]), np.asarray(log.q[:n]), np.asarray(log.v[:n]),
                          f"recorded walk of {log.t[n - 1] if n else 0:.2f} s ({log.outcome})")


def variant_configs(cfg: Config) -> dict[str, Config]:
    """The three variants of the module docstring."""
    h = cfg.horizon
    horizon_s = h.n_wb * h.dt_wb + h.n_srb * h.dt_srb
    n_same_t = max(1, int(round(horizon_s / h.dt_wb)))
    return {
        "cascade": cfg,
        "wb_only_same_n": cfg.replace_dotted({"horizon.alpha": 1.0}),
        "wb_only_same_T": cfg.replace_dotted({"horizon.alpha": 1.0, "horizon.n": n_same_t}),
    }


def _stats_ms(values: list[float]) -> dict[str, float]:
    a = np.asarray(values) * 1e3
    return {"median_ms": float(np.median(a)), "p95_ms": float(np.percentile(a, 95)),
            "p99_ms": float(np.percentile(a, 99)), "max_ms": float(a.max()),
            "mean_ms": float(a.mean())}


def stage_dims(problem: Any) -> dict[str, dict[str, int]]:
    """QP dimensions per phase (its stages share them; stage 0 differs: x fixed by x0):
    nx, nu, nbx, nbu, ng (linear rows), nh (nonlinear rows), ns (slacked rows)."""
    out: dict[str, dict[str, int]] = {}
    for st in problem.stages:
        key = "stage0" if st.index == 0 else st.group
        out.setdefault(key, {"nx": st.nx, "nu": st.nu, "nbx": st.nbx, "nbu": st.nbu,
                             "ng": st.ng, "nh": st.nh, "ns": st.ns, "stages": 0})
        out[key]["stages"] += 1
    return out


def bench_variant(robot: Any, cfg: Config, states: RecordedStates, repeats: int = 1,
                  on_tick: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Replay the states through one controller; timing statistics, the per-tick split, the
    QP dimensions and the HPIPM iterations per QP. on_tick(done, total) after each tick,
    outside its timing (progress)."""
    from cfmpc.controller import Controller

    ctl = Controller(robot, cfg)
    totals: list[float] = []
    split: dict[str, list[float]] = {k: [] for k in _SPLIT_KEYS}
    outside: list[float] = []
    sqp_iters: list[int] = []
    qp_iters: list[np.ndarray] = []
    fallbacks = 0
    total, done = repeats * len(states.t), 0
    for _ in range(repeats):
        ctl.reset(float(states.t[0]), states.q[0], states.v[0])
        for i, (t, q, v) in enumerate(zip(states.t, states.q, states.v, strict=True)):
            res = ctl.step(float(t), q, v)
            done += 1
            if on_tick is not None:
                on_tick(done, total)
            if i == 0:
                continue  # every pass starts cold (reset: no plan, no duals)
            tm = res.timing
            totals.append(res.solve_s)
            split["lin_terms"].append(tm["lin_terms"])
            split["refs_params"].append(tm["prepare"] - tm["lin_terms"])
            split["acados_lin"].append(tm["solver_lin"])
            split["qp"].append(tm["solver_qp"])
            split["reg"].append(tm["solver_reg"])
            split["glue"].append(tm["solver_glue"])
            split["python"].append(tm["solver_python"])
            split["other"].append(res.solve_s - tm["prepare"] - tm["solver_total"])
            outside.append(res.solve_s - tm["solver_acados"])
            sqp_iters.append(res.sqp_iter)
            qp_iters.append(res.stats["qp_iter"])
            fallbacks += 0 if res.ok else 1
    ctl.solver.close()
    h = cfg.horizon
    out: dict[str, Any] = _stats_ms(totals)
    out["split_median_ms"] = {k: float(np.median(v) * 1e3) for k, v in split.items()}
    out["split_mean_ms"] = {k: float(np.mean(v) * 1e3) for k, v in split.items()}
    out["acados_median_ms"] = float(
        np.median(np.add.reduce([split[k] for k in ("acados_lin", "qp", "reg")])) * 1e3)
    out["outside_acados_median_ms"] = float(np.median(outside) * 1e3)
    qi = np.array(qp_iters)
    per_qp = qi[np.isfinite(qi)]
    out["hpipm_iters"] = {
        "per_qp_median": float(np.median(per_qp)), "per_qp_max": float(per_qp.max()),
        "per_tick_median": float(np.median(np.nansum(qi, axis=1))),
        "per_sqp_iter_mean": [float(x) for x in np.nanmean(qi, axis=0)],
    }
    out["dims"] = stage_dims(ctl.problem)
    out.update(ticks=len(totals), sqp_iters_mean=statistics.fmean(sqp_iters),
               fallbacks=fallbacks, n=h.n, n_wb=h.n_wb, n_srb=h.n_srb,
               horizon_s=h.n_wb * h.dt_wb + h.n_srb * h.dt_srb)
    return out


def machine_info() -> dict[str, Any]:
    """The CPU model (Linux: /proc/cpuinfo's model name; else platform.processor()), the
    logical CPUs, the platform and the load averages (1, 5, 15 min) now."""
    cpu = ""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"cpu": cpu or platform.processor() or "unknown", "logical_cpus": os.cpu_count(),
            "platform": platform.platform(), "load_avg": _load_avg()}


def _load_avg() -> list[float]:
    """The load averages (1, 5, 15 min), [] where the platform has none."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return []


def run_bench(robot: Any, cfg: Config, states: RecordedStates, repeats: int = 1,
              variants: list[str] | None = None, progress: Progress = NO_PROGRESS
              ) -> dict[str, Any]:
    """All variants on the same states; ``speedup_vs_wb_only`` = WB-only (same N) median over
    the cascade median, ``speedup_vs_wb_only_same_T`` likewise for the same horizon length.
    progress: one bar of ticks per variant."""
    cfgs = variant_configs(cfg)
    names = variants or list(cfgs)
    unknown = [n for n in names if n not in cfgs]
    if unknown:
        raise ConfigError(f"bench: unknown variant(s) {unknown}; known: {list(cfgs)}")
    results = {}
    machine = machine_info()
    for name in names:
        with progress.bar(name, total=repeats * len(states.t), unit="tick") as bar:
            results[name] = bench_variant(robot, cfgs[name], states, repeats, bar.callback())
    machine["load_avg_after"] = _load_avg()
    out: dict[str, Any] = {"states": states.source, "ticks": int(len(states.t)),
                           "repeats": repeats, "variants": results, "machine": machine}
    if "cascade" in results:
        base = results["cascade"]["median_ms"]
        if "wb_only_same_n" in results:
            out["speedup_vs_wb_only"] = results["wb_only_same_n"]["median_ms"] / base
        if "wb_only_same_T" in results:
            out["speedup_vs_wb_only_same_T"] = results["wb_only_same_T"]["median_ms"] / base
    return out


def format_report(report: dict[str, Any]) -> str:
    """A human-readable table of a :func:`run_bench` report."""
    lines = [f"states: {report['states']} ({report['ticks']} ticks x {report['repeats']})"]
    m = report.get("machine")
    if m:
        lines.append(f"machine: {m['cpu']}, {m['logical_cpus']} logical CPUs; load "
                     f"{m['load_avg']} -> {m.get('load_avg_after', '?')}")
    lines.append(f"{'variant':16s} {'N':>3s} {'T s':>5s} {'median':>8s} {'p95':>8s} "
                 f"{'p99':>8s} {'max':>8s}  split (median ms): " + " ".join(_SPLIT_KEYS))
    for name, r in report["variants"].items():
        sp = " ".join(f"{r['split_median_ms'][k]:.3f}" for k in _SPLIT_KEYS)
        lines.append(f"{name:16s} {r['n']:3d} {r['horizon_s']:5.2f} {r['median_ms']:8.3f} "
                     f"{r['p95_ms']:8.3f} {r['p99_ms']:8.3f} {r['max_ms']:8.3f}  {sp}")
    for name, r in report["variants"].items():
        hi = r["hpipm_iters"]
        dims = "; ".join(f"{g} x{d['stages']}: " + " ".join(f"{k}={d[k]}" for k in
                                                            ("nx", "nu", "nbx", "nbu", "ng",
                                                             "nh", "ns"))
                         for g, d in r["dims"].items())
        lines.append(f"{name}: outside acados {r['outside_acados_median_ms']:.3f} ms; HPIPM "
                     f"iterations per QP median {hi['per_qp_median']:.0f} max "
                     f"{hi['per_qp_max']:.0f}, per tick {hi['per_tick_median']:.0f}; {dims}")
    for key in ("speedup_vs_wb_only", "speedup_vs_wb_only_same_T"):
        if key in report:
            lines.append(f"{key}: {report[key]:.2f}x")
    return "\n".join(lines)


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report as JSON (creating the folder)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    return p
