"""`run_walk` with a stand-in controller, and the `cfmpc walk` command line."""

from __future__ import annotations

import json
import sys
import types

import pytest
from sim_helpers import short

from cfmpc.cli import WALK_OVERRIDES, build_parser, main
from cfmpc.sim import StandController, load_log, run_walk


def _stand(robot, cfg):
    return StandController(robot)


def test_run_walk_writes_log_and_summary(robot, base_cfg, tmp_path):
    res = run_walk(
        short(base_cfg, 0.3),
        out_dir=tmp_path / "run",
        controller_factory=_stand,
        robot=robot,
        json_path=tmp_path / "s.json",
    )
    assert res.log_path.exists() and res.meta_path.exists()
    assert load_log(res.out_dir).n_ticks == 30
    summary = json.loads(res.summary_path.read_text())
    assert summary == json.loads((tmp_path / "s.json").read_text())
    assert summary["fell"] is False and summary["ticks"] == 30
    assert summary["duration_s"] == pytest.approx(0.3)
    assert not (res.out_dir / "plots").exists()  # drawn by the command line (cfmpc.viz)


def _one_error_line(capsys) -> str:
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("cfmpc walk: error: ")
    return lines[0]


def test_walk_bad_config_key_exits_2_with_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[sim]\nduraton = 1.0\n")
    assert main(["walk", "--config", str(bad)]) == 2
    line = _one_error_line(capsys)
    assert str(bad) in line and "sim.duraton" in line and "unknown key" in line


def test_walk_bad_flag_value_exits_2(capsys):
    assert main(["walk", "--alpha", "1.5"]) == 2
    assert "horizon.alpha" in _one_error_line(capsys)
    assert main(["walk", "--config", "/nonexistent.toml"]) == 2
    assert "config file not found" in _one_error_line(capsys)
    assert main(["walk", "--robot", "no_such_robot", "--duration", "1"]) == 2
    _one_error_line(capsys)
    assert main(["walk", "--push", "1,2,3"]) == 2
    assert "push" in _one_error_line(capsys)
    assert main(["walk", "--set", "solver.hpipm_mod=SPEED"]) == 2
    assert "solver.hpipm_mod" in _one_error_line(capsys)
    assert main(["walk", "--set", "solver.max_iter"]) == 2
    assert "expected key=value" in _one_error_line(capsys)


def test_walk_cli_end_to_end_with_stand_in(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("cfmpc.controller")
    fake.make_controller = _stand  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cfmpc.controller", fake)
    out, js = tmp_path / "out", tmp_path / "summary.json"
    argv = ["walk", "--duration", "0.2", "--vx", "0.1", "--seed", "3", "--out", str(out),
            "--set", "target.vy=0.05", "--set", "solver.hpipm_mode=SPEED_ABS",
            "--set", "solver.qp_warm_start_floor_sqp=0.1"]
    assert main(argv + ["--json", str(js), "--no-plots", "--viewer"]) == 0
    text = capsys.readouterr().out
    assert "outcome: completed" in text and str(out / "log.npz") in text and str(js) in text
    assert "viewer: " in text  # headless notice (no DISPLAY in the test environment)
    log = load_log(out)
    assert log.meta["config"]["sim"]["duration"] == 0.2
    assert log.meta["config"]["target"]["vx"] == 0.1 and log.meta["config"]["sim"]["seed"] == 3
    assert log.meta["config"]["target"]["vy"] == 0.05
    assert log.meta["config"]["solver"]["hpipm_mode"] == "SPEED_ABS"
    assert json.loads(js.read_text())["ticks"] == 20


def test_every_walk_flag_maps_to_a_config_key(base_cfg):
    args = build_parser().parse_args(
        ["walk", "--vx", "0.2", "--vy", "0.05", "--wz", "0.1", "--duration", "2", "--sqp-iters",
         "2", "--alpha", "0.6", "--n", "10", "--dt-wb", "0.025", "--dt-srb", "0.125", "--rate",
         "50", "--robot", "heron", "--realtime", "--seed", "4"]
    )  # fmt: skip
    overrides = {key: getattr(args, dest) for dest, key in WALK_OVERRIDES.items()}
    assert None not in overrides.values()
    cfg = base_cfg.replace_dotted(overrides)
    assert (cfg.target.vx, cfg.target.vy, cfg.target.wz) == (0.2, 0.05, 0.1)
    assert (cfg.sim.duration, cfg.solver.max_iter, cfg.horizon.alpha) == (2.0, 2, 0.6)
    assert (cfg.horizon.n, cfg.horizon.dt_wb, cfg.horizon.dt_srb) == (10, 0.025, 0.125)
    assert cfg.controller.rate_hz == 50.0 and cfg.controller.realtime is True
    assert cfg.sim.robot == "heron" and cfg.sim.seed == 4
    default = build_parser().parse_args(["walk"])
    assert all(getattr(default, dest) is None for dest in WALK_OVERRIDES)
    assert build_parser().parse_args(["check-robot"]).command == "check-robot"


class _Terminal:
    """A stderr that claims to be a terminal."""

    def __init__(self) -> None:
        self.parts: list[str] = []

    def write(self, text: str) -> int:
        self.parts.append(text)
        return len(text)

    def flush(self) -> None:
        pass

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("quiet", [False, True])
def test_walk_progress_bar_on_a_terminal_unless_quiet(monkeypatch, tmp_path, quiet):
    fake = types.ModuleType("cfmpc.controller")
    fake.make_controller = _stand  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "cfmpc.controller", fake)
    term = _Terminal()
    monkeypatch.setattr(sys, "stderr", term)
    argv = ["walk", "--duration", "0.2", "--out", str(tmp_path / "o"), "--no-plots"]
    assert main(argv + (["--quiet"] if quiet else [])) == 0
    text = "".join(term.parts)
    if quiet:
        assert text == ""
    else:
        assert "walk" in text and "0.20/0.20 s" in text
