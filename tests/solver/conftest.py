"""Fixtures shared by the whole test run: one cache directory for the solver tests (each toy
compiles once), the toy, and a short recorded heron walk."""

from __future__ import annotations

import pytest
from toy_problems import two_phase_toy


@pytest.fixture(scope="session")
def cache_dir(tmp_path_factory: pytest.TempPathFactory):
    return tmp_path_factory.mktemp("cfmpc_cache")


@pytest.fixture(scope="session")
def toy():
    return two_phase_toy()


@pytest.fixture(scope="session")
def heron_walk(heron):
    """(robot, log) of a 0.4 s default heron walk (configs/paper.toml): recorded states whose
    QPs the walk tests replay."""
    from cfmpc.config import load_config
    from cfmpc.controller import Controller
    from cfmpc.sim.loop import simulate

    cfg = load_config().replace_dotted({"sim.duration": 0.4})
    return heron, simulate(heron, Controller(heron, cfg), cfg)
