"""Fixtures shared by the whole test run: the bundled robots, each loaded once.

``bundled_robot(name)`` loads a bundled robot the first time it is asked for and returns the
same object afterwards; ``heron`` (the robot of most tests) and its alias ``robot`` are that
object for heron.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import cache

import pytest

from cfmpc.robot import Robot, load_robot


@pytest.fixture(scope="session")
def bundled_robot() -> Callable[[str], Robot]:
    """The loader of the bundled robots by name, one Robot per name for the whole test run."""
    return cache(load_robot)


@pytest.fixture(scope="session")
def heron(bundled_robot: Callable[[str], Robot]) -> Robot:
    """The bundled robot heron."""
    return bundled_robot("heron")


@pytest.fixture(scope="session")
def robot(heron: Robot) -> Robot:
    """The robot of the robot, simulation and controller tests: heron."""
    return heron
