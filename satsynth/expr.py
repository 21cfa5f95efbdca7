"""The one definition of the dynamics f, and its three interpretations (SPEC §1).

An :class:`Expr` is a small immutable expression tree over state variables ``x1..xn``, input
variables ``u1..um`` and named parameters, built from ``+ - * /``, integer powers, ``sin``,
``cos``, ``exp``, ``sqrt``, constants and one conditional ``a if cond else b`` whose condition
may depend on inputs and parameters only (enough for the Dubins ``u = 0`` limit).

It is built either by :func:`parse` from text (a TOML spec; parsed with :mod:`ast` and a
whitelist, never ``eval``) or by tracing a Python function (``x[0] + 0.1 * x[1]``), and it is
interpreted by :func:`evaluate` with one *interpretation* object:

* :class:`FloatOps` — numpy floats (simulation),
* :class:`satsynth.interval.IntervalOps` — vectorised intervals rounded outward (abstraction),
* a z3 interpretation (checks, :mod:`satsynth.z3check`).

Numbers are exact rationals (:class:`fractions.Fraction`). A float written in a spec means the
decimal it prints as (``0.1`` is 1/10): every interpretation encloses that rational soundly.
"""
from __future__ import annotations

import ast
import math
from fractions import Fraction
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .errors import SpecError

FUNCTIONS = ("sin", "cos", "exp", "sqrt")
NAMED_CONSTANTS = {"pi": Fraction(math.pi), "e": Fraction(math.e)}
_CMP = {ast.Eq: "==", ast.NotEq: "!=", ast.Lt: "<", ast.LtE: "<=", ast.Gt: ">", ast.GtE: ">="}


def to_fraction(value: Any, field: str = "value") -> Fraction:
    """A number as the exact rational it is written as: floats by their shortest decimal."""
    if isinstance(value, bool):
        raise SpecError(field, f"expected a number, got {value!r}", "write a number")
    if isinstance(value, Fraction):
        return value
    if isinstance(value, np.bool_):
        raise SpecError(field, f"expected a number, got {value!r}", "write a number")
    if isinstance(value, (int, np.integer)):
        return Fraction(int(value))
    if isinstance(value, np.floating):
        value = float(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise SpecError(field, f"{value!r} is not a finite number", "write a finite number")
        return Fraction(repr(value))
    raise SpecError(field, f"expected a number, got {type(value).__name__} {value!r}",
                    "write a number")


class Expr:
    """An immutable expression node: ``op`` and ``args`` (and ``value`` for constants)."""

    __slots__ = ("op", "args", "value", "_hash")

    def __init__(self, op: str, args: tuple = (), value: Any = None):
        self.op = op
        self.args = args
        self.value = value
        self._hash = hash((op, args, value))

    # structural equality, so that expressions can be compared and cached
    def __eq__(self, other):
        return (isinstance(other, Expr) and self._hash == other._hash and self.op == other.op
                and self.value == other.value and self.args == other.args)

    def __hash__(self):
        return self._hash

    def __repr__(self):
        return f"Expr({to_text(self)!r})"

    # -- tracing: build trees with Python operators ------------------------------------------
    def __add__(self, o): return add(self, lift(o))
    def __radd__(self, o): return add(lift(o), self)
    def __sub__(self, o): return sub(self, lift(o))
    def __rsub__(self, o): return sub(lift(o), self)
    def __mul__(self, o): return mul(self, lift(o))
    def __rmul__(self, o): return mul(lift(o), self)
    def __truediv__(self, o): return div(self, lift(o))
    def __rtruediv__(self, o): return div(lift(o), self)
    def __neg__(self): return neg(self)
    def __pos__(self): return self

    def __pow__(self, k):
        if isinstance(k, Expr) and k.op == "const":
            k = k.value
        if isinstance(k, float) and k.is_integer():
            k = int(k)
        if isinstance(k, Fraction) and k.denominator == 1:
            k = int(k)
        if not isinstance(k, int):
            raise SpecError("dynamics", f"power {k!r} is not an integer",
                            "use integer powers; write sqrt(...) for square roots")
        return power(self, k)

    def __bool__(self):
        raise SpecError("dynamics", "a condition on the state is not allowed",
                        "branch only on inputs and parameters (they are constant per input)")

    # ordering a traced state variable is a state-dependent condition: say so (not TypeError)
    def _no_order(self, other):
        raise SpecError("dynamics", "a condition on the state is not allowed",
                        "branch only on inputs and parameters (they are constant per input)")

    __lt__ = __le__ = __gt__ = __ge__ = _no_order


def const(v) -> Expr:
    return Expr("const", (), to_fraction(v))


def var(name: str) -> Expr:
    return Expr("var", (), name)


def lift(v) -> Expr:
    return v if isinstance(v, Expr) else const(v)


ZERO, ONE = const(0), const(1)


def _is(e: Expr, c) -> bool:
    return e.op == "const" and e.value == c


# -- smart constructors: fold constants and the trivial identities --------------------------
def add(a: Expr, b: Expr) -> Expr:
    if a.op == "const" and b.op == "const":
        return const(a.value + b.value)
    if _is(a, 0):
        return b
    if _is(b, 0):
        return a
    return Expr("add", (a, b))


def sub(a: Expr, b: Expr) -> Expr:
    if a.op == "const" and b.op == "const":
        return const(a.value - b.value)
    if _is(b, 0):
        return a
    if _is(a, 0):
        return neg(b)
    if a == b:
        return ZERO
    return Expr("sub", (a, b))


def mul(a: Expr, b: Expr) -> Expr:
    if a.op == "const" and b.op == "const":
        return const(a.value * b.value)
    if _is(a, 0) or _is(b, 0):
        return ZERO
    if _is(a, 1):
        return b
    if _is(b, 1):
        return a
    if _is(a, -1):
        return neg(b)
    if _is(b, -1):
        return neg(a)
    return Expr("mul", (a, b))


def div(a: Expr, b: Expr) -> Expr:
    if b.op == "const" and b.value == 0:
        raise SpecError("dynamics", "division by the constant 0", "fix the expression")
    if a.op == "const" and b.op == "const":
        return const(a.value / b.value)
    if _is(a, 0):
        return ZERO
    if _is(b, 1):
        return a
    return Expr("div", (a, b))


def neg(a: Expr) -> Expr:
    if a.op == "const":
        return const(-a.value)
    if a.op == "neg":
        return a.args[0]
    return Expr("neg", (a,))


def power(a: Expr, k: int) -> Expr:
    if k == 0:
        return ONE
    if k == 1:
        return a
    if a.op == "const":
        if a.value == 0 and k < 0:
            raise SpecError("dynamics", "0 to a negative power", "fix the expression")
        return const(a.value ** k)
    return Expr("pow", (a,), k)


def func(name: str, a: Expr) -> Expr:
    a = lift(a)
    if a.op == "const" and a.value == 0 and name in ("sin", "cos", "exp", "sqrt"):
        return {"sin": ZERO, "cos": ONE, "exp": ONE, "sqrt": ZERO}[name]
    if name == "sqrt" and a.op == "const" and a.value < 0:
        raise SpecError("dynamics", "sqrt of a negative constant", "fix the expression")
    return Expr(name, (a,))


def sin(a): return func("sin", a)
def cos(a): return func("cos", a)
def exp(a): return func("exp", a)
def sqrt(a): return func("sqrt", a)


def cond(op: str, lhs: Expr, rhs: Expr, then: Expr, other: Expr) -> Expr:
    """``then if lhs <op> rhs else other``; the condition must not depend on the state."""
    return Expr("if", (lift(lhs), lift(rhs), lift(then), lift(other)), op)


# -- inspection ------------------------------------------------------------------------------
def variables(e: Expr) -> set[str]:
    out: set[str] = set()
    for n in _postorder(e):
        if n.op == "var":
            out.add(n.value)
    return out


def _postorder(root: Expr) -> list[Expr]:
    """Nodes of the DAG below ``root``, children first, each once (iterative)."""
    seen: set[int] = set()
    order: list[Expr] = []
    stack: list[tuple[Expr, bool]] = [(root, False)]
    while stack:
        node, done = stack.pop()
        if done:
            order.append(node)
            continue
        if id(node) in seen:
            continue
        seen.add(id(node))
        stack.append((node, True))
        for a in node.args:
            if id(a) not in seen:
                stack.append((a, False))
    return order


def to_text(e: Expr) -> str:
    """A readable rendering that :func:`parse` reads back."""
    op = e.op
    if op == "const":
        v = e.value
        return str(v.numerator) if v.denominator == 1 else f"({v.numerator}/{v.denominator})"
    if op == "var":
        return e.value
    if op == "neg":
        return f"(-{to_text(e.args[0])})"
    if op in ("add", "sub", "mul", "div"):
        sym = {"add": "+", "sub": "-", "mul": "*", "div": "/"}[op]
        return f"({to_text(e.args[0])} {sym} {to_text(e.args[1])})"
    if op == "pow":
        return f"({to_text(e.args[0])} ** {e.value})"
    if op in FUNCTIONS:
        return f"{op}({to_text(e.args[0])})"
    if op == "if":
        l, r, t, o = e.args
        return f"({to_text(t)} if {to_text(l)} {e.value} {to_text(r)} else {to_text(o)})"
    raise AssertionError(op)


# -- substitution, specialisation and differentiation --------------------------------------
def substitute(e: Expr, env: Mapping[str, Any]) -> Expr:
    """Replace variables by constants or expressions; fold constants; resolve conditions.

    A condition must fold to constants (it may not depend on the state): that is checked.
    """
    memo: dict[int, Expr] = {}

    def go(n: Expr) -> Expr:
        r = memo.get(id(n))
        if r is not None:
            return r
        op = n.op
        if op == "const":
            r = n
        elif op == "var":
            r = lift(env[n.value]) if n.value in env else n
        elif op == "if":   # resolve the condition first: the other branch may not be defined
            lhs, rhs = go(n.args[0]), go(n.args[1])
            if lhs.op == "const" and rhs.op == "const":
                r = go(n.args[2]) if _compare(n.value, lhs.value, rhs.value) else go(n.args[3])
            else:
                r = Expr("if", (lhs, rhs, go(n.args[2]), go(n.args[3])), n.value)
        else:
            a = [go(c) for c in n.args]
            if op == "neg":
                r = neg(a[0])
            elif op in ("add", "sub", "mul", "div"):
                r = {"add": add, "sub": sub, "mul": mul, "div": div}[op](*a)
            elif op == "pow":
                r = power(a[0], n.value)
            elif op in FUNCTIONS:
                r = func(op, a[0])
            else:
                raise AssertionError(op)
        memo[id(n)] = r
        return r

    return go(e)


def _compare(op: str, a: Fraction, b: Fraction) -> bool:
    return {"==": a == b, "!=": a != b, "<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]


def diff(e: Expr, name: str) -> Expr:
    """The symbolic derivative ∂e/∂name (for the mean-value form and monotonicity tests)."""
    memo: dict[int, Expr] = {}
    for n in _postorder(e):
        op = n.op
        d = [memo[id(c)] for c in n.args]
        a = n.args
        if op == "const":
            r = ZERO
        elif op == "var":
            r = ONE if n.value == name else ZERO
        elif op == "neg":
            r = neg(d[0])
        elif op == "add":
            r = add(d[0], d[1])
        elif op == "sub":
            r = sub(d[0], d[1])
        elif op == "mul":
            r = add(mul(d[0], a[1]), mul(a[0], d[1]))
        elif op == "div":   # (a'b - ab') / b²
            r = div(sub(mul(d[0], a[1]), mul(a[0], d[1])), power(a[1], 2))
        elif op == "pow":
            r = mul(mul(const(n.value), power(a[0], n.value - 1)), d[0])
        elif op == "sin":
            r = mul(cos(a[0]), d[0])
        elif op == "cos":
            r = neg(mul(sin(a[0]), d[0]))
        elif op == "exp":
            r = mul(n, d[0])
        elif op == "sqrt":
            r = div(d[0], mul(const(2), n))
        elif op == "if":
            r = Expr("if", (a[0], a[1], d[2], d[3]), n.value)
        else:
            raise AssertionError(op)
        memo[id(n)] = r
    return memo[id(e)]


# -- interpretation ---------------------------------------------------------------------------
def evaluate(e: Expr, env: Mapping[str, Any], ops, memo: dict | None = None) -> Any:
    """Interpret ``e`` with ``ops`` (an object with ``const add sub mul div neg pow sin cos exp
    sqrt``); ``env`` maps each variable to a value of that interpretation.

    ``memo`` (optional) is shared between calls over the same ``env`` and keyed by structure
    (nodes hash structurally), so expressions evaluated one after another — f and its
    Jacobian — reuse each other's common subexpressions. Each node's value is a function of the
    node and env alone, so sharing changes no result."""
    if memo is None:
        memo = {}
    r = memo.get(e)
    if r is not None:
        return r
    for n in _postorder(e):
        if n in memo:
            continue
        op = n.op
        if op == "const":
            r = ops.const(n.value)
        elif op == "var":
            try:
                r = env[n.value]
            except KeyError:
                raise SpecError("dynamics", f"unknown variable {n.value!r}",
                                "use x1..xn, u1..um or a declared parameter") from None
        elif op == "if":
            raise SpecError("dynamics", "a condition depends on the state",
                            "branch only on inputs and parameters")
        else:
            a = [memo[c] for c in n.args]
            r = ops.pow(a[0], n.value) if op == "pow" else getattr(ops, op)(*a)
        memo[n] = r
    return memo[e]


class _NumberOps:
    """The arithmetic of an interpretation whose values are numbers with Python operators."""

    add = staticmethod(lambda a, b: a + b)
    sub = staticmethod(lambda a, b: a - b)
    mul = staticmethod(lambda a, b: a * b)
    div = staticmethod(lambda a, b: a / b)
    neg = staticmethod(lambda a: -a)
    pow = staticmethod(lambda a, k: a ** k)


class FloatOps(_NumberOps):
    """numpy float interpretation (simulation, sampling)."""

    @staticmethod
    def const(v: Fraction):
        return float(v)

    sin = staticmethod(lambda a: np.sin(a))
    cos = staticmethod(lambda a: np.cos(a))
    exp = staticmethod(lambda a: np.exp(a))
    sqrt = staticmethod(lambda a: np.sqrt(a))


class MpOps(_NumberOps):
    """mpmath interpretation at the current ``mpmath.mp.dps`` (z3 counterexamples, tests);
    constants exactly as the rationals they are."""

    @staticmethod
    def const(v: Fraction):
        import mpmath
        return mpmath.mpf(v.numerator) / v.denominator

    @staticmethod
    def sin(a):
        import mpmath
        return mpmath.sin(a)

    @staticmethod
    def cos(a):
        import mpmath
        return mpmath.cos(a)

    @staticmethod
    def exp(a):
        import mpmath
        return mpmath.exp(a)

    @staticmethod
    def sqrt(a):
        import mpmath
        if a < 0:
            raise ValueError("sqrt of a negative number: f is undefined here")
        return mpmath.sqrt(a)


# -- parsing ---------------------------------------------------------------------------------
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
    try:
        # ``^`` means a power, with the precedence of ``**`` (Python's ``^`` is XOR and binds
        # looser than + - * /: "1 - x1^2" would read as "(1 - x1)**2"). Rewrite it before parsing.
        tree = ast.parse(_caret_to_pow(text.strip()), mode="eval")
    except SyntaxError as exc:
        raise SpecError(field, f"syntax error in {text!r} at column {exc.offset}",
                        "write an arithmetic expression such as x1 + tau*x2") from None

    def bad(node, what):
        raise SpecError(field, f"{what} is not allowed in {text!r}",
                        "use + - * / ** (integer powers), sin cos exp sqrt, numbers, "
                        f"the names {sorted(allowed)} and 'a if cond else b'")

    def walk(node) -> Expr:
        if isinstance(node, ast.Constant):
            if isinstance(node.value, (int, float)) and not isinstance(node.value, bool):
                return const(node.value)
            bad(node, f"the literal {node.value!r}")
        if isinstance(node, ast.Name):
            if node.id in allowed:
                return var(node.id)
            if node.id in NAMED_CONSTANTS:
                return Expr("const", (), NAMED_CONSTANTS[node.id])
            raise SpecError(field, f"unknown name {node.id!r} in {text!r}",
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
                    raise SpecError(field, f"non-integer power in {text!r}",
                                    "use integer powers; write sqrt(...) for square roots")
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
                raise SpecError(field, f"{node.func.id} takes one argument in {text!r}",
                                f"write {node.func.id}(expression)")
            return func(node.func.id, walk(node.args[0]))
        if isinstance(node, ast.IfExp):
            t = node.test
            if not (isinstance(t, ast.Compare) and len(t.ops) == 1 and type(t.ops[0]) in _CMP):
                bad(t, "this condition (use one comparison such as u1 == 0)")
            return cond(_CMP[type(t.ops[0])], walk(t.left), walk(t.comparators[0]),
                        walk(node.body), walk(node.orelse))
        bad(node, type(node).__name__)

    return walk(tree.body)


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
    return to_fraction(value, field)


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
    out = list(out)
    if len(out) != n_states:
        raise SpecError(field, f"the dynamics return {len(out)} components, the state has "
                        f"{n_states}", "return one expression per state dimension")
    return [lift(o) for o in out]
