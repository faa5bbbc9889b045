"""`cfmpc --version` and `cfmpc.__version__` report the installed distribution's version,
which is pyproject.toml's."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from importlib.metadata import version
from pathlib import Path

import pytest

import cfmpc
from cfmpc.cli import main

REPO = Path(__file__).resolve().parents[1]


def test_package_version_is_the_distribution_metadata():
    assert cfmpc.__version__ == version("cfmpc")


def test_installed_version_is_pyprojects():
    if not (REPO / "pyproject.toml").is_file():
        pytest.skip("needs the source checkout")
    with open(REPO / "pyproject.toml", "rb") as fh:
        declared = tomllib.load(fh)["project"]["version"]
    assert version("cfmpc") == declared, "reinstall (make setup): the metadata is stale"


def test_version_flag_prints_the_version_and_exits_0(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"cfmpc {version('cfmpc')}\n"


def test_version_flag_of_the_installed_command():
    exe = Path(sys.executable).parent / "cfmpc"
    if not exe.is_file():
        pytest.skip("no cfmpc script next to this interpreter")
    res = subprocess.run([str(exe), "--version"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout == f"cfmpc {version('cfmpc')}\n"
