"""The wheel carries the robots and configs: built from this checkout, installed into a fresh
virtual environment, `cfmpc robots`, `cfmpc check-robot` and a 1 s walk run from a temporary
directory (no source tree in sight). Uses pip's configured index and cache; takes ~1-2 min."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
import zipfile
from pathlib import Path

import pytest

from cfmpc.robot import bundled_robots

REPO = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow


def _run(cmd: list[str], cwd: Path, env: dict[str, str], timeout: float) -> str:
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert res.returncode == 0, f"{cmd} -> {res.returncode}\n{res.stdout}\n{res.stderr}"
    return res.stdout


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    if not (REPO / "pyproject.toml").is_file():
        pytest.skip("needs the source checkout")
    tmp = tmp_path_factory.mktemp("wheel")
    env = {k: v for k, v in os.environ.items() if k not in ("VIRTUAL_ENV", "PYTHONPATH")}
    env["CFMPC_CACHE_DIR"] = str(tmp / "cache")
    dist = tmp / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", str(dist),
         "-C", f"build-dir={tmp / 'build'}", str(REPO)],
        tmp, env, 600,
    )
    (wheel,) = dist.glob("cfmpc-*.whl")
    venv.create(tmp / "venv", with_pip=True, symlinks=True)
    py = tmp / "venv" / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "--quiet", str(wheel)], tmp, env, 900)
    work = tmp / "work"
    work.mkdir()
    return wheel, tmp / "venv" / "bin" / "cfmpc", work, env


def test_wheel_has_the_data_and_no_leftovers(installed):
    wheel = installed[0]
    names = zipfile.ZipFile(wheel).namelist()
    for robot in bundled_robots():
        for f in ("robot.xml", "robot.toml"):
            assert f"cfmpc/robots/{robot}/{f}" in names
    assert "cfmpc/configs/paper.toml" in names and "cfmpc/configs/fast.toml" in names
    assert "cfmpc/solver/_lib/libcfmpc_acados.so" in names
    licenses = [n for n in names if n.endswith(".dist-info/licenses/LICENSE")]
    assert len(licenses) == 1
    text = zipfile.ZipFile(wheel).read(licenses[0]).decode()
    assert text == (REPO / "LICENSE").read_text() and "BSD 3-Clause" in text
    bad = [
        n for n in names
        if "__pycache__" in n or n.endswith((".pyc", ".o", ".a")) or "CMakeFiles" in n
        or n.startswith(("build/", "tests/", "out/")) or "MUJOCO_LOG" in n or ".cache" in n
    ]
    assert bad == []


def test_installed_cli_runs_from_another_directory(installed):
    _, cfmpc, work, env = installed
    out = _run([str(cfmpc), "robots"], work, env, 300)
    for robot in bundled_robots():
        assert f"  {robot} " in out
    assert "site-packages" in out and str(REPO) not in out
    out = _run([str(cfmpc), "check-robot", "g1", "--samples", "3"], work, env, 300)
    assert "result: OK" in out
    out = _run(
        [str(cfmpc), "walk", "--robot", "g1", "--duration", "1", "--out", "walk", "--no-plots"],
        work, env, 600,
    )
    assert "outcome: completed" in out and (work / "walk" / "summary.json").is_file()


def test_installed_cli_takes_a_robot_folder_outside_the_package(installed):
    _, cfmpc, work, env = installed
    site = Path(_run([str(cfmpc.parent / "python"), "-c",
                      "import cfmpc.resources as r; print(r.data_dir('robots'))"],
                     work, env, 120).strip())
    mine = work / "my_robot"
    shutil.copytree(site / "talos", mine)
    out = _run([str(cfmpc), "check-robot", "./my_robot", "--samples", "2"], work, env, 300)
    assert "robot my_robot" in out and "result: OK" in out
