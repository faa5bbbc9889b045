"""The `cfmpc` command line: an argparse dispatcher, one function per subcommand.

To add a subcommand, write `_add_<name>(subparsers)` (which registers the parser and sets
`func`) and `cmd_<name>(args) -> int`, and list `_add_<name>` in `_SUBCOMMANDS`.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Mapping
from pathlib import Path

from cfmpc.errors import CfmpcError, one_line

__all__ = [
    "main",
    "build_parser",
    "cmd_check_robot",
    "cmd_robots",
    "cmd_import_urdf",
    "cmd_walk",
    "cmd_replay",
    "WALK_OVERRIDES",
    "cmd_sweep",
    "cmd_robustness",
    "cmd_plot",
    "cmd_bench",
]

_TOL = 1e-9


# ---------------------------------------------------------------------------------------------
# check-robot


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text}")
    return value


def _add_check_robot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "check-robot",
        help="load a robot, print its figures and check MuJoCo against Pinocchio",
        description="Load a robot folder (robot.xml + robot.toml), print its figures and the "
        "worst disagreement between MuJoCo, Pinocchio and the CasADi kinematics over seeded "
        f"random states. Exit 1 if any exceeds {_TOL:g}, 2 if the robot is malformed.",
    )
    p.add_argument(
        "robot",
        nargs="?",
        default=None,
        help="bundled robot name or robot folder path (with a '/'); default: sim.robot of the "
        "default config",
    )
    p.add_argument("--samples", type=_positive_int, default=20, help="random states (default: 20)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    p.set_defaults(func=cmd_check_robot)


def _verdict(err: float, tol: float) -> str:
    return "ok" if err <= tol else f"FAIL (> {tol:g})"


def _print_errors(title: str, errors: Mapping[str, float], tol: float) -> bool:
    print(title)
    ok = True
    width = max(len(k) for k in errors)
    for key, err in errors.items():
        print(f"  {key:<{width}}  {err:9.2e}  {_verdict(err, tol)}")
        ok = ok and err <= tol
    return ok


def cmd_check_robot(args: argparse.Namespace) -> int:
    """`cfmpc check-robot [ROBOT]`: figures and model agreement; exit 0 / 1 (mismatch) / 2."""
    prog = "cfmpc check-robot"
    try:
        if args.robot is None:
            from cfmpc.config import default_robot

            args.robot = default_robot()
        return _check_robot(args.robot, args.samples, args.seed)
    except CfmpcError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # never a traceback for a malformed robot
        if os.environ.get("CFMPC_TRACEBACK"):
            raise
        print(
            f"{prog}: error: {args.robot}: internal error: {type(exc).__name__}: {exc} "
            "(set CFMPC_TRACEBACK=1 for the traceback)",
            file=sys.stderr,
        )
        return 2


def _check_robot(name: str, samples: int, seed: int) -> int:

    from cfmpc.robot import load_robot
    from cfmpc.robot.check import compare_with_mujoco, robot_figures

    robot = load_robot(name)
    fig = robot_figures(robot)
    desc = robot.desc
    print(f"robot {robot.name}: {desc.folder.resolve()}")
    print(f"  DoF: nq {robot.nq}, nv {robot.nv}, {robot.nj} joints, {robot.nu} actuators")
    print(f"  mass: {fig.mass:.3f} kg")
    print(f"  height: {fig.height:.4f} m (in {desc.nominal_posture!r})")
    print(f"  standing base height: {fig.base_height:.4f} m")
    for s in robot.sides:
        length, width = robot.foot_size[s]
        x, y, z = fig.sole_in_base[s]
        print(
            f"  {s} foot: {length:.3f} x {width:.3f} m, friction {robot.foot_friction[s]:g}; "
            f"sole at ({x:+.3f}, {y:+.3f}, {z:+.3f}) m in the base frame"
        )
    print(
        f"  {desc.nominal_posture!r}: soles at |z| <= {fig.sole_height_error:.1e} m, "
        f"tilt <= {fig.sole_tilt_error:.1e} rad; CoM {fig.com_margin:.3f} m inside the "
        "support box"
    )
    print("  joint         range [rad]        torque [N m]  velocity [rad/s]  armature  damping")
    for j, jn in enumerate(robot.joint_names):
        print(
            f"    {jn:<18} [{robot.q_min[j]:+.2f}, {robot.q_max[j]:+.2f}]  "
            f"[{robot.tau_min[j]:+5.0f}, {robot.tau_max[j]:+4.0f}]  {robot.v_max[j]:6.1f}"
            f"  {robot.armature[6 + j]:8.3f}  {robot.damping[6 + j]:7.2f}"
        )

    ok = fig.sole_height_error <= 1e-6 and fig.sole_tilt_error <= 1e-6 and fig.com_margin > 0
    if not ok:
        print(
            f"  FAIL: {desc.nominal_posture!r} must have both soles flat on z = 0 and the "
            "CoM above the support box"
        )
    errors = compare_with_mujoco(robot, samples, seed)
    ok &= _print_errors(
        f"MuJoCo vs Pinocchio, worst abs error over {samples} random states (seed {seed}):",
        errors,
        _TOL,
    )
    from cfmpc.kinematics import max_error_vs_pinocchio

    ok &= _print_errors(
        f"CasADi vs Pinocchio kinematics, worst abs error ({samples} states):",
        max_error_vs_pinocchio(robot, samples, seed),
        _TOL,
    )
    print("result: " + ("OK" if ok else "FAIL"))
    return 0 if ok else 1


# ---------------------------------------------------------------------------------------------
# robots


def _add_robots(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robots",
        help="list the installed robots: name, DoF, mass, height",
        description="Load every robot shipped with cfmpc and print its name, joints (DoF), "
        "mass (kg), standing height and base height (m), and folder. Exit 2 if one is "
        "malformed.",
    )
    p.set_defaults(func=cmd_robots)


def cmd_robots(args: argparse.Namespace) -> int:
    """`cfmpc robots`: one line per bundled robot; exit 0, or 2 with one line for a bad one."""
    from cfmpc.robot import bundled_robots, load_robot, robots_dir
    from cfmpc.robot.check import robot_figures

    try:
        names = bundled_robots()
        print(f"robots in {robots_dir()}:")
        print(f"  {'name':<10} {'DoF':>4} {'nv':>4} {'mass kg':>8} {'height m':>9} {'base m':>7}")
        for name in names:
            robot = load_robot(name)
            fig = robot_figures(robot)
            print(
                f"  {name:<10} {robot.nj:>4} {robot.nv:>4} {fig.mass:>8.2f} "
                f"{fig.height:>9.3f} {fig.base_height:>7.3f}"
            )
    except CfmpcError as exc:
        return _one_line_error("cfmpc robots", exc)
    return 0


# ---------------------------------------------------------------------------------------------
# import-urdf


def _add_import_urdf(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import-urdf",
        help="turn a URDF biped into a cfmpc robot folder (robot.xml, robot.toml, SOURCE.md)",
        description="Lock every joint but the legs at its nominal value (merging the inertia of "
        "what they carry into the parent), write an MJCF with explicit inertials, a free-joint "
        "base, torque motors from the URDF effort, primitive collision geometry, box feet with "
        "sole and corner sites and a solved standing keyframe, and a robot.toml. Exit 0, or 2 "
        "with one line naming the file and item at fault. Patterns are shell-style.",
    )
    p.add_argument("urdf", help="URDF file, or DIST::FILE: a file of an installed distribution")
    p.add_argument("--out", required=True, metavar="DIR", help="robot folder to write")
    p.add_argument("--keep", nargs="+", default=[], metavar="JOINT",
                   help="joints (patterns) to keep: the 12 leg joints; all others are locked")
    p.add_argument("--lock", nargs="+", default=[], metavar="JOINT",
                   help="joints (patterns) to lock (when --keep is not given)")
    p.add_argument("--knee-bend", type=float, default=0.6,
                   help="mean knee angle of the standing keyframe (rad, default 0.6)")
    p.add_argument("--foot-spread", type=float, default=0.0,
                   help="standing soles this much further out than with straight legs (m)")
    p.add_argument("--foot-thickness", type=float, default=0.02,
                   help="height of the foot boxes (m, default 0.02)")
    p.add_argument("--armature", type=float, default=0.0,
                   help="rotor inertia of every kept joint (kg m^2, default 0)")
    p.add_argument("--damping", type=float, default=None,
                   help="joint damping (N m s/rad; default: the URDF's <dynamics damping>)")
    p.add_argument("--package-dir", action="append", default=[], metavar="NAME=DIR",
                   help="folder of a package:// name (default: a parent folder of that name)")
    p.add_argument("--note", default="", help="extra provenance note for SOURCE.md (markdown)")
    p.set_defaults(func=cmd_import_urdf)


def cmd_import_urdf(args: argparse.Namespace) -> int:
    """`cfmpc import-urdf URDF --out DIR [...]`: exit 0, or 2 with one line for bad input."""
    import shlex
    from pathlib import Path

    from cfmpc.robot.urdf_import import ImportOptions, import_urdf, resolve_urdf

    prog = "cfmpc import-urdf"
    try:
        packages = []
        for item in args.package_dir:
            pkg, sep, folder = item.partition("=")
            if not sep or not pkg:
                raise CfmpcError(f"--package-dir: expected NAME=DIR, got {item!r}")
            packages.append((pkg, Path(folder)))
        command = "cfmpc " + " ".join(shlex.quote(a) for a in args.argv)
        urdf, provenance = resolve_urdf(args.urdf)
        if args.note:
            provenance += "\n- Note: " + args.note
        opts = ImportOptions(
            urdf=urdf,
            out=Path(args.out),
            keep=tuple(args.keep),
            lock=tuple(args.lock),
            knee_bend=args.knee_bend,
            foot_spread=args.foot_spread,
            foot_thickness=args.foot_thickness,
            armature=args.armature,
            damping=args.damping,
            package_dirs=tuple(packages),
            source=provenance,
            command=command,
        )
        report = import_urdf(opts)
    except CfmpcError as exc:
        return _one_line_error(prog, exc)
    length, width = report.foot_size
    print(
        f"{prog}: wrote {report.folder}: {len(report.joints)} joints, {len(report.locked)} "
        f"locked, {report.mass:.3f} kg, standing base height {report.base_height:.4f} m, feet "
        f"{length:.3f} x {width:.3f} m"
    )
    print(f"  check it with: cfmpc check-robot {report.folder}")
    return 0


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


def _add_walk(sub: argparse._SubParsersAction) -> None:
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
        help="simulated time advances by the measured solve time [controller.realtime]",
    )
    p.add_argument("--seed", type=int, help="initial-perturbation seed [sim.seed]")
    p.add_argument("--config", metavar="FILE", help="TOML config (default: configs/paper.toml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override any config key (dotted, e.g. solver.hpipm_mode=SPEED_ABS; TOML values); "
        "repeatable, after the flags above (which are its aliases)",
    )
    p.add_argument("--out", metavar="DIR", help="output directory (default: out/walk-<time>)")
    p.add_argument("--json", metavar="FILE", help="also write the JSON summary here")
    p.add_argument(
        "--push",
        action="append",
        default=[],
        metavar="T,DUR,FX,FY,FZ",
        help="push the base with force (N, world) from T for DUR (s); repeatable",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument(
        "--viewer",
        action="store_true",
        help="MuJoCo passive viewer with the plan overlays and keyboard commands (arrows: vx / "
        "wz, PgUp/PgDn: vy, Space: pause, Enter: push, Home/End: push direction, Ins/Del: "
        "push size, F9: reset; needs a display)",
    )
    _add_video_args(p, spans=False)
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_walk)


def _add_video_args(p: argparse.ArgumentParser, *, spans: bool) -> None:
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
        help="track | side | front | back | top, or AZ,EL,DIST (deg, deg, m); follows the base",
    )
    p.add_argument(
        "--no-overlays", action="store_true", help="video without the plan, forces and text"
    )
    if spans:
        p.add_argument("--speed", type=float, default=1.0, help="simulated s per video s (1)")
        p.add_argument("--from", dest="t_from", type=float, metavar="T", help="start (s)")
        p.add_argument("--to", dest="t_to", type=float, metavar="T", help="end (s)")


def _video_options(args: argparse.Namespace):  # -> cfmpc.sim.video.VideoOptions
    from cfmpc.sim.video import VideoOptions, check_output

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
    from cfmpc.sim.video import render_log

    with progress.bar("video", unit="frame") as bar:
        stats = render_log(log, args.video, options, robot=robot, on_frame=bar.callback())
    return f"  video: {stats.describe()}"


def _walk_error(message: object) -> int:
    print(f"cfmpc walk: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 2


def _fmt(x: object, spec: str) -> str:
    return "n/a" if x is None else format(x, spec)


def cmd_walk(args: argparse.Namespace) -> int:
    """`cfmpc walk [flags]`: one MuJoCo walking run; exit 0 (completed) / 1 (not) / 2 (usage)."""
    from cfmpc.config import load_config, parse_overrides
    from cfmpc.progress import Progress
    from cfmpc.robot import load_robot
    from cfmpc.sim import Push, load_controller_factory, run_walk
    from cfmpc.sim.log import check_out_dir
    from cfmpc.sim.render import gl_backend
    from cfmpc.sim.viewer import open_interactive_viewer
    from cfmpc.sim.walk import default_out_dir

    flags = {k: v for k, v in vars(args).items() if k != "func"}
    try:
        overrides = {key: flags[dest] for dest, key in WALK_OVERRIDES.items()}
        overrides = {k: v for k, v in overrides.items() if v is not None}
        overrides.update(parse_overrides(args.set, "--set"))
        cfg = load_config(args.config, overrides, overrides_source="command line")
        pushes = [Push.parse(p) for p in args.push]
        robot = load_robot(cfg.sim.robot)
        factory = load_controller_factory()
        video = _video_options(args) if args.video else None
        if video is not None:
            gl_backend()  # no OpenGL: fail before the run, not after it
        out = default_out_dir() if args.out is None else args.out
        check_out_dir(out, "--out")
        if args.json:
            check_out_dir(Path(args.json).parent, "--json")
    except CfmpcError as exc:
        return _walk_error(exc)

    viewer = open_interactive_viewer(robot, cfg) if args.viewer else None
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
            plots=not args.no_plots,
        )
        bar.close()
        video_line = (
            _render_video(res.log, args, video, robot, progress) if video is not None else None
        )
    except CfmpcError as exc:
        return _walk_error(exc)
    except KeyboardInterrupt:
        print(f"cfmpc walk: interrupted; the log so far is in {out}", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, no traceback (the log is saved by the loop)
        if os.environ.get("CFMPC_TRACEBACK"):
            raise
        return _walk_error(
            f"internal error: {type(exc).__name__}: {exc} (log in {out}; set CFMPC_TRACEBACK=1 "
            "for the traceback)"
        )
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
    if res.plot_paths:
        print(f"  plots: {res.plot_paths[0].parent}/ ({len(res.plot_paths)} PNG)")
    if video_line is not None:
        print(video_line)
    return 0 if s["outcome"] == "completed" else 1


# ---------------------------------------------------------------------------------------------
# replay


def _add_replay(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="render a saved walk log to a video (headless)",
        description="Re-render a `cfmpc walk` log (its folder or log.npz) to an MP4 or GIF with "
        "the plan overlays, offscreen (MUJOCO_GL=egl, else osmesa). The default options give "
        "the frames of `cfmpc walk --video`. Exit 0, or 2 with one line for bad input.",
    )
    p.add_argument("log", help="run folder or log.npz written by cfmpc walk")
    _add_video_args(p, spans=True)
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    """`cfmpc replay LOG --video FILE`: exit 0, or 2 with one line for bad input."""
    from cfmpc.progress import Progress
    from cfmpc.sim.log import load_log
    from cfmpc.sim.render import gl_backend
    from cfmpc.sim.video import log_robot

    prog = "cfmpc replay"
    try:
        options = _video_options(args)
        log = load_log(args.log)
        robot = log_robot(log)
        gl_backend()
        line = _render_video(log, args, options, robot, Progress.for_cli(quiet=args.quiet))
    except CfmpcError as exc:
        return _one_line_error(prog, exc)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # one line, no traceback
        if os.environ.get("CFMPC_TRACEBACK"):
            raise
        return _one_line_error(prog, f"{args.log}: internal error: {type(exc).__name__}: {exc} "
                               "(set CFMPC_TRACEBACK=1 for the traceback)")
    print(f"{prog}: {args.log} ({log.n_ticks} ticks, {log.t_end:.2f} s, {log.outcome})")
    print(line)
    return 0


# ---------------------------------------------------------------------------------------------
# sweep / plot (bodies in cfmpc.experiments.sweep and cfmpc.experiments.sweep_plots)


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="run a resumable parameter sweep of walks (the paper's Figs. 2-4, or any grid)",
        description="Run one walk per grid point and repeat, appending one CSV row per finished "
        "run; rerunning the same command skips the runs already in the file. Presets: "
        "sqp-iters (solver.max_iter 1..10), alpha (horizon.alpha 0.1..0.9, horizon.n 10), dt "
        "(horizon.dt_wb 0.010..0.040 s by 1 ms, horizon.dt_srb = 5 dt_wb), alpha-fixed-T "
        "(alpha 0.1..1.0 at T = 0.6 s), horizon-length (T 0.2..1.2 s at alpha 0.5), "
        "alpha-diagonal (Fig. 3 with T recorded); --list shows their grids. Points whose "
        "derived values fail a condition are left out, printed and recorded (status invalid). "
        "Exit 0 when every run is recorded, 1 if some crashed, 2 for bad arguments, 130 when "
        "interrupted.",
    )
    p.add_argument(
        "preset",
        nargs="?",
        help="sqp-iters | alpha | dt | alpha-fixed-T | horizon-length | alpha-diagonal (--list)",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KEY=V1,V2|START:STOP:STEP",
        help="sweep a config key (cartesian product; replaces a preset's values)",
    )
    p.add_argument(
        "--link",
        action="append",
        default=[],
        metavar="KEY=FACTOR*SOURCE",
        help="derived key set at every point, e.g. horizon.dt_srb=5*horizon.dt_wb",
    )
    p.add_argument(
        "--derive",
        action="append",
        default=[],
        metavar="KEY=EXPR",
        help="value computed at every point from swept values, sweep variables (names without "
        "a dot, e.g. T) and config keys, e.g. 'horizon.dt_srb=(T - N_wb*horizon.dt_wb) / N_srb'; "
        "a KEY without a dot is a variable recorded in params only",
    )
    p.add_argument(
        "--require",
        action="append",
        default=[],
        metavar="EXPR",
        help="condition every point must meet, e.g. 'horizon.dt_srb >= horizon.dt_wb'; points "
        "that fail are left out and recorded as status invalid",
    )
    p.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="runs per point, seeds base+0..R-1, perturbed initial state if R > 1",
    )
    p.add_argument("--config", metavar="FILE", help="TOML config (default: configs/paper.toml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="fixed config override (repeatable)",
    )
    p.add_argument("--duration", type=float, help="simulated time per run (s) [sim.duration]")
    p.add_argument("--vx", type=float, help="target forward velocity (m/s) [target.vx]")
    p.add_argument("--out", metavar="DIR", help="results folder (default: out/sweep-<name>)")
    p.add_argument("--jobs", type=int, help="parallel runs (default: number of cores)")
    p.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks there ('local': start one)")
    p.add_argument(
        "--cache-dir",
        metavar="DIR",
        help="compiled-problem cache (default: $CFMPC_CACHE_DIR or ~/.cache/cfmpc)",
    )
    p.add_argument("--walk", metavar="MODULE:FUNC", help="walk function cfg -> summary dict")
    p.add_argument("--keep-logs", action="store_true", help="keep each run's log in DIR/logs")
    p.add_argument("--retry-errors", action="store_true", help="rerun runs recorded as errors")
    p.add_argument("--dry-run", action="store_true", help="list the runs still to do and stop")
    p.add_argument("--list", action="store_true", help="list the presets and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)


def _one_line_error(prog: str, exc: object) -> int:
    print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
    return 2


def cmd_sweep(args: argparse.Namespace) -> int:
    """`cfmpc sweep [PRESET] [--grid ...]`: exit 0 / 1 (crashed runs) / 2 (usage) / 130."""
    from cfmpc.experiments.sweep import SweepInterrupted, cli_sweep
    from cfmpc.sim.log import check_out_dir

    try:
        if args.out and not (args.list or args.dry_run):
            out = Path(args.out)
            check_out_dir(out.parent if out.suffix.lower() == ".csv" else out, "--out")
        return cli_sweep(args)
    except CfmpcError as exc:
        return _one_line_error("cfmpc sweep", exc)
    except SweepInterrupted as exc:
        print(f"cfmpc sweep: {exc}; rerun the same command to resume", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("cfmpc sweep: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


# ---------------------------------------------------------------------------------------------
# robustness (body in cfmpc.experiments.robustness)


def _add_robustness(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "robustness",
        help="scenario suite on perturbed plants: success rates and limits (pushes, model "
        "mismatch, latency, noise, contact, commands)",
        description="Walk the unchanged controller on perturbed simulated plants (pushes "
        "bisected per direction and gait phase, payload, link errors, damping, friction, "
        "torque constant, state / torque delay, noise, ground friction, slopes, steps, soft "
        "floor, command steps and ramps) on the sweep engine (resumable results.csv, process "
        "pool or Ray, progress bars) and write report.md, report.json and plots/*.png to "
        "--out. Exit 0 when every run is recorded (falls are findings), 1 if some crashed, 2 "
        "for bad arguments, 130 when interrupted (rerun the same command to resume).",
    )
    p.add_argument("--suite", default="quick", help="quick (CI-sized) | full (default quick)")
    p.add_argument("--family", action="append", default=[], metavar="NAME",
                   help="only this family (repeatable): pushes mismatch latency contact commands")
    p.add_argument("--only", action="append", default=[], metavar="SET",
                   help="only this set (repeatable): a level set's name (payload, friction, "
                   "...), push or commands")
    p.add_argument("--seeds", type=int, help="at most this many seeds per level")
    p.add_argument("--directions", type=int, help="push directions, evenly spaced from 0 deg")
    p.add_argument("--phase", action="append", default=[], metavar="PHASE",
                   help="only these push phases (repeatable or comma-separated): "
                   "ss_left_early ss_left_late ss_right_early ss_right_late ds")
    p.add_argument("--config", metavar="FILE", help="TOML config (default: configs/paper.toml)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override (repeatable)")
    p.add_argument("--robot", help="robot name or folder [sim.robot]")
    p.add_argument("--out", metavar="DIR", help="output folder (default: out/robustness-SUITE)")
    p.add_argument("--jobs", type=int, help="parallel runs (default 1)")
    p.add_argument("--ray", metavar="ADDRESS", help="run as Ray tasks there ('local': start one)")
    p.add_argument("--cache-dir", metavar="DIR", help="compiled-problem cache")
    p.add_argument("--walk", metavar="MODULE:FUNC",
                   help="walk function (cfg, scenario) -> summary (a stand-in, for tests)")
    p.add_argument("--keep-logs", action="store_true", help="keep every run's log in OUT/logs")
    p.add_argument("--retry-errors", action="store_true", help="rerun runs recorded as errors")
    p.add_argument("--dry-run", action="store_true", help="list the first round's runs and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_robustness)


def cmd_robustness(args: argparse.Namespace) -> int:
    """`cfmpc robustness [--suite quick|full] ...`: exit 0 / 1 (crashed runs) / 2 / 130."""
    from cfmpc.experiments.robustness import cli_robustness
    from cfmpc.experiments.sweep import SweepInterrupted

    prog = "cfmpc robustness"
    try:
        return cli_robustness(args)
    except CfmpcError as exc:
        return _one_line_error(prog, exc)
    except (SweepInterrupted, KeyboardInterrupt):
        print(f"{prog}: interrupted; rerun the same command to resume", file=sys.stderr)
        return 130


def _add_plot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "plot",
        help="draw figures of sweep results, a robustness report or a walk log",
        description="Sweep results CSV(s): one PNG per swept key (paper Figs. 2-4: solve time "
        "with the real-time limit, NLP cost, height and velocity error vs the swept value, "
        "mean +- std over repeats, real-time-capable settings green, falls as red crosses); "
        "several files are drawn together (one series per sweep); --map X,Y instead draws one "
        "2-D map of falls and velocity error over two keys of params (e.g. horizon.alpha,T), "
        "with --overlay files drawn as lines on it. A robustness folder (or its report.json): "
        "its plots/*.png. A walk log (run folder or log.npz, also a killed run's truncated "
        "log): the walk plots.",
    )
    p.add_argument("results", nargs="+", help="results CSV(s) written by cfmpc sweep, or one "
                   "robustness folder / report.json, or one walk log")
    p.add_argument("--out", metavar="DIR", help="output folder (default: next to the (first) "
                   "input)")
    p.add_argument("--key", action="append", default=[], help="only this swept key (repeatable)")
    p.add_argument("--map", metavar="X,Y", help="draw the 2-D map over these two params keys")
    p.add_argument(
        "--overlay",
        action="append",
        default=[],
        metavar="CSV",
        help="with --map: another results file drawn on the map as a line (repeatable)",
    )
    p.set_defaults(func=cmd_plot)


def _plot_kind(path: str) -> str:
    from cfmpc.experiments.robustness import REPORT_FILE
    from cfmpc.sim.log import CHUNK_DIR, LOG_FILE

    p = Path(path)
    if p.is_dir():
        if (p / REPORT_FILE).exists():
            return "robustness"
        if (p / LOG_FILE).exists() or (p / CHUNK_DIR).is_dir():
            return "log"
        return "results"
    if p.name == REPORT_FILE or p.suffix == ".json":
        return "robustness"
    if p.suffix == ".npz":
        return "log"
    return "results"


def cmd_plot(args: argparse.Namespace) -> int:
    """`cfmpc plot RESULTS... | REPORT | LOG [--out DIR]`: write the PNGs, print their paths;
    0 / 2."""
    prog = "cfmpc plot"
    try:
        kinds = [_plot_kind(r) for r in args.results]
        if all(k == "results" for k in kinds):
            from cfmpc.experiments.sweep_plots import cli_plot

            return cli_plot(args)
        other = next(r for r, k in zip(args.results, kinds, strict=True) if k != "results")
        kind = _plot_kind(other)
        if len(args.results) > 1:
            raise CfmpcError(f"{other}: a {kind} is drawn alone; several inputs must all be "
                             "sweep results CSVs")
        for flag, value in (("--key", args.key), ("--map", args.map),
                            ("--overlay", args.overlay)):
            if value:
                raise CfmpcError(f"{flag}: only for sweep results, not a {kind} ({other})")
        src = Path(other)
        folder = src if src.is_dir() else src.parent
        out = Path(args.out) if args.out else folder / "plots"
        if kind == "robustness":
            from cfmpc.experiments.robustness import load_report, plot_report

            paths = plot_report(load_report(other), out)
        else:
            from cfmpc.sim.log import load_log
            from cfmpc.sim.plots import plot_run

            log = load_log(other)
            paths = plot_run(log, out)
            if log.outcome == "truncated":
                print(f"{prog}: {other}: {log.reason}", file=sys.stderr)
    except CfmpcError as exc:
        return _one_line_error(prog, exc)
    for path in paths:
        print(path)
    return 0


# ---------------------------------------------------------------------------------------------
# bench (body in cfmpc.experiments.bench)


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="per-tick controller time on recorded walking states: cascade vs whole-body only",
        description="Replays walking states through the cascade controller and through "
        "whole-body-only horizons of the same N and of the same length in time; prints the "
        "per-tick time distribution, its split and the speedups.",
    )
    p.add_argument("--config", default=None, help="TOML config (default configs/paper.toml)")
    p.add_argument("--log", default=None, help="a cfmpc walk log (folder or log.npz) to replay")
    p.add_argument("--record-duration", type=float, default=2.0,
                   help="without --log: walk this long (s) with the configured controller")
    p.add_argument("--repeats", type=_positive_int, default=1, help="passes over the states")
    p.add_argument("--variants", nargs="+", default=None,
                   help="subset of: cascade wb_only_same_n wb_only_same_T")
    p.add_argument("--sqp-iters", type=_positive_int, default=None, help="solver.max_iter")
    p.add_argument("--robot", default=None, help="robot name or folder [sim.robot]")
    p.add_argument("--json", default=None, help="write the report as JSON here")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_bench)


def cmd_bench(args: argparse.Namespace) -> int:
    """`cfmpc bench`: exit 0, or 2 with one line for bad input."""
    from cfmpc.config import load_config
    from cfmpc.experiments import bench
    from cfmpc.progress import Progress
    from cfmpc.robot import load_robot

    progress = Progress.for_cli(quiet=args.quiet)
    try:
        overrides: dict[str, object] = {}
        if args.sqp_iters is not None:
            overrides["solver.max_iter"] = args.sqp_iters
        if args.robot is not None:
            overrides["sim.robot"] = args.robot
        cfg = load_config(args.config, overrides, overrides_source="command line")
        robot = load_robot(cfg.sim.robot)
        states = (bench.load_states(args.log) if args.log is not None
                  else bench.record_states(robot, cfg, args.record_duration, progress))
        report = bench.run_bench(robot, cfg, states, args.repeats, args.variants, progress)
    except CfmpcError as exc:
        return _one_line_error("cfmpc bench", exc)
    print(bench.format_report(report))
    if args.json:
        print(f"json: {bench.write_json(report, args.json)}")
    return 0


# ---------------------------------------------------------------------------------------------
# dispatcher

_SUBCOMMANDS: tuple[Callable[[argparse._SubParsersAction], None], ...] = (
    _add_check_robot,
    _add_robots,
    _add_import_urdf,
    _add_walk,
    _add_replay,
    _add_sweep,
    _add_robustness,
    _add_plot,
    _add_bench,
)


def build_parser() -> argparse.ArgumentParser:
    """The `cfmpc` parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="cfmpc", description="Real-time cascaded-fidelity whole-body MPC for bipeds."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in _SUBCOMMANDS:
        add(sub)
    return parser


#: MUJOCO_GL values that `import mujoco` accepts on Linux (any other makes it raise).
_MUJOCO_GL_OK = ("", "disable", "disabled", "off", "false", "0", "enable", "enabled", "on",
                 "true", "1", "glfw", "glx", "egl", "osmesa")


def main(argv: list[str] | None = None) -> int:
    """Entry point of `cfmpc`; returns the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    gl = os.environ.get("MUJOCO_GL", "").lower().strip()
    if sys.platform.startswith("linux") and gl not in _MUJOCO_GL_OK:
        print(f"cfmpc {args.command}: error: MUJOCO_GL={gl}: not a MuJoCo OpenGL backend "
              "(egl, osmesa, glfw)", file=sys.stderr)
        return 2
    return int(args.func(args))
