"""What the cascade's SRB part costs, and how much of it its constraint rows are (a script,
not a test; timing only: the controllers with rows dropped solve a different problem).

Records a walk with the config, then replays its states through the controllers below, their
passes interleaved (pass 1 of each, then pass 2 in the reverse order, ...: the machine's drift
falls on all alike, and each pass runs one controller alone, its data in the caches):

* ``cascade``: the config as given;
* ``no_<names>``: the cascade with those SRB constraints left out of the problem (each
  ``--drop`` a comma-separated list of SRB constraint names: cone, fz, no_slip, foot_height,
  reach), an upper bound on what a cheaper form of those rows could save;
* ``wb_part``: the cascade's WB stages alone (alpha = 1, N = N_wb): the cascade with a free
  SRB part;
* ``wb_only_same_n``: whole-body only with the same N (alpha = 1), ``cfmpc bench``'s reference
  for ``speedup_vs_wb_only``.

Prints per controller the tick's median and p99, the QP's median, HPIPM iterations per tick,
the QP's time per HPIPM iteration, the SRB stages' general rows (ng) and the speedup
wb_only_same_n / controller (tick medians).

    python benchmarks/srb_part.py [--config paper] [--duration 2] [--reps 6] \\
        [--drop cone --drop no_slip --drop cone,no_slip,foot_height]
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="paper")
    ap.add_argument("--duration", type=float, default=2.0, help="recorded walk (s)")
    ap.add_argument("--reps", type=int, default=6, help="passes over the recording")
    ap.add_argument("--drop", action="append", default=None, metavar="NAME[,NAME...]",
                    help="SRB constraints to leave out (repeatable: one controller each; "
                    "default: no_slip; cone; cone,no_slip,foot_height)")
    args = ap.parse_args()
    if args.reps < 1 or args.duration <= 0:
        raise SystemExit("srb_part: --reps >= 1 and --duration > 0")

    import cfmpc.ocp.cascade as cascade
    from cfmpc.config import load_config
    from cfmpc.controller import Controller
    from cfmpc.experiments.bench import record_states
    from cfmpc.robot import load_robot

    cfg = load_config(args.config)
    robot = load_robot(cfg.sim.robot)
    full = cascade.SRB_CONSTRAINTS
    known = {c.name for c in full}
    drops = [d.split(",") for d in (args.drop or ["no_slip", "cone", "cone,no_slip,foot_height"])]
    for d in drops:
        if not set(d) <= known:
            raise SystemExit(f"srb_part: --drop {','.join(d)}: SRB constraints are {sorted(known)}")

    def build(drop: list[str], overrides: dict | None = None) -> Controller:
        cascade.SRB_CONSTRAINTS = tuple(c for c in full if c.name not in drop)
        try:
            return Controller(robot, cfg.replace_dotted(overrides or {}))
        finally:
            cascade.SRB_CONSTRAINTS = full

    ctls = {"cascade": build([])}
    dropped = ["no_" + "+".join(d) for d in drops]
    for name, d in zip(dropped, drops, strict=True):
        ctls[name] = build(d)
    ctls["wb_part"] = build([], {"horizon.alpha": 1.0, "horizon.n": cfg.horizon.n_wb})
    ctls["wb_only_same_n"] = build([], {"horizon.alpha": 1.0})
    st = record_states(robot, cfg, args.duration)
    rec = {k: {"tick": [], "qp": [], "it": []} for k in ctls}
    names = list(ctls)
    for rep in range(args.reps):
        for k in (names if rep % 2 == 0 else names[::-1]):
            ctls[k].reset(float(st.t[0]), st.q[0], st.v[0])
            for i, (t, q, v) in enumerate(zip(st.t, st.q, st.v, strict=True)):
                r = ctls[k].step(float(t), q, v)
                if i == 0:
                    continue  # each pass's cold start
                rec[k]["tick"].append(r.solve_s)
                rec[k]["qp"].append(r.timing["solver_qp"])
                rec[k]["it"].append(float(np.nansum(r.stats["qp_iter"])))
    print(f"states: {st.source} ({len(st.t)} ticks x {args.reps}, passes interleaved)")
    print(f"{'controller':36s} {'tick med':>8s} {'p99':>7s} {'QP med':>7s} {'it/tick':>7s} "
          f"{'QP/it':>7s} {'SRB ng':>6s} {'speedup':>7s}")
    ref = float(np.median(rec["wb_only_same_n"]["tick"]))
    for k, d in rec.items():
        srb = [s for s in ctls[k].problem.stages if s.group == "srb"]
        tick = np.asarray(d["tick"]) * 1e3
        print(f"{k:36s} {np.median(tick):8.3f} {np.percentile(tick, 99):7.3f} "
              f"{np.median(d['qp']) * 1e3:7.3f} {np.mean(d['it']):7.2f} "
              f"{np.sum(d['qp']) / np.sum(d['it']) * 1e3:7.4f} "
              f"{srb[0].ng if srb else '-':>6} {ref / np.median(d['tick']):7.2f}")
    base, part = (float(np.median(rec[k]["tick"])) for k in ("cascade", "wb_part"))
    print(f"SRB part (cascade - wb_part, tick medians): {(base - part) * 1e3:.3f} ms")
    for k in dropped:
        saved = base - float(np.median(rec[k]["tick"]))
        print(f"{k}: saves {saved * 1e3:.3f} ms of it ({saved / (base - part):.0%})")


if __name__ == "__main__":
    main()
