"""`cfmpc walk` and `cfmpc replay` (with their video and viewer options)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Mapping
from pathlib import Path

from cfmpc.cli.common import add_config_flags, internal_error, usage_error
from cfmpc.errors import CfmpcError

__all__ = [
    "add_walk",
    "cmd_walk",
    "add_replay",
    "cmd_replay",
    "WALK_OVERRIDES",
]

# ---------------------------------------------------------------------------------------------
# walk

#: `cfmpc walk` flag (argparse dest) -> dotted config key it overrides.
WALK_OVERRIDES: Mapping[str, str] = {
    "vx": "target.vx",
    "vy": "target.vy",
    "wz": "target.wz",
    "duration": "sim.duration",
    "sqp_iters": "solver.max_iter",
    "alpha": "horizon.alpha",
    "n": "horizon.n",
    "dt_wb": "horizon.dt_wb",
    "dt_srb": "horizon.dt_srb",
    "rate": "controller.rate_hz",
    "robot": "sim.robot",
    "realtime": "controller.realtime",
    "seed": "sim.seed",
}


def add_walk(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "walk",
        help="simulate the MPC walking in MuJoCo; write the log, plots and a JSON summary",
        description="Run the cascaded-fidelity MPC on a robot in MuJoCo (pure torque control) "
        "and write log.npz + meta.json, summary.json and plots/*.png to --out. Flags override "
        "the config (default configs/paper.toml). Exit 0 if the run completed, 1 if it fell or "
        "stopped on an error, 2 for bad arguments, config or robot, or no controller.",
    )
    p.add_argument("--vx", type=float, help="target forward velocity (m/s) [target.vx]")
    p.add_argument("--vy", type=float, help="target lateral velocity (m/s) [target.vy]")
    p.add_argument("--wz", type=float, help="target yaw rate (rad/s) [target.wz]")
    p.add_argument("--duration", type=float, help="simulated time (s) [sim.duration]")
    p.add_argument("--sqp-iters", type=int, help="SQP iterations per tick [solver.max_iter]")
    p.add_argument("--alpha", type=float, help="whole-body fraction N_wb/N [horizon.alpha]")
    p.add_argument("--n", type=int, help="total horizon stages N [horizon.n]")
    p.add_argument("--dt-wb", type=float, help="whole-body step (s) [horizon.dt_wb]")
    p.add_argument("--dt-srb", type=float, help="SRB step (s) [horizon.dt_srb]")
    p.add_argument("--rate", type=float, help="control rate (Hz) [controller.rate_hz]")
    p.add_argument("--robot", help="robot name or folder [sim.robot]")
    p.add_argument(
        "--realtime",
        action="store_true",
        default=None,
        help="simulated time advances by the solve time (measured, or modelled: "
        "controller.solve_time_model) [controller.realtime]",
    )
    p.add_argument("--seed", type=int, help="initial-perturbation seed [sim.seed]")
    add_config_flags(p, "override any config key (dotted, e.g. solver.max_iter=2; TOML "
                     "values); repeatable, after the flags above (which are its aliases)")
    p.add_argument("--out", metavar="DIR", help="output directory (default: out/walk-<time>)")
    p.add_argument("--json", metavar="FILE", help="also write the JSON summary here")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="T,DUR,FX,FY,FZ",
        help="push the base with force (N, world) from T for DUR (s); repeatable",
    )
    p.add_argument(
        "--terrain",
        action="append",
        default=[],
        metavar="SPEC",
        help="simulated ground (the controller walks blind): slope:DEG[,X0], step:CM[,X0], "
        "stairs:RISE_CM,RUN_CM,COUNT[,X0] (negative rise: down), rough:AMP_CM[,WAVELENGTH_M"
        "[,SEED]]; X0 m ahead of the start along its heading (default 0.55); repeatable (specs "
        "compose along the way); replaces sim.terrain",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--viewer",
        action="store_true",
        help="MuJoCo passive viewer with the plan overlays and keyboard commands (arrows: vx / "
        "wz, PgUp/PgDn: vy, Space: pause, Enter: push, Home/End: push direction, Ins/Del: "
        "push size, F9: reset; needs a display), on the --camera view following the base",
    )
    add_video_args(p, spans=False)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_walk)


def add_video_args(p: argparse.ArgumentParser, *, spans: bool) -> None:
    """The video flags of `walk` and `replay` (spans: --speed, --from, --to)."""
    p.add_argument(
        "--video",
        metavar="FILE",
        required=spans,
        help="render the run (from its log, after it) to FILE.mp4 or FILE.gif, headless",
    )
    p.add_argument("--fps", type=float, default=30.0, help="video frames per second (30)")
    p.add_argument("--size", default="1280x720", metavar="WxH", help="video size (1280x720)")
    p.add_argument(
        "--camera",
        default="track",
        help=("video" if spans else "video and viewer") + " camera: track | side | front | back "
        "| top, or AZ,EL,DIST (deg, deg, m); follows the base",
    )
    p.add_argument(
        "--no-overlays", action="store_true", help="video without the plan, forces and text"
    )
    if spans:
        p.add_argument("--speed", type=float, default=1.0, help="simulated s per video s (1)")
        p.add_argument("--from", dest="t_from", type=float, metavar="T", help="start (s)")
        p.add_argument("--to", dest="t_to", type=float, metavar="T", help="end (s)")


def _video_options(args: argparse.Namespace):  # -> cfmpc.viz.video.VideoOptions
    from cfmpc.viz.video import VideoOptions, check_output

    check_output(args.video)
    width, height = VideoOptions.parse_size(args.size)
    return VideoOptions(
        fps=args.fps,
        width=width,
        height=height,
        speed=getattr(args, "speed", 1.0),
        t_from=getattr(args, "t_from", None),
        t_to=getattr(args, "t_to", None),
        camera=args.camera,
        overlays=not args.no_overlays,
    )


def _render_video(log, args: argparse.Namespace, options, robot, progress) -> str:
    """Render the log's video; the line to print."""
    from cfmpc.viz.video import render_log

    with progress.bar("video", unit="frame") as bar:
        stats = render_log(log, args.video, options, robot=robot, on_frame=bar.callback())
    return f"  video: {stats.describe()}"


_WALK = "cfmpc walk"


def _terrain_specs(items: list[str]) -> list[str]:
    """The --terrain specs, checked (a bad one: ``--terrain SPEC: FIELD: ...``)."""
    from cfmpc.terrain import TerrainError, parse_specs

    try:
        parse_specs(items)
    except TerrainError as exc:
        raise TerrainError(f"--terrain {exc}") from None
    return list(items)


def _fmt(x: object, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def cmd_walk(args: argparse.Namespace) -> int:
    """`cfmpc walk [flags]`: one MuJoCo walking run; exit 0 (completed) / 1 (not) / 2 (usage)."""
    from cfmpc.config import load_config, parse_overrides
    from cfmpc.progress import Progress
    from cfmpc.robot import load_robot
    from cfmpc.sim import Push, load_controller_factory, run_walk
    from cfmpc.sim.logfile import check_out_dir
    from cfmpc.sim.terrain import check_fits
    from cfmpc.sim.walk import default_out_dir
    from cfmpc.terrain import Terrain
    from cfmpc.viz.plots import plot_run
    from cfmpc.viz.render import CameraView, gl_backend
    from cfmpc.viz.viewer import open_interactive_viewer

    flags = {k: v for k, v in vars(args).items() if k != "func"}
    try:
        overrides = {key: flags[dest] for dest, key in WALK_OVERRIDES.items()}
        overrides = {k: v for k, v in overrides.items() if v is not None}
        overrides.update(parse_overrides(args.set, "--set"))
        if args.terrain:
            overrides["sim.terrain"] = _terrain_specs(args.terrain)
        cfg = load_config(args.config, overrides, overrides_source="command line")
        pushes = [Push.parse(p) for p in args.push]
        robot = load_robot(cfg.sim.robot)
        check_fits(robot, Terrain(cfg.sim.terrain))  # before the run, not in it
        factory = load_controller_factory()
        video = _video_options(args) if args.video else None
        view = CameraView.parse(args.camera) if args.viewer else None
        if video is not None:
            gl_backend()  # no OpenGL: fail before the run, not after it
        out = default_out_dir() if args.out is None else args.out
        check_out_dir(out, "--out")
        if args.json:
            check_out_dir(Path(args.json).parent, "--json")
    except CfmpcError as exc:
        return usage_error(_WALK, exc)
    except Exception as exc:  # one line, no traceback
        return internal_error(_WALK, exc)

    viewer = open_interactive_viewer(robot, cfg, view=view) if args.viewer else None
    progress = Progress.for_cli(quiet=args.quiet)
    bar = progress.bar("walk", total=cfg.sim.duration, unit="s", decimals=2)
    try:
        res = run_walk(
            cfg,
            out_dir=out,
            controller_factory=factory,
            robot=robot,
            pushes=pushes,
            callbacks=[progress.sim_time(bar)] if bar.enabled else [],
            observers=[viewer] if viewer is not None else [],
            live=viewer,
            json_path=args.json,
        )
        bar.close()
        plot_paths = [] if args.no_plots else plot_run(res.log, res.out_dir / "plots")
        video_line = (
            _render_video(res.log, args, video, robot, progress) if video is not None else None
        )
    except CfmpcError as exc:
        return usage_error(_WALK, exc)
    except KeyboardInterrupt:
        print(f"{_WALK}: interrupted; the log so far is in {out}", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, no traceback (the log is saved by the loop)
        return internal_error(_WALK, exc, hint=f"log in {out}")
    finally:
        bar.close()
        if viewer is not None:
            viewer.close()

    s, h = res.summary, cfg.horizon
    mode = "realtime" if cfg.controller.realtime else "paused while solving"
    print(
        f"cfmpc walk: {robot.name}, target vx {cfg.target.vx:g} m/s vy {cfg.target.vy:g} m/s "
        f"wz {cfg.target.wz:g} rad/s, {cfg.sim.duration:g} s, N {h.n} (alpha {h.alpha:g}: "
        f"{h.n_wb} WB + {h.n_srb} SRB), {cfg.solver.max_iter} SQP iters, "
        f"{cfg.controller.rate_hz:g} Hz ({mode})"
    )
    if s.get("terrain"):
        print(f"  terrain: {' + '.join(s['terrain'])} (the controller walks blind)")
    verdict = s["outcome"] if s["reason"] is None else f"{s['outcome']}: {s['reason']}"
    print(f"  outcome: {verdict} ({s['ticks']} ticks, {s['duration_s']:.2f} s simulated)")
    print(
        f"  distance {_fmt(s['distance_m'], '.3f')} m, mean speed "
        f"{_fmt(s['mean_speed_mps'], '.3f')} m/s, velocity RMSE "
        f"{_fmt(s['velocity_rmse_mps'], '.3f')} m/s, height RMSE "
        f"{_fmt(s['height_rmse_m'], '.4f')} m"
    )
    sm = s["solve_ms"]
    print(
        f"  solve time median {_fmt(sm['median'], '.2f')} ms, p95 {_fmt(sm['p95'], '.2f')} ms, "
        f"max {_fmt(sm['max'], '.2f')} ms; SQP iters {_fmt(s['sqp_iters_mean'], '.2f')}; "
        f"fallbacks {s['fallbacks']}; clipped ticks {s['torque_clipped_ticks']}; "
        f"realtime factor {_fmt(s['realtime_factor'], '.2f')}"
    )
    print(f"  log: {res.log_path} (+ {res.meta_path.name})")
    print(f"  summary: {res.summary_path}" + (f", {args.json}" if args.json else ""))
    if plot_paths:
        print(f"  plots: {plot_paths[0].parent}/ ({len(plot_paths)} PNG)")
    if video_line is not None:
        print(video_line)
    return 0 if s["outcome"] == "completed" else 1


# ---------------------------------------------------------------------------------------------
# replay


def add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="render a saved walk log to a video (headless)",
        description="Re-render a `cfmpc walk` log (its folder or log.npz) to an MP4 or GIF with "
        "the plan overlays, offscreen (MUJOCO_GL=egl, else osmesa). The default options give "
        "the frames of `cfmpc walk --video`. Exit 0, or 2 with one line for bad input.",
    )
    p.add_argument("log", help="run folder or log.npz written by cfmpc walk")
    add_video_args(p, spans=True)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    """`cfmpc replay LOG --video FILE`: exit 0, or 2 with one line for bad input."""
    from cfmpc.progress import Progress
    from cfmpc.sim.logfile import load_log
    from cfmpc.viz.render import gl_backend
    from cfmpc.viz.video import log_robot

    prog = "cfmpc replay"
    try:
        options = _video_options(args)
        log = load_log(args.log)
        robot = log_robot(log)
        gl_backend()
        line = _render_video(log, args, options, robot, Progress.for_cli(quiet=args.quiet))
    except CfmpcError as exc:
        return usage_error(prog, exc)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, no traceback
        return internal_error(prog, exc, subject=args.log)
    print(f"{prog}: {args.log} ({log.n_ticks} ticks, {log.t_end:.2f} s, {log.outcome})")
    print(line)
    return 0
