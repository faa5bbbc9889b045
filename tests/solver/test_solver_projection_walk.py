"""The glue's projection regularization equals acados' PROJECT on the QPs of a recorded walk:
from the same iterate, both give every stage the same regularized Hessian."""

from __future__ import annotations

import numpy as np

from cfmpc.config import load_config
from cfmpc.controller import Controller


def test_cfmpc_projection_gives_acados_project_hessians(heron_walk):
    robot, log = heron_walk
    # the QP of one SQP iteration from the same iterate, without an LM term (which alone lifts
    # the spectrum above eps on many blocks)
    one = {"solver.max_iter": 1, "solver.adaptive_lm": False, "solver.levenberg_marquardt": 0.0}
    ours, ref = (Controller(robot, load_config().replace_dotted({**one, "solver.projection": p}))
                 for p in ("cfmpc", "acados"))
    assert ours.solver.options.driven and ref.solver.options.regularization == "PROJECT"
    eps = ours.cfg.solver.reg_epsilon
    lifted = 0.0
    for t, q, v in zip(log.t[::5], log.q[::5], log.v[::5], strict=True):
        for c in (ours, ref):
            c.reset(float(t), q, v)
        a, b = ours.step(float(t), q, v), ref.step(float(t), q, v)
        assert a.sqp_iter == b.sqp_iter == 1
        for i in range(ours.problem.N + 1):
            Ha, Hb = ours.solver.qp_hessian(i), ref.solver.qp_hessian(i)
            scale = max(1.0, np.max(np.abs(Hb)))
            np.testing.assert_allclose(Ha, Hb, rtol=0, atol=1e-10 * scale)
            assert np.linalg.eigvalsh(Ha).min() >= eps * (1 - 1e-6)
        lifted += ours.solver._stats[ours.solver._tab["stats"]["reg_lifted"]]
    assert lifted > 0  # eigenvalues were lifted: the blocks are only semi-definite
