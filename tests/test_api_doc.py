"""docs/api.md: its examples run as written, the own-loop example is the built-in loop, and
every cfmpc name it mentions exists (and is exported where it names a package's export)."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"
_EXAMPLE = re.compile(r"<!-- example: ([\w-]+) -->\n```python\n(.*?)\n```", re.DOTALL)
#: The packages whose exports the page documents.
PACKAGES = ("cfmpc.robot", "cfmpc.config", "cfmpc.controller", "cfmpc.sim", "cfmpc.interfaces",
            "cfmpc.errors")


def examples() -> dict[str, str]:
    """The page's marked examples: name -> code."""
    return dict(_EXAMPLE.findall(DOC.read_text()))


def run_example(name: str) -> dict[str, object]:
    """Run example ``name`` as a script; its namespace afterwards."""
    code = examples()[name]
    namespace: dict[str, object] = {"__name__": "__main__"}
    exec(compile(code, f"{DOC}:{name}", "exec"), namespace)  # the page's own code
    return namespace


def test_the_page_has_its_examples():
    assert set(examples()) == {"own-loop", "simulate"}
    assert DOC.read_text().count("```python") == len(examples())  # every python block runs


def test_own_loop_example_walks_and_is_the_built_in_loop(tmp_path, monkeypatch, capsys):
    from cfmpc.controller import make_controller
    from cfmpc.errors import SolverError
    from cfmpc.sim import LiveCommand, simulate

    monkeypatch.chdir(tmp_path)
    ns = run_example("own-loop")
    assert "base height" in capsys.readouterr().out
    robot, cfg, data = ns["robot"], ns["cfg"], ns["data"]
    assert data.time == pytest.approx(0.6)
    with pytest.raises(SolverError, match="step after close"):  # the with block closed it
        ns["controller"].step(0.6, robot.q_stand, np.zeros(robot.nv))

    class NewCommandAtTick30:
        """The example's set_command, through the built-in loop's live input."""

        def poll(self, t: float) -> LiveCommand:
            at = abs(t - 30 * cfg.controller.period) < 1e-9
            return LiveCommand(velocity=(0.2, 0.0, 0.2) if at else None)

    run = cfg.replace_dotted({"sim.duration": 0.6})
    with make_controller(robot, run) as controller:
        log = simulate(robot, controller, run, live=NewCommandAtTick30())
    assert log.outcome == "completed" and log.n_ticks == 60
    np.testing.assert_array_equal(log.final_qpos, data.qpos)
    np.testing.assert_array_equal(log.final_qvel, data.qvel)


def test_simulate_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    ns = run_example("simulate")
    assert ns["saved"].outcome == "completed"
    assert "completed: 50 ticks" in capsys.readouterr().out


def _resolve(dotted: str) -> tuple[object, object, str]:
    """(module, object, attribute name) of ``a.b.c`` with the longest importable module."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            module = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        obj: object = module
        for attr in parts[i:]:
            assert hasattr(obj, attr), f"docs/api.md names {dotted}: no {attr} in {obj!r}"
            obj = getattr(obj, attr)
        return module, obj, parts[i] if i < len(parts) else ""
    raise AssertionError(f"docs/api.md names {dotted}: not importable")


def test_every_name_on_the_page_exists_and_is_exported():
    text = DOC.read_text()
    names = sorted(set(re.findall(r"`(cfmpc(?:\.\w+)+)", text)))
    assert len(names) > 20, names
    for dotted in names:
        module, _, attr = _resolve(dotted)
        if attr and module.__name__ in PACKAGES:
            assert attr in module.__all__, f"docs/api.md names {dotted}: not in __all__"
    for method in ("reset", "step", "set_command", "close"):
        assert f"`Controller.{method}(" in text
    from cfmpc.controller import Controller

    for attr in ("reset", "step", "set_command", "close", "__enter__", "__exit__"):
        assert callable(getattr(Controller, attr))
