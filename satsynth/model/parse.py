"""Text and Python functions into expressions: the safe parser, constants, tracing (SPEC §1).

:func:`parse` reads an expression string of a spec with :mod:`ast` and a whitelist (never
``eval``); :func:`eval_constant` reads a number or a constant expression (``"pi/2"``);
:func:`trace` builds the expressions of a Python function ``f(x, u)`` by calling it on symbolic
state variables. All three produce :class:`satsynth.model.expr.Expr` trees.
"""
from __future__ import annotations

import ast
import math
import sys
from fractions import Fraction
from typing import Any, Callable, Iterable, Mapping, NoReturn, Sequence

from ..errors import SpecError
from .expr import (FUNCTIONS, NAMED_CONSTANTS, Expr, add, check_exponent, cond, const,
                   decimal_fraction, div, func, lift, mul, neg, postorder, power, sub,
                   substitute, var)
from .literals import exact_decimal

_CMP = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}
#: the longest expression text accepted (a bound on the work of parsing, before any)
MAX_TEXT = 10_000
#: the most nodes (distinct subexpressions) one component of f may have
MAX_NODES = 5000


def check_size(e: Expr, field: str) -> None:
    """Refuse an expression of more than :data:`MAX_NODES` distinct subexpressions."""
    n = len(postorder(e))
    if n > MAX_NODES:
        raise SpecError(field, f"the expression has {n} distinct subexpressions, more than "
                        f"{MAX_NODES}", "simplify it, or split the dynamics")


def _caret_to_pow(text: str) -> str:
    """``text`` with every ``^`` operator token replaced by ``**`` (strings are not allowed in
    an expression, so a plain replacement cannot change a literal)."""
    return text.replace("^", "**")


def parse(text: str, names: Iterable[str], field: str) -> Expr:
    """Parse ``text`` into an :class:`Expr`; only ``names`` (and ``pi``, ``e``) may appear.

    ``^`` is accepted as a power, like ``**``. Everything else than arithmetic, the four
    functions, numbers, names and ``a if cond else b`` is refused with a message naming
    ``field``.
    """
    allowed = set(names)
    if not isinstance(text, str):
        raise SpecError(field, f"expected an expression string, got {text!r}",
                        'write it as a string, e.g. "x1 + 0.1*x2"')
    if len(text) > MAX_TEXT:
        raise SpecError(field, f"the expression is {len(text)} characters long, more than "
                        f"{MAX_TEXT}", "simplify it, or define parts under [parameters]")
    try:
        # ``^`` means a power, with the precedence of ``**`` (Python's ``^`` is XOR and binds
        # looser than + - * /: "1 - x1^2" would read as "(1 - x1)**2"). Rewrite it before parsing.
        source = _caret_to_pow(text.strip())
        tree = ast.parse(source, mode="eval")
    except SyntaxError as exc:
        if "integer string conversion" in str(exc.msg):   # (issue 19 E3) not a syntax error
            raise SpecError(field, f"an integer literal in {_short(text)!r} has more digits "
                            f"than Python converts ({sys.get_int_max_str_digits()}, "
                            "sys.get_int_max_str_digits)", "write it shorter, e.g. as "
                            "a product of powers or under [parameters]") from None
        raise SpecError(field, f"syntax error in {_short(text)!r} at column {exc.offset}",
                        "write an arithmetic expression such as x1 + tau*x2") from None
    except (RecursionError, MemoryError, ValueError) as exc:   # nesting, huge literals
        raise SpecError(field, f"cannot parse {_short(text)!r}: {type(exc).__name__}: {exc}",
                        "write a shorter, less deeply nested expression") from None

    def bad(node, what) -> NoReturn:
        raise SpecError(field, f"{what} is not allowed in {_short(text)!r}",
                        "use + - * / ** (integer powers), sin cos exp sqrt, numbers, "
                        f"the names {sorted(allowed)} and 'a if cond else b'")

    def walk(node) -> Expr:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, float):   # its written text, exactly (not the double)
                seg = ast.get_source_segment(source, node)
                return const(exact_decimal(seg, field) if seg is not None else node.value)
            if isinstance(node.value, int) and not isinstance(node.value, bool):
                return const(node.value)
            bad(node, f"the literal {node.value!r}")
        if isinstance(node, ast.Name):
            if node.id in allowed:
                return var(node.id)
            if node.id in NAMED_CONSTANTS:
                return Expr("const", (), NAMED_CONSTANTS[node.id])
            raise SpecError(field, f"unknown name {node.id!r} in {_short(text)!r}",
                            f"use one of {sorted(allowed) + sorted(NAMED_CONSTANTS)} or declare "
                            "it under [parameters]")
        if isinstance(node, ast.UnaryOp):
            if isinstance(node.op, ast.USub):
                return neg(walk(node.operand))
            if isinstance(node.op, ast.UAdd):
                return walk(node.operand)
            bad(node, type(node.op).__name__)
        if isinstance(node, ast.BinOp):
            a = walk(node.left)
            if isinstance(node.op, (ast.Pow, ast.BitXor)):
                k = walk(node.right)
                if k.op != "const" or k.value.denominator != 1:
                    raise SpecError(field, f"non-integer power in {_short(text)!r}",
                                    "use integer powers; write sqrt(...) for square roots")
                check_exponent(int(k.value), field, _short(text))
                return power(a, int(k.value))
            b = walk(node.right)
            ops = {ast.Add: add, ast.Sub: sub, ast.Mult: mul, ast.Div: div}
            for k_, f_ in ops.items():
                if isinstance(node.op, k_):
                    return f_(a, b)
            bad(node, f"the operator {type(node.op).__name__}")
        if isinstance(node, ast.Call):
            if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
                bad(node, "this function call")
            if len(node.args) != 1 or node.keywords:
                raise SpecError(field, f"{node.func.id} takes one argument in {_short(text)!r}",
                                f"write {node.func.id}(expression)")
            return func(node.func.id, walk(node.args[0]))
        if isinstance(node, ast.IfExp):
            t = node.test
            if not (isinstance(t, ast.Compare) and len(t.ops) == 1 and type(t.ops[0]) in _CMP):
                bad(t, "this condition (use one comparison such as u1 == 0)")
            return cond(_CMP[type(t.ops[0])], walk(t.left), walk(t.comparators[0]),
                        walk(node.body), walk(node.orelse))
        bad(node, type(node).__name__)

    try:
        out = walk(tree.body)
    except SpecError as exc:
        if exc.field != "dynamics":
            raise
        # a smart constructor (division by 0, sqrt of a negative constant) names no field:
        # the error belongs to the field being parsed (a parameter, a bound, a component of f)
        raise SpecError(field, f"{exc.problem} in {_short(text)!r}", exc.fix) from None
    except RecursionError:
        raise SpecError(field, f"{_short(text)!r} is nested too deeply",
                        "write a less deeply nested expression") from None
    check_size(out, field)
    return out


def _short(text: str, limit: int = 80) -> str:
    """``text`` cut to ``limit`` characters for a message."""
    return text if len(text) <= limit else text[:limit] + "..."


def eval_constant(value: Any, field: str, names: Mapping[str, Fraction] | None = None) -> Fraction:
    """A number, or a constant expression string (``"pi"``, ``"-pi/2"``), as a rational.

    Transcendental constants are taken at their double value (``pi`` is ``math.pi``).
    """
    if isinstance(value, str):
        e = substitute(parse(value, (names or {}).keys(), field), names or {})
        if e.op != "const":
            raise SpecError(field, f"{value!r} is not a constant",
                            "write a number or an expression of numbers, pi and parameters")
        return e.value
    return decimal_fraction(value, field)


def trace(function: Callable, n_states: int, u_value: Sequence[Fraction], field="dynamics"
          ) -> list[Expr]:
    """Build the expressions of a Python dynamics ``function(x, u)`` for one input value.

    ``x`` is a list of state variables ``x1..xn`` (Expr), ``u`` the input as floats, so plain
    Python branches on ``u`` work. The function must return ``n_states`` expressions.
    """
    xs = [var(f"x{i + 1}") for i in range(n_states)]
    try:
        out = function(xs, tuple(float(v) for v in u_value))
    except SpecError:
        raise
    except Exception as exc:  # a user's function failing is bad input, not an internal error
        raise SpecError(field, f"the dynamics function raised {type(exc).__name__}: {exc}",
                        "build it from +, -, *, /, ** and satsynth.expr.sin/cos/exp/sqrt") from None
    try:
        out = list(out)
    except TypeError:
        raise SpecError(field, f"the dynamics return {type(out).__name__}, not a list",
                        "return one expression per state dimension") from None
    if len(out) != n_states:
        raise SpecError(field, f"the dynamics return {len(out)} components, the state has "
                        f"{n_states}", "return one expression per state dimension")
    exprs = [lift(o) for o in out]
    for i, e in enumerate(exprs):
        check_size(e, f"{field}.x{i + 1}" if field == "dynamics" else field)
    return exprs
