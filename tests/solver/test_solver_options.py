"""SolverOptions checks every field on construction and names the field at fault."""

import pytest

from cfmpc.configlib import FieldValueError
from cfmpc.solver import SolverOptions


@pytest.mark.parametrize(
    ("changes", "field", "text"),
    [
        ({"nlp_solver": "IPOPT"}, "nlp_solver", "must be one of"),
        ({"max_iter": 2.5}, "max_iter", "expected an integer"),
        ({"max_iter": True}, "max_iter", "expected an integer"),
        ({"warm_start": 1}, "warm_start", "expected a boolean"),
        ({"qp_mu0": float("nan")}, "qp_mu0", "finite"),
        ({"qp_mu0": "10"}, "qp_mu0", "expected a number"),
        ({"qp_tol_max": 0.0}, "qp_tol_max", "must be > 0"),
        ({"levenberg_marquardt": -1.0}, "levenberg_marquardt", "must be >= 0"),
        ({"adaptive_lm_lam": 1.0}, "adaptive_lm_lam", "must be > 1"),
        ({"max_iter": 0}, "max_iter", "1..1000"),
        ({"qp_warm_start": 3}, "qp_warm_start", "0, 1 or 2"),
        ({"first_qp_warm_start": -1}, "first_qp_warm_start", "0, 1 or 2"),
        ({"qp_iter_max": 0}, "qp_iter_max", "1..10000"),
        ({"globalization": "merit_backtracking"}, "adaptive_lm", "fixed_step"),
        ({"globalization": "merit_backtracking", "adaptive_lm": False, "qp_tol_strategy": "FIXED",
          "projection": "acados", "mask_open_bounds": False}, "qp_warm_start_floor_sqp",
         "fixed_step"),
        ({"globalization": "merit_backtracking", "adaptive_lm": False, "qp_tol_strategy": "FIXED",
          "projection": "acados", "mask_open_bounds": False, "qp_warm_start_floor": 0.2,
          "qp_warm_start_floor_sqp": 0.1}, "qp_warm_start_floor", "fixed_step"),
        ({"qp_warm_start_floor": 0.0}, "qp_warm_start_floor", r"\(0, 1\]"),
        ({"qp_warm_start_floor_sqp": 2.0}, "qp_warm_start_floor_sqp", r"\(0, 1\]"),
        ({"qp_warm_start_floor_sqp": float("nan")}, "qp_warm_start_floor_sqp", "finite"),
        ({"hpipm_mode": "SPEED_ABS"}, "qp_warm_start_floor_sqp", "SPEED_ABS"),
        ({"hpipm_mode": "SPEED_ABS", "qp_warm_start_floor_sqp": 0.1,
          "qp_warm_start_floor": 0.01}, "qp_warm_start_floor", "SPEED_ABS"),
    ],
)
def test_bad_option_names_its_field(changes, field, text):
    with pytest.raises(FieldValueError, match=text) as info:
        SolverOptions(**changes)
    assert info.value.field == field
    assert isinstance(info.value, ValueError)


def test_good_options_and_replace():
    opts = SolverOptions(qp_mu0=1, max_iter=5)
    assert opts.replace(max_iter=2).max_iter == 2
    with pytest.raises(ValueError, match="unknown option"):
        opts.replace(max_iters=2)
    assert SolverOptions.from_dict({"hpipm_mode": "SPEED"}).hpipm_mode == "SPEED"
    ok = SolverOptions(globalization="merit_backtracking", adaptive_lm=False,
                       qp_tol_strategy="FIXED", projection="acados", mask_open_bounds=False,
                       qp_warm_start_floor_sqp=0.1)
    assert not ok.driven
