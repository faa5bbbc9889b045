"""Figures of sweep results in the style of the paper's Figs. 2-4.

For each swept key, one PNG ``<key>.png`` with four stacked panels against the swept value:
mean solve time (with the control period as the real-time limit), NLP cost, height error and
velocity error (a log axis when the means span more than a factor 100, as the cost of a
setting that fell does). Markers are the mean over repeats with +- one (sample) standard
deviation as error bars; real-time-capable settings (mean solve time below the control period, the
paper's "average solve time") are filled green, the others grey; settings where any repeat
fell (or its controller gave up) get a red cross. Runs that crashed are left out and counted
in the title, as are points the sweep left out (status ``invalid``, drawn as grey dotted
lines). When the other swept keys take several values, each combination is a series; rows of
several sweeps are one series per sweep.

:func:`plot_map` draws a 2-D map over two keys of ``params`` (e.g. ``horizon.alpha`` x ``T``):
the fraction of repeats that fell, and the velocity error with the falls crossed; other sweeps
can be drawn on it as lines (``overlays``).

    paths = plot_results("sweeps/alpha/results.csv", out_dir="sweeps/alpha")
    plot_map(read_rows("map/results.csv"), "horizon.alpha", "T", "map/map.png")
"""

from __future__ import annotations

import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from cfmpc.experiments.sweep.aggregate import (
    METRICS,
    SettingStats,
    aggregate,
    aggregate_cells,
    swept_keys,
)
from cfmpc.experiments.sweep.results import ResultsError, latest_rows, read_rows

__all__ = ["AXIS_LABELS", "plot_results", "plot_key", "plot_map", "cli_plot"]

#: x-axis labels of the keys the paper sweeps (others use the dotted key).
AXIS_LABELS: dict[str, str] = {
    "solver.max_iter": "max. SQP iterations (-)",
    "horizon.alpha": r"$\alpha = N_{wb} / N$ (-)",
    "horizon.dt_wb": r"$\Delta t_{wb}$ (s), $\Delta t_{srb} = 5\,\Delta t_{wb}$",
    "horizon.n": "N (-)",
    "T": r"horizon length $T = N_{wb}\Delta t_{wb} + N_{srb}\Delta t_{srb}$ (s)",
}

_RT_COLOR = "tab:green"
_NO_RT_COLOR = "0.55"
_LINE_COLORS = ("0.3", "tab:blue", "tab:purple", "tab:orange", "tab:brown", "tab:cyan", "tab:olive")
_FALL_COLOR = "tab:red"
#: A panel whose positive means span more than this factor gets a log scale (not solve time).
_LOG_RATIO = 100.0


def _file_name(key: str) -> str:
    safe = "".join(c if c.isalnum() or c in "._-" else "_" for c in key)
    return f"{safe}.png"


def plot_key(rows: Sequence[Mapping[str, Any]], key: str, path: str | Path) -> Path | None:
    """Draw the figure of one swept key to ``path``; ``None`` if no row swept it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stats = aggregate(rows, key)
    if not stats:
        return None
    series: dict[str, list[SettingStats]] = {}
    for st in stats:
        series.setdefault(st.series, []).append(st)
    fig, axes = plt.subplots(len(METRICS), 1, sharex=True, figsize=(6.0, 2.0 * len(METRICS)))
    markers = "osD^v<>p"
    for si, (name, pts) in enumerate(series.items()):
        xs = [p.x for p in pts]
        marker = markers[si % len(markers)]
        line = _LINE_COLORS[si % len(_LINE_COLORS)]
        for ax, (col, _label) in zip(axes, METRICS, strict=True):
            ys = [p.mean.get(col) for p in pts]
            es = [p.std.get(col) for p in pts]
            valid = [i for i, y in enumerate(ys) if y is not None]
            if not valid:
                continue
            vx = [xs[i] for i in valid]
            vy = [ys[i] for i in valid]
            ve = [es[i] or 0.0 for i in valid]
            ax.errorbar(
                vx, vy, yerr=ve, color=line, lw=1.0, capsize=3, zorder=1, label=name or None
            )
            colors = [_RT_COLOR if pts[i].realtime_capable else _NO_RT_COLOR for i in valid]
            ax.scatter(
                vx, vy, c=colors, marker=marker, s=36, zorder=2, edgecolors="k", linewidths=0.5
            )
            fell = [i for i in valid if pts[i].fell]
            if fell:
                ax.scatter(
                    [xs[i] for i in fell],
                    [ys[i] for i in fell],
                    marker="x",
                    s=90,
                    color=_FALL_COLOR,
                    linewidths=2.0,
                    zorder=3,
                )
    left = [st for st in stats if st.n + st.n_error == 0 and st.n_invalid]
    for ax in axes:
        for st in left:
            ax.axvline(st.x, color=_NO_RT_COLOR, ls=":", lw=1.0, zorder=0)
    periods = [st.period_ms for st in stats if st.period_ms]
    if periods:
        axes[0].axhline(
            periods[0],
            color="k",
            ls="--",
            lw=1.0,
            label=f"real-time limit {periods[0]:g} ms",
        )
    for ax, (col, label) in zip(axes, METRICS, strict=True):
        ax.set_ylabel(label)
        ax.grid(True, alpha=0.3)
        values = [v for st in stats if (v := st.mean.get(col)) is not None and v > 0]
        if col != "solve_ms_mean" and values and max(values) > _LOG_RATIO * min(values):
            ax.set_yscale("log", nonpositive="clip")  # a fall's cost flattens the rest
            ax.set_ylabel(f"{label}, log")
    axes[0].set_ylim(bottom=0.0)  # solve times from 0, the real-time limit in context
    axes[-1].set_xlabel(AXIS_LABELS.get(key, key))
    if all(float(st.x).is_integer() for st in stats):
        from matplotlib.ticker import MaxNLocator

        axes[-1].xaxis.set_major_locator(MaxNLocator(integer=True))
    _legend(axes[0], any(st.fell for st in stats), bool(left))
    n_runs = sum(st.n + st.n_error for st in stats)
    n_err = sum(st.n_error for st in stats)
    reps = max(st.n + st.n_error for st in stats)
    names = sorted({str(r.get("sweep")) for r in rows if key in str(r.get("axes") or "")})
    title = f"{' / '.join(names) or 'sweep'}\nover {key}: {n_runs} runs, up to {reps} per setting"
    if left:
        title += f", {len(left)} left out"
    shared = max((st.shared_max or 1) for st in stats)
    if shared > 1:
        title += f"\nsolve times measured with up to {shared} runs sharing a host"
    if n_err:
        title += f", {n_err} crashed (not shown)"
    axes[0].set_title(title, fontsize=9)
    return _save(fig, path, 120)


def _save(fig: Any, path: str | Path, dpi: int) -> Path:
    """Lay the figure out, write it to ``path`` (its folder created) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def _legend(ax: Any, any_fell: bool, any_left: bool = False) -> None:
    from matplotlib.lines import Line2D

    handles, labels = ax.get_legend_handles_labels()
    extra = [
        Line2D([], [], marker="o", ls="", color=_RT_COLOR, mec="k", label="real-time capable"),
        Line2D([], [], marker="o", ls="", color=_NO_RT_COLOR, mec="k", label="not real-time"),
    ]
    if any_fell:
        extra.append(Line2D([], [], marker="x", ls="", color=_FALL_COLOR, mew=2, label="fell"))
    if any_left:
        extra.append(Line2D([], [], ls=":", color=_NO_RT_COLOR, label="left out (not run)"))
    ax.legend(handles=[*handles, *extra], fontsize=7, loc="best")


def _edges(values: Sequence[float]) -> list[float]:
    """Cell edges around sorted, possibly unevenly spaced values (midpoints; half a step out)."""
    if len(values) == 1:
        return [values[0] - 0.5, values[0] + 0.5]
    mids = [(a + b) / 2 for a, b in zip(values[:-1], values[1:], strict=True)]
    return [values[0] - (mids[0] - values[0]), *mids, values[-1] + (values[-1] - mids[-1])]


def plot_map(
    rows: Sequence[Mapping[str, Any]],
    x_key: str,
    y_key: str,
    path: str | Path,
    overlays: Sequence[Sequence[Mapping[str, Any]]] = (),
) -> Path | None:
    """A 2-D map over ``x_key`` x ``y_key`` (keys of ``params``) to ``path``; ``None`` if no
    row has both. Left panel: fraction of repeats that fell (``k/n`` written in the cell);
    right: mean velocity error (m/s) with the settings where any repeat fell crossed. Cells of
    left-out points are grey with "left out"; crashed runs are counted in the title.
    ``overlays``: rows of other sweeps, drawn on both panels as a line through their points
    (crosses where a repeat fell), labeled with their sweep name.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cells = aggregate_cells(rows, x_key, y_key)
    if not cells:
        return None
    xs = sorted({x for x, _ in cells})
    ys = sorted({y for _, y in cells})
    fell = np.full((len(ys), len(xs)), np.nan)
    vel = np.full((len(ys), len(xs)), np.nan)
    for (x, y), st in cells.items():
        i, j = ys.index(y), xs.index(x)
        if st.n:
            fell[i, j] = st.n_fell / st.n
            v = st.mean.get("velocity_rmse_mps")
            vel[i, j] = np.nan if v is None else v
    # the velocity colors span the settings that never fell; those that did are drawn in the
    # "over" color when their error is larger, so they do not flatten the scale
    standing = vel[np.isfinite(vel) & (fell == 0)]
    lo, hi = (standing.min(), standing.max()) if standing.size else (None, None)
    fig, axes = plt.subplots(1, 2, figsize=(12.0, 5.0), sharey=True)
    ex, ey = _edges(xs), _edges(ys)
    cmap_fell = matplotlib.colormaps["Reds"].with_extremes(bad="0.85")
    cmap_vel = matplotlib.colormaps["viridis"].with_extremes(bad="0.85", over="lightcoral")
    mesh0 = axes[0].pcolormesh(ex, ey, np.ma.masked_invalid(fell), cmap=cmap_fell, vmin=0, vmax=1)
    mesh1 = axes[1].pcolormesh(ex, ey, np.ma.masked_invalid(vel), cmap=cmap_vel, vmin=lo, vmax=hi)
    fig.colorbar(mesh0, ax=axes[0], label="fraction of repeats that fell (-)")
    over = bool(standing.size) and bool(np.nanmax(vel) > hi)
    fig.colorbar(
        mesh1,
        ax=axes[1],
        extend="max" if over else "neither",
        label="velocity error (m/s)" + (", scale of the settings that stood" if over else ""),
    )
    mid = (np.nanmin(vel) + np.nanmax(vel)) / 2 if lo is None else (lo + hi) / 2
    for (x, y), st in cells.items():
        if not st.n:
            text = "left out" if st.n_invalid else "crashed"
            for ax in axes:
                ax.text(x, y, text, ha="center", va="center", fontsize=6, color="0.3")
            continue
        dark = st.n_fell / st.n > 0.5
        axes[0].text(x, y, f"{st.n_fell}/{st.n}", ha="center", va="center", fontsize=7,
                     color="w" if dark else "k")
        v = st.mean.get("velocity_rmse_mps")
        if v is not None:
            light = v < mid and not st.fell
            axes[1].text(x, y, f"{v:.3f}", ha="center", va="top", fontsize=6,
                         color="w" if light else "k")
        if st.fell:
            i = ys.index(y)
            up = y + 0.25 * (ey[i + 1] - ey[i])  # above the number
            axes[1].scatter([x], [up], marker="x", s=40, color=_FALL_COLOR, linewidths=2, zorder=3)
    for k, extra in enumerate(overlays):
        pts = sorted(aggregate_cells(extra, x_key, y_key).items())
        pts = [(xy, st) for xy, st in pts if st.n]
        if not pts:
            continue
        names = sorted({str(r.get("sweep")) for r in latest_rows(extra)})
        color = _LINE_COLORS[(k + 1) % len(_LINE_COLORS)]
        for ax in axes:
            ax.plot(
                [xy[0] for xy, _ in pts],
                [xy[1] for xy, _ in pts],
                "o--",
                color=color,
                ms=4,
                lw=1.2,
                label=" / ".join(names),
                zorder=4,
            )
            bad = [xy for xy, st in pts if st.fell]
            if bad:
                ax.scatter(*zip(*bad, strict=True), marker="x", s=60, color=color, zorder=5)
    for ax in axes:
        ax.set_xlabel(AXIS_LABELS.get(x_key, x_key))
        ax.set_xlim(ex[0], ex[-1])
        ax.set_ylim(ey[0], ey[-1])
    axes[0].set_ylabel(AXIS_LABELS.get(y_key, y_key))
    if overlays:
        axes[0].legend(fontsize=7, loc="upper right")
    n_runs = sum(st.n + st.n_error for st in cells.values())
    n_err = sum(st.n_error for st in cells.values())
    n_left = sum(1 for st in cells.values() if st.n_invalid and not st.n)
    reps = max(st.n + st.n_error for st in cells.values())
    names = sorted({str(r.get("sweep")) for r in latest_rows(rows)})
    title = f"{' / '.join(names)}: {n_runs} runs, up to {reps} per cell"
    if n_left:
        title += f", {n_left} points left out"
    if n_err:
        title += f", {n_err} crashed (not shown)"
    axes[0].set_title("falls", fontsize=9)
    axes[1].set_title("velocity error (red cross: a repeat fell)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path, 110)


def plot_results(
    results: str | Path | Iterable[Mapping[str, Any]],
    out_dir: str | Path | None = None,
    keys: Sequence[str] | None = None,
) -> list[Path]:
    """One PNG per swept key (``<out_dir>/<key>.png``) from a results CSV or its rows.

    out_dir: default the CSV's folder (required when rows are given); keys: default every
    swept key in the file.
    """
    if isinstance(results, str | Path):
        rows = read_rows(results)
        folder = Path(out_dir) if out_dir is not None else Path(results).parent
    else:
        rows = [dict(r) for r in results]
        if out_dir is None:
            raise ValueError("plot_results: out_dir is required when rows are given")
        folder = Path(out_dir)
    paths = []
    for key in keys if keys is not None else swept_keys(rows):
        path = plot_key(rows, key, folder / _file_name(key))
        if path is not None:
            paths.append(path)
    return paths


def _map_name(x_key: str, y_key: str) -> str:
    return f"map-{_file_name(x_key)[:-4]}-{_file_name(y_key)}"


def cli_plot(args: Any, stream: TextIO | None = None) -> int:
    """Body of ``cfmpc plot RESULTS... [--out DIR] [--key KEY] [--map X,Y --overlay CSV]``:
    print the PNG paths; exit 0.

    Errors (missing or foreign file, no swept key, map keys not in the rows) raise CfmpcError.
    """
    out_stream = stream or sys.stdout
    files = [args.results] if isinstance(args.results, str | Path) else list(args.results)
    rows: list[dict[str, Any]] = []
    for f in files:
        got = read_rows(f)
        if not got:
            raise ResultsError(f"{f}: no rows yet")
        rows += got
    where = files[0] if len(files) == 1 else " + ".join(map(str, files))
    out = Path(args.out) if args.out else Path(files[0]).parent
    if getattr(args, "map", None):
        parts = [p.strip() for p in str(args.map).split(",")]
        if len(parts) != 2 or not all(parts):
            raise ResultsError(f"--map {args.map}: expected X_KEY,Y_KEY (keys of params)")
        overlays = [read_rows(f) for f in getattr(args, "overlay", ())]
        path = plot_map(rows, parts[0], parts[1], out / _map_name(*parts), overlays)
        if path is None:
            raise ResultsError(f"{where}: --map {args.map}: no row has both keys in params")
        print(path, file=out_stream)
        return 0
    if getattr(args, "overlay", None):
        raise ResultsError("--overlay: only with --map")
    keys = list(args.key) if args.key else swept_keys(rows)
    missing = [k for k in keys if k not in swept_keys(rows)]
    if missing:
        known = ", ".join(swept_keys(rows)) or "none"
        raise ResultsError(f"{where}: --key {missing[0]}: not swept here (swept: {known})")
    paths = plot_results(rows, out, keys)
    for p in paths:
        print(p, file=out_stream)
    return 0
