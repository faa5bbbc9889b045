"""Fixtures for the controller tests: heron's kinematics and its cascade parts (heron itself
comes from tests/conftest.py)."""

from __future__ import annotations

import pytest
from controller_parts import Parts, make_parts

from cfmpc.config import load_config
from cfmpc.kinematics import SymbolicKinematics


@pytest.fixture(scope="session")
def heron_kin(heron):
    return SymbolicKinematics.from_robot(heron)


@pytest.fixture(scope="session")
def parts(heron, heron_kin) -> Parts:
    return make_parts(heron, load_config(), heron_kin)
