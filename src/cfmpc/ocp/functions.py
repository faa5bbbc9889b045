"""A stage model's CasADi functions in acados' calling convention (:func:`stage_functions`)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca

from cfmpc.errors import ProblemError

if TYPE_CHECKING:
    from cfmpc.ocp.model import StageModel

__all__ = ["stage_functions"]


def stage_functions(model: StageModel, prefix: str = "", cost_form: str = "nls"
                    ) -> dict[str, ca.Function]:
    """CasADi functions in acados' calling convention (p is the last input, z is empty).

    dyn_fun (x,u,p)->phi; dyn_fun_jac (x,u,p)->(phi, (dphi/d[u;x])^T);
    y_fun (x,u,z,p)->y; y_fun_jac (x,u,z,p)->(y, (dy/d[u;x])^T, dy/dz);
    h_fun (x,u,z,p)->h; h_fun_jac (x,u,z,p)->(h, (dh/d[u;x])^T, (dh/dz)^T) (nonlinear rows);
    bnd_fun (p)->(bx0, bu0, g0, C, D): the offsets of the x / u box expressions and of the
    linear rows at x = 0, u = 0, and the linear rows' dense C (ng x nx), D (ng x nu).
    dyn_* are omitted without dynamics (terminal), h_* without nonlinear rows; y_* and
    bnd_fun always exist.

    cost_form "external" (acados' EXTERNAL cost; the same cost, gradient and Gauss-Newton
    Hessian as "nls", the Hessian J^T diag(w) J built with J's sparsity): every function
    but bnd_fun takes pe = [p; yref; w] (np + 2 ny) in place of p, and the y_* slots hold
    y_fun (x,u,z,pe)->f = 0.5 sum w (y - yref)^2 and y_fun_jac (x,u,z,pe)->(f,
    df/d[u;x], J^T diag(w) J, d2f/dz2, d2f/dz d[u;x]), acados' ext_cost_fun and
    ext_cost_fun_jac_hess. The Hessian output is its lower triangle only (acados zeroes
    the rest): HPIPM and both projections read the lower triangle of the QP's Hessian
    blocks (acados' PROJECT mirrors it first), and the upper one was ~30 % of the WB
    cost function's code.
    """
    if cost_form not in ("nls", "external"):
        raise ProblemError(f"model '{model.name}': cost_form must be 'nls' or 'external', "
                           f"got {cost_form!r}")
    x, u, p = model.x, model.u, model.p
    z = ca.SX(0, 1)
    ux = ca.vertcat(u, x)
    name = prefix + model.name
    out: dict[str, ca.Function] = {}
    ny = model.y_layout.size
    if cost_form == "external":
        pe = ca.SX.sym("pe", model.np + 2 * ny)
        p_of_pe = pe[: model.np]
    else:
        pe = p

    def make(kind: str, inputs: list, names: list[str], outputs: list, onames: list[str]):
        fname = f"{name}_{kind}"
        try:
            out[kind] = ca.Function(fname, inputs, outputs, names, onames)
        except RuntimeError as exc:
            msg = str(exc).splitlines()[-1] if str(exc) else repr(exc)
            raise ProblemError(
                f"model '{model.name}': cannot build {kind} ({msg}); expressions may only "
                "depend on this model's x, u and p"
            ) from None

    def in_pe(exprs: list) -> list:
        """The expressions of p rewritten in pe (external cost form)."""
        if pe is p:
            return exprs
        return ca.substitute(exprs, [p], [p_of_pe])

    if model.dynamics is not None:
        phi = model.dynamics
        jac_t = ca.jacobian(phi, ux).T
        phi, jac_t = in_pe([phi, jac_t])
        make("dyn_fun", [x, u, pe], ["x", "u", "p"], [phi], ["phi"])
        make("dyn_fun_jac", [x, u, pe], ["x", "u", "p"], [phi, jac_t], ["phi", "jac_ux_t"])
    # always present: acados' cost modules evaluate them even for ny = 0
    y = model.y_expr()
    if cost_form == "nls":
        make("y_fun", [x, u, z, p], ["x", "u", "z", "p"], [y], ["y"])
        make(
            "y_fun_jac",
            [x, u, z, p],
            ["x", "u", "z", "p"],
            [y, ca.jacobian(y, ux).T, ca.jacobian(y, z)],
            ["y", "jac_ux_t", "jac_z"],
        )
    else:
        jac = ca.jacobian(y, ux)
        y, jac = in_pe([y, jac])
        yref, w = pe[model.np:model.np + ny], pe[model.np + ny:]
        r = y - yref
        f = 0.5 * ca.sum1(w * r * r) if ny else ca.SX(1, 1)
        grad = ca.mtimes(jac.T, w * r) if ny else ca.SX(ux.numel(), 1)
        # J^T diag(w) J, with the sparsity of J (rows scaled, then one sparse product);
        # its lower triangle (the docstring)
        hess = (ca.tril(ca.mtimes(jac.T, ca.mtimes(ca.diag(w), jac))) if ny
                else ca.SX(ux.numel(), ux.numel()))
        make("y_fun", [x, u, z, pe], ["x", "u", "z", "p"], [f], ["f"])
        make(
            "y_fun_jac",
            [x, u, z, pe],
            ["x", "u", "z", "p"],
            [f, grad, hess, ca.SX(0, 0), ca.SX(0, ux.numel())],
            ["f", "grad_ux", "hess_ux", "hess_z", "hess_z_ux"],
        )
    if model.blocks_of("nonlinear"):
        h = model.kind_expr("nonlinear")
        h, h_jac_t = in_pe([h, ca.jacobian(h, ux).T])
        make("h_fun", [x, u, z, pe], ["x", "u", "z", "p"], [h], ["h"])
        make(
            "h_fun_jac",
            [x, u, z, pe],
            ["x", "u", "z", "p"],
            [h, h_jac_t, ca.jacobian(h, z).T],
            ["h", "jac_ux_t", "jac_z_t"],
        )
    def at_zero(e: Any) -> Any:
        if not e.numel():
            return e
        return ca.substitute([e], [x, u], [ca.SX.zeros(x.shape), ca.SX.zeros(u.shape)])[0]

    g = model.kind_expr("linear")
    outs = [ca.densify(e) for e in (at_zero(model.kind_expr("box_x")),
                                      at_zero(model.kind_expr("box_u")), at_zero(g),
                                      ca.jacobian(g, x), ca.jacobian(g, u))]
    make("bnd_fun", [p], ["p"], outs, ["bx0", "bu0", "g0", "C", "D"])
    return out
