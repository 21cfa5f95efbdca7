"""Rigorous rational enclosures of sin, cos, exp and sqrt at a rational point, and dyadic
rounding (SPEC §3 "Faces are decided exactly", §8).

Everything is exact :class:`fractions.Fraction` arithmetic: a series is summed until its
Lagrange remainder is far below the requested step, and the enclosure is rounded *outward* to
multiples of ``2^-bits``, so the true value always lies inside. The abstraction uses these to
decide a face exactly at a mixed-monotone corner (:mod:`satsynth.model.exact`); the z3 floor
builds its Taylor models on them (:mod:`satsynth.verify.enclosures` re-exports them).
"""
from __future__ import annotations

import math
from fractions import Fraction
from functools import lru_cache

#: dyadic precision (fraction bits) of the rational enclosures of sin c, cos c, e^c and √c:
#: their radii (≤ 2^-121 ≈ 4e-37) are far below any difference a face decision has to see
COEFF_BITS = 120
#: a series is summed until its Lagrange bound is 2^GUARD_BITS below the rounding step
#: 2^-bits, so that rounding outward, not truncation, dominates the enclosure's width
GUARD_BITS = 8
#: an integer above e, so ``E_BOUND**⌈|c|⌉ ≥ e^|c|`` bounds the derivatives of exp on [0, |c|]
E_BOUND = 3


def dyadic_outward(lo: Fraction, hi: Fraction, bits: int) -> tuple[Fraction, Fraction]:
    """``[lo, hi]`` rounded outward to multiples of ``2^-bits``."""
    s = 1 << bits
    return Fraction(math.floor(lo * s), s), Fraction(math.ceil(hi * s), s)


@lru_cache(maxsize=4096)
def sin_cos_at(c: Fraction, bits: int = COEFF_BITS
               ) -> tuple[tuple[Fraction, Fraction], tuple[Fraction, Fraction]]:
    """Rational enclosures ``((sin_lo, sin_hi), (cos_lo, cos_hi))`` of sin c and cos c.

    Exact rational partial sums of the series about 0, stopped at degree k−1 once the Lagrange
    bound ``|c|^k/k!`` (every derivative of sin and cos is at most 1) is below
    2^-(bits+:data:`GUARD_BITS`); then rounded outward to multiples of 2^-bits.
    """
    eps = Fraction(1, 1 << (bits + GUARD_BITS))
    s = co = Fraction(0)
    term = Fraction(1)        # c^k / k!
    k = 0
    while True:
        r = k % 4
        if r == 0:
            co += term
        elif r == 1:
            s += term
        elif r == 2:
            co -= term
        else:
            s -= term
        k += 1
        term = term * c / k
        if k > abs(c) and abs(term) <= eps:
            break
    rem = abs(term)
    return dyadic_outward(s - rem, s + rem, bits), dyadic_outward(co - rem, co + rem, bits)


@lru_cache(maxsize=4096)
def exp_at(c: Fraction, bits: int = COEFF_BITS) -> tuple[Fraction, Fraction]:
    """A rational enclosure of exp c: the series of e^|c| about 0, its remainder at most
    ``e^|c|·|c|^k/k! ≤ 3^⌈|c|⌉·|c|^k/k!`` (:data:`E_BOUND`); ``exp(−c) = 1/exp(c)``; rounded
    outward to multiples of 2^-bits."""
    a = abs(c)
    eps = Fraction(1, 1 << (bits + GUARD_BITS))
    total, term, k = Fraction(0), Fraction(1), 0
    while True:
        total += term
        k += 1
        term = term * a / k
        if k > a and E_BOUND ** math.ceil(a) * term <= eps * max(Fraction(1), total):
            break
    lo, hi = total, total + E_BOUND ** math.ceil(a) * term
    if c < 0:
        lo, hi = 1 / hi, 1 / lo
    return dyadic_outward(lo, hi, bits)


def sqrt_at(c: Fraction, bits: int = COEFF_BITS) -> tuple[Fraction, Fraction]:
    """A rational enclosure of √c for c ≥ 0: exact when c is the square of a rational, else
    ``isqrt`` of c scaled by 4^bits, rounded outward to multiples of 2^-bits."""
    if c < 0:
        raise ValueError("sqrt of a negative number")
    rn, rd = math.isqrt(c.numerator), math.isqrt(c.denominator)
    if rn * rn == c.numerator and rd * rd == c.denominator:
        r = Fraction(rn, rd)
        return r, r
    s = 1 << bits
    q = c * s * s                       # √c · 2^bits = √q
    m = math.isqrt(math.floor(q))       # m² ≤ ⌊q⌋ ≤ q < (m+1)²
    return Fraction(m, s), Fraction(m + 1, s)
