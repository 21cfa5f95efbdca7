"""The z3 interpretation of the dynamics: :mod:`satsynth.model.expr` as z3 real terms (SPEC §8;
docs/z3-verification.md, "The encoding is an interpretation of the one dynamics definition").

:class:`Z3Ops` is one more interpretation object for :func:`satsynth.model.expr.evaluate`, so
the dynamics are never written twice:

* every number enters z3 as the exact rational it is (:func:`rval`: ``n/d``, never a decimal
  string, since ``z3.RealVal(0.1)`` is 1/10 and not the double 0.1);
* ``+ - *`` and integer powers are exact polynomials; ``a / b`` is a fresh real ``q`` with
  ``b ≠ 0 → q·b = a``; ``sqrt(a)`` a fresh ``y ≥ 0`` with ``a ≥ 0 → y² = a``;
* the **domain conditions** ``b ≠ 0`` and ``a ≥ 0`` (SPEC §3: f must be defined where it is
  used) are collected in :attr:`Z3Ops.domain`, and every constraint of a fresh real holds only
  where the conditions met so far do. A query asks for a point where f is undefined *or*
  violates the bound (:mod:`.prove`): a box of f where f is undefined is a refutation, never a
  vacuous proof (``y² = a`` has no solution for ``a < 0``, which made such boxes "proved");
* ``sin cos exp`` of an argument ``t`` are fresh reals ``y`` with ``|y − P(t − c)| ≤ R``, a
  :class:`~.enclosures.TaylorModel` on a rational enclosure of ``t``'s range, and ``y`` is
  kept in the interval enclosure of ``f([a, b])`` (and in ``[−1, 1]``, or ``y > 0`` for exp).

A query that used a Taylor relaxation may have spurious models; :func:`mp_value` evaluates f at
a model's point at :data:`MP_DIGITS` digits to tell.
"""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Any, Sequence

import z3

from ..model import expr as E
from ..errors import SpecError
from ..model.interval import Interval, IntervalOps, iv_add, iv_cos, iv_div, iv_exp, iv_mul, \
    iv_neg, iv_pow, iv_sin, iv_sqrt, iv_sub
from .enclosures import TaylorModel, binary_fraction, taylor_model

#: mpmath precision (significant digits) at which z3's counterexamples are checked: far more
#: than a double's 17, so that a genuine violation of a float bound is never lost in rounding
MP_DIGITS = 60
#: the digits to which an algebraic model value (a root of a polynomial) is read as a rational
MODEL_DIGITS = 40
#: target remainder of a Taylor model when the caller gives none
DEFAULT_TOL = Fraction(1, 10 ** 20)
#: a Taylor model is used only on arguments whose enclosure is at most this wide: the Lagrange
#: bound ``r^(N+1)/(N+1)!`` grows with the half-width r, so wider arguments would need degrees
#: past :data:`~.enclosures.MAX_DEGREE`; there the function is enclosed by its interval alone
TAYLOR_MAX_WIDTH = 8


def rval(x: Any) -> z3.ArithRef:
    """The exact rational ``x`` (its :func:`~.enclosures.binary_fraction`) as a z3 real
    numeral, written ``n/d`` — never as a decimal (SPEC §8)."""
    q = binary_fraction(x)
    return z3.RealVal(f"{q.numerator}/{q.denominator}")


def z3_to_fraction(v: Any, digits: int = MODEL_DIGITS) -> Fraction:
    """A z3 model value as a rational (an algebraic number by a ``digits``-digit rational)."""
    if z3.is_rational_value(v):
        return Fraction(v.numerator_as_long(), v.denominator_as_long())
    if z3.is_algebraic_value(v):
        a = v.approx(digits)
        return Fraction(a.numerator_as_long(), a.denominator_as_long())
    raise ValueError(f"not a numeral: {v}")


class Z3Value:
    """One value of the z3 interpretation: a z3 term ``t``, its float interval enclosure
    ``iv`` (``None`` when the interpretation keeps no enclosures), and its exact value ``q``
    when it is a constant."""

    __slots__ = ("t", "iv", "q")

    def __init__(self, t: Any, iv: Interval | None, q: Fraction | None = None):
        self.t, self.iv, self.q = t, iv, q


def _ivq(iv: Interval) -> tuple[Fraction | None, Fraction | None]:
    """The ends of a one-element interval as exact rationals (``None`` for an infinite end)."""
    lo, hi = float(iv.lo[0]), float(iv.hi[0])
    return (Fraction(lo) if math.isfinite(lo) else None,
            Fraction(hi) if math.isfinite(hi) else None)


class Z3Ops:
    """Interpretation of :mod:`satsynth.model.expr` as z3 terms (see the module docstring).

    ``side`` collects the constraints of the fresh reals; ``relaxed`` tells whether a Taylor
    relaxation was used (then a model may be spurious); ``taylor`` lists the models used;
    ``tol`` is their target remainder. ``intervals=False`` skips the interval enclosures,
    which only ``sqrt``, ``sin``, ``cos`` and ``exp`` need.
    """

    def __init__(self, tol: Fraction = DEFAULT_TOL, intervals: bool = True):
        self.tol = tol
        self.intervals = intervals
        self.side: list = []
        self.domain: list = []
        self.relaxed = False
        self.taylor: list[TaylorModel] = []
        self._n = 0

    def _fresh(self, what):
        self._n += 1
        return z3.Real(f"_{what}{self._n}")

    def _guarded(self, *constraints) -> list:
        """The constraints, each required only where every domain condition so far holds (where
        f is undefined its fresh reals are free: such a point must stay a model)."""
        if not self.domain:
            return list(constraints)
        d = z3.And(*self.domain) if len(self.domain) > 1 else self.domain[0]
        return [z3.Implies(d, c) for c in constraints]

    def undefined(self) -> Any:
        """The z3 condition "f is undefined here" (some domain condition fails), or None when
        f has no partial operation."""
        if not self.domain:
            return None
        return z3.Not(z3.And(*self.domain)) if len(self.domain) > 1 else z3.Not(self.domain[0])

    def const(self, v: Fraction) -> Z3Value:
        """A constant: its exact numeral."""
        v = Fraction(v)
        return Z3Value(rval(v), IntervalOps.const(v) if self.intervals else None, v)

    def add(self, a: Z3Value, b: Z3Value) -> Z3Value:
        """``a + b``."""
        q = a.q + b.q if a.q is not None and b.q is not None else None
        return Z3Value(a.t + b.t, iv_add(a.iv, b.iv) if self.intervals else None, q)

    def sub(self, a: Z3Value, b: Z3Value) -> Z3Value:
        """``a − b``."""
        q = a.q - b.q if a.q is not None and b.q is not None else None
        return Z3Value(a.t - b.t, iv_sub(a.iv, b.iv) if self.intervals else None, q)

    def mul(self, a: Z3Value, b: Z3Value) -> Z3Value:
        """``a · b``."""
        q = a.q * b.q if a.q is not None and b.q is not None else None
        return Z3Value(a.t * b.t, iv_mul(a.iv, b.iv) if self.intervals else None, q)

    def neg(self, a: Z3Value) -> Z3Value:
        """``−a``."""
        return Z3Value(-a.t, iv_neg(a.iv) if self.intervals else None,
                       None if a.q is None else -a.q)

    def div(self, a: Z3Value, b: Z3Value) -> Z3Value:
        """``a / b``: by a constant, multiplication by its exact inverse; otherwise a fresh
        ``q`` with ``q·b = a ∧ b ≠ 0``."""
        iv = iv_div(a.iv, b.iv) if self.intervals else None
        if b.q is not None:
            if b.q == 0:
                raise SpecError("dynamics", "division by zero", "fix the expression")
            return Z3Value(a.t * rval(1 / b.q), iv, None if a.q is None else a.q / b.q)
        q = self._fresh("q")
        self.domain.append(b.t != 0)
        self.side += self._guarded(q * b.t == a.t)
        return Z3Value(q, iv)

    def pow(self, a: Z3Value, k: int) -> Z3Value:
        """``a^k`` for an integer k: an exact product by repeated squaring (a division for
        ``k < 0``)."""
        if k < 0:
            return self.div(self.const(Fraction(1)), self.pow(a, -k))
        if k == 0:
            return self.const(Fraction(1))
        t, base, e = None, a.t, k
        while e:
            if e & 1:
                t = base if t is None else t * base
            e >>= 1
            if e:
                base = base * base
        return Z3Value(t, iv_pow(a.iv, k) if self.intervals else None,
                       None if a.q is None else a.q ** k)

    def sqrt(self, a: Z3Value) -> Z3Value:
        """``sqrt(a)``: a fresh ``y ≥ 0`` with ``y² = a``, inside the interval enclosure."""
        y = self._fresh("sqrt")
        self.domain.append(a.t >= 0)
        self.side += [y >= 0, *self._guarded(y * y == a.t)]
        iv = iv_sqrt(a.iv)
        self._bounds(y, iv)
        return Z3Value(y, iv)

    def _bounds(self, y, iv):
        lo, hi = _ivq(iv)
        if lo is not None:
            self.side += self._guarded(y >= rval(lo))
        if hi is not None:
            self.side += self._guarded(y <= rval(hi))

    def _transcendental(self, fname, a, iv):
        y = self._fresh(fname)
        self._bounds(y, iv)
        if fname != "exp":
            self.side += [y >= -1, y <= 1]
        else:
            self.side.append(y > 0)
        lo, hi = _ivq(a.iv)
        if lo is not None and hi is not None and hi - lo <= TAYLOR_MAX_WIDTH:
            tm = taylor_model(fname, lo, hi, self.tol)
            self.taylor.append(tm)
            h = a.t - rval(tm.centre)
            p = rval(tm.coeffs[-1])
            for cf in reversed(tm.coeffs[:-1]):
                p = rval(cf) + h * p
            R = rval(tm.remainder)
            self.side += self._guarded(y - p <= R, p - y <= R)
        self.relaxed = True
        return Z3Value(y, iv)

    def sin(self, a: Z3Value) -> Z3Value:
        """``sin(a)``: a fresh real in a Taylor model and the interval enclosure."""
        return self._transcendental("sin", a, iv_sin(a.iv))

    def cos(self, a: Z3Value) -> Z3Value:
        """``cos(a)``: a fresh real in a Taylor model and the interval enclosure."""
        return self._transcendental("cos", a, iv_cos(a.iv))

    def exp(self, a: Z3Value) -> Z3Value:
        """``exp(a)``: a fresh positive real in a Taylor model and the interval enclosure."""
        return self._transcendental("exp", a, iv_exp(a.iv))


class _MpDomainOps(E.MpOps):
    """:class:`~satsynth.model.expr.MpOps` that records where f is undefined: a sqrt argument
    below ``-margin`` or a denominator within ``margin`` of 0 (``margin`` relative, 10^-40)."""

    def __init__(self, margin: Any):
        self.margin = margin
        self.undefined: str | None = None

    def sqrt(self, a):
        import mpmath
        if a < -self.margin * max(1, abs(a)):
            self.undefined = self.undefined or f"sqrt of {mpmath.nstr(a, 6)} < 0"
            return mpmath.mpf(0)
        return mpmath.sqrt(max(a, 0))

    def div(self, a, b):
        import mpmath
        if abs(b) <= self.margin:
            self.undefined = self.undefined or f"division by {mpmath.nstr(b, 6)}"
            return mpmath.mpf(0)
        return a / b

    def pow(self, a, k):
        if k < 0:
            return self.div(1, a ** -k)
        return a ** k


def mp_undefined(e: E.Expr, names: Sequence[str], point: Sequence[Fraction],
                 digits: int = MP_DIGITS, margin_digits: int = 40) -> str | None:
    """Why ``e`` is undefined at ``point`` (a sqrt of a negative number, a division by 0), at
    ``digits`` digits, or None where it is defined: how a z3 model of "f is undefined here"
    is checked when the encoding was relaxed (docs/z3-verification.md)."""
    import mpmath
    with mpmath.workdps(digits):
        ops = _MpDomainOps(mpmath.mpf(10) ** (-margin_digits))
        env = {x: E.MpOps.const(Fraction(p)) for x, p in zip(names, point)}
        E.evaluate(e, env, ops)
        return ops.undefined


def mp_value(e: E.Expr, names: Sequence[str], point: Sequence[Fraction],
             digits: int = MP_DIGITS) -> Any:
    """``e(point)`` at ``digits`` significant digits (an mpmath number): how a z3 model is
    checked against the real dynamics (docs/z3-verification.md, "What counts as a failure")."""
    import mpmath
    with mpmath.workdps(digits):
        env = {x: E.MpOps.const(Fraction(p)) for x, p in zip(names, point)}
        return +E.evaluate(e, env, E.MpOps)
