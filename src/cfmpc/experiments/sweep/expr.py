"""Small arithmetic expressions over sweep values, for derived keys and point conditions.

An expression is Python syntax restricted to numbers, names, ``+ - * / ** %``, comparisons,
``and`` / ``or`` / ``not``, parentheses and the functions ``min``, ``max``, ``abs``, ``round``
(to an int) and ``sqrt``.
A name is a dotted config key (``horizon.dt_wb``) or a sweep variable (an identifier without a
dot, e.g. ``T``)::

    e = parse_expr("(T - horizon.n*horizon.alpha*horizon.dt_wb) / (horizon.n*(1-horizon.alpha))")
    e.names                                   # ('T', 'horizon.n', 'horizon.alpha', 'horizon.dt_wb')
    e.evaluate({"T": 0.6, "horizon.n": 10, "horizon.alpha": 0.5, "horizon.dt_wb": 0.02})  # 0.1

Nothing is ever passed to ``eval``: the syntax tree is walked node by node.
"""

from __future__ import annotations

import ast
import dataclasses
import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

from cfmpc.errors import CfmpcError, ConfigError

__all__ = ["Expr", "EvaluationError", "parse_expr"]

_BINARY: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add,
    ast.Sub: operator.sub,
    ast.Mult: operator.mul,
    ast.Div: operator.truediv,
    ast.Pow: operator.pow,
    ast.Mod: operator.mod,
}
_COMPARE: dict[type[ast.cmpop], Callable[[Any, Any], bool]] = {
    ast.Lt: operator.lt,
    ast.LtE: operator.le,
    ast.Gt: operator.gt,
    ast.GtE: operator.ge,
    ast.Eq: operator.eq,
    ast.NotEq: operator.ne,
}
_FUNCTIONS: dict[str, Callable[..., Any]] = {
    "min": min,
    "max": max,
    "abs": abs,
    "round": round,
    "sqrt": math.sqrt,
}


class EvaluationError(CfmpcError):
    """An expression has no finite real value at a point (division by zero, overflow...)."""


@dataclasses.dataclass(frozen=True)
class Expr:
    """A parsed expression: its text and the names it reads, in order of first use."""

    text: str
    names: tuple[str, ...]
    tree: ast.Expression = dataclasses.field(compare=False, repr=False)

    def evaluate(self, env: Mapping[str, Any]) -> float | bool:
        """The value with ``env`` giving every name (units of the names); raises
        :class:`EvaluationError` for a value that is not a finite real number, KeyError for a
        missing name."""
        try:
            value = _eval(self.tree.body, env)
        except (ArithmeticError, ValueError) as exc:
            raise EvaluationError(f"{self.text}: {exc or type(exc).__name__}") from None
        if isinstance(value, bool):
            return value
        if not isinstance(value, int | float) or not math.isfinite(value):
            raise EvaluationError(f"{self.text}: value {value!r} is not a finite real number")
        return value


def _dotted(node: ast.expr) -> str | None:
    if isinstance(node, ast.Name):
        return node.id
    if isinstance(node, ast.Attribute):
        head = _dotted(node.value)
        return None if head is None else f"{head}.{node.attr}"
    return None


def _check(node: ast.AST, where: str, names: dict[str, None]) -> None:
    """Raise ConfigError for any node outside the grammar; collect the names."""
    if isinstance(node, ast.Constant):
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise ConfigError(f"{where}: only numbers are allowed, got {node.value!r}")
        return
    if isinstance(node, ast.Name | ast.Attribute):
        name = _dotted(node)
        if name is None:
            raise ConfigError(f"{where}: {ast.unparse(node)!r} is not a name")
        names.setdefault(name, None)
        return
    if isinstance(node, ast.BinOp) and type(node.op) in _BINARY:
        _check(node.left, where, names)
        _check(node.right, where, names)
        return
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd | ast.Not):
        _check(node.operand, where, names)
        return
    if isinstance(node, ast.Compare) and all(type(op) in _COMPARE for op in node.ops):
        for child in (node.left, *node.comparators):
            _check(child, where, names)
        return
    if isinstance(node, ast.BoolOp):
        for child in node.values:
            _check(child, where, names)
        return
    if isinstance(node, ast.Call):
        fname = node.func.id if isinstance(node.func, ast.Name) else None
        if fname not in _FUNCTIONS or node.keywords or not node.args:
            known = ", ".join(_FUNCTIONS)
            raise ConfigError(f"{where}: {ast.unparse(node.func)!r}: known functions: {known}")
        for child in node.args:
            _check(child, where, names)
        return
    raise ConfigError(f"{where}: {ast.unparse(node)!r} is not allowed in an expression")


def _eval(node: ast.expr, env: Mapping[str, Any]) -> Any:
    if isinstance(node, ast.Constant):
        return node.value
    if isinstance(node, ast.Name | ast.Attribute):
        return env[_dotted(node)]  # type: ignore[index]
    if isinstance(node, ast.BinOp):
        return _BINARY[type(node.op)](_eval(node.left, env), _eval(node.right, env))
    if isinstance(node, ast.UnaryOp):
        value = _eval(node.operand, env)
        if isinstance(node.op, ast.Not):
            return not value
        return -value if isinstance(node.op, ast.USub) else +value
    if isinstance(node, ast.Compare):
        left = _eval(node.left, env)
        for op, comp in zip(node.ops, node.comparators, strict=True):
            right = _eval(comp, env)
            if not _COMPARE[type(op)](left, right):
                return False
            left = right
        return True
    if isinstance(node, ast.BoolOp):
        values = (_eval(v, env) for v in node.values)
        return all(values) if isinstance(node.op, ast.And) else any(values)
    if isinstance(node, ast.Call):
        assert isinstance(node.func, ast.Name)
        return _FUNCTIONS[node.func.id](*(_eval(a, env) for a in node.args))
    raise AssertionError(f"unchecked node {ast.dump(node)}")  # _check rejects everything else


def parse_expr(text: str, where: str) -> Expr:
    """Parse ``text``; syntax errors and anything outside the grammar raise ConfigError
    naming ``where`` (the flag or preset)."""
    stripped = " ".join(text.split())
    if not stripped:
        raise ConfigError(f"{where}: empty expression")
    try:
        tree = ast.parse(stripped, mode="eval")
    except SyntaxError as exc:
        raise ConfigError(f"{where}: {stripped!r} is not an expression ({exc.msg})") from None
    names: dict[str, None] = {}
    _check(tree.body, where, names)
    return Expr(stripped, tuple(names), tree)
