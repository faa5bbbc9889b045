"""Config loading: paper values, the generic loader, errors naming file + field, overrides."""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import tomllib
from pathlib import Path
from typing import Literal

import numpy as np
import pytest

from cfmpc.config import (
    DEFAULT_CONFIG,
    Config,
    FieldValueError,
    HorizonConfig,
    config_hash,
    from_mapping,
    load_config,
    parse_overrides,
    replace_dotted,
    to_dict,
    to_toml,
)
from cfmpc.errors import CfmpcError, ConfigError
from cfmpc.ocp.terms import SRB_COSTS, WB_COSTS, expand_weight
from cfmpc.solver import SolverOptions


@pytest.fixture(scope="module")
def paper() -> Config:
    return load_config()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "run.toml"
    path.write_text(text)
    return path


def _leaves(d: dict, prefix: str = "") -> set[str]:
    out: set[str] = set()
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        out |= _leaves(v, key) if isinstance(v, dict) else {key}
    return out


# ---------------------------------------------------------------- paper values


def test_paper_toml_equals_defaults_and_lists_every_field(paper: Config) -> None:
    assert DEFAULT_CONFIG.name == "paper.toml" and DEFAULT_CONFIG.exists()
    assert paper == Config()
    with open(DEFAULT_CONFIG, "rb") as fh:
        raw = tomllib.load(fh)
    expected = {k for k in _leaves(to_dict(paper))}
    optional_none = {"target.base_height"}  # TOML has no null
    assert _leaves(raw) == expected - optional_none
    assert paper.target.base_height is None


def test_paper_horizon_and_stage_times(paper: Config) -> None:
    h = paper.horizon
    assert (h.n, h.n_wb, h.n_srb) == (10, 5, 5)
    assert (h.dt_wb, h.dt_srb) == (0.02, 0.1)
    assert h.duration == pytest.approx(0.6)
    expected = [0, 0.02, 0.04, 0.06, 0.08, 0.10, 0.2, 0.3, 0.4, 0.5, 0.6]
    np.testing.assert_allclose(h.node_times(), expected, atol=1e-15)
    np.testing.assert_allclose(h.node_dt(), [0.02] * 5 + [0.1] * 5 + [0.0])
    wb_only = HorizonConfig(n=10, alpha=1.0)
    assert (wb_only.n_wb, wb_only.n_srb) == (10, 0)
    assert wb_only.node_times()[-1] == pytest.approx(0.2)
    for k in range(1, 11):  # the paper's alpha sweep, N = 10
        assert HorizonConfig(alpha=k / 10).n_wb == k


def test_paper_table_one(paper: Config) -> None:
    wb, srb = paper.cost.wb, paper.cost.srb
    table_wb = {
        "base_pose": (0, 0, 50, 10, 10, 1), "joint_pos": (1e-8,),
        "base_vel": (40, 40, 10, 10, 10, 1), "joint_vel": (0.05,), "foot_height": (10,),
        "foot_roll_pitch": (30, 30), "foot_yaw": (60,), "foot_hip_y": (10,),
        "foot_vel_swing": (1, 1, 1), "foot_vel_approach": (10, 10, 30), "torque": (1e-13,),
        "wrench": (1e-8,),
    }  # fmt: skip
    table_srb = {
        "base_pose": (0, 0, 50, 10, 10, 1), "base_vel": (40, 40, 10, 10, 10, 1),
        "foot_pos_xy": (100, 100), "foot_height": (10,), "foot_vel": (2,), "wrench": (1e-8,),
    }  # fmt: skip
    assert wb.term_names() == tuple(table_wb) and srb.term_names() == tuple(table_srb)
    for table, expected in ((wb, table_wb), (srb, table_srb)):
        for name, weight in expected.items():
            term = getattr(table, name)
            assert term.enabled and term.weight == tuple(float(w) for w in weight), name
    # the input terms (left out of the transition / terminal cost) come from the terms
    assert {c.name for c in WB_COSTS if c.inputs} == {"torque", "wrench"}
    assert {c.name for c in SRB_COSTS if c.inputs} == {"foot_vel", "wrench"}
    # a weight entry expands over its residual: 1 entry broadcasts, per-foot terms repeat
    spec = {w.key: (c, w) for c in WB_COSTS for w in c.weights}

    def expand(key, block, nj=12):
        c, w = spec[key]
        return expand_weight(getattr(wb, key).weight, w, block, c.per_foot, nj, f"cost.wb.{key}")

    np.testing.assert_array_equal(expand("joint_pos", 12), np.full(12, 1e-8))
    np.testing.assert_array_equal(expand("wrench", 6), np.full(12, 1e-8))
    with pytest.raises(ValueError, match=r"cost\.wb\.base_pose\.weight: has 6 entries.*12"):
        expand("base_pose", 12)
    with pytest.raises(ValueError, match=r"cost\.wb\.joint_vel\.weight: has 3 entries"):
        expand_weight((1.0, 2.0, 3.0), spec["joint_vel"][1], 12, False, 12, "cost.wb.joint_vel")


def test_paper_solver_and_controller(paper: Config) -> None:
    s = paper.solver
    assert isinstance(s, SolverOptions) and s == SolverOptions()
    assert (s.nlp_solver, s.max_iter, s.hessian_approx) == ("SQP", 3, "GAUSS_NEWTON")
    assert (s.qp_solver, s.hpipm_mode) == ("PARTIAL_CONDENSING_HPIPM", "BALANCE")
    assert s.warm_start and s.qp_warm_start >= 1 and s.warm_start_first_qp and s.adaptive_lm
    assert (s.regularization, s.globalization) == ("PROJECT", "fixed_step")
    assert s.qp_tol_strategy == "ADAPTIVE_CURRENT_RES_JOINT"
    assert paper.controller.rate_hz == 100 and paper.controller.realtime is False
    assert (paper.sim.timestep, paper.sim.duration, paper.sim.robot) == (0.001, 5.0, "heron")
    assert (paper.target.vx, paper.target.vy, paper.target.wz) == (0.3, 0.0, 0.0)
    g = paper.gait
    assert (g.stance_time, g.double_support_time, g.swing_height) == (0.5, 0.1, 0.03)
    assert g.swing_time == pytest.approx(0.3) and g.cycle_time == pytest.approx(0.8)


# ---------------------------------------------------------------- errors in files


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        ("[horizon]\nalph = 0.5\n", "horizon.alph", "unknown key.*did you mean 'horizon.alpha'"),
        ("[horizons]\nn = 10\n", "horizons", "unknown key"),
        ("[cost.wb]\nbase_pos = { weight = [1] }\n", "cost.wb.base_pos", "unknown key"),
        ("[horizon]\nalpha = '0.5'\n", "horizon.alpha", "expected a number, got str"),
        ("[horizon]\nn = 10.0\n", "horizon.n", "expected an integer, got float"),
        ("[horizon]\nalpha = true\n", "horizon.alpha", "expected a number, got bool"),
        ("[controller]\nrealtime = 1\n", "controller.realtime", "expected a boolean"),
        ("[horizon]\nalpha = 0.0\n", "horizon.alpha", r"must be in \(0, 1\]"),
        ("[horizon]\nalpha = 1.5\n", "horizon.alpha", r"must be in \(0, 1\]"),
        ("[horizon]\nalpha = 0.33\n", "horizon.alpha", "not an integer number"),
        ("[horizon]\nn = 0\n", "horizon.n", "must be >= 1"),
        ("[horizon]\ndt_wb = -0.02\n", "horizon.dt_wb", "must be > 0"),
        ("[horizon]\ndt_srb = nan\n", "horizon.dt_srb", "finite"),
        ("[target]\nvx = inf\n", "target.vx", "finite"),
        ("[target]\nbase_height = -0.7\n", "target.base_height", "must be > 0"),
        ("[gait]\ndouble_support_time = 0.3\n", "gait.double_support_time", "swing time"),
        ("[gait]\nfirst_swing_foot = 'up'\n", "gait.first_swing_foot", "must be one of"),
        (
            "[cost.wb]\nbase_pose = { weight = [0, 0, 50] }\n",
            "cost.wb.base_pose.weight",
            "has 3 entries, expected 6",
        ),
        (
            "[cost.wb]\nfoot_height = { weight = [-1] }\n",
            r"cost.wb.foot_height.weight\[0\]",
            "must be >= 0",
        ),
        ("[cost.srb]\nwrench = { weight = [1, 2] }\n", "cost.srb.wrench.weight", "1 or 6"),
        ("[cost.wb]\ntorque = 3\n", "cost.wb.torque", "expected a table"),
        ("[cost.wb]\ntorque = { weight = 3 }\n", "cost.wb.torque.weight", "expected list"),
        (
            "[constraints.reach_left]\nlower = [0, 0]\nupper = [1, 1, 1]\n",
            "constraints.reach_left.lower",
            "expected 3 entries",
        ),
        (
            "[constraints.reach_left]\nlower = [0, 0.1, 0]\nupper = [1, 0.05, 1]\n",
            r"constraints.reach_left.lower\[1\]",
            "y: lower",
        ),
        (
            "[constraints.reach_left]\nlower = [-0.3, -0.1, -0.7]\n",
            "constraints.reach_left.lower",
            "side-dependent",
        ),
        ("[constraints]\nmu = -0.1\n", "constraints.mu", "must be > 0"),
        ("[solver]\nnlp_solver = 'IPOPT'\n", "solver.nlp_solver", "'SQP' | 'SQP_RTI'"),
        ("[solver]\nqp_warm_start = 3\n", "solver.qp_warm_start", "0, 1 or 2"),
        ("[solver]\nmax_iter = 0\n", "solver.max_iter", "must be in 1..1000"),
        ("[solver]\nqp_tol_max = 0.0\n", "solver.qp_tol_max", "must be > 0"),
        ("[solver]\nhessian = 'EXACT'\n", "solver.hessian", "unknown key.*hessian_approx"),
        ("[solver]\nmax_iter = 2.5\n", "solver.max_iter", "expected an integer"),
        ("[gait]\nswing_height = 0.2\n", "gait.swing_height", "constraints.h_max"),
        ("[gait]\napproach_steps = 20\n", "gait.approach_steps", "exceeds the swing time"),
        ("[sim]\ntimestep = 0.003\n", "sim.timestep", "integer multiple"),
        ("horizon = 3\n", "horizon", "expected a table"),
    ],
)
def test_file_errors_name_file_and_field(
    tmp_path: Path, text: str, field: str, message: str
) -> None:
    path = _write(tmp_path, text)
    with pytest.raises(ConfigError, match=rf"^{path}: {field}: .*{message}") as info:
        load_config(path)
    assert isinstance(info.value, CfmpcError)


def test_file_level_errors(tmp_path: Path) -> None:
    missing = tmp_path / "nope.toml"
    with pytest.raises(ConfigError, match=rf"^{missing}: config file not found"):
        load_config(missing)
    bad = _write(tmp_path, "[horizon\n")
    with pytest.raises(ConfigError, match=rf"^{bad}: invalid TOML"):
        load_config(bad)


def test_partial_file_takes_defaults(tmp_path: Path) -> None:
    text = (
        "[horizon]\nalpha = 0.6\n[target]\nbase_height = 0.7\n"
        "[cost.srb]\nwrench = { enabled = false }\n"
    )
    cfg = load_config(_write(tmp_path, text))
    assert cfg.horizon.n_wb == 6 and cfg.target.base_height == 0.7
    assert not cfg.cost.srb.wrench.enabled and cfg.cost.srb.wrench.weight == (1e-8,)
    assert cfg.cost.wb == Config().cost.wb
    cfg = load_config(_write(tmp_path, "[constraints.reach_left]\nupper = [0.3, 0.2, -0.5]\n"))
    assert cfg.constraints.reach_left.lower == Config().constraints.reach_left.lower
    assert load_config("paper") == Config()  # bare names are looked up in configs/


# ---------------------------------------------------------------- dotted overrides


def test_replace_dotted(paper: Config) -> None:
    new = paper.replace_dotted({"horizon.alpha": 0.3, "solver.nlp_solver": "SQP_RTI"})
    assert new.horizon.n_wb == 3 and new.solver.nlp_solver == "SQP_RTI"
    assert paper.horizon.alpha == 0.5  # frozen original untouched
    assert new.cost == paper.cost
    merged = paper.replace_dotted({"cost.wb.torque": {"enabled": False}})
    assert not merged.cost.wb.torque.enabled and merged.cost.wb.torque.weight == (1e-13,)
    assert not merged.cost.wb.enabled("torque") and merged.cost.wb.enabled("wrench")
    assert paper.replace_dotted({"target.base_height": 0.7}).target.base_height == 0.7
    new2 = paper.replace_dotted({"cost.srb.foot_pos_xy.weight": np.array([50.0, 60.0])})
    assert new2.cost.srb.foot_pos_xy.weight == (50.0, 60.0)
    assert paper.replace_dotted({"horizon.n": np.int64(20)}).horizon.n_srb == 10
    assert paper.replace_dotted({}) == paper


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"horizon.alph": 0.3}, r"horizon\.alph: unknown key \(did you mean 'horizon\.alpha'"),
        ({"horizonn.alpha": 0.3}, "horizonn.alpha: unknown key"),
        ({"horizon.alpha.x": 0.3}, r"horizon\.alpha\.x: 'horizon\.alpha' is a value"),
        ({"horizon..alpha": 0.3}, "malformed dotted key"),
        ({"horizon.alpha": 0.33}, "horizon.alpha: alpha . n = 0.33"),
        ({"horizon.alpha": float("nan")}, "horizon.alpha: must be a finite number"),
        ({"cost.wb.foot_yaw.weight": [1, 2]}, "cost.wb.foot_yaw.weight: has 2 entries"),
        ({"gait.approach_steps": 1.0}, "gait.approach_steps: expected an integer"),
    ],
)
def test_replace_dotted_errors(paper: Config, overrides: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=rf"^overrides: .*{message}"):
        paper.replace_dotted(overrides)


def test_load_config_with_overrides() -> None:
    cfg = load_config(overrides={"horizon.alpha": 0.6, "controller.realtime": True})
    assert cfg.horizon.n_wb == 6 and cfg.controller.realtime
    with pytest.raises(ConfigError, match=r"paper\.toml \(overrides\): horizon\.alpha: "):
        load_config(overrides={"horizon.alpha": 2.0})


def test_parse_overrides() -> None:
    items = ["horizon.alpha=0.75", "horizon.n = 12", "solver.nlp_solver=SQP_RTI",
             "controller.realtime=true", "cost.wb.foot_yaw.weight=[30]"]  # fmt: skip
    parsed = parse_overrides(items)
    assert parsed == {
        "horizon.alpha": 0.75, "horizon.n": 12, "solver.nlp_solver": "SQP_RTI",
        "controller.realtime": True, "cost.wb.foot_yaw.weight": [30],
    }  # fmt: skip
    cfg = Config().replace_dotted(parsed)
    assert (cfg.horizon.n, cfg.horizon.n_wb, cfg.cost.wb.foot_yaw.weight) == (12, 9, (30.0,))
    with pytest.raises(ConfigError, match=r"^command line: horizon\.alpha: expected key=value"):
        parse_overrides(["horizon.alpha"])


# ---------------------------------------------------------------- serialization


def test_hash_and_to_dict_deterministic(paper: Config, tmp_path: Path) -> None:
    assert config_hash(paper) == config_hash(load_config())
    assert config_hash(paper) != config_hash(paper.replace_dotted({"horizon.alpha": 0.6}))
    assert config_hash(paper.horizon) != config_hash(paper.horizon, paper.gait)
    assert len(config_hash(paper)) == 64
    d = to_dict(paper)
    assert json.loads(json.dumps(d)) == d
    assert d["cost"]["wb"]["base_vel"]["weight"] == [40.0, 40.0, 10.0, 10.0, 10.0, 1.0]
    text = to_toml(paper.replace_dotted({"target.base_height": 0.71}))
    back = load_config(_write(tmp_path, text))
    assert back == paper.replace_dotted({"target.base_height": 0.71})
    assert hash(paper) == hash(Config())  # frozen and hashable


def test_direct_construction_validates() -> None:
    with pytest.raises(ConfigError, match="alpha"):
        HorizonConfig(alpha=0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        Config().horizon.alpha = 0.2  # type: ignore[misc]


# ---------------------------------------------------------------- generic loader


class Mode(enum.Enum):
    FAST = "fast"
    SAFE = "safe"


@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float
    pair: tuple[float, float] = (0.0, 1.0)

    def validate(self) -> None:
        if self.pair[0] > self.pair[1]:
            raise ValueError("pair must be increasing")


@dataclasses.dataclass(frozen=True)
class Foreign:
    """Stands in for a dataclass of another module (e.g. solver options)."""

    name: str
    level: Literal[0, 1, 2] = 1
    limit: int | None = None
    scale: float | None = None
    mode: Mode = Mode.FAST
    inner: Inner = dataclasses.field(default_factory=lambda: Inner(gain=1.0))
    values: tuple[float, ...] = ()
    opt_inner: Inner | None = None

    def __post_init__(self) -> None:
        if self.name == "forbidden":
            raise ValueError("name is forbidden")

    def validate(self) -> None:
        if self.limit is not None and self.limit < 0:
            raise FieldValueError("limit", "must be >= 0")


def test_generic_loader_builds_foreign_dataclass() -> None:
    obj = from_mapping(
        Foreign,
        {"name": "x", "level": 2, "limit": 3, "scale": 2, "mode": "safe",
         "inner": {"gain": 4, "pair": [1, 2]}, "values": [1, 2.5]},
        "f.toml",
    )  # fmt: skip
    assert obj == Foreign("x", 2, 3, 2.0, Mode.SAFE, Inner(4.0, (1.0, 2.0)), (1.0, 2.5))
    assert isinstance(obj.scale, float) and isinstance(obj.inner.pair, tuple)
    assert to_dict(obj)["mode"] == "safe"
    assert from_mapping(Foreign, {"name": "y"}, "f.toml") == Foreign("y")
    partial = from_mapping(Foreign, {"name": "y", "inner": {"pair": [0, 3]}}, "f.toml")
    assert partial.inner == Inner(gain=1.0, pair=(0.0, 3.0))  # partial table keeps defaults
    assert from_mapping(Foreign, {"name": "y", "opt_inner": {"gain": 2}}, "f").opt_inner == Inner(2)
    assert replace_dotted(obj, {"inner.gain": 5}).inner.gain == 5.0


@pytest.mark.parametrize(
    ("mapping", "message"),
    [
        ({}, "sec.name: missing required key"),
        ({"name": "x", "level": 3}, r"sec.level: must be one of 0 \| 1 \| 2, got 3"),
        ({"name": "x", "level": True}, "sec.level: must be one of"),
        ({"name": "x", "limit": 1.5}, "sec.limit: expected an integer, got float 1.5"),
        ({"name": "x", "limit": -1}, "sec.limit: must be >= 0"),
        ({"name": "x", "mode": "slow"}, "sec.mode: must be one of 'fast', 'safe'"),
        ({"name": "x", "opt_inner": {}}, "sec.opt_inner.gain: missing required key"),
        ({"name": "x", "inner": {"gain": 1, "pair": [2, 1]}}, "sec.inner: pair must be increasing"),
        ({"name": "x", "values": [1, "a"]}, r"sec.values\[1\]: expected a number"),
        ({"name": "x", "values": "abc"}, "sec.values: expected list of float"),
        ({"name": "forbidden"}, "sec: name is forbidden"),
        ({"name": "x", "extra": 1}, "sec.extra: unknown key"),
    ],
)
def test_generic_loader_errors(mapping: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=rf"^f\.toml: {message}"):
        from_mapping(Foreign, mapping, "f.toml", prefix="sec")


def test_generic_loader_rejects_non_dataclass() -> None:
    with pytest.raises(TypeError):
        from_mapping(dict, {}, "x")  # type: ignore[arg-type]
    assert math.isfinite(Config().horizon.duration)
