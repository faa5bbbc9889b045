"""cfmpc: real-time cascaded-fidelity whole-body MPC for bipedal robots.

``__version__`` is the installed distribution's version (its metadata, from pyproject.toml).
"""

from importlib.metadata import PackageNotFoundError, version

from cfmpc.errors import CfmpcError, ConfigError, RobotError, SolverError

try:
    __version__ = version("cfmpc")
except PackageNotFoundError:  # imported from a source tree that was never installed
    __version__ = "0+unknown"
__all__ = ["CfmpcError", "ConfigError", "RobotError", "SolverError", "__version__"]
