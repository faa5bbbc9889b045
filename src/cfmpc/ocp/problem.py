"""Multi-phase optimal-control problems: phases of stage models and a terminal stage.

``Problem(name, phases=[Phase(wb, 5, 0.02), Phase(transition, 1, 1.0), Phase(srb, 5, 0.1)],
terminal=srb_terminal)`` is the shooting grid of acados: stages 0 .. N-1 come from the phases
in order (each with its model's x, u, p and dynamics to the next stage), stage N is the
terminal model (cost and constraints on x only). The initial state x0 fixes all of x at stage
0, so the x-box constraint blocks are not applied there (their bounds are kept but unused).

Stage cost: ``0.5 * (y - yref)^T W (y - yref)`` + slack penalties ``l1*s + 0.5*l2*s^2``
(acados' NONLINEAR_LS convention). Run-time values live in :class:`~cfmpc.ocp.data.ProblemData`;
:func:`cfmpc.ocp.solve_ipopt` solves the same NLP with IPOPT as a reference.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from cfmpc.errors import ProblemError, SolverError
from cfmpc.ocp.blocks import KINDS
from cfmpc.ocp.model import StageModel

if TYPE_CHECKING:
    from cfmpc.ocp.data import ProblemData

__all__ = ["Phase", "Problem", "StageInfo"]


@dataclass(frozen=True)
class Phase:
    """``n_stages`` consecutive shooting stages of one model with time step ``dt`` (s).

    dt is acados' ``Ts`` of these stages (it scales the Levenberg-Marquardt term); the
    discretisation itself is whatever the model's dynamics expression does. name defaults to
    the model's name and must be unique within a problem.
    """

    model: StageModel
    n_stages: int
    dt: float
    name: str | None = None

    @property
    def label(self) -> str:
        """The phase's name (``name`` or the model's name)."""
        return self.name or self.model.name


@dataclass(frozen=True)
class StageInfo:
    """Sizes and structure of one shooting stage (global index ``index``).

    nbx / idxbx: bounded x elements (stage 0: all of x, fixed by x0; else the model's x boxes);
    nbu / idxbu: the model's u boxes; ng: linear rows; nh: nonlinear rows; nsbu, nsbx, nsg,
    nsh: softened rows of each kind, idxs*: their positions within that kind's rows (acados'
    idxsbu / idxsbx / idxsg / idxsh); ns: all slacks.
    """

    index: int
    group: str
    k: int
    model: StageModel
    dt: float
    nx: int
    nu: int
    np: int
    ny: int
    ng: int
    nh: int
    idxbx: np.ndarray
    idxbu: np.ndarray
    idxsbu: np.ndarray
    idxsbx: np.ndarray
    idxsg: np.ndarray
    idxsh: np.ndarray
    terminal: bool

    @property
    def nbx(self) -> int:
        """Number of bounded state elements."""
        return int(self.idxbx.size)

    @property
    def nbu(self) -> int:
        """Number of bounded input elements."""
        return int(self.idxbu.size)

    @property
    def ns(self) -> int:
        """Number of slacks (each softened row has one per side)."""
        return int(self.idxsbu.size + self.idxsbx.size + self.idxsg.size + self.idxsh.size)

    @property
    def applies_x_boxes(self) -> bool:
        """False at stage 0, where x0 fixes x and the model's x boxes are left out."""
        return self.index != 0


_SYMBOL_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*$")


def _check_name(name: Any, what: str, strict: bool = False) -> str:
    if not isinstance(name, str) or not name.isidentifier():
        raise ProblemError(f"{what} name {name!r} is not an identifier")
    if strict and not _SYMBOL_NAME.match(name):
        raise ProblemError(
            f"{what} name {name!r} must start with a letter and have no leading, trailing or "
            "double underscores (it becomes part of C symbol names)"
        )
    return name


class Problem:
    """A multi-phase OCP: phases in order, then a terminal stage model (no input, no dynamics).

    The constructor checks the description and raises ProblemError naming the problem, the
    phase and the field at fault (empty phase, dynamics size vs. the next stage's state,
    transition target layout, terminal with an input or dynamics, duplicate names, ...).
    """

    def __init__(
        self,
        name: str,
        phases: Sequence[Phase],
        terminal: StageModel,
        *,
        terminal_name: str = "terminal",
    ) -> None:
        self.name = _check_name(name, "problem", strict=True)
        pre = f"problem '{name}'"
        if not isinstance(phases, Sequence) or not phases:
            raise ProblemError(f"{pre}: needs at least one phase")
        for i, ph in enumerate(phases):
            if not isinstance(ph, Phase):
                raise ProblemError(f"{pre}: phases[{i}] is not a Phase")
        if not isinstance(terminal, StageModel):
            raise ProblemError(f"{pre}: terminal must be a StageModel")
        self.phases: tuple[Phase, ...] = tuple(phases)
        self.terminal = terminal
        self.terminal_name = _check_name(terminal_name, f"{pre}: terminal")

        groups = [ph.label for ph in self.phases] + [self.terminal_name]
        for g in groups:
            _check_name(g, f"{pre}: phase")
        dup = sorted({g for g in groups if groups.count(g) > 1})
        if dup:
            raise ProblemError(f"{pre}: phase names {dup} are not unique (set Phase.name)")
        models: dict[str, StageModel] = {}
        for m in [ph.model for ph in self.phases] + [terminal]:
            _check_name(m.name, f"{pre}: stage model", strict=True)
            if m.name in models and models[m.name] is not m:
                raise ProblemError(f"{pre}: two different stage models are named '{m.name}'")
            models[m.name] = m
        self.models: dict[str, StageModel] = models
        self._check_phases(pre)

        self.stages: tuple[StageInfo, ...] = tuple(self._make_stages())
        self.N: int = len(self.stages) - 1
        self._groups: dict[str, tuple[int, int, StageModel]] = {}
        start = 0
        for ph in self.phases:
            self._groups[ph.label] = (start, ph.n_stages, ph.model)
            start += ph.n_stages
        self._groups[self.terminal_name] = (start, 1, terminal)
        self._functions: dict[str, dict[str, dict[str, ca.Function]]] = {}
        self._ipopt_cache: dict[Any, Any] = {}

    def _check_phases(self, pre: str) -> None:
        for i, ph in enumerate(self.phases):
            where = f"{pre}, phase '{ph.label}'"
            if isinstance(ph.n_stages, bool) or not isinstance(ph.n_stages, (int, np.integer)):
                raise ProblemError(f"{where}: n_stages must be an integer")
            if ph.n_stages < 1:
                raise ProblemError(f"{where}: empty phase (n_stages = {ph.n_stages})")
            if not (np.isfinite(ph.dt) and ph.dt > 0):
                raise ProblemError(f"{where}: dt must be finite and > 0, got {ph.dt}")
            if ph.model.dynamics is None:
                raise ProblemError(f"{where}: model '{ph.model.name}' has no dynamics")
            nxt = self.phases[i + 1].model if i + 1 < len(self.phases) else self.terminal
            if ph.n_stages > 1 and ph.model.dynamics.numel() != ph.model.nx:
                raise ProblemError(
                    f"{where}: dynamics of '{ph.model.name}' maps to {ph.model.dynamics.numel()} "
                    f"states but the phase has {ph.n_stages} stages of nx = {ph.model.nx} "
                    "(a transition must be a phase of 1 stage)"
                )
            n_out = ph.model.dynamics.numel()
            if n_out != nxt.nx:
                raise ProblemError(
                    f"{where}: dynamics of '{ph.model.name}' gives {n_out} states, the next stage "
                    f"('{nxt.name}') has nx = {nxt.nx}"
                )
            target = ph.model.dynamics_target
            if target is not None and target != nxt.x_layout:
                raise ProblemError(
                    f"{where}: dynamics target layout {target!r} differs from the next model's "
                    f"x layout {nxt.x_layout!r}"
                )
        if self.terminal.dynamics is not None:
            raise ProblemError(
                f"{pre}: terminal model '{self.terminal.name}' must not have dynamics"
            )
        if self.terminal.nu != 0:
            raise ProblemError(f"{pre}: terminal model '{self.terminal.name}' must have no input u")

    def _make_stages(self) -> list[StageInfo]:
        out: list[StageInfo] = []
        idx = 0
        groups = [(ph.label, ph.model, ph.n_stages, float(ph.dt), False) for ph in self.phases]
        groups.append((self.terminal_name, self.terminal, 1, 1.0, True))
        for label, m, n, dt, term in groups:
            soft = {k: m.soft_rows(k) for k in KINDS}
            for k in range(n):
                first = idx == 0
                out.append(
                    StageInfo(
                        index=idx, group=label, k=k, model=m, dt=dt, nx=m.nx, nu=m.nu,
                        np=m.np, ny=m.y_layout.size, ng=m.g_layout.size, nh=m.h_layout.size,
                        idxbx=np.arange(m.nx, dtype=int) if first else m.box_elements("x"),
                        idxbu=m.box_elements("u"),
                        idxsbu=soft["box_u"],
                        idxsbx=np.zeros(0, dtype=int) if first else soft["box_x"],
                        idxsg=soft["linear"], idxsh=soft["nonlinear"], terminal=term,
                    )
                )
                idx += 1
        return out

    # ------------------------------------------------------------------ queries
    @property
    def group_names(self) -> tuple[str, ...]:
        """Phase names in order, then the terminal's name."""
        return tuple(self._groups)

    def group(self, name: str) -> tuple[int, int, StageModel]:
        """(first global stage index, number of stages, model) of a phase or the terminal."""
        try:
            return self._groups[name]
        except KeyError:
            raise SolverError(
                f"problem '{self.name}': no phase '{name}' (phases: {list(self._groups)})"
            ) from None

    def functions(self, cost_form: str = "nls") -> dict[str, dict[str, ca.Function]]:
        """acados-convention CasADi functions per model name (built once per cost form,
        cached); cost_form: see :meth:`StageModel.functions`."""
        cached = self._functions.get(cost_form)
        if cached is None:
            cached = self._functions[cost_form] = {
                n: m.functions(prefix=f"{self.name}_", cost_form=cost_form)
                for n, m in self.models.items()
            }
        return cached

    def default_data(self) -> ProblemData:
        """Run-time data filled with the models' defaults."""
        from cfmpc.ocp.data import ProblemData

        return ProblemData(self)

    def __repr__(self) -> str:
        parts = ", ".join(f"{ph.label}x{ph.n_stages}" for ph in self.phases)
        return f"Problem({self.name}: {parts}, {self.terminal_name}; N={self.N})"
