"""PNG plots of a run from its log, and the plots of `cfmpc walk`."""

from __future__ import annotations

import sys
import types

from cfmpc.cli import main
from cfmpc.sim import StandController, simulate
from cfmpc.viz.plots import PLOTS, plot_run

PNG = b"\x89PNG\r\n\x1a\n"


def test_plots_are_written(robot, base_cfg, tmp_path):
    log = simulate(robot, StandController(robot), base_cfg.replace_dotted({"sim.duration": 0.6}))
    log.meta["fall_time_s"] = 0.5  # the fall marker is drawn too
    paths = plot_run(log, tmp_path / "plots")
    assert [p.stem for p in paths] == list(PLOTS)
    assert {"base_height", "forward_velocity", "solve_time", "foot_height"} <= set(PLOTS)
    assert {"joint_torques", "contact_forces"} <= set(PLOTS)
    for p in paths:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 5000


def _stand(robot, cfg):
    return StandController(robot)


def test_walk_writes_its_plots_unless_told_not_to(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("cfmpc.controller")
    fake.make_controller = _stand  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cfmpc.controller", fake)
    out = tmp_path / "walk"
    assert main(["walk", "--duration", "0.2", "--out", str(out), "--quiet"]) == 0
    assert f"plots: {out / 'plots'}/ ({len(PLOTS)} PNG)" in capsys.readouterr().out
    pngs = sorted((out / "plots").glob("*.png"))
    assert [p.stem for p in pngs] == sorted(PLOTS)
    assert all(p.read_bytes()[:8] == PNG for p in pngs)
    bare = tmp_path / "bare"
    assert main(["walk", "--duration", "0.2", "--out", str(bare), "--quiet", "--no-plots"]) == 0
    assert "plots:" not in capsys.readouterr().out and not (bare / "plots").exists()
