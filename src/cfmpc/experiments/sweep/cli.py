"""The body of ``cfmpc sweep``: the presets' list, the dry run, the run and its table."""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from cfmpc.config import config_hash
from cfmpc.experiments.sweep.aggregate import aggregate
from cfmpc.experiments.sweep.driver import plan_sweep, run_sweep
from cfmpc.experiments.sweep.parse import build_spec
from cfmpc.experiments.sweep.presets import PRESETS
from cfmpc.experiments.sweep.results import latest_rows, read_rows, row_key
from cfmpc.experiments.sweep.run import load_walk_fn
from cfmpc.experiments.sweep.spec import LeftOut
from cfmpc.experiments.sweep.tasks import (
    build_base_config,
    expand_runs,
    left_out_points,
    left_out_row,
    results_path,
)

__all__ = ["describe_presets", "cli_sweep"]


def describe_presets() -> str:
    """Per preset: name, points (and left out), description; then its sweep variables,
    derived values and conditions, indented."""
    width = max(len(name) for name in PRESETS)
    lines = []
    for name, spec in PRESETS.items():
        run, left = spec.split_points()
        count = f"{len(run):3d} points" + (f" (+{len(left)} left out)" if left else "")
        lines.append(f"  {name:<{width}} {count}  {spec.description}")
        lines += [f"  {'':<{width}}   {k} = {v!r}" for k, v in spec.variables.items()]
        lines += [f"  {'':<{width}}   {d.key} = {d.expr.text}" for d in spec.derived]
        lines += [f"  {'':<{width}}   require {r.expr.text}" for r in spec.requires]
    return "\n".join(lines)


def _table(rows: Sequence[Mapping[str, Any]], keys: Sequence[str]) -> list[str]:
    lines = []
    for key in keys:
        stats = aggregate(rows, key)
        if not stats:
            continue
        lines.append(
            f"  {key:>18}  runs  solve mean [ms]  RT  height err [m]  vel err [m/s]  fell  error"
        )
        for st in stats:
            if st.n + st.n_error == 0 and st.n_invalid:
                lines.append(f"  {st.x:>18g}  {st.invalid[0]}")
                continue
            solve, h, v = (st.mean.get(c) for c in _TABLE_COLS)
            lines.append(
                f"  {st.x:>18g}  {st.n + st.n_error:4d}  {_f(solve, '15.2f')}  "
                f"{'yes' if st.realtime_capable else ' no'}  {_f(h, '14.4f')}  {_f(v, '13.4f')}"
                f"  {st.n_fell:4d}  {st.n_error:5d}" + (f"  [{st.series}]" if st.series else "")
            )
    return lines


_TABLE_COLS = ("solve_ms_mean", "height_rmse_m", "velocity_rmse_mps")


def _f(x: float | None, spec: str) -> str:
    width = int(spec.split(".")[0]) if spec[0].isdigit() else 0
    return format(x, spec) if x is not None else "n/a".rjust(width)


def _print_left_out(left: Sequence[LeftOut], stream: TextIO) -> None:
    if left:
        print(f"  {len(left)} points left out (not run; rows with status invalid):", file=stream)
    for lo in left:
        print(f"    {lo.label()}: {lo.reason}", file=stream)


def cli_sweep(args: Any, stream: TextIO | None = None) -> int:
    """Body of ``cfmpc sweep`` (argparse namespace from :func:`cfmpc.cli.build_parser`).

    Exit 0: every run of the sweep is in the results file without error; 1: some runs are
    error rows; 130: interrupted (rerun the same command to resume). Errors raise CfmpcError.
    """
    out_stream = stream or sys.stdout
    if args.list:
        print("presets:\n" + describe_presets(), file=out_stream)
        return 0
    spec = build_spec(
        args.preset,
        args.grid,
        args.link,
        getattr(args, "derive", ()) or (),
        getattr(args, "require", ()) or (),
    )
    base = build_base_config(
        spec, args.config, args.set, duration=args.duration, vx=args.vx, repeats=args.repeats
    )
    out = Path(args.out) if args.out else Path("out") / f"sweep-{spec.name}"
    path = results_path(out)
    walk_fn = load_walk_fn(args.walk) if args.walk else None
    n_points, left = len(spec.points(base)), left_out_points(spec, base)
    if args.dry_run:
        tasks, pending = plan_sweep(
            spec, base, out, repeats=args.repeats, retry_errors=args.retry_errors
        )
        print(
            f"cfmpc sweep {spec.name}: {len(tasks)} runs ({n_points} points x "
            f"{args.repeats} repeats), {len(tasks) - len(pending)} already in {path}, "
            f"{len(pending)} to run, {len({t.problem_hash for t in tasks})} distinct problems",
            file=out_stream,
        )
        _print_left_out(left, out_stream)
        for t in pending:
            print(f"  {t.label()}  seed {t.seed}  config {t.config_hash[:12]}", file=out_stream)
        return 0
    h = base.horizon
    print(
        f"cfmpc sweep {spec.name}: {n_points} points x {args.repeats} repeats over "
        f"{', '.join(spec.keys)}; walks of {base.sim.duration:g} s at vx {base.target.vx:g} m/s, "
        f"{base.controller.rate_hz:g} Hz (realtime {'on' if base.controller.realtime else 'off'}),"
        f" N {h.n}, {base.solver.max_iter} SQP iters unless swept -> {path}",
        file=out_stream,
    )
    _print_left_out(left, out_stream)
    report = run_sweep(
        spec,
        base,
        out,
        repeats=args.repeats,
        walk_fn=walk_fn,
        jobs=args.jobs,
        ray_address=args.ray,
        cache_dir=args.cache_dir,
        log_dir=path.parent / "logs" if args.keep_logs else None,
        retry_errors=args.retry_errors,
        progress=not args.quiet,
    )
    keys = {t.key for t in expand_runs(spec, base, args.repeats)}
    keys |= {row_key(left_out_row(spec, config_hash(base), lo)) for lo in left}
    mine = [r for r in latest_rows(read_rows(path)) if row_key(r) in keys] if path.exists() else []
    errors = sum(1 for r in mine if r.get("status") == "error")
    ran = ", ".join(f"{v} {k}" for k, v in sorted(report.status.items())) or "nothing to run"
    engine = f"{report.engine} x{report.jobs}" if report.executed else "-"
    print(
        f"  {report.total} runs: {report.skipped} already done, {report.executed} run ({ran}); "
        f"engine {engine}" + (f", {report.prebuilt} problems prebuilt" if report.prebuilt else ""),
        file=out_stream,
    )
    if report.executed and report.jobs > 1:
        print(
            f"  note: solve times were measured with up to {report.jobs} runs sharing a host "
            "(column shared_workers)",
            file=out_stream,
        )
    for line in _table(mine, spec.keys):
        print(line, file=out_stream)
    print(f"  results: {path}; figures: cfmpc plot {path}", file=out_stream)
    if errors:
        print(
            f"  {errors} runs crashed (column error); rerun with --retry-errors to retry them",
            file=out_stream,
        )
    return 1 if errors else 0
