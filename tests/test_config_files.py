"""Every configuration shipped in configs/ loads and validates."""

from pathlib import Path

import pytest

from cfmpc.config import CONFIG_DIR, Config, load_config, to_dict

FILES = sorted(Path(CONFIG_DIR).glob("*.toml"))


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_shipped_config_loads(path):
    assert isinstance(load_config(path), Config)


def test_fast_differs_from_paper_only_in_the_hpipm_mode():
    """... and in the later QPs' warm-start floor, which SPEED_ABS needs at HPIPM's 0.1."""
    paper, fast = to_dict(load_config("paper")), to_dict(load_config("fast"))
    assert fast["solver"].pop("hpipm_mode") == "SPEED_ABS"
    assert paper["solver"].pop("hpipm_mode") == "BALANCE"
    assert fast["solver"].pop("qp_warm_start_floor_sqp") == 0.1
    assert paper["solver"].pop("qp_warm_start_floor_sqp") == 1e-4
    assert fast == paper
