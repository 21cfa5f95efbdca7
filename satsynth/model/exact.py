"""Vectorised exact evaluation of the dynamics at rational points (SPEC §3 "Faces are decided
exactly").

A :class:`QArray` holds exact rationals ``n/d`` elementwise: ``n`` a numpy object array (or a
Python int) of Python integers, ``d`` a positive Python int shared by every element (what grid
corners and constants give) or an object array of positive ints. A :class:`QInterval` is a
pair of them with a ``bad`` mask; :class:`ExactOps` interprets :mod:`satsynth.model.expr` over
them. ``+ − ×``, integer powers and division by a non-zero value are exact (``lo is hi``);
``sin cos exp sqrt`` give rigorous enclosures of width ≤ 2^-119 (:mod:`.rational`). Elements
where f is not defined (a divisor interval containing 0, sqrt of a negative number) are marked
``bad``: their values mean nothing, a caller must not decide anything from them.

So ``evaluate(f, env, ExactOps)`` at a mixed-monotone corner gives the exact extreme of f over
the cell (for rational f), or an enclosure of it narrow enough to decide every face that does
not lie within 2^-119 of the extreme.
"""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np

from .rational import COEFF_BITS, exp_at, sin_cos_at, sqrt_at


def _as_obj(x: Any) -> Any:
    """An integer array as an object array of Python ints (a Python int stays as it is)."""
    if isinstance(x, np.ndarray) and x.dtype != object:
        return x.astype(object)
    return x


class QArray:
    """Exact rationals ``n/d`` elementwise (see the module docstring); ``d > 0``."""

    __slots__ = ("n", "d")

    def __init__(self, n: Any, d: Any = 1):
        self.n, self.d = _as_obj(n), _as_obj(d)

    @staticmethod
    def of(q: Fraction) -> "QArray":
        """A rational constant (broadcasts against any array)."""
        return QArray(q.numerator, q.denominator)

    def fractions(self, size: int) -> list[Fraction]:
        """The elements as :class:`~fractions.Fraction` (broadcast to ``size``)."""
        n = np.broadcast_to(np.asarray(self.n, dtype=object), (size,))
        d = np.broadcast_to(np.asarray(self.d, dtype=object), (size,))
        return [Fraction(int(a), int(b)) for a, b in zip(n, d)]


def q_add(a: QArray, b: QArray) -> QArray:
    """``a + b`` exactly (a common scalar denominator is kept as one)."""
    if isinstance(a.d, int) and isinstance(b.d, int):
        if a.d == b.d:
            return QArray(a.n + b.n, a.d)
        m = math.lcm(a.d, b.d)
        return QArray(a.n * (m // a.d) + b.n * (m // b.d), m)
    return QArray(a.n * b.d + b.n * a.d, a.d * b.d)


def q_neg(a: QArray) -> QArray:
    """``−a``."""
    return QArray(-a.n, a.d)


def q_sub(a: QArray, b: QArray) -> QArray:
    """``a − b`` exactly."""
    return q_add(a, q_neg(b))


def q_mul(a: QArray, b: QArray) -> QArray:
    """``a · b`` exactly."""
    return QArray(a.n * b.n, a.d * b.d)


def q_sign(a: QArray) -> np.ndarray:
    """The sign of each element (−1, 0, 1) as an int array."""
    n = np.asarray(a.n, dtype=object)
    return (n > 0).astype(np.int8) - (n < 0).astype(np.int8)


def q_le(a: QArray, b: QArray) -> np.ndarray:
    """``a ≤ b`` elementwise (a bool array)."""
    return np.asarray(a.n * b.d <= b.n * a.d, dtype=bool)


def q_lt(a: QArray, b: QArray) -> np.ndarray:
    """``a < b`` elementwise (a bool array)."""
    return np.asarray(a.n * b.d < b.n * a.d, dtype=bool)


def _where(c: np.ndarray, a: QArray, b: QArray) -> QArray:
    if isinstance(a.d, int) and isinstance(b.d, int) and a.d == b.d:
        return QArray(np.where(c, a.n, b.n), a.d)
    return QArray(np.where(c, a.n, b.n), np.where(c, a.d, b.d))


def q_min(a: QArray, b: QArray) -> QArray:
    """Elementwise minimum."""
    return _where(q_le(a, b), a, b)


def q_max(a: QArray, b: QArray) -> QArray:
    """Elementwise maximum."""
    return _where(q_le(a, b), b, a)


def q_inv(a: QArray) -> tuple[QArray, np.ndarray]:
    """``1/a`` and the mask of the elements that are 0 (there the value is a placeholder)."""
    s = q_sign(a)
    zero = s == 0
    n = np.asarray(a.n, dtype=object)
    sgn = np.where(zero, 1, s).astype(object)
    return QArray(a.d * sgn, np.where(zero, 1, n * sgn)), zero


def q_pow(a: QArray, k: int) -> QArray:
    """``a^k`` for an integer ``k ≥ 0``."""
    return QArray(a.n ** k, a.d ** k)


class QInterval:
    """A rational interval ``[lo, hi]`` per element, exact when ``lo is hi``; ``bad`` marks the
    elements where the expression is not defined (the module docstring)."""

    __slots__ = ("lo", "hi", "bad")

    def __init__(self, lo: QArray, hi: QArray | None = None, bad: Any = False):
        self.lo = lo
        self.hi = lo if hi is None else hi
        self.bad = bad

    @property
    def exact(self) -> bool:
        """Whether every element is a single rational (``lo is hi``)."""
        return self.lo is self.hi


def _bad(*xs: QInterval) -> Any:
    b: Any = False
    for x in xs:
        b = b | x.bad
    return b


def _hull(vals: list[QArray]) -> tuple[QArray, QArray]:
    lo = hi = vals[0]
    for v in vals[1:]:
        lo, hi = q_min(lo, v), q_max(hi, v)
    return lo, hi


def iq_mul(a: QInterval, b: QInterval) -> QInterval:
    """The product: exact for exact operands, else the hull of the four endpoint products."""
    if a.exact and b.exact:
        return QInterval(q_mul(a.lo, b.lo), bad=_bad(a, b))
    lo, hi = _hull([q_mul(x, y) for x in (a.lo, a.hi) for y in (b.lo, b.hi)])
    return QInterval(lo, hi, _bad(a, b))


def iq_div(a: QInterval, b: QInterval) -> QInterval:
    """The quotient; ``bad`` where the divisor (interval) contains 0."""
    if b.exact:
        inv, zero = q_inv(b.lo)
        return iq_mul(a, QInterval(inv, bad=_bad(b) | zero))
    s_lo, s_hi = q_sign(b.lo), q_sign(b.hi)
    zero = (s_lo <= 0) & (s_hi >= 0)
    i_lo, z1 = q_inv(b.hi)
    i_hi, z2 = q_inv(b.lo)
    return iq_mul(a, QInterval(i_lo, i_hi, _bad(b) | zero | z1 | z2))


def iq_pow(a: QInterval, k: int) -> QInterval:
    """``a^k`` for an integer k (k < 0 through :func:`iq_div`)."""
    if k < 0:
        return iq_div(QInterval(QArray(1)), iq_pow(a, -k))
    if k == 0:
        return QInterval(QArray(1), bad=a.bad)
    if a.exact:
        return QInterval(q_pow(a.lo, k), bad=a.bad)
    p_lo, p_hi = q_pow(a.lo, k), q_pow(a.hi, k)
    if k % 2:
        return QInterval(p_lo, p_hi, a.bad)      # odd powers increase
    through = (q_sign(a.lo) <= 0) & (q_sign(a.hi) >= 0)
    lo = _where(through, QArray(0), q_min(p_lo, p_hi))
    return QInterval(lo, q_max(p_lo, p_hi), a.bad)


def _elementwise(a: QInterval, fn) -> QInterval:
    """Apply ``fn(lo, hi) -> (lo, hi)`` (Fractions, dyadic results with COEFF_BITS fraction
    bits) to every element; an element where fn raises ValueError is bad."""
    size = int(np.broadcast_shapes(np.shape(a.lo.n), np.shape(a.hi.n), np.shape(a.bad),
                                   (1,))[0])
    los, his = a.lo.fractions(size), a.hi.fractions(size)
    bad = np.broadcast_to(np.asarray(a.bad, dtype=bool), (size,)).copy()
    s = 1 << COEFF_BITS
    n_lo = np.empty(size, dtype=object)
    n_hi = np.empty(size, dtype=object)
    for i, (x, y) in enumerate(zip(los, his)):
        if bad[i]:
            n_lo[i] = n_hi[i] = 0
            continue
        try:
            lo, hi = fn(x, y)
        except ValueError:
            bad[i] = True
            n_lo[i] = n_hi[i] = 0
            continue
        n_lo[i], n_hi[i] = math.floor(lo * s), math.ceil(hi * s)
    return QInterval(QArray(n_lo, s), QArray(n_hi, s), bad)


def _trig(which: int):
    def fn(x: Fraction, y: Fraction) -> tuple[Fraction, Fraction]:
        lo, hi = sin_cos_at(x)[which]
        r = y - x                      # |sin' | = |cos'| ≤ 1: the value moves at most y − x
        return max(lo - r, Fraction(-1)), min(hi + r, Fraction(1))
    return fn


def _exp(x: Fraction, y: Fraction) -> tuple[Fraction, Fraction]:
    return exp_at(x)[0], exp_at(y)[1]            # exp increases


def _sqrt(x: Fraction, y: Fraction) -> tuple[Fraction, Fraction]:
    return sqrt_at(x)[0], sqrt_at(y)[1]          # sqrt increases; raises below 0


class ExactOps:
    """The exact rational interpretation of :mod:`satsynth.model.expr` (module docstring)."""

    @staticmethod
    def const(v: Fraction) -> QInterval:
        """A constant: itself."""
        return QInterval(QArray.of(Fraction(v)))

    @staticmethod
    def add(a: QInterval, b: QInterval) -> QInterval:
        """``a + b``."""
        if a.exact and b.exact:
            return QInterval(q_add(a.lo, b.lo), bad=_bad(a, b))
        return QInterval(q_add(a.lo, b.lo), q_add(a.hi, b.hi), _bad(a, b))

    @staticmethod
    def neg(a: QInterval) -> QInterval:
        """``−a``."""
        if a.exact:
            return QInterval(q_neg(a.lo), bad=a.bad)
        return QInterval(q_neg(a.hi), q_neg(a.lo), a.bad)

    @staticmethod
    def sub(a: QInterval, b: QInterval) -> QInterval:
        """``a − b``."""
        return ExactOps.add(a, ExactOps.neg(b))

    mul = staticmethod(iq_mul)
    div = staticmethod(iq_div)
    pow = staticmethod(iq_pow)

    @staticmethod
    def sin(a: QInterval) -> QInterval:
        """sin, enclosed (:func:`~.rational.sin_cos_at`)."""
        return _elementwise(a, _trig(0))

    @staticmethod
    def cos(a: QInterval) -> QInterval:
        """cos, enclosed (:func:`~.rational.sin_cos_at`)."""
        return _elementwise(a, _trig(1))

    @staticmethod
    def exp(a: QInterval) -> QInterval:
        """exp, enclosed (:func:`~.rational.exp_at`)."""
        return _elementwise(a, _exp)

    @staticmethod
    def sqrt(a: QInterval) -> QInterval:
        """sqrt, enclosed (:func:`~.rational.sqrt_at`); bad below 0."""
        return _elementwise(a, _sqrt)
