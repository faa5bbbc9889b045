"""The soft-constraint runs' table (soft-constraints.csv) from their ``cfmpc walk --out`` folders.

    python docs/results/paper/soft_table.py OUT_ROOT > docs/results/paper/soft-constraints.csv

OUT_ROOT holds one folder per run, named ``<variant>-<scenario>`` (scenario: walk, push7,
push10). Columns: variant, scenario, outcome, fall time (s), ticks, fallbacks, failed solves
(acados status other than 0 / 2) and the time of the first, velocity RMSE (m/s), height RMSE
(mm), HPIPM iterations per tick (mean), the run's reason.
"""

from __future__ import annotations

import csv
import json
import sys
from pathlib import Path

import numpy as np

COLUMNS = ("variant", "scenario", "outcome", "fall_time_s", "ticks", "fallbacks",
           "failed_solves", "first_failed_s", "velocity_rmse_mps", "height_rmse_mm",
           "hpipm_iter_per_tick", "reason")


def row(run: Path) -> dict[str, object]:
    """One run's row."""
    s = json.loads((run / "summary.json").read_text())
    z = np.load(run / "log.npz", allow_pickle=True)
    failed = np.flatnonzero(~np.isin(z["status"], (0, 2)))
    variant, scenario = run.name.rsplit("-", 1)
    return {
        "variant": variant, "scenario": scenario, "outcome": s["outcome"],
        "fall_time_s": s["fall_time_s"], "ticks": s["ticks"], "fallbacks": s["fallbacks"],
        "failed_solves": int(failed.size),
        "first_failed_s": round(float(z["t"][failed[0]]), 3) if failed.size else None,
        "velocity_rmse_mps": round(s["velocity_rmse_mps"], 4),
        "height_rmse_mm": round(1e3 * s["height_rmse_m"], 2),
        "hpipm_iter_per_tick": round(float(np.nanmean(np.nansum(z["stats.qp_iter"], axis=1))), 1),
        "reason": s["reason"],
    }


def main(argv: list[str]) -> int:
    runs = sorted(p for p in Path(argv[0]).iterdir() if (p / "summary.json").is_file())
    out = csv.DictWriter(sys.stdout, COLUMNS, lineterminator="\n")
    out.writeheader()
    for run in runs:
        out.writerow(row(run))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
