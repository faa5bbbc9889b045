"""Compiled-problem cache: content keyed, reused across solvers and processes, never recompiled."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from toy_problems import PARAMS, X0, two_phase_toy

from cfmpc.errors import SolverError
from cfmpc.solver import Solver, SolverOptions, codegen


def test_cache_hit_and_content_key(tmp_path, capfd):
    cache = tmp_path / "cache"
    first = codegen.build(two_phase_toy("ctoy"), cache)
    assert first.build_time is not None and first.path.exists()
    assert "compiled problem 'ctoy'" in capfd.readouterr().err
    mtime = first.path.stat().st_mtime_ns
    again = codegen.build(two_phase_toy("ctoy"), cache)  # a fresh, identical description
    assert again.build_time is None and again.path == first.path
    assert first.path.stat().st_mtime_ns == mtime
    assert capfd.readouterr().err == ""
    changed = codegen.build(two_phase_toy("ctoy", gain=0.7), cache)
    assert changed.build_time is not None and changed.key != first.key
    assert sorted(p.name for p in cache.iterdir() if p.suffix == ".so") == sorted(
        [first.path.name, changed.path.name]
    )
    assert not [p for p in cache.iterdir() if p.name.startswith(".")]  # no temporary leftovers
    # Solvers with different options share the object; a second process reuses it too
    for opts in (SolverOptions(), SolverOptions(nlp_solver="SQP_RTI")):
        with Solver(two_phase_toy("ctoy"), opts, cache_dir=cache) as s:
            assert s.compiled.build_time is None
    script = textwrap.dedent(
        f"""
        import sys
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from toy_problems import two_phase_toy
        from cfmpc.solver import codegen
        c = codegen.build(two_phase_toy("ctoy"), {str(cache)!r})
        print("CACHED" if c.build_time is None else "BUILT", c.path)
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["CACHED", str(first.path)]


def test_default_cache_dir_is_outside_the_package(monkeypatch, tmp_path):
    monkeypatch.setenv("CFMPC_CACHE_DIR", str(tmp_path / "envcache"))
    assert codegen.default_cache_dir() == tmp_path / "envcache"
    monkeypatch.delenv("CFMPC_CACHE_DIR")
    import cfmpc

    pkg = Path(cfmpc.__file__).resolve().parent
    assert pkg not in codegen.default_cache_dir().resolve().parents


def test_compile_errors_name_the_problem(tmp_path):
    with pytest.raises(SolverError, match="problem .ctoy2."):
        codegen.build(two_phase_toy("ctoy2"), tmp_path, cc="/nonexistent/cc")


def test_solver_runs_from_the_env_cache(monkeypatch, cache_dir):
    monkeypatch.setenv("CFMPC_CACHE_DIR", os.fspath(cache_dir))
    with Solver(two_phase_toy(), SolverOptions()) as s:
        assert s.compiled.path.parent == cache_dir
        s.data.set_x0(X0)
        s.data.set_params(PARAMS)
        assert s.solve().success  # the default budget of 3 iterations
