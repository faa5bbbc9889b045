"""The run log is written in chunks as the run goes: a SIGKILLed run keeps all but the last
chunk, and `cfmpc plot` / `cfmpc bench --log` read the truncated log."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest
from sim_helpers import short

from cfmpc.cli import main
from cfmpc.sim import LogError, StandController, load_log, simulate
from cfmpc.sim.logfile import CHUNK_DIR, LOG_FILE, META_FILE


def test_chunks_appear_while_running_and_give_way_to_the_final_log(robot, base_cfg, tmp_path):
    seen: list[tuple[int, str]] = []

    def watch(info) -> None:
        if abs(info.t - 0.25) < 1e-9:
            chunks = sorted((tmp_path / CHUNK_DIR).glob("chunk-*.npz"))
            meta = json.loads((tmp_path / META_FILE).read_text())
            seen.append((len(chunks), meta["outcome"]))

    (tmp_path / LOG_FILE).write_bytes(b"an older run's log")  # must not survive the start
    log = simulate(robot, StandController(robot), short(base_cfg, 0.35), out_dir=tmp_path,
                   observers=[watch], chunk_ticks=10)
    assert seen == [(2, "running")]  # ticks 0-9 and 10-19 written, 20-25 still in memory
    assert not (tmp_path / CHUNK_DIR).exists()
    loaded = load_log(tmp_path)
    assert loaded.outcome == "completed" and loaded.n_ticks == log.n_ticks == 35


_KILLED_RUN = textwrap.dedent(
    """
    import os, signal, sys
    from cfmpc.config import load_config
    from cfmpc.robot import load_robot
    from cfmpc.sim import StandController, simulate

    def kill(info):
        if info.t > 0.345:  # tick 35: chunks 0-2 (ticks 0-29) are on disk
            os.kill(os.getpid(), signal.SIGKILL)

    cfg = load_config(None, {"sim.duration": 1.0, "target.vx": 0.0})
    robot = load_robot(cfg.sim.robot)
    simulate(robot, StandController(robot), cfg, out_dir=sys.argv[1], observers=[kill],
             chunk_ticks=10)
    """
)


@pytest.fixture(scope="module")
def killed_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("killed")
    proc = subprocess.run([sys.executable, "-c", _KILLED_RUN, str(out)], capture_output=True,
                          text=True)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    return out


def test_a_sigkilled_run_keeps_every_whole_chunk(killed_run):
    assert not (killed_run / LOG_FILE).exists()
    (killed_run / CHUNK_DIR / "chunk-00003.tmp").write_bytes(b"torn")  # a write cut short
    log = load_log(killed_run)
    assert log.outcome == "truncated" and log.n_ticks == 30
    assert "killed" in log.reason and "30 ticks" in log.reason
    np.testing.assert_allclose(log.t, 0.01 * np.arange(30), atol=1e-12)
    assert log.t_end == pytest.approx(0.30)
    np.testing.assert_array_equal(log.final_qpos, log.qpos[-1])
    assert log.meta["robot"] == "heron" and log.command.shape == (30, 3)


def test_plot_and_bench_read_a_truncated_log(killed_run, tmp_path, capsys):
    assert main(["plot", str(killed_run), "--out", str(tmp_path / "plots")]) == 0
    cap = capsys.readouterr()
    assert len(cap.out.split()) == 6 and "truncated" in cap.err
    assert all((tmp_path / "plots").joinpath(p.rsplit("/", 1)[-1]).exists()
               for p in cap.out.split())
    js = tmp_path / "bench.json"
    assert main(["bench", "--log", str(killed_run), "--variants", "cascade", "--quiet",
                 "--json", str(js)]) == 0
    assert json.loads(js.read_text())


def test_a_run_killed_before_its_first_chunk_is_one_clear_error(tmp_path, capsys):
    (tmp_path / CHUNK_DIR).mkdir()
    (tmp_path / META_FILE).write_text(json.dumps({"format": "cfmpc-runlog/1"}))
    with pytest.raises(LogError, match="before its first chunk"):
        load_log(tmp_path)
    assert main(["plot", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cfmpc plot: error: ") and CHUNK_DIR in err and "\n" not in err
