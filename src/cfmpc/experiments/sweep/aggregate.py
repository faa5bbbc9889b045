"""Statistics of sweep results over the repeats of each setting (for tables and figures).

A setting is one value of a swept key within a series (the other swept values); the metrics
(:data:`METRICS`) are averaged over the runs that did not crash, falls and errors counted.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from cfmpc.experiments.sweep.results import finite_number, latest_rows

__all__ = ["METRICS", "SettingStats", "swept_keys", "aggregate", "aggregate_cells"]

#: Plotted metrics: column and axis label (units), in panel order (paper Figs. 2-4).
METRICS: tuple[tuple[str, str], ...] = (
    ("solve_ms_mean", "solve time (ms)"),
    ("nlp_cost_mean", "NLP cost (-)"),
    ("height_rmse_m", "height error (m)"),
    ("velocity_rmse_mps", "velocity error (m/s)"),
)


def _axes(row: Mapping[str, Any]) -> list[str]:
    return [a for a in str(row.get("axes") or "").split(";") if a]


def swept_keys(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """The swept keys (``axes``) present in the rows, in first-seen order."""
    keys: dict[str, None] = {}
    for r in rows:
        for a in _axes(r):
            keys.setdefault(a, None)
    return list(keys)


@dataclass
class SettingStats:
    """One setting of one swept key: statistics over its repeats.

    ``series`` names the other swept values (and the fixed config when files mix several);
    ``mean`` / ``std`` per metric column over the runs that did not crash (sample std, 0 for a
    single run; ``None`` without data); ``realtime_capable``: mean over repeats of
    ``solve_ms_mean`` < ``period_ms``; ``shared_max``: largest ``shared_workers`` marker of
    its runs; ``fell``: any repeat fell (or its controller gave up).
    Rows with ``status = error`` are counted in ``n_error``, rows with ``status = invalid``
    (points left out, never run) in ``n_invalid`` with their reasons in ``invalid``; neither
    enters the statistics.
    """

    key: str
    x: float
    series: str
    n: int = 0
    n_error: int = 0
    n_fell: int = 0
    n_invalid: int = 0
    period_ms: float | None = None
    shared_max: int | None = None
    mean: dict[str, float | None] = field(default_factory=dict)
    std: dict[str, float | None] = field(default_factory=dict)
    errors: list[str] = field(default_factory=list)
    invalid: list[str] = field(default_factory=list)

    @property
    def fell(self) -> bool:
        """Any repeat of this setting fell."""
        return self.n_fell > 0

    @property
    def realtime_capable(self) -> bool:
        """Mean solve time over repeats below the control period."""
        solve = self.mean.get("solve_ms_mean")
        return solve is not None and self.period_ms is not None and solve < self.period_ms


def _stats(values: Sequence[float]) -> tuple[float | None, float | None]:
    if not values:
        return None, None
    n = len(values)
    mean = sum(values) / n
    if n == 1:
        return mean, 0.0
    var = sum((v - mean) ** 2 for v in values) / (n - 1)
    return mean, math.sqrt(var)


def _setting(key: str, x: float, series: str, group: Sequence[Mapping[str, Any]]) -> SettingStats:
    """The statistics of one setting's rows."""
    st = SettingStats(key=key, x=x, series=series)
    good = [r for r in group if r.get("status") not in ("error", "invalid")]
    st.n = len(good)
    st.n_error = sum(1 for r in group if r.get("status") == "error")
    st.n_invalid = sum(1 for r in group if r.get("status") == "invalid")
    st.n_fell = sum(1 for r in good if r.get("fell") or r.get("status") == "failed")
    st.errors = [str(r.get("error")) for r in group if r.get("status") == "error"]
    st.invalid = [str(r.get("error")) for r in group if r.get("status") == "invalid"]
    periods = [p for p in (finite_number(r.get("control_period_ms")) for r in group) if p]
    st.period_ms = periods[0] if periods else None
    shared = [int(r["shared_workers"]) for r in good if r.get("shared_workers")]
    st.shared_max = max(shared) if shared else None
    for col, _ in METRICS:
        vals = [v for v in (finite_number(r.get(col)) for r in good) if v is not None]
        st.mean[col], st.std[col] = _stats(vals)
    return st


def aggregate(rows: Iterable[Mapping[str, Any]], key: str) -> list[SettingStats]:
    """Statistics per (series, value of ``key``) over the rows that swept ``key``.

    Rows are first reduced with :func:`latest_rows`. A series is a combination of the other
    swept values, plus the sweep name when several sweeps swept ``key`` and the fixed config
    when several differ. Sorted by series, then value.
    """
    rows = [r for r in latest_rows(rows) if key in _axes(r)]
    bases = {r.get("base_hash") for r in rows}
    sweeps = {r.get("sweep") for r in rows}
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for r in rows:
        params = r.get("params") or {}
        x = finite_number(params.get(key))
        if x is None:
            continue
        others = [f"{a}={params.get(a)}" for a in _axes(r) if a != key]
        if len(sweeps) > 1:
            others.insert(0, str(r.get("sweep") or ""))
        if len(bases) > 1:
            others.append(f"config {str(r.get('base_hash') or '')[:8]}")
        groups.setdefault((", ".join(others), x), []).append(r)
    return [_setting(key, x, series, group) for (series, x), group in sorted(groups.items())]


def aggregate_cells(
    rows: Iterable[Mapping[str, Any]], x_key: str, y_key: str
) -> dict[tuple[float, float], SettingStats]:
    """Statistics per (value of ``x_key``, value of ``y_key``) over the rows whose ``params``
    hold both (swept, variable or derived values), for 2-D maps; latest rows only."""
    groups: dict[tuple[float, float], list[dict[str, Any]]] = {}
    for r in latest_rows(rows):
        params = r.get("params") or {}
        x, y = finite_number(params.get(x_key)), finite_number(params.get(y_key))
        if x is not None and y is not None:
            groups.setdefault((x, y), []).append(r)
    return {xy: _setting(x_key, xy[0], f"{y_key}={xy[1]:g}", g) for xy, g in groups.items()}
