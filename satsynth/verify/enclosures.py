"""Exact rational enclosures: the binary value of a double, dyadic rounding, sin/cos/exp at a
rational point (from :mod:`satsynth.model.rational`, re-exported), and Taylor models with a
rigorous remainder (SPEC §8; docs/z3-verification.md, "Taylor models: the remainder argument").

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
from typing import Any

import numpy as np

# the rigorous enclosures at a rational point live on the model floor (the abstraction decides
# faces with them); re-exported here, where the Taylor models are built on them
from ..model.rational import COEFF_BITS, E_BOUND, GUARD_BITS, dyadic_outward, exp_at, sin_cos_at

__all__ = ["COEFF_BITS", "E_BOUND", "GUARD_BITS", "CENTRE_BITS", "MAX_DEGREE", "EXP_SUP_BITS",
           "binary_fraction", "dyadic_outward", "dyadic_nearest", "sin_cos_at", "exp_at",
           "TaylorModel", "taylor_model"]

#: the Taylor centre is a dyadic rational with this many fraction bits: close enough to the
#: midpoint, and short, so that the polynomial's z3 numerals stay small
CENTRE_BITS = 30
#: the highest Taylor degree tried; the remainder stays rigorous at any degree, a capped
#: degree only makes a proof less likely
MAX_DEGREE = 24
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


def dyadic_nearest(q: Fraction, bits: int = CENTRE_BITS) -> Fraction:
    """The multiple of ``2^-bits`` nearest to ``q`` (ties to even)."""
    s = 1 << bits
    return Fraction(round(q * s), s)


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
