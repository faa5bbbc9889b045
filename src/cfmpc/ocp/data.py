"""Run-time values of a problem: parameters, references, weights, bounds, slack weights.

:class:`ProblemData` keeps, per phase, one ``(n_stages, size)`` array per field in the phase
model's layouts (so a controller writes whole phases with one assignment) and assembles the
concatenated per-stage arrays the compiled solver consumes (:meth:`ProblemData.flat`).

Fields (:data:`FIELDS`): ``p``; ``yref`` and ``w`` (the diagonal of W; full blocks go through
:meth:`ProblemData.set_weight` with ``full=True``); the bounds of each constraint kind on the
constraint *expressions* — ``lbu/ubu`` (u boxes), ``lbx/ubx`` (x boxes), ``lg/ug`` (linear
rows), ``lh/uh`` (nonlinear rows) — where +-inf opens a side and both infinite makes a row
inactive; slack weights ``zl/zu`` (L1) and ``Zl/Zu`` (L2) in the model's slack layout.
Stage 0's x is fixed by :meth:`ProblemData.set_x0`; its x-box bounds are kept but unused.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from cfmpc.errors import SolverError
from cfmpc.ocp.blocks import KIND_FIELDS, KINDS
from cfmpc.ocp.layout import Layout
from cfmpc.ocp.model import StageModel
from cfmpc.ocp.problem import Problem

__all__ = ["FIELDS", "FLAT_FIELDS", "ProblemData"]

#: Per-phase fields, (n_stages, size) each.
FIELDS = ("p", "yref", "w", "lbu", "ubu", "lbx", "ubx", "lg", "ug", "lh", "uh",
          "zl", "zu", "Zl", "Zu")
#: Fields of :meth:`ProblemData.flat` (the solver's data fields; W is sent as its diagonal
#: ``w`` or as full blocks ``W``; ``x0``, stage 0's x boxes, alone: :meth:`ProblemData.set_x0`
#: marks only it changed, so a tick sends x0 without the other stages' x boxes).
FLAT_FIELDS = ("p", "yref", "w", "W", "lbu", "ubu", "lbx", "ubx", "lg", "ug", "lh", "uh",
               "zl", "zu", "Zl", "Zu", "x0")
_KIND_OF_FIELD = {f: k for k, pair in KIND_FIELDS.items() for f in pair}
_SLACK_FIELDS = ("zl", "zu", "Zl", "Zu")
#: fields whose stage 0 differs from its model's layout (x fixed by x0: no x boxes there)
_STAGE0_FIELDS = ("lbx", "ubx", *_SLACK_FIELDS)


def _field_layout(model: StageModel, field: str) -> Layout:
    if field == "p":
        return model.p_layout
    if field in ("yref", "w"):
        return model.y_layout
    if field in _SLACK_FIELDS:
        return model.slack_layout
    return model.kind_layout(_KIND_OF_FIELD[field])


def _stage_selection(n: int, stages: Any, pre: str) -> np.ndarray:
    if stages is None:
        return np.arange(n)
    sel = np.atleast_1d(np.asarray(stages)).reshape(-1)
    if sel.dtype == bool:
        if sel.size != n:
            raise SolverError(f"{pre}: boolean stage mask needs {n} entries, got {sel.size}")
        return np.flatnonzero(sel)
    if not np.issubdtype(sel.dtype, np.integer):
        raise SolverError(f"{pre}: stages must be integers")
    if sel.size and (sel.min() < -n or sel.max() >= n):
        raise SolverError(f"{pre}: stage index out of range 0..{n - 1}: {sel.tolist()}")
    return np.mod(sel, n)


def _rows(value: Any, m: int, count: int, pre: str, finite: bool = True) -> np.ndarray:
    """``value`` broadcast to (count, m): scalar, (m,), or (count, m)."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise SolverError(f"{pre}: not a numeric array") from None
    if arr.size == 1 and m > 0:
        arr = np.full((count, m), float(arr.reshape(-1)[0]))
    elif arr.ndim <= 1 and arr.size == m:
        arr = np.broadcast_to(arr.reshape(1, m), (count, m))
    elif arr.ndim == 2 and arr.shape == (count, m):
        pass
    else:
        raise SolverError(
            f"{pre}: expected a scalar, {m} values or a ({count}, {m}) array, got shape {arr.shape}"
        )
    if np.any(np.isnan(arr)):
        bad = np.argwhere(np.isnan(arr))[0]
        raise SolverError(f"{pre}: NaN at (stage {bad[0]}, element {bad[-1]})")
    if finite and not np.isfinite(arr).all():
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise SolverError(f"{pre}: non-finite value at (stage {bad[0]}, element {bad[-1]})")
    return arr


class ProblemData:
    """All run-time values of a problem (module docstring).

    ``arrays[group][field]`` is the (n_stages, size) array of a phase; ``x0`` the initial state.
    Setters address phases by name, blocks by layout name and optionally a subset of the
    phase's stages; every size is checked and SolverError names the problem, phase, field and
    block. ``dirty`` collects the changed fields (writers of ``arrays`` call :meth:`touch`).
    """

    def __init__(self, problem: Problem) -> None:
        self.problem = problem
        self.arrays: dict[str, dict[str, np.ndarray]] = {}
        self.full_w: dict[int, np.ndarray] = {}
        self._cat: dict[str, np.ndarray] = {}
        # fields whose stages all have the model's layout live in one flat buffer (the
        # solver's layout) with a (n_stages, size) view per phase: no copy when sent
        self._flat = {f: np.zeros(sum(problem.group(g)[1] * _field_layout(problem.group(g)[2],
                                                                           f).size
                                      for g in problem.group_names))
                      for f in FIELDS if f not in _STAGE0_FIELDS}
        offset = dict.fromkeys(self._flat, 0)
        for g in problem.group_names:
            _, n, m = problem.group(g)
            lo = {k: m.default_bounds(k) for k in KINDS}
            l1, l2 = m.default_slack_weights()
            defaults = {
                "p": np.zeros(m.np), "yref": m.default_yref(),
                "w": np.diag(m.default_weight()).copy(),
                "zl": l1, "zu": l1, "Zl": l2, "Zu": l2,
            }
            for k, (f_lo, f_up) in KIND_FIELDS.items():
                defaults[f_lo], defaults[f_up] = lo[k]
            self.arrays[g] = {}
            for f in FIELDS:
                rows = np.tile(np.asarray(defaults[f], float), (n, 1))
                if f in self._flat:
                    size = rows.size
                    view = self._flat[f][offset[f]:offset[f] + size].reshape(rows.shape)
                    view[:] = rows
                    offset[f] += size
                    rows = view
                self.arrays[g][f] = rows
            if not np.allclose(m.default_weight(), np.diag(defaults["w"])):
                start = problem.group(g)[0]
                for k in range(n):
                    self.full_w[start + k] = m.default_weight()
        st0 = problem.stages[0]
        self.x0 = np.zeros(st0.nx)
        self.x0_set = False  # a solve needs a measured x0 first
        # stage 0 leaves its x-box slacks out: the columns of the first model's slack layout
        # that stage 0 keeps
        m0 = st0.model
        keep = [m0.slack_layout.indices(c.name) for kind in KINDS for c in m0.blocks_of(kind)
                if c.slack is not None and kind != "box_x"]
        self._keep0 = np.sort(np.concatenate(keep + [np.zeros(0, dtype=int)])).astype(int)
        self.dirty: set[str] = set(FLAT_FIELDS) - {"W" if not self.full_w else "w"}

    def copy(self) -> ProblemData:
        """An independent copy (same problem)."""
        new = object.__new__(ProblemData)
        new.problem = self.problem
        new._flat = {f: a.copy() for f, a in self._flat.items()}
        new._cat = {}
        new.arrays = {}
        for g, d in self.arrays.items():
            new.arrays[g] = {}
            for f, a in d.items():
                if f in new._flat:  # the same view into the copied buffer
                    off = (a.__array_interface__["data"][0]
                           - self._flat[f].__array_interface__["data"][0]) // a.itemsize
                    new.arrays[g][f] = new._flat[f][off:off + a.size].reshape(a.shape)
                else:
                    new.arrays[g][f] = a.copy()
        new.full_w = {k: v.copy() for k, v in self.full_w.items()}
        new.x0 = self.x0.copy()
        new.x0_set = self.x0_set
        new._keep0 = self._keep0
        new.dirty = set(self.dirty)
        return new

    def touch(self, *fields: str) -> None:
        """Mark fields as changed (after writing ``arrays`` directly)."""
        self.dirty.update(fields)
        if "w" in fields and self.full_w:
            self.dirty.add("W")

    # ------------------------------------------------------------------ flat arrays
    def has_buffer(self, field: str) -> bool:
        """Whether :meth:`flat` returns the same array (the data's own buffer) on every call
        for ``field``, as a holder of its address needs."""
        return field == "x0" or field in self._flat

    def flat(self, field: str) -> np.ndarray:
        """The concatenated per-stage array of a solver field (module docstring); for the
        fields that have one, the buffer behind the phase arrays itself (do not resize); for
        lbx / ubx one buffer per field, refilled by each call; x0 the initial state itself."""
        groups = self.problem.group_names
        if field == "W":
            return self._flat_full_w()
        if field == "x0":
            return self.x0
        if field in self._flat:
            return self._flat[field]
        parts = [self.arrays[g][field] for g in groups]
        if field in ("lbx", "ubx"):
            # one buffer per field, refilled: the solver's send keeps its address
            pieces = [self.x0, parts[0][1:].ravel()] + [p.ravel() for p in parts[1:]]
            size = sum(a.size for a in pieces)
            buf = self._cat.get(field)
            if buf is None or buf.size != size:
                buf = self._cat[field] = np.empty(size)
            return np.concatenate(pieces, out=buf)
        if field in _SLACK_FIELDS:
            first = parts[0]
            return np.concatenate([first[0, self._keep0], first[1:].ravel()]
                                  + [p.ravel() for p in parts[1:]])
        raise AssertionError(field)  # every other field has a flat buffer

    def _flat_full_w(self) -> np.ndarray:
        out = []
        for st in self.problem.stages:
            W = self.full_w.get(st.index)
            if W is None:
                W = np.diag(self.stage("w", st.index))
            out.append(W.reshape(-1, order="F"))
        return np.concatenate(out) if out else np.zeros(0)

    def stage(self, field: str, i: int) -> np.ndarray:
        """View of stage i's row of a per-phase field (model layout)."""
        st = self.problem.stages[i]
        start, _, _ = self.problem.group(st.group)
        return self.arrays[st.group][field][i - start]

    def weight_matrix(self, i: int) -> np.ndarray:
        """The full W of stage i."""
        W = self.full_w.get(i)
        return W.copy() if W is not None else np.diag(self.stage("w", i))

    # ------------------------------------------------------------------ helpers
    def _pre(self, group: str, what: str) -> str:
        return f"problem '{self.problem.name}', phase '{group}', {what}"

    def _targets(self, group: str, stages: Any, what: str) -> tuple[np.ndarray, StageModel, str]:
        _, n, model = self.problem.group(group)
        pre = self._pre(group, what)
        return _stage_selection(n, stages, pre), model, pre

    @staticmethod
    def _block(lay: Layout, block: str | None, pre: str) -> slice:
        if block is None:
            return slice(0, lay.size)
        if block not in lay:
            raise SolverError(
                f"{pre}: no block '{block}' in layout '{lay.name}' (blocks: {list(lay)})"
            )
        return lay.slice(block)

    # ------------------------------------------------------------------ setters
    def set_x0(self, x0: Any) -> None:
        """Initial state (fixes x at stage 0); must be finite."""
        st = self.problem.stages[0]
        arr = np.asarray(x0, dtype=float).reshape(-1)
        if arr.size != st.nx:
            raise SolverError(
                f"problem '{self.problem.name}', field 'x0': expected {st.nx} values "
                f"(layout '{st.model.x_layout.name}'), got {arr.size}"
            )
        if not np.isfinite(arr).all():
            bad = int(np.flatnonzero(~np.isfinite(arr))[0])
            raise SolverError(
                f"problem '{self.problem.name}', field 'x0': non-finite value at element {bad}"
            )
        self.x0[:] = arr
        self.x0_set = True
        self.dirty.add("x0")

    def set_params(self, group: str | Mapping[str, Any], values: Any = None,
                   stages: Any = None) -> None:
        """Parameters of a phase: (np,) for all stages, (n, np) per stage, or a mapping
        {block: (size,) | (n, size)} that updates only those blocks of the p layout; or
        ``set_params({phase: values, ...})`` for several phases. Checked completely before
        anything is changed; non-finite values raise."""
        if isinstance(group, Mapping):
            if values is not None or stages is not None:
                raise SolverError(
                    f"problem '{self.problem.name}': set_params(dict) takes no values/stages"
                )
            self.apply([u for g, v in group.items() for u in self.prepare_params(g, v)])
        else:
            self.apply(self.prepare_params(group, values, stages))

    def prepare_params(
        self, group: str, values: Any, stages: Any = None
    ) -> list[tuple[str, str, np.ndarray, slice, np.ndarray]]:
        """Checked (group, field, stages, columns, rows) updates of :meth:`set_params`."""
        sel, model, pre = self._targets(group, stages, "field 'p'")
        lay = model.p_layout
        out = []
        if isinstance(values, Mapping):
            for block, val in values.items():
                if block not in lay:
                    raise SolverError(f"{pre}: no parameter block '{block}' (blocks: {list(lay)})")
                sl = lay.slice(block)
                out.append((group, "p", sel, sl,
                            _rows(val, sl.stop - sl.start, sel.size, f"{pre}, block '{block}'")))
        else:
            out.append((group, "p", sel, slice(0, lay.size), _rows(values, lay.size, sel.size,
                                                                    pre)))
        return out

    def apply(self, updates: list[tuple[str, str, np.ndarray, slice, np.ndarray]]) -> None:
        """Write prepared updates and mark their fields dirty."""
        for group, field, sel, sl, rows in updates:
            self.arrays[group][field][sel, sl] = rows
            self.dirty.add(field)

    def set_yref(self, group: str, term: str | None, value: Any, stages: Any = None) -> None:
        """Reference of one cost term (or of the whole y when term is None)."""
        sel, model, pre = self._targets(group, stages, f"field 'yref', term '{term}'")
        sl = self._block(model.y_layout, term, pre)
        self.arrays[group]["yref"][sel, sl] = _rows(value, sl.stop - sl.start, sel.size, pre)
        self.dirty.add("yref")

    def set_weight(
        self, group: str, term: str | None, value: Any, stages: Any = None, *, full: bool = False
    ) -> None:
        """Weight of one cost term (or of all of y when term is None). By default ``value`` is
        the diagonal: a scalar, (m,) or (n, m) per stage; zero switches the term off. With
        ``full=True`` it is a symmetric positive semi-definite (m, m) block or (n, m, m)."""
        sel, model, pre = self._targets(group, stages, f"field 'W', term '{term}'")
        sl = self._block(model.y_layout, term, pre)
        m = sl.stop - sl.start
        start = self.problem.group(group)[0]
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise SolverError(f"{pre}: not a numeric array") from None
        if not full:
            diag = _rows(arr, m, sel.size, pre)
            if np.any(diag < 0):
                raise SolverError(f"{pre}: diagonal weights must be >= 0")
            self.arrays[group]["w"][sel, sl] = diag
            for j, k in enumerate(sel):
                W = self.full_w.get(start + int(k))
                if W is not None:
                    W[sl, :] = 0.0
                    W[:, sl] = 0.0
                    W[sl, sl] = np.diag(diag[j])
            self.touch("w")
            return
        if arr.shape == (m, m):
            arr = np.broadcast_to(arr, (sel.size, m, m))
        if arr.shape != (sel.size, m, m):
            raise SolverError(
                f"{pre}: full weight must be ({m}, {m}) or ({sel.size}, {m}, {m}), got {arr.shape}"
            )
        if not np.isfinite(arr).all() or not np.allclose(arr, np.swapaxes(arr, 1, 2)):
            raise SolverError(f"{pre}: weight matrix must be finite and symmetric")
        if m and np.linalg.eigvalsh(arr).min() < -1e-12 * max(1.0, float(np.abs(arr).max())):
            raise SolverError(f"{pre}: weight matrix must be positive semi-definite")
        for j, k in enumerate(sel):
            i = start + int(k)
            W = self.full_w.setdefault(i, np.diag(self.arrays[group]["w"][k]))
            W[sl, :] = 0.0
            W[:, sl] = 0.0
            W[sl, sl] = arr[j]
            self.arrays[group]["w"][k, sl] = np.diag(arr[j])
        self.dirty.update(("W", "w"))

    def set_constraint_bounds(
        self, group: str, block: str, lower: Any = None, upper: Any = None, stages: Any = None
    ) -> None:
        """Bounds of a constraint block on its expression (+-inf opens a side, both sides
        infinite make the rows inactive; equality: lower == upper). Checked completely
        before anything is changed."""
        sel, model, pre = self._targets(group, stages, f"constraint block '{block}'")
        names = [c.name for c in model.constraints]
        if block not in names:
            raise SolverError(f"{pre}: no constraint block '{block}' (blocks: {names})")
        c = model.constraint(block)
        f_lo, f_up = KIND_FIELDS[c.kind]
        sl = model.kind_layout(c.kind).slice(block)
        m = sl.stop - sl.start
        lo = self.arrays[group][f_lo][sel, sl]
        up = self.arrays[group][f_up][sel, sl]
        if lower is not None:
            lo = _rows(lower, m, sel.size, f"{pre}, lower", finite=False)
        if upper is not None:
            up = _rows(upper, m, sel.size, f"{pre}, upper", finite=False)
        bad = lo > up
        if np.any(bad):
            k = int(np.argwhere(bad)[0][0])
            raise SolverError(f"{pre}: stage {sel[k]}: lower > upper")
        self.arrays[group][f_lo][sel, sl] = lo
        self.arrays[group][f_up][sel, sl] = up
        self.dirty.update((f_lo, f_up))

    #: the name of :meth:`set_constraint_bounds` for nonlinear rows, kept for callers
    set_h_bounds = set_constraint_bounds

    def set_bounds(self, group: str, var: str, block: str, lower: Any = None, upper: Any = None,
                   stages: Any = None) -> None:
        """Bounds of the box block ``<var>_<block>`` made by ``StageModel.add_bounds``."""
        if var not in ("x", "u"):
            raise SolverError(self._pre(group, f"bounds: var must be 'x' or 'u', got {var!r}"))
        self.set_constraint_bounds(group, f"{var}_{block}", lower, upper, stages)

    def set_slack_weights(
        self, group: str, block: str, l1: Any = None, l2: Any = None, stages: Any = None
    ) -> None:
        """L1 / L2 slack penalties of a softened constraint block (both sides)."""
        sel, model, pre = self._targets(group, stages, f"slacks of constraint block '{block}'")
        lay = model.slack_layout
        if block not in lay:
            raise SolverError(f"{pre}: block is not softened (give it a SlackSpec)")
        sl = lay.slice(block)
        todo = []
        for names, val in ((("zl", "zu"), l1), (("Zl", "Zu"), l2)):
            if val is None:
                continue
            rows = _rows(val, sl.stop - sl.start, sel.size, f"{pre}, slack weights")
            if np.any(rows < 0):
                raise SolverError(f"{pre}: slack weights must be >= 0")
            todo.append((names, rows))
        for names, rows in todo:
            for name in names:
                self.arrays[group][name][sel, sl] = rows
                self.dirty.add(name)
