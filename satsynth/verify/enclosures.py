"""Exact rational enclosures: the binary value of a double, dyadic rounding, sin/cos/exp at a
rational point, and Taylor models with a rigorous remainder (SPEC §8; docs/z3-verification.md,
"Taylor models: the remainder argument").

z3 has no usable sin, cos or exp (SPEC §8), so :mod:`.z3ops` encloses ``f(t)`` for
``f ∈ {sin, cos, exp}`` by a :class:`TaylorModel`: ``|f(t) − P(t − c)| ≤ R`` for every t in a
rational interval ``[lo, hi]``. Everything here is exact :class:`fractions.Fraction`
arithmetic, so the remainder is rigorous; only the degree (completeness, never soundness)
depends on the requested tolerance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Any

import numpy as np

#: dyadic precision (fraction bits) of the rational enclosures of sin c, cos c and e^c. The
#: Taylor coefficients are their midpoints and their radii (≤ 2^-121 ≈ 4e-37) are added to the
#: remainder: far below the tolerance of every face but the tightest retries, and sound always
COEFF_BITS = 120
#: a series is summed until its Lagrange bound is 2^GUARD_BITS below the rounding step
#: 2^-bits, so that rounding outward, not truncation, dominates the enclosure's width
GUARD_BITS = 8
#: the Taylor centre is a dyadic rational with this many fraction bits: close enough to the
#: midpoint, and short, so that the polynomial's z3 numerals stay small
CENTRE_BITS = 30
#: the highest Taylor degree tried; the remainder stays rigorous at any degree, a capped
#: degree only makes a proof less likely
MAX_DEGREE = 24
#: an integer above e, so ``E_BOUND**⌈|c|⌉ ≥ e^|c|`` bounds the derivatives of exp on [0, |c|]
E_BOUND = 3
#: the sup of exp on [lo, hi] is taken at hi rounded *up* to this many fraction bits: few
#: distinct points, so :func:`exp_at`'s cache answers most of them
EXP_SUP_BITS = 8


# -- exact numbers ----------------------------------------------------------------------------
def binary_fraction(x: Any) -> Fraction:
    """The exact rational value of a float / int / Fraction: a float is its *binary* value
    (``0.1`` is 3602879701896397/2^55), the number the computer holds (SPEC §8).

    Contrast :func:`satsynth.model.expr.decimal_fraction`, the number a user *wrote*
    (``0.1`` is 1/10). Φ's float bounds enter a proof by this conversion. Raises
    :class:`ValueError` for a non-finite float.
    """
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (int, np.integer)):
        return Fraction(int(x))
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r} is not a finite number")
    return Fraction(x)


def dyadic_outward(lo: Fraction, hi: Fraction, bits: int) -> tuple[Fraction, Fraction]:
    """``[lo, hi]`` rounded outward to multiples of ``2^-bits``."""
    s = 1 << bits
    return Fraction(math.floor(lo * s), s), Fraction(math.ceil(hi * s), s)


def dyadic_nearest(q: Fraction, bits: int = CENTRE_BITS) -> Fraction:
    """The multiple of ``2^-bits`` nearest to ``q`` (ties to even)."""
    s = 1 << bits
    return Fraction(round(q * s), s)


# -- rigorous rational enclosures of sin, cos, exp at a rational point ---------------------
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


def _derivatives(fname: str, c: Fraction) -> list[tuple[Fraction, Fraction]]:
    """Enclosures of f(c), f'(c), f''(c), f'''(c) (they repeat with period 4; exp: all e^c)."""
    if fname == "exp":
        e = exp_at(c)
        return [e, e, e, e]
    (sl, sh), (cl, ch) = sin_cos_at(c)
    sin_, cos_, msin, mcos = (sl, sh), (cl, ch), (-sh, -sl), (-ch, -cl)
    if fname == "sin":
        return [sin_, cos_, msin, mcos]
    if fname == "cos":
        return [cos_, msin, mcos, sin_]
    raise ValueError(fname)


# -- Taylor models ------------------------------------------------------------------------------
@dataclass(frozen=True)
class TaylorModel:
    """``f(t) ∈ P(t − c) ± R`` for every t in [lo, hi]; ``coeffs[k]`` of ``(t − c)^k``
    (docs/z3-verification.md, "Taylor models"); built by :func:`taylor_model`."""

    fname: str
    lo: Fraction
    hi: Fraction
    centre: Fraction
    coeffs: tuple[Fraction, ...]
    remainder: Fraction

    def poly(self, t: Fraction) -> Fraction:
        """``P(t − c)``, exactly (Horner)."""
        h = t - self.centre
        acc = Fraction(0)
        for a in reversed(self.coeffs):
            acc = acc * h + a
        return acc


def taylor_model(fname: str, lo: Fraction, hi: Fraction, tol: Fraction) -> TaylorModel:
    """The Taylor model of ``fname`` (sin, cos or exp) on ``[lo, hi]`` (rationals) with
    remainder about ``≤ tol``.

    The degree N is the least with ``M r^(N+1)/(N+1)! ≤ tol`` (capped at :data:`MAX_DEGREE`),
    ``M ≥ sup |f^(N+1)|`` on [lo, hi] (1 for sin and cos, an upper bound of e^hi for exp) and
    ``r`` the larger distance from the dyadic centre to an end. The coefficients are the
    midpoints of the enclosures of ``f^(k)(c)/k!``; their radii times ``r^k`` are added to the
    Lagrange bound, so the returned remainder is rigorous whatever the degree.
    """
    if not lo <= hi:
        raise ValueError("empty interval")
    c = dyadic_nearest((lo + hi) / 2)
    c = min(max(c, lo), hi)
    r = max(hi - c, c - lo)
    if fname == "exp":
        M = exp_at(dyadic_outward(hi, hi, EXP_SUP_BITS)[1])[1]   # sup of every derivative
    else:
        M = Fraction(1)
    ders = _derivatives(fname, c)
    N, bound, fact = 0, M * r, 1
    while N < MAX_DEGREE and bound > tol:
        N += 1
        fact *= N + 1
        bound = M * r ** (N + 1) / fact
    coeffs, slack = [], bound
    kfact = 1
    for k in range(N + 1):
        if k:
            kfact *= k
        dlo, dhi = ders[k % 4]
        mid = (dlo + dhi) / 2                       # dyadic: the enclosure ends are dyadic
        coeffs.append(mid / kfact)
        slack += (dhi - dlo) / 2 / kfact * r ** k   # coefficient error, times |t − c|^k ≤ r^k
    return TaylorModel(fname, lo, hi, c, tuple(coeffs), slack)
