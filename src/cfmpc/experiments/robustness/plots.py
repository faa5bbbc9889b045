"""A robustness report's figures (``plots/*.png``): push limits, success rates per level,
terrain limits, command tracking."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["plot_report"]

def plot_report(report: Mapping[str, Any], out_dir: str | Path) -> list[Path]:
    """PNG figures of a report into ``out_dir``: the push limits (polar, one line per phase),
    success rate against level per family, the terrain limits (bars), command tracking errors
    and settling times."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    fam = report["families"]
    if "pushes" in fam:
        p = fam["pushes"]
        fig = plt.figure(figsize=(6.5, 6.0))
        ax = fig.add_subplot(projection="polar")
        dirs = p["directions_deg"]
        for phase in p["phases"]:
            vals = []
            for d in dirs:
                e = next(x for x in p["table"] if x["phase"] == phase
                         and x["direction_deg"] == d)
                vals.append(e["limit_Ns"] if e["runs"] else np.nan)
            th = np.radians([*dirs, dirs[0]])
            ax.plot(th, [*vals, vals[0]], marker="o", label=phase)
        if p["goal_Ns"]:
            ax.plot(np.linspace(0, 2 * np.pi, 100), np.full(100, p["goal_Ns"]), "k--", lw=0.8,
                    label=f"goal {p['goal_Ns']:g} N s")
        ax.set_title(f"largest recovered impulse (N s), {p['duration_s']:g} s pushes\n"
                     "0 deg = walking direction, 90 deg = left")
        ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.15), fontsize=8)
        path = out / "pushes_polar.png"
        fig.savefig(path, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(path)
    for family in ("mismatch", "latency", "contact"):
        if family not in fam:
            continue
        if fam[family].get("limits"):
            paths.append(_terrain_plot(plt, fam[family]["limits"], out / "terrain_limits.png"))
        sets = fam[family]["sets"]
        if not sets:
            continue
        fig, axes = plt.subplots(len(sets), 1, figsize=(6.5, 1.9 * len(sets) + 0.6),
                                 squeeze=False)
        for ax, s in zip(axes[:, 0], sets, strict=True):
            xs = [e["level"] for e in s["levels"] if e["runs"]]
            ys = [e["rate"] for e in s["levels"] if e["runs"]]
            colors = ["tab:green" if y == 1.0 else "tab:red" for y in ys]
            ax.plot([s["nominal"]], [1.0], marker="*", color="k", ms=10, ls="",
                    label="nominal")
            ax.scatter(xs, ys, c=colors, zorder=3)
            rate = dict(zip(xs, ys, strict=True))
            line_x = sorted([*xs, s["nominal"]])
            ax.plot(line_x, [rate.get(x, 1.0) for x in line_x], color="0.6", lw=0.8, zorder=1)
            if s["goal"]:
                ax.axvspan(s["goal"][0], s["goal"][1], color="tab:blue", alpha=0.08,
                           label="goal range")
            ax.set_ylim(-0.1, 1.1)
            ax.set_ylabel("success")
            ax.set_xlabel(f"{s['name']} ({s['unit']})")
            ax.legend(fontsize=7, loc="lower left")
        fig.suptitle(f"{family}: success rate per level")
        fig.tight_layout()
        path = out / f"{family}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    if "commands" in fam:
        rows = [(e["name"], s) for e in fam["commands"]["table"] if e["done"]
                for s in e["segments"]]
        if rows:
            fig, axes = plt.subplots(2, 1, figsize=(8.0, 7.0))
            names = ("vx", "vy", "wz")
            y = np.arange(len(rows))
            for k in range(3):
                rel = []
                for _, s in rows:
                    tol = s["tolerance"][k]
                    rel.append(s["error"][k] / tol if tol else 0.0)
                axes[0].barh(y + (k - 1) * 0.27, rel, height=0.25, label=names[k])
                settle = [s["settle_s"][k] if s["settle_s"][k] is not None else np.nan
                          for _, s in rows]
                axes[1].barh(y + (k - 1) * 0.27, settle, height=0.25, label=names[k])
            labels = [f"{n} [{' '.join(f'{c:+.1f}' for c in s['command'])}]"
                      for n, s in rows]
            for ax in axes:
                ax.set_yticks(y, labels, fontsize=6)
                ax.legend(fontsize=7)
            axes[0].axvline(-1, color="k", lw=0.8, ls="--")
            axes[0].axvline(1, color="k", lw=0.8, ls="--")
            axes[0].set_xlabel("steady error / tolerance (-): |x| <= 1 is within tolerance")
            axes[1].set_xlabel("settling time (s); missing = never settled")
            fig.tight_layout()
            path = out / "commands.png"
            fig.savefig(path, dpi=110)
            plt.close(fig)
            paths.append(path)
    return paths


def _terrain_plot(plt: Any, limits: list[Mapping[str, Any]], path: Path) -> Path:
    """Bars of the terrain limits (one per kind and direction), the first failing sizes and
    the goals."""
    fig, ax = plt.subplots(figsize=(6.5, 0.45 * len(limits) + 1.4))
    y = np.arange(len(limits))[::-1]
    vals = [t["limit"] if t["tried"] else np.nan for t in limits]
    colors = ["tab:blue" if t["goal"] is None else "tab:green" if t["goal_met"] else "tab:red"
              for t in limits]
    ax.barh(y, vals, color=colors, alpha=0.7,
            label="limit (walked at every start place; green / red: goal met / missed)")
    ff = [(yy, t["first_fail"]) for yy, t in zip(y, limits, strict=True)
          if t["first_fail"] is not None]
    if ff:
        ax.plot([f for _, f in ff], [yy for yy, _ in ff], "kx", ls="", label="first failure")
    gl = [(yy, t["goal"]) for yy, t in zip(y, limits, strict=True) if t["goal"] is not None]
    if gl:
        ax.plot([g for _, g in gl], [yy for yy, _ in gl], "|", color="k", ms=14, mew=2, ls="",
                label="goal")
    labels = [f"{t['name'].replace('_', ' ')} ({t['unit']})" + (
        "" if t["complete"] else " *") for t in limits]
    ax.set_yticks(y, labels, fontsize=8)
    ax.set_xlabel("size (deg for slopes, cm otherwise); * = unfinished")
    ax.set_xlim(left=0.0)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title("terrain limits, walked blind")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
