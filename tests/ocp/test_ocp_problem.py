"""Problem descriptions: build-time checks (sizes, names, phases) and the IPOPT reference."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from cfmpc.errors import CfmpcError, ProblemError, SolverError
from cfmpc.ocp import (
    ConstraintBlock,
    Layout,
    Phase,
    Problem,
    ResidualBlock,
    SlackSpec,
    StageModel,
    solve_ipopt,
)


def models(nx_next: int = 2):
    a = StageModel("a", x=Layout([("q", 1), ("v", 1)]), u=Layout([("f", 1)]), p=Layout([("k", 1)]))
    q, v, f = a.X["q"], a.X["v"], a.U["f"]
    a.set_dynamics(ca.vertcat(q + 0.1 * v, v + 0.1 * (f - a.P["k"] * ca.sin(q))))
    a.add_cost("q", q - 1.0, weight=10.0)
    a.add_cost("f", f, weight=0.1)
    a.add_bounds("u", "f", -2.0, 2.0)
    e = StageModel(
        "e", x=Layout([("q", 1), ("v", 1)]) if nx_next == 2 else Layout([("s", nx_next)])
    )
    e.add_cost("end", e.x, weight=1.0)
    return a, e


def test_stages_and_structure():
    a, e = models()
    a.add_constraint("h", a.X["v"] ** 2, -np.inf, 1.0, slack=SlackSpec(l1=1.0))
    prob = Problem("p1", [Phase(a, 3, 0.1)], e)
    assert prob.N == 3 and prob.group_names == ("a", "terminal")
    st = prob.stages
    assert [s.nx for s in st] == [2, 2, 2, 2] and [s.nu for s in st] == [1, 1, 1, 0]
    assert st[0].nbx == 2 and st[1].nbx == 0 and st[1].nbu == 1 and st[1].ns == 1
    assert prob.group("a") == (0, 3, a)
    funs = prob.functions()["a"]
    assert set(funs) == {"dyn_fun", "dyn_fun_jac", "y_fun", "y_fun_jac", "h_fun", "h_fun_jac",
                         "bnd_fun"}
    assert funs["dyn_fun_jac"].size_out(1) == (3, 2)  # (d phi / d[u; x])^T
    assert "dyn_fun" not in prob.functions()["e"]


def test_description_errors():
    a, e = models()
    with pytest.raises(ProblemError, match="empty phase"):
        Problem("p", [Phase(a, 0, 0.1)], e)
    with pytest.raises(ProblemError, match="needs at least one phase"):
        Problem("p", [], e)
    a2, e3 = models(nx_next=3)
    with pytest.raises(ProblemError, match="problem 'p'.*gives 2 states.*nx = 3"):
        Problem("p", [Phase(a2, 2, 0.1)], e3)
    with pytest.raises(ProblemError, match="must not have dynamics"):
        Problem("p", [Phase(a, 2, 0.1)], a)
    with pytest.raises(ProblemError, match="not unique"):
        Problem("p", [Phase(a, 2, 0.1), Phase(a, 2, 0.1)], e)
    with pytest.raises(ProblemError, match="double underscores"):
        Problem("bad__name", [Phase(a, 2, 0.1)], e)
    with pytest.raises(ProblemError, match="dt"):
        Problem("p", [Phase(a, 2, 0.0)], e)
    # a transition (different next size) must be a phase of exactly one stage
    t = StageModel("t", x=Layout([("q", 1), ("v", 1)]))
    with pytest.raises(ProblemError, match="dynamics has 1 elements"):
        t.set_dynamics(t.x[0] + t.x[1])  # a size change needs the target layout
    e1 = StageModel("e1", x=Layout([("s", 1)]))
    t.set_dynamics(t.x[0] + t.x[1], target=e1.x_layout)
    with pytest.raises(ProblemError, match="transition must be a phase of 1 stage"):
        Problem("p", [Phase(t, 2, 1.0)], e1)
    # declared target layout vs the next model's x layout
    t2 = StageModel("t2", x=Layout([("q", 1), ("v", 1)]))
    t2.set_dynamics(t2.x[0], target=Layout([("zz", 1)]))
    with pytest.raises(ProblemError, match="target layout"):
        Problem("p", [Phase(t2, 1, 1.0)], e1)


def test_layout_size_checks_at_build_time():
    a, _ = models()
    with pytest.raises(ProblemError, match="declared size 2, residual has 1"):
        a.add_cost("bad", a.X["q"], size=2)
    with pytest.raises(ProblemError, match="weight"):
        ResidualBlock("w", a.x, weight=[1.0, 2.0, 3.0])
    with pytest.raises(ProblemError, match="declared size 3"):
        ConstraintBlock("h", a.x, -1.0, 1.0, size=3)
    with pytest.raises(ProblemError, match="lower > upper"):
        ConstraintBlock("h", a.x, 1.0, -1.0)
    assert ConstraintBlock("h", a.x, -np.inf, np.inf).dim == 2  # inactive rows are allowed
    with pytest.raises(ProblemError, match="l1 > 0 or l2 > 0"):
        ConstraintBlock("h", a.x, -1.0, 1.0, slack=SlackSpec())
    with pytest.raises(ProblemError, match="dynamics has 1 elements"):
        a.set_dynamics(a.X["q"])
    with pytest.raises(ProblemError, match="x_sym has 3 elements"):
        StageModel("m", x=Layout([("q", 2)]), x_sym=ca.SX.sym("x", 3))
    with pytest.raises(ProblemError, match="added twice"):
        a.add_cost("q", a.X["q"])
    other = ca.SX.sym("other")
    b, e = models()
    b.add_cost("free", other)
    with pytest.raises(ProblemError, match="model 'a'.*only depend"):
        Problem("p", [Phase(b, 2, 0.1)], e).functions()


def test_problem_data_setters():
    a, e = models()
    prob = Problem("p2", [Phase(a, 3, 0.1)], e)
    d = prob.default_data()
    d.set_params("a", [[1.0], [2.0], [3.0]])
    np.testing.assert_array_equal(d.flat("p"), [1, 2, 3])
    d.set_params("a", {"k": 5.0}, stages=[1])
    np.testing.assert_array_equal(d.arrays["a"]["p"][:, 0], [1, 5, 3])
    d.set_weight("a", "f", 0.5, stages=[-1])
    assert d.weight_matrix(2)[1, 1] == 0.5 and d.weight_matrix(1)[1, 1] == 0.1
    d.set_x0([0.5, -0.5])
    np.testing.assert_array_equal(d.flat("lbx"), [0.5, -0.5])  # stage 0 only: x0
    for call, match in [
        (lambda: d.set_params("a", [np.nan]), "NaN"),
        (lambda: d.set_params("a", np.ones((2, 1))), "expected"),
        (lambda: d.set_params("zz", [1.0]), "no phase 'zz'"),
        (lambda: d.set_params("a", [1.0], stages=[5]), "out of range"),
        (lambda: d.set_x0([1.0, np.inf]), "non-finite"),
        (lambda: d.set_yref("a", "q", [1.0, 2.0]), "expected"),
    ]:
        with pytest.raises(SolverError, match=match):
            call()
    assert isinstance(SolverError("x"), CfmpcError)


def test_ipopt_reference_solves_a_transition_problem():
    a, _ = models()
    t = StageModel("t", x=a.x_layout)
    t.set_dynamics(t.X["q"] * 2.0, target=Layout([("s", 1)]))
    t.add_cost("v", t.X["v"], weight=1.0)
    b = StageModel("b", x=Layout([("s", 1)]), u=Layout([("g", 1)]))
    b.set_dynamics(b.x + 0.2 * b.u)
    b.add_cost("s", b.x - 1.0, weight=2.0)
    b.add_cost("g", b.u, weight=0.1)
    e = StageModel("e", x=b.x_layout)
    e.add_cost("s", e.x - 1.0, weight=2.0)
    prob = Problem("p3", [Phase(a, 3, 0.1), Phase(t, 1, 1.0), Phase(b, 2, 0.2)], e)
    res = solve_ipopt(prob, [0.0, 0.0], params={"a": [1.0]})
    assert res.success
    assert [x.size for x in res.x] == [2, 2, 2, 2, 1, 1, 1] and res.u[3].size == 0
    # dynamics hold, the transition maps 2 -> 1
    assert res.x[4][0] == pytest.approx(2.0 * res.x[3][0], abs=1e-8)
    assert np.all(np.abs(np.concatenate(res.u[:3])) <= 2.0 + 1e-9)


def test_constraint_kinds_are_detected_from_the_expressions():
    m = StageModel("k", x=Layout([("q", 2), ("v", 2)]), u=Layout([("f", 2)]),
                   p=Layout([("c", 2)]))
    q, v, f, c = m.X["q"], m.X["v"], m.U["f"], m.P["c"]
    boxes = {
        "bu": (f, "box_u", [0, 1]),
        "bx_offset": (c + q, "box_x", [0, 1]),  # offset c(p): the glue moves it to the bounds
        "bx_one": (v[1], "box_x", [3]),
    }
    for name, (expr, kind, elems) in boxes.items():
        block = m.add_constraint(name, expr, -1.0, 1.0)
        assert block.kind == kind and block.elements.tolist() == elems
    assert m.add_constraint("twice", q[0], -1.0, 1.0).kind == "linear"  # q[0] is a box already
    assert m.add_constraint("scaled", 2.0 * v[0], -1.0, 1.0).kind == "linear"
    assert m.add_constraint("mixed", v[0] + f[0], -1.0, 1.0).kind == "linear"
    assert m.add_constraint("param_lin", c[0] * v[0] + c[1], -1.0, 1.0).kind == "linear"
    assert m.add_constraint("nl", q[0] * v[0], -1.0, 1.0).kind == "nonlinear"
    assert m.kind_layout("linear").names == ("twice", "scaled", "mixed", "param_lin")
    np.testing.assert_array_equal(m.box_elements("x"), [0, 1, 3])
    with pytest.raises(ProblemError, match="symbols that are not this model"):
        m.add_constraint("foreign", ca.SX.sym("w"), -1.0, 1.0)
    # the offsets and the linear rows' C, D as the glue gets them
    m.set_dynamics(m.x)
    bnd = m.functions()["bnd_fun"]
    bx0, bu0, g0, C, D = (np.array(o) for o in bnd([2.0, 3.0]))
    np.testing.assert_allclose(bx0.ravel(), [2.0, 3.0, 0.0])
    np.testing.assert_allclose(bu0.ravel(), [0.0, 0.0])
    np.testing.assert_allclose(g0.ravel(), [0.0, 0.0, 0.0, 3.0])
    np.testing.assert_allclose(C, [[1, 0, 0, 0], [0, 0, 2, 0], [0, 0, 1, 0], [0, 0, 2, 0]])
    np.testing.assert_allclose(D, [[0, 0], [0, 0], [1, 0], [0, 0]])
    # "nonlinear" forms: the same constraints, all as h rows
    n = StageModel("n", x=Layout([("q", 2)]), forms="nonlinear")
    assert n.add_constraint("b", n.X["q"], -1.0, 1.0).kind == "nonlinear"
