"""constraints.hard: single soft constraints made hard (no slack), the others left as their
group has them."""

from __future__ import annotations

import pytest

from cfmpc.config import load_config
from cfmpc.errors import ConfigError
from cfmpc.ocp.cascade import build_models
from cfmpc.ocp.config import SOFT_CONSTRAINTS


def _soft(models) -> dict[str, set[str]]:
    """Per model, the names of its constraints that have a slack."""
    return {m.name: {c.name for c in m.constraints if c.slack is not None}
            for m in (models.wb, models.transition, models.srb, models.terminal)}


def test_hard_removes_the_named_constraints_slack_in_its_phase_only(robot):
    base = _soft(build_models(robot, load_config()))
    cfg = load_config(overrides={"constraints.hard": ["wb.no_slip", "srb.reach"]})
    hard = _soft(build_models(robot, cfg))
    assert "no_slip" in base["wb"] and "reach" in base["srb"] and "no_slip" in base["srb"]
    assert hard["wb"] == base["wb"] - {"no_slip"}
    assert hard["transition"] == base["transition"] - {"no_slip"}
    assert hard["srb"] == base["srb"] - {"reach"}  # the SRB no-slip stays soft
    assert hard["terminal"] == base["terminal"] - {"reach"}


def test_every_soft_constraint_can_be_named(robot):
    models = build_models(robot, load_config())
    soft = _soft(models)
    named = {f"{ph}.{c}" for ph, m in (("wb", "wb"), ("srb", "srb")) for c in soft[m]}
    assert named == set(SOFT_CONSTRAINTS)


@pytest.mark.parametrize("value, text", [
    (["wb.reach"], "'wb.reach' is not a soft constraint"),
    (["fz"], "'fz' is not a soft constraint"),
    (["wb.no_slip", "wb.no_slip"], "named twice"),
])
def test_hard_names_soft_constraints_once(value, text):
    with pytest.raises(ConfigError, match=f"constraints.hard: .*{text}"):
        load_config(overrides={"constraints.hard": value})
