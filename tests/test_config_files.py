"""Every configuration shipped in configs/ loads and validates."""

from pathlib import Path

import pytest

from cfmpc.config import CONFIG_DIR, Config, load_config, to_dict

FILES = sorted(Path(CONFIG_DIR).glob("*.toml"))


@pytest.mark.parametrize("path", FILES, ids=[p.name for p in FILES])
def test_shipped_config_loads(path):
    assert isinstance(load_config(path), Config)


def test_fast_differs_from_paper_only_in_the_hpipm_mode():
    paper, fast = to_dict(load_config("paper")), to_dict(load_config("fast"))
    assert fast["solver"].pop("hpipm_mode") == "SPEED_ABS"
    assert paper["solver"].pop("hpipm_mode") == "BALANCE"
    assert fast == paper
