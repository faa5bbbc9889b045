"""The named sweeps of ``cfmpc sweep PRESET`` (:data:`PRESETS`): the paper's figures and maps.

* ``sqp-iters``: ``solver.max_iter`` 1..10 (Fig. 2), ``solver.nlp_solver = "SQP"``.
* ``alpha``: ``horizon.alpha`` 0.1..0.9 step 0.1 with ``horizon.n = 10`` (Fig. 3).
* ``dt``: ``horizon.dt_wb`` 0.010..0.040 s step 0.001 s with ``horizon.dt_srb = 5 dt_wb``
  (Fig. 4). A 1 ms grid, because the values the paper's text reports (unstable below 15 ms,
  smallest height error at ~21 ms, falls above 37 ms) lie on a 1 ms grid and on none of the
  2 ms grid from 10 ms; ``--grid horizon.dt_wb=0.010:0.040:0.002`` keeps the link and halves it.
* ``alpha-fixed-T``: model composition at a fixed horizon length: ``horizon.alpha`` 0.1..1.0
  with N = 10, ``dt_wb`` = 0.02 s and ``dt_srb`` derived so that ``T = N_wb dt_wb + N_srb
  dt_srb`` = 0.6 s (the sweep variable ``T``; ``--grid T=...`` makes it the alpha x T map).
  Points with ``dt_srb < dt_wb`` and alpha = 1 (no SRB step to absorb T) are left out.
* ``horizon-length``: horizon length at a fixed composition: ``T`` 0.2..1.2 s at alpha = 0.5,
  N = 10, ``dt_wb = T / (N_wb + 5 N_srb)``, ``dt_srb = 5 dt_wb``.
* ``alpha-diagonal``: the paper's Fig. 3 (dt_wb = 0.02 s, dt_srb = 0.1 s fixed) with alpha = 1
  added and ``T`` recorded: alpha and T change together.
"""

from __future__ import annotations

from cfmpc.experiments.sweep.expr import parse_expr
from cfmpc.experiments.sweep.spec import Axis, Derived, Link, Require, SweepSpec, frange

__all__ = ["PRESETS"]


def _derived(key: str, text: str) -> Derived:
    return Derived(key, parse_expr(text, f"preset {key}"))


def _require(text: str, reason: str) -> Require:
    return Require(parse_expr(text, "preset condition"), reason)


#: The horizon split as sweep variables: N_wb and N_srb (-), as :class:`cfmpc.config.HorizonConfig`.
_SPLIT = (
    _derived("N_wb", "round(horizon.n*horizon.alpha)"),
    _derived("N_srb", "horizon.n - N_wb"),
)

#: The presets by name (``cfmpc sweep --list`` describes them).
PRESETS: dict[str, SweepSpec] = {
    "sqp-iters": SweepSpec(
        "sqp-iters",
        (Axis("solver.max_iter", tuple(range(1, 11))),),
        {"solver.nlp_solver": "SQP"},
        "Fig. 2: SQP iteration budget solver.max_iter = 1..10",
    ),
    "alpha": SweepSpec(
        "alpha",
        (Axis("horizon.alpha", tuple(frange(0.1, 0.9, 0.1))),),
        {"horizon.n": 10},
        "Fig. 3: WB fraction horizon.alpha = 0.1..0.9 with horizon.n = 10",
    ),
    "dt": SweepSpec(
        "dt",
        (
            Axis(
                "horizon.dt_wb",
                tuple(frange(0.010, 0.040, 0.001)),
                (Link("horizon.dt_srb", 5.0, "horizon.dt_wb"),),
            ),
        ),
        {},
        "Fig. 4: horizon.dt_wb = 0.010..0.040 s (1 ms steps), horizon.dt_srb = 5 dt_wb",
    ),
    "alpha-fixed-T": SweepSpec(
        "alpha-fixed-T",
        (Axis("horizon.alpha", tuple(frange(0.1, 1.0, 0.1))),),
        {"horizon.n": 10, "horizon.dt_wb": 0.02},
        "composition at fixed horizon length: horizon.alpha = 0.1..1.0, horizon.n = 10, "
        "dt_wb = 0.02 s, dt_srb derived so that T = N_wb dt_wb + N_srb dt_srb = 0.6 s; left out: "
        "dt_srb < dt_wb, and alpha = 1 (no SRB step: T = N dt_wb); --grid T=... for the map",
        variables={"T": 0.6},
        derived=(*_SPLIT, _derived("horizon.dt_srb", "(T - N_wb*horizon.dt_wb) / N_srb")),
        requires=(
            _require(
                "horizon.alpha < 1",
                "alpha = 1 has no SRB stage, so T = N dt_wb whatever dt_srb (the WB-only point "
                "is in preset alpha-diagonal)",
            ),
            _require("horizon.dt_srb >= horizon.dt_wb", "the SRB step would be shorter than dt_wb"),
        ),
    ),
    "horizon-length": SweepSpec(
        "horizon-length",
        (Axis("T", tuple(frange(0.2, 1.2, 0.1))),),
        {"horizon.n": 10, "horizon.alpha": 0.5},
        "horizon length at fixed composition: T = 0.2..1.2 s, horizon.alpha = 0.5, "
        "horizon.n = 10, dt_wb = T / (N_wb + 5 N_srb), dt_srb = 5 dt_wb",
        derived=(
            *_SPLIT,
            _derived("horizon.dt_wb", "T / (N_wb + 5*N_srb)"),
            _derived("horizon.dt_srb", "5*horizon.dt_wb"),
        ),
    ),
    "alpha-diagonal": SweepSpec(
        "alpha-diagonal",
        (Axis("horizon.alpha", tuple(frange(0.1, 1.0, 0.1))),),
        {"horizon.n": 10, "horizon.dt_wb": 0.02, "horizon.dt_srb": 0.1},
        "the paper's Fig. 3 as it varies T too: horizon.alpha = 0.1..1.0, horizon.n = 10, "
        "dt_wb = 0.02 s, dt_srb = 0.1 s, T = N_wb dt_wb + N_srb dt_srb (0.92..0.2 s) recorded",
        derived=(*_SPLIT, _derived("T", "N_wb*horizon.dt_wb + N_srb*horizon.dt_srb")),
    ),
}
