"""`cfmpc bench`: per-tick controller time on recorded walking states, cascade vs whole-body only.

The states (t, q, v) of a walk (a `cfmpc walk` log, or a fresh walk recorded with the paper's
controller) are replayed through each variant's controller in tick order (so warm starts behave
as in closed loop). Variants:

* ``cascade``: the configuration as given (paper: N = 10, alpha = 0.5);
* ``wb_only_same_n``: alpha = 1 with the same N (a shorter horizon in time);
* ``wb_only_same_T``: alpha = 1 with N = T / dt_wb stages, T the cascade's horizon in time;
* ``wb_part``: alpha = 1 with N = N_wb: the cascade's WB part alone, i.e. the cascade with a free
  SRB part. The cascade minus it is what the SRB part costs per tick, and WB-only (same N) over
  it bounds ``speedup_vs_wb_only``.

Per tick the whole ``Controller.step`` is timed (wall clock, s -> reported in ms) and split into:
``lin_terms`` (M, n, B, J and SRB inertia at q0 with the M^-1 solves), ``refs_params`` (the
references, writing the node data, x0 and warm start), the solver's ``acados_lin``, ``qp``,
``reg`` (acados' own times; reg includes the glue's projection), ``glue`` (C glue beyond
acados' time_tot), ``python`` (the solver's Python beyond the glue call) and ``other`` (the
controller after the solve); ``outside_acados`` is the tick minus acados' time_tot. The report
also has each phase's QP dimensions, the HPIPM iterations per QP and the machine (CPU model,
logical CPUs, load averages before and after: ticks of different CPUs do not compare). The
first tick of each pass (cold start) is excluded from the statistics. The variants run one
after the other, or with their passes interleaved (``interleave``: ratios immune to the
machine's drift in speed).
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

__all__ = ["RecordedStates", "bench_variant", "bench_variants", "check_variants",
           "format_report", "load_states", "machine_info", "record_states", "run_bench",
           "stage_dims", "variant_configs", "write_json"]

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
    from cfmpc.sim.logfile import load_log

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
    """The four variants of the module docstring."""
    h = cfg.horizon
    horizon_s = h.n_wb * h.dt_wb + h.n_srb * h.dt_srb
    n_same_t = max(1, int(round(horizon_s / h.dt_wb)))
    return {
        "cascade": cfg,
        "wb_only_same_n": cfg.replace_dotted({"horizon.alpha": 1.0}),
        "wb_only_same_T": cfg.replace_dotted({"horizon.alpha": 1.0, "horizon.n": n_same_t}),
        "wb_part": cfg.replace_dotted({"horizon.alpha": 1.0, "horizon.n": h.n_wb}),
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


class _Tally:
    """One variant's per-tick records (s) and, at the end, its statistics."""

    def __init__(self) -> None:
        self.totals: list[float] = []
        self.split: dict[str, list[float]] = {k: [] for k in _SPLIT_KEYS}
        self.outside: list[float] = []
        self.sqp_iters: list[int] = []
        self.qp_iters: list[np.ndarray] = []
        self.fallbacks = 0

    def add(self, res: Any) -> None:
        """One timed tick (a ControllerResult)."""
        tm = res.timing
        self.totals.append(res.solve_s)
        self.split["lin_terms"].append(tm["lin_terms"])
        self.split["refs_params"].append(tm["prepare"] - tm["lin_terms"])
        self.split["acados_lin"].append(tm["solver_lin"])
        self.split["qp"].append(tm["solver_qp"])
        self.split["reg"].append(tm["solver_reg"])
        self.split["glue"].append(tm["solver_glue"])
        self.split["python"].append(tm["solver_python"])
        self.split["other"].append(res.solve_s - tm["prepare"] - tm["solver_total"])
        self.outside.append(res.solve_s - tm["solver_acados"])
        self.sqp_iters.append(res.sqp_iter)
        self.qp_iters.append(res.stats["qp_iter"])
        self.fallbacks += 0 if res.ok else 1

    def summary(self, ctl: Any, cfg: Config) -> dict[str, Any]:
        """Timing statistics (ms), the split, the QP dimensions and the HPIPM iterations."""
        h = cfg.horizon
        out: dict[str, Any] = _stats_ms(self.totals)
        out["split_median_ms"] = {k: float(np.median(v) * 1e3) for k, v in self.split.items()}
        out["split_mean_ms"] = {k: float(np.mean(v) * 1e3) for k, v in self.split.items()}
        out["acados_median_ms"] = float(
            np.median(np.add.reduce([self.split[k] for k in ("acados_lin", "qp", "reg")]))
            * 1e3)
        out["outside_acados_median_ms"] = float(np.median(self.outside) * 1e3)
        qi = np.array(self.qp_iters)
        per_qp = qi[np.isfinite(qi)]
        out["hpipm_iters"] = {
            "per_qp_median": float(np.median(per_qp)), "per_qp_max": float(per_qp.max()),
            "per_tick_median": float(np.median(np.nansum(qi, axis=1))),
            "per_sqp_iter_mean": [float(x) for x in np.nanmean(qi, axis=0)],
        }
        out["dims"] = stage_dims(ctl.problem)
        out.update(ticks=len(self.totals), sqp_iters_mean=statistics.fmean(self.sqp_iters),
                   fallbacks=self.fallbacks, n=h.n, n_wb=h.n_wb, n_srb=h.n_srb,
                   horizon_s=h.n_wb * h.dt_wb + h.n_srb * h.dt_srb)
        return out


def bench_variants(robot: Any, cfgs: dict[str, Config], states: RecordedStates,
                   repeats: int = 1, interleave: bool = False,
                   on_tick: Callable[[str, int, int], None] | None = None
                   ) -> dict[str, dict[str, Any]]:
    """Replay the states through one controller per variant; per variant the statistics of
    :class:`_Tally`. Sequential (default): one variant's passes after the other's.
    ``interleave``: the variants' passes alternate (pass 1 of each variant, then pass 2 in
    the reverse order, ...), so the machine's drift in speed over seconds to minutes falls
    on all variants alike. Either way a pass runs one controller alone over all ticks, its
    own data in the caches between its ticks, as in a control loop (alternating single
    ticks would start each tick after another controller's). on_tick(name, done, total)
    after each tick, done and total counting all variants' ticks, outside its timing
    (progress)."""
    from cfmpc.controller import Controller

    names = list(cfgs)
    if interleave:
        passes = [n for rep in range(repeats) for n in (names if rep % 2 == 0 else names[::-1])]
    else:
        passes = [n for n in names for _ in range(repeats)]
    ctls: dict[str, Any] = {}
    tallies = {name: _Tally() for name in cfgs}
    total, done = len(passes) * len(states.t), 0
    try:
        for name, cfg in cfgs.items():
            ctls[name] = Controller(robot, cfg)
        for name in passes:
            ctl = ctls[name]
            ctl.reset(float(states.t[0]), states.q[0], states.v[0])
            for i, (t, q, v) in enumerate(zip(states.t, states.q, states.v, strict=True)):
                res = ctl.step(float(t), q, v)
                done += 1
                if on_tick is not None:
                    on_tick(name, done, total)
                if i > 0:  # every pass starts cold (reset: no plan, no duals)
                    tallies[name].add(res)
        return {name: tallies[name].summary(ctls[name], cfgs[name]) for name in cfgs}
    finally:
        for ctl in ctls.values():
            ctl.solver.close()


def bench_variant(robot: Any, cfg: Config, states: RecordedStates, repeats: int = 1,
                  on_tick: Callable[[int, int], None] | None = None) -> dict[str, Any]:
    """Replay the states through one controller; timing statistics, the per-tick split, the
    QP dimensions and the HPIPM iterations per QP. on_tick(done, total) after each tick,
    outside its timing (progress)."""
    cb = None if on_tick is None else (lambda _name, done, total: on_tick(done, total))
    return bench_variants(robot, {"variant": cfg}, states, repeats, on_tick=cb)["variant"]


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


def check_variants(cfg: Config, variants: list[str] | None) -> list[str]:
    """The variants to run (None: all); ConfigError naming any unknown one."""
    known = list(variant_configs(cfg))
    names = variants or known
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ConfigError(f"bench: unknown variant(s) {unknown}; known: {known}")
    return names


def run_bench(robot: Any, cfg: Config, states: RecordedStates, repeats: int = 1,
              variants: list[str] | None = None, progress: Progress = NO_PROGRESS,
              interleave: bool = False) -> dict[str, Any]:
    """All variants on the same states (:func:`bench_variants`); the ratios of medians:
    ``speedup_vs_wb_only`` = WB-only (same N) over the cascade, ``speedup_vs_wb_only_same_T``
    likewise for the same horizon length; ``srb_part_ms`` = the cascade minus its WB part
    alone, and ``speedup_vs_wb_only_if_srb_free`` = WB-only (same N) over the WB part alone,
    the speedup a free SRB part would give. progress: one bar of ticks per variant (one for
    all when interleaved)."""
    cfgs = variant_configs(cfg)
    names = check_variants(cfg, variants)
    chosen = {n: cfgs[n] for n in names}
    machine = machine_info()
    if interleave:
        total = repeats * len(states.t) * len(chosen)
        with progress.bar("interleaved", total=total, unit="tick") as bar:
            cb = bar.callback()
            results = bench_variants(robot, chosen, states, repeats, True,
                                     lambda _name, done, tot: cb(done, tot))
    else:
        results = {}
        for name, c in chosen.items():
            with progress.bar(name, total=repeats * len(states.t), unit="tick") as bar:
                results[name] = bench_variant(robot, c, states, repeats, bar.callback())
    machine["load_avg_after"] = _load_avg()
    out: dict[str, Any] = {"states": states.source, "ticks": int(len(states.t)),
                           "repeats": repeats, "interleaved": interleave,
                           "variants": results, "machine": machine}
    med = {name: r["median_ms"] for name, r in results.items()}
    if "cascade" in med:
        if "wb_only_same_n" in med:
            out["speedup_vs_wb_only"] = med["wb_only_same_n"] / med["cascade"]
        if "wb_only_same_T" in med:
            out["speedup_vs_wb_only_same_T"] = med["wb_only_same_T"] / med["cascade"]
        if "wb_part" in med:
            out["srb_part_ms"] = med["cascade"] - med["wb_part"]
    if "wb_part" in med and "wb_only_same_n" in med:
        out["speedup_vs_wb_only_if_srb_free"] = med["wb_only_same_n"] / med["wb_part"]
    return out


def format_report(report: dict[str, Any]) -> str:
    """A human-readable table of a :func:`run_bench` report."""
    mode = ", interleaved" if report.get("interleaved") else ""
    lines = [f"states: {report['states']} ({report['ticks']} ticks x {report['repeats']}"
             f"{mode})"]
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
    for key in ("speedup_vs_wb_only", "speedup_vs_wb_only_same_T",
                "speedup_vs_wb_only_if_srb_free"):
        if key in report:
            lines.append(f"{key}: {report[key]:.2f}x")
    if "srb_part_ms" in report:
        lines.append(f"srb_part_ms (cascade - wb_part, medians): {report['srb_part_ms']:.3f}")
    return "\n".join(lines)


def write_json(report: dict[str, Any], path: str | Path) -> Path:
    """Write the report as JSON (creating the folder)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    return p
