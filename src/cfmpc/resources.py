"""Data folders shipped inside the package: the bundled robots and run configurations.

In the repository they are the top-level `robots/` and `configs/` folders; the wheel carries them
as `cfmpc/robots` and `cfmpc/configs` (pyproject.toml, `[tool.scikit-build] wheel.packages`).
They are found with `importlib.resources`, so an installed cfmpc (wheel, `pip install .`,
editable) finds them from any working directory.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from cfmpc.errors import CfmpcError

__all__ = ["ROBOTS", "CONFIGS", "data_dir"]

ROBOTS = "robots"
CONFIGS = "configs"


def data_dir(name: str) -> Path:
    """The installed data folder `name` (`ROBOTS` or `CONFIGS`) as a filesystem path."""
    if name not in (ROBOTS, CONFIGS):
        raise ValueError(f"data_dir: unknown data folder {name!r}")
    root = importlib.resources.files("cfmpc")
    folder = root.joinpath(name)
    # A regular install gives a pathlib.Path; an editable install a multiplexed path over the
    # source tree and site-packages whose str() is the resolved folder.
    path = folder if isinstance(folder, Path) else Path(str(folder))
    if not path.is_dir():
        raise CfmpcError(
            f"{path}: cfmpc data folder {name!r} not found: cfmpc was installed without its "
            "package data (reinstall with `pip install .`)"
        )
    return path
