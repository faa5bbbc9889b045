"""Side-by-side rows of the sweeps in falls.md: one row per swept value, one cell per condition.

    python docs/results/paper/falls_table.py KEY CSV [CSV ...]

KEY: the swept config key (horizon.alpha, horizon.dt_wb, solver.max_iter); each CSV a
``cfmpc sweep`` results file of one condition (one run per point), its folder and name the
column's header. A cell: "fell T s" or "ok", then velocity RMSE (m/s) / height RMSE (mm).
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path


def _cell(r: dict[str, str]) -> str:
    state = f"**fell {float(r['fall_time_s']):.2f} s**" if r["fell"] == "true" else "ok"
    vel, height = float(r["velocity_rmse_mps"]), 1e3 * float(r["height_rmse_m"])
    return f"{state}, {vel:.3f} / {height:.1f}"


def _name(f: Path) -> str:
    """A column's header: the file's folder (the cost scaling) and name."""
    return f"{f.parent.name}/{f.stem}" if f.parent.name else f.stem


def main(argv: list[str]) -> int:
    key, files = argv[0], [Path(a) for a in argv[1:]]
    cols: list[dict[float, str]] = []
    for f in files:
        with f.open() as fh:
            cols.append({json.loads(r["params"])[key]: _cell(r) for r in csv.DictReader(fh)
                         if r["status"] in ("ok", "fell")})
    values = sorted(set().union(*cols))
    print("| " + key + " | " + " | ".join(_name(f) for f in files) + " |")
    print("| --- " * (len(files) + 1) + "|")
    for v in values:
        print(f"| {v:g} | " + " | ".join(c.get(v, "-") for c in cols) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
