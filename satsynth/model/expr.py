"""The one definition of the dynamics f, and its three interpretations (SPEC §1).

An :class:`Expr` is a small immutable expression tree over state variables ``x1..xn``, input
variables ``u1..um`` and named parameters, built from ``+ - * /``, integer powers, ``sin``,
``cos``, ``exp``, ``sqrt``, constants and one conditional ``a if cond else b`` whose condition
may depend on inputs and parameters only (enough for the Dubins ``u = 0`` limit).

It is built either from text by :func:`satsynth.model.parse.parse` (a TOML spec; :mod:`ast` and a
whitelist, never ``eval``) or by tracing a Python function (``x[0] + 0.1 * x[1]``,
:func:`satsynth.model.parse.trace`), and it is interpreted by :func:`evaluate` with one
*interpretation* object:

* :class:`FloatOps` — numpy floats (simulation),
* :class:`satsynth.model.interval.IntervalOps` — vectorised intervals rounded outward (abstraction),
* :class:`satsynth.verify.z3ops.Z3Ops` — z3 terms (proofs).

Numbers are exact rationals (:class:`fractions.Fraction`). A float written in a spec means the
decimal it prints as (``0.1`` is 1/10): every interpretation encloses that rational soundly.
"""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Any, Mapping

import numpy as np

from ..errors import InternalError, SpecError

FUNCTIONS = ("sin", "cos", "exp", "sqrt")
#: the most bits of the numerator or denominator of a constant (about 10^±19700, far beyond a
#: double): constant folding stays fast, and such a constant overflows any float anyway
MAX_CONST_BITS = 1 << 16
NAMED_CONSTANTS = {"pi": Fraction(math.pi), "e": Fraction(math.e)}
#: the largest |k| of a power ``a ** k`` (issue 10): degree 100 is far beyond what the abstraction
#: or z3 encloses usefully, and a huge k makes constant folding and proofs explode
MAX_EXPONENT = 100


def check_exponent(k: int, field: str, text: str = "") -> None:
    """Refuse a power whose exponent exceeds :data:`MAX_EXPONENT` in magnitude (when an
    expression is built, before any work: constant folding alone would take minutes)."""
    if abs(k) > MAX_EXPONENT:
        where = f" in {text!r}" if text else ""
        shown = str(k) if abs(k) < 10 ** 12 else f"about 10^{len(str(abs(k))) - 1}"
        raise SpecError(field, f"the exponent {shown}{where} is larger than {MAX_EXPONENT}",
                        f"use powers of at most {MAX_EXPONENT} in magnitude")


def decimal_fraction(value: Any, field: str = "value") -> Fraction:
    """A number as the exact rational it is *written* as: a float by its shortest decimal
    (``0.1`` is 1/10, the number the user typed; SPEC §8). Contrast
    :func:`satsynth.verify.enclosures.binary_fraction`, the exact binary value of a double."""
    if isinstance(value, (bool, np.bool_)):
        raise SpecError(field, f"expected a number, got {value!r}", "write a number")
    if isinstance(value, Fraction):
        return value
    if isinstance(value, (int, np.integer)):
        return Fraction(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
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
        if (isinstance(k, float) and k.is_integer()
                or isinstance(k, Fraction) and k.denominator == 1):
            k = int(k)
        if not isinstance(k, int):
            raise SpecError("dynamics", f"power {k!r} is not an integer",
                            "use integer powers; write sqrt(...) for square roots")
        check_exponent(k, "dynamics")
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
    """A constant node, the exact rational the value is written as."""
    q = decimal_fraction(v)
    if max(q.numerator.bit_length(), q.denominator.bit_length()) > MAX_CONST_BITS:
        raise SpecError("dynamics", f"a constant of more than {MAX_CONST_BITS} bits (beyond "
                        "10^±19000)", "use numbers within double precision")
    return Expr("const", (), q)


def var(name: str) -> Expr:
    """A variable node (``x1..xn``, ``u1..um`` or a parameter)."""
    return Expr("var", (), name)


def lift(v) -> Expr:
    """An expression as is, a number as a constant."""
    return v if isinstance(v, Expr) else const(v)


ZERO, ONE = const(0), const(1)


def _is(e: Expr, c) -> bool:
    return e.op == "const" and e.value == c


def _total(e: Expr) -> bool:
    """Defined and finite wherever its variables are (no division, sqrt, exp or negative
    power inside): only then may ``0·e``, ``e − e`` and ``e⁰`` fold away — else the domain
    check (issue 10) must still see e (``0/e`` never folds: it needs e ≠ 0)."""
    return not any(n.op in ("div", "sqrt", "exp") or (n.op == "pow" and n.value < 0)
                   for n in postorder(e))


# -- smart constructors: fold constants and the trivial identities --------------------------
def add(a: Expr, b: Expr) -> Expr:
    """``a + b``, constants folded."""
    if a.op == "const" and b.op == "const":
        return const(a.value + b.value)
    if _is(a, 0):
        return b
    if _is(b, 0):
        return a
    return Expr("add", (a, b))


def sub(a: Expr, b: Expr) -> Expr:
    """``a - b``, constants folded."""
    if a.op == "const" and b.op == "const":
        return const(a.value - b.value)
    if _is(b, 0):
        return a
    if _is(a, 0):
        return neg(b)
    if a == b and _total(a):
        return ZERO
    return Expr("sub", (a, b))


def mul(a: Expr, b: Expr) -> Expr:
    """``a * b``, constants and ±1, 0 folded."""
    if a.op == "const" and b.op == "const":
        return const(a.value * b.value)
    if (_is(a, 0) and _total(b)) or (_is(b, 0) and _total(a)):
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
    """``a / b``, constants folded; division by the constant 0 is refused."""
    if b.op == "const" and b.value == 0:
        raise SpecError("dynamics", "division by the constant 0", "fix the expression")
    if a.op == "const" and b.op == "const":
        return const(a.value / b.value)
    if _is(b, 1):
        return a
    return Expr("div", (a, b))


def neg(a: Expr) -> Expr:
    """``-a``, constants and double negation folded."""
    if a.op == "const":
        return const(-a.value)
    if a.op == "neg":
        return a.args[0]
    return Expr("neg", (a,))


def power(a: Expr, k: int) -> Expr:
    """``a ** k`` for an integer k."""
    if k == 0 and _total(a):
        return ONE
    if k == 1:
        return a
    if a.op == "const":
        if a.value == 0 and k < 0:
            raise SpecError("dynamics", "0 to a negative power", "fix the expression")
        bits = max(a.value.numerator.bit_length(), a.value.denominator.bit_length())
        if bits > 1 and abs(k) * (bits - 1) > MAX_CONST_BITS:   # refuse before computing it
            raise SpecError("dynamics", f"a constant to the power {k} has more than "
                            f"{MAX_CONST_BITS} bits (beyond 10^±19000)",
                            "use numbers within double precision")
        return const(a.value ** k)
    return Expr("pow", (a,), k)


def func(name: str, a: Expr) -> Expr:
    """``name(a)`` for one of sin, cos, exp, sqrt; constant 0 folded."""
    a = lift(a)
    if a.op == "const" and a.value == 0 and name in ("sin", "cos", "exp", "sqrt"):
        return {"sin": ZERO, "cos": ONE, "exp": ONE, "sqrt": ZERO}[name]
    if name == "sqrt" and a.op == "const" and a.value < 0:
        raise SpecError("dynamics", "sqrt of a negative constant", "fix the expression")
    return Expr(name, (a,))


def sin(a) -> Expr:
    """``sin(a)`` (build dynamics in Python: ``lambda x, u: [x[0] + 0.1 * sin(x[1])]``)."""
    return func("sin", a)


def cos(a) -> Expr:
    """``cos(a)``."""
    return func("cos", a)


def exp(a) -> Expr:
    """``exp(a)``."""
    return func("exp", a)


def sqrt(a) -> Expr:
    """``sqrt(a)``; the argument must be ≥ 0 wherever f is used (SPEC §3)."""
    return func("sqrt", a)


def cond(op: str, lhs: Expr, rhs: Expr, then: Expr, other: Expr) -> Expr:
    """``then if lhs <op> rhs else other``; the condition must not depend on the state."""
    return Expr("if", (lift(lhs), lift(rhs), lift(then), lift(other)), op)


# -- inspection ------------------------------------------------------------------------------
def variables(e: Expr) -> set[str]:
    """The names of the variables ``e`` depends on."""
    out: set[str] = set()
    for n in postorder(e):
        if n.op == "var":
            out.add(n.value)
    return out


def postorder(root: Expr) -> list[Expr]:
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
    raise InternalError(f"unknown expression node {op!r}")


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
                raise InternalError(f"unknown expression node {op!r}")
        memo[id(n)] = r
        return r

    return go(e)


def _compare(op: str, a: Fraction, b: Fraction) -> bool:
    return {"==": a == b, "!=": a != b, "<": a < b, "<=": a <= b, ">": a > b, ">=": a >= b}[op]


def diff(e: Expr, name: str) -> Expr:
    """The symbolic derivative ∂e/∂name (for the mean-value form and monotonicity tests)."""
    memo: dict[int, Expr] = {}
    for n in postorder(e):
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
            raise InternalError(f"unknown expression node {op!r}")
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
    for n in postorder(e):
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


class NumberOps:
    """The arithmetic of an interpretation whose values are numbers with Python operators."""

    add = staticmethod(lambda a, b: a + b)
    sub = staticmethod(lambda a, b: a - b)
    mul = staticmethod(lambda a, b: a * b)
    div = staticmethod(lambda a, b: a / b)
    neg = staticmethod(lambda a: -a)
    pow = staticmethod(lambda a, k: a ** k)


class FloatOps(NumberOps):
    """numpy float interpretation (simulation, sampling)."""

    @staticmethod
    def const(v: Fraction):
        try:
            return float(v)
        except OverflowError:   # beyond the largest double (the domain check refuses it)
            return math.inf if v > 0 else -math.inf

    sin = staticmethod(lambda a: np.sin(a))
    cos = staticmethod(lambda a: np.cos(a))
    exp = staticmethod(lambda a: np.exp(a))
    sqrt = staticmethod(lambda a: np.sqrt(a))


def _mpmath_function(name: str):
    """mpmath's ``name`` (imported on first use: mpmath loads slowly and few runs need it)."""
    def f(a):
        import mpmath
        return getattr(mpmath, name)(a)
    return f


class MpOps(NumberOps):
    """mpmath interpretation at the current ``mpmath.mp.dps`` (z3 counterexamples, tests);
    constants exactly as the rationals they are."""

    @staticmethod
    def const(v: Fraction):
        import mpmath
        return mpmath.mpf(v.numerator) / v.denominator

    sin, cos, exp = (staticmethod(_mpmath_function(f)) for f in ("sin", "cos", "exp"))

    @staticmethod
    def sqrt(a):
        import mpmath
        if a < 0:
            raise ValueError("sqrt of a negative number: f is undefined here")
        return mpmath.sqrt(a)
