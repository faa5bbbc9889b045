"""Yaw-rate tracking before / after a change of cost weights (a script, not a test).

Walks 20 s step commands from standing (the robustness suite's command scenarios, the
unchanged controller) with the config's weights and with dotted overrides, and prints the
steady tracking (mean of the simulated base motion over the last 10 s) per component. The
controller's code is not touched: only configuration.

    .venv/bin/python benchmarks/robustness_yaw_weights.py
    .venv/bin/python benchmarks/robustness_yaw_weights.py \\
        'cost.wb.base_vel.weight=[40,40,10,10,10,10]' 'cost.wb.foot_yaw.weight=[6]'
"""

from __future__ import annotations

import sys

from cfmpc.config import load_config, parse_overrides
from cfmpc.experiments.robustness import scenario_walk

COMMANDS = ((0.0, 0.0, 0.6), (0.3, 0.1, 0.3), (0.6, 0.2, 0.6), (0.4, 0.0, 0.0), (0.0, 0.2, 0.0))


def main(sets: list[str]) -> None:
    """Print one line per command: outcome, steady (vx, vy, wz), within tolerance, settle."""
    for c in COMMANDS:
        cfg = load_config(None, {**parse_overrides(sets), "sim.duration": 20.0,
                                 "controller.realtime": False, "target.vx": 0.0,
                                 "target.vy": 0.0, "target.wz": 0.0})
        s = scenario_walk(cfg, {"segments": [[0, 0, 0, 0, 0], [1.0, *c, 0]], "perturbation": {}})
        tr = s["extra"]["tracking"][-1]
        steady = " ".join(f"{x:+.3f}" for x in tr["steady"])
        print(f"{' '.join(sets) or 'config as is'}: command {c}: {s['outcome']}, steady "
              f"{steady}, within {tr['ok']}, settle {tr['settle_s']} s", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
