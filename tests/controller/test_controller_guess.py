"""The warm start's re-expression around a new linearization point: the compiled function
equals cfmpc.lie.rechart (tested against Pinocchio) stage by stage, and keeps what does not
depend on the chart."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from cfmpc.controller.guess import rechart_function
from cfmpc.lie import rechart
from cfmpc.solver.compiled import CompiledFunction


def _q(rng, nj):
    quat = pin.Quaternion(pin.exp3(rng.uniform(-1.0, 1.0, 3))).coeffs()
    return np.concatenate([rng.normal(size=3), quat, rng.uniform(-1, 1, nj)])


def test_rechart_function_equals_lie_rechart(tmp_path):
    nj, nv = 4, 10
    # two "WB" stages [dq (nv), v (nv)], then an "SRB" stage [dq_base 6, v_base 6, feet 6]
    sizes = [2 * nv, 2 * nv, 18]
    offs = np.cumsum([0] + sizes)
    f = CompiledFunction(*rechart_function(int(offs[-1]), 7 + nj, [int(o) for o in offs[:-1]],
                                           [int(offs[0]) + 6, int(offs[1]) + 6]), tmp_path)
    rng = np.random.default_rng(3)
    for trial in range(5):
        q_old, q_new = _q(rng, nj), _q(rng, nj)
        if trial == 0:
            q_new = q_old.copy()  # the same chart: nothing moves
        x = rng.normal(size=offs[-1]) * 0.5
        for o in offs[:-1]:  # rotations from 0 (the log at the identity) to 2.5 rad
            x[o + 3:o + 6] *= (0.0, 1e-9, 1e-3, 1.0, 5.0)[trial]
        (out,) = f(x, q_old, q_new)
        for s, o in enumerate(offs[:-1]):
            width = nv if s < 2 else 6
            want = rechart(q_old, q_new, x[o:o + width])[0] if s < 2 else \
                rechart(q_old[:7], q_new[:7], x[o:o + 6])[0]
            np.testing.assert_allclose(out[o:o + width], want, atol=1e-12)
            np.testing.assert_array_equal(out[o + width:offs[s + 1]], x[o + width:offs[s + 1]])
        if trial == 0:
            np.testing.assert_allclose(out, x, atol=1e-14)
