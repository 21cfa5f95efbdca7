"""Vectorised interval arithmetic with exact directed rounding (the abstraction's Φ, SPEC §3).

Every operation returns an interval that contains the exact real result for every point of its
operands. ``+ - * /`` and ``sqrt`` are rounded *exactly* in the right direction: an error-free
transformation (TwoSum, Dekker's TwoProduct) tells whether the rounded float is above or below
the true value, and only then is the bound moved one ulp. So results that are exact in floating
point stay exact — numbers on grid lines do not grow spurious successors — and inexact ones are
always enclosed. ``sin cos exp`` come from libm/numpy, which is not correctly rounded: they are
padded by :data:`TRANSCENDENTAL_ULPS` ulps (SPEC §8). Overflow, underflow and NaN fall back to
padding or to ``±inf``, which is always sound.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

TRANSCENDENTAL_ULPS = 4
_INF = np.inf
_SPLIT = 134217729.0  # 2**27 + 1, Dekker's splitter
_TINY = 2.0 ** -960    # below this, products may lose the exactness of TwoProduct
_ULPS_SMALL = 512      # below this size, _ulps calls np.nextafter directly
_MODERATE = 2.0 ** 470  # iv_mul's fast path: endpoints 0 or of magnitude in [2^-470, 2^470]


def _ulps(x, move, steps):
    """``np.where(move, x moved |steps| ulps up (steps > 0) or down (steps < 0), x)``, bit for
    bit what repeated ``np.nextafter`` gives, at the cost of a few integer operations.

    On the int64 view of a double, moving away from zero is +1 and towards zero −1 (for either
    sign), so one ulp up is ``i + sgn`` and one down ``i − sgn`` with ``sgn = (i >> 63) | 1``
    (+1 for a clear sign bit, −1 for a set one). That is exact for every finite double except
    where the move crosses zero (+0 down, −0 up, subnormals moved past 0): there the integer
    wraps into the NaN patterns ±0x7FF…F. A move past ±max lands on ±inf or on NaN patterns.
    So wherever the result or x is not finite (±0 crossings, ±inf, NaN, overflow) it is redone
    by np.nextafter — rare, and exactly the reference.
    """
    x = np.asarray(x, dtype=np.float64)
    toward = _INF if steps > 0 else -_INF
    if x.size < _ULPS_SMALL:   # fewer numpy calls win on small arrays
        r = x
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(abs(steps)):
                r = np.nextafter(r, toward)
        return np.where(move, r, x)
    i = x.view(np.int64)
    sgn = (i >> 63) | 1
    if abs(steps) != 1:
        sgn *= abs(steps)
    d = move * sgn
    r = (i + d if steps > 0 else i - d).view(np.float64)
    fix = ~(np.isfinite(r) & np.isfinite(x))
    if fix.any():
        xs = np.broadcast_to(x, r.shape)[fix]
        ref = xs
        with np.errstate(over="ignore", invalid="ignore"):
            for _ in range(abs(steps)):
                ref = np.nextafter(ref, toward)
        r[fix] = np.where(np.broadcast_to(move, r.shape)[fix], ref, xs)
    return r


def _down(x, n=1):
    """x moved n ulps down (np.nextafter towards −inf, n times)."""
    return _ulps(x, True, -n)


def _up(x, n=1):
    """x moved n ulps up (np.nextafter towards +inf, n times)."""
    return _ulps(x, True, n)


def _two_sum(a, b):
    s = a + b
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    return s, e


def _two_prod(a, b):
    p = a * b
    c = _SPLIT * a
    ah = c - (c - a)
    al = a - ah
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def _directed(s, e, exact_ok):
    """Bounds of the real value s + e (e the exact error), padding where exactness is lost."""
    bad = ~exact_ok | ~np.isfinite(e)
    return _ulps(s, bad | (e < 0), -1), _ulps(s, bad | (e > 0), 1)


def add_down(a, b):
    """a + b rounded down exactly (``_directed(s, e, isfinite(s))[0]``, one side only)."""
    with np.errstate(invalid="ignore", over="ignore"):
        s, e = _two_sum(a, b)
        return _ulps(s, ~np.isfinite(s) | ~np.isfinite(e) | (e < 0), -1)


def add_up(a, b):
    """a + b rounded up exactly (``_directed(s, e, isfinite(s))[1]``, one side only)."""
    with np.errstate(invalid="ignore", over="ignore"):
        s, e = _two_sum(a, b)
        return _ulps(s, ~np.isfinite(s) | ~np.isfinite(e) | (e > 0), 1)


def _mul_bounds(a, b):
    with np.errstate(invalid="ignore", over="ignore", under="ignore"):
        p, e = _two_prod(a, b)
        ok = np.isfinite(p) & ((np.abs(p) > _TINY) | (p == 0)) & (np.abs(a) < 1e290) & (np.abs(b) < 1e290)
        ok &= ~((p == 0) & (a != 0) & (b != 0))  # underflow to zero
        lo, hi = _directed(p, e, ok)
        # 0 * inf and friends: be safe
        nan = np.isnan(p)
        return np.where(nan, -_INF, lo), np.where(nan, _INF, hi)


def _div_bounds(a, b):
    with np.errstate(invalid="ignore", over="ignore", under="ignore", divide="ignore"):
        q = a / b
        p, e = _two_prod(q, b)
        r = (a - p) - e          # sign of a - q*b, exact in sign (Sterbenz)
        err = np.where(b > 0, r, -r)  # > 0: the true quotient is above q
        # the residual a - q·b is exact only if q·b (≈ a) does not underflow either
        ok = np.isfinite(q) & (np.abs(q) > _TINY) & (np.abs(b) < 1e290) & (np.abs(a) < 1e290)
        ok &= (np.abs(a) > _TINY) & (np.abs(b) > _TINY)
        ok |= (a == 0) & (b != 0)
        lo, hi = _directed(q, np.where(ok, err, np.nan), ok)
        nan = np.isnan(q)
        return np.where(nan, -_INF, lo), np.where(nan, _INF, hi)


def fraction_bounds(q: Fraction) -> tuple[float, float]:
    """The two doubles enclosing the rational q (equal when q is a double). A rational beyond
    the largest double is enclosed by ``(max, inf)`` (or ``(-inf, -max)``): still sound, and
    the infinite bound is what the domain check (:mod:`satsynth.abstraction.domain`) refuses
    as an overflow — ``float(q)`` itself would raise :class:`OverflowError`."""
    try:
        f = float(q)
    except OverflowError:
        big = np.finfo(float).max
        return (big, math.inf) if q > 0 else (-math.inf, -big)
    fq = Fraction(f)
    if fq == q:
        return f, f
    if fq < q:
        return f, math.nextafter(f, math.inf)
    return math.nextafter(f, -math.inf), f


class Interval:
    """A vector of closed intervals ``[lo, hi]`` (numpy arrays of one shape)."""

    __slots__ = ("lo", "hi")

    def __init__(self, lo, hi=None):
        lo = np.asarray(lo, dtype=float)
        self.lo = lo
        self.hi = lo if hi is None else np.asarray(hi, dtype=float)

    @property
    def width(self):
        return self.hi - self.lo

    def __repr__(self):
        return f"Interval({self.lo!r}, {self.hi!r})"

    def contains(self, x):
        return (self.lo <= x) & (x <= self.hi)

    def meet(self, other: "Interval") -> "Interval":
        """Intersection of two enclosures of the same quantity (both sound ⇒ so is this)."""
        return Interval(np.maximum(self.lo, other.lo), np.minimum(self.hi, other.hi))


def _as_iv(x) -> Interval:
    if isinstance(x, Interval):
        return x
    if isinstance(x, Fraction):
        lo, hi = fraction_bounds(x)
        return Interval(lo) if lo == hi else Interval(lo, hi)   # a double: a point (lo is hi)
    return Interval(x)


def iv_add(a, b):
    """Interval sum, each bound rounded exactly in its direction."""
    a, b = _as_iv(a), _as_iv(b)
    return Interval(add_down(a.lo, b.lo), add_up(a.hi, b.hi))


def iv_neg(a):
    """Interval negation (exact)."""
    a = _as_iv(a)
    return Interval(-a.hi, -a.lo)


def iv_sub(a, b):
    """Interval difference, rounded exactly."""
    return iv_add(a, iv_neg(b))


def _split(x):
    """Dekker's split x = h + l (as in :func:`_two_prod`)."""
    c = _SPLIT * x
    h = c - (c - x)
    return h, x - h


def _moderate(x) -> bool:
    """Every element is 0 or of magnitude in [2^-470, 2^470]. A product of two such numbers is
    exactly 0 (a zero factor) or of magnitude in [2^-940, 2^940]: TwoProduct is exact, no split
    overflows, nothing is NaN or infinite — :func:`_mul_bounds`' exactness test holds for it."""
    ax = np.abs(x)
    return bool(np.all((ax <= _MODERATE) & ((ax >= 1.0 / _MODERATE) | (ax == 0))))


def _min2(x, y):
    return x if x is y else np.minimum(x, y)


def _max2(x, y):
    return x if x is y else np.maximum(x, y)


def iv_mul(a, b):
    """Interval product: the hull of the four endpoint products, each rounded exactly.

    Fast path (every endpoint moderate, :func:`_moderate`): rounding down is monotone, so the
    minimum of the four products rounded down is the minimum m of the four float products,
    moved one ulp down iff a product equal to m has a negative TwoProduct error (any other
    product p > m rounds down to at least m). That is the same double as the minimum of the
    four directed roundings, without rounding each; likewise for the maximum. Each endpoint is
    split once, and a point operand (``lo is hi``) contributes one endpoint, not two.
    """
    a, b = _as_iv(a), _as_iv(b)
    xs = (a.lo,) if a.lo is a.hi else (a.lo, a.hi)
    ys = (b.lo,) if b.lo is b.hi else (b.lo, b.hi)
    if all(_moderate(v) for v in xs + ys):
        sx = [_split(x) for x in xs]
        sy = [_split(y) for y in ys]
        ps, es = [], []
        for x, (xh, xl) in zip(xs, sx):
            for y, (yh, yl) in zip(ys, sy):
                p = x * y
                ps.append(p)
                es.append(((xh * yh - p) + xh * yl + xl * yh) + xl * yl)
        ny = len(ys)
        # the four products (alo·blo, alo·bhi, ahi·blo, ahi·bhi), duplicates for point operands,
        # reduced in the same order as the general path (the same zero sign on ties)
        four = [ps[i * ny + j] for i in (0, len(xs) - 1) for j in (0, ny - 1)]
        m_lo = _min2(_min2(four[0], four[1]), _min2(four[2], four[3]))
        m_hi = _max2(_max2(four[0], four[1]), _max2(four[2], four[3]))
        mv_lo = mv_hi = False
        for p, e in zip(ps, es):
            mv_lo = mv_lo | ((p == m_lo) & (e < 0))
            mv_hi = mv_hi | ((p == m_hi) & (e > 0))
        return Interval(_ulps(m_lo, mv_lo, -1), _ulps(m_hi, mv_hi, 1))
    return _iv_mul_hull(a, b)


def _iv_mul_hull(a, b):
    """The general product: each of the four endpoint products rounded by _mul_bounds."""
    los, his = [], []
    for x in (a.lo, a.hi):
        for y in (b.lo, b.hi):
            lo, hi = _mul_bounds(x, y)
            los.append(lo)
            his.append(hi)
    lo = np.minimum(np.minimum(los[0], los[1]), np.minimum(los[2], los[3]))
    hi = np.maximum(np.maximum(his[0], his[1]), np.maximum(his[2], his[3]))
    return Interval(lo, hi)


def iv_div(a, b):
    """Interval quotient; a divisor interval containing 0 gives (−∞, ∞)."""
    a, b = _as_iv(a), _as_iv(b)
    zero_in = (b.lo <= 0) & (b.hi >= 0)
    los, his = [], []
    with np.errstate(divide="ignore", invalid="ignore"):
        for x in (a.lo, a.hi):
            for y in (b.lo, b.hi):
                lo, hi = _div_bounds(x, np.where(zero_in, 1.0, y))
                los.append(lo)
                his.append(hi)
    lo = np.minimum(np.minimum(los[0], los[1]), np.minimum(los[2], los[3]))
    hi = np.maximum(np.maximum(his[0], his[1]), np.maximum(his[2], his[3]))
    # a divisor interval containing 0: the quotient is unbounded — sound, and it sends the
    # cell to the sink downstream.
    return Interval(np.where(zero_in, -_INF, lo), np.where(zero_in, _INF, hi))


#: up to this exponent a power is the product of k factors, one rounding after each (the
#: results of every earlier version, bit for bit); above it, exponentiation by squaring
POW_LINEAR_MAX = 16


def _pow_nonneg(m_lo, m_hi, k):
    """[m_lo^k, m_hi^k] rounded outward, for 0 <= m_lo <= m_hi and k >= 1.

    Every factor is ≥ 0, so a product of lower bounds rounded down is a lower bound of the
    product (and likewise up): any order of the multiplications is sound. Up to
    :data:`POW_LINEAR_MAX` the factors are multiplied one by one; above, by squaring, in
    O(log k) multiplications — ``x**100000000`` must not take 10^8 of them (issue 10).
    """
    if k <= POW_LINEAR_MAX:
        lo, hi = m_lo, m_hi
        for _ in range(k - 1):
            lo = _mul_bounds(lo, m_lo)[0]
            hi = _mul_bounds(hi, m_hi)[1]
        return np.maximum(lo, 0.0), hi
    r_lo = r_hi = None
    b_lo, b_hi, e = m_lo, m_hi, k
    while e:
        if e & 1:
            r_lo = b_lo if r_lo is None else np.maximum(_mul_bounds(r_lo, b_lo)[0], 0.0)
            r_hi = b_hi if r_hi is None else _mul_bounds(r_hi, b_hi)[1]
        e >>= 1
        if e:
            b_lo = np.maximum(_mul_bounds(b_lo, b_lo)[0], 0.0)
            b_hi = _mul_bounds(b_hi, b_hi)[1]
    return np.maximum(r_lo, 0.0), r_hi


def iv_pow(a, k: int):
    """Interval integer power (even powers of a sign-changing interval start at 0)."""
    a = _as_iv(a)
    if k == 0:
        return Interval(np.ones_like(a.lo))
    if k < 0:
        return iv_div(Interval(np.ones_like(a.lo)), iv_pow(a, -k))
    if k == 1:
        return a
    if k % 2 == 0:
        absl, absh = np.abs(a.lo), np.abs(a.hi)
        m_hi = np.maximum(absl, absh)
        m_lo = np.where((a.lo <= 0) & (a.hi >= 0), 0.0, np.minimum(absl, absh))
        return Interval(*_pow_nonneg(m_lo, m_hi, k))
    # odd: increasing; x^k = sign(x) |x|^k
    lo_mag = _pow_nonneg(np.abs(a.lo), np.abs(a.lo), k)
    hi_mag = _pow_nonneg(np.abs(a.hi), np.abs(a.hi), k)
    lo = np.where(a.lo >= 0, lo_mag[0], -lo_mag[1])
    hi = np.where(a.hi >= 0, hi_mag[1], -hi_mag[0])
    return Interval(lo, hi)


def _pad(lo, hi, exact):
    n = TRANSCENDENTAL_ULPS
    return _ulps(lo, ~exact, -n), _ulps(hi, ~exact, n)


def _contains_point(a, b, phase, period=2 * math.pi):
    """Whether [a, b] contains phase + k·period for some integer k (erring towards yes)."""
    slack = 1e-12 * (1.0 + np.abs(a) + np.abs(b))
    k = np.ceil((a - slack - phase) / period)
    return phase + k * period <= b + slack


def _trig(a, fn, max_at: float, min_at: float):
    """sin/cos over intervals: endpoint values padded, ±1 wherever a maximum (at
    ``max_at + 2kπ``) or a minimum (at ``min_at + 2kπ``) lies inside."""
    a = _as_iv(a)
    with np.errstate(invalid="ignore"):
        fa, fb = fn(a.lo), fn(a.hi)
        lo, hi = np.minimum(fa, fb), np.maximum(fa, fb)
        exact = (a.lo == 0) & (a.hi == 0)
        lo, hi = _pad(lo, hi, exact)
        hi = np.where(_contains_point(a.lo, a.hi, max_at), 1.0, hi)
        lo = np.where(_contains_point(a.lo, a.hi, min_at), -1.0, lo)
        wide = ~np.isfinite(a.lo) | ~np.isfinite(a.hi) | (a.hi - a.lo >= 6.28)
        return Interval(np.where(wide, -1.0, np.maximum(lo, -1.0)),
                        np.where(wide, 1.0, np.minimum(hi, 1.0)))


def iv_sin(a):
    """sin over intervals (libm values padded, ±1 at enclosed extrema)."""
    return _trig(a, np.sin, math.pi / 2, -math.pi / 2)


def iv_cos(a):
    """cos over intervals (libm values padded, ±1 at enclosed extrema)."""
    return _trig(a, np.cos, 0.0, math.pi)


def iv_exp(a):
    """exp over intervals (increasing; libm values padded)."""
    a = _as_iv(a)
    with np.errstate(over="ignore"):
        lo, hi = np.exp(a.lo), np.exp(a.hi)
    exact_lo, exact_hi = a.lo == 0, a.hi == 0
    lo = np.maximum(_ulps(lo, ~exact_lo, -TRANSCENDENTAL_ULPS), 0.0)   # exp(0) = 1 stays
    hi = _ulps(hi, ~exact_hi, TRANSCENDENTAL_ULPS)
    return Interval(lo, hi)


def _sqrt_bounds(x):
    with np.errstate(invalid="ignore"):
        r = np.sqrt(x)
        p, e = _two_prod(r, r)
        d = (p - x) + e                 # sign of r² - x
        ok = np.isfinite(r) & ((r > 1e-150) | (r == 0)) & (r < 1e150)
        lo, hi = _directed(r, np.where(ok, -d, np.nan), ok)
        return np.maximum(lo, 0.0), hi


def iv_sqrt(a):
    """sqrt over the part of the interval where it is defined (the dynamics' domain)."""
    a = _as_iv(a)
    lo = _sqrt_bounds(np.maximum(a.lo, 0.0))[0]
    hi = _sqrt_bounds(np.maximum(a.hi, 0.0))[1]
    hi = np.where(np.isnan(a.hi), _INF, hi)
    return Interval(lo, hi)


class IntervalOps:
    """The interval interpretation of :mod:`satsynth.expr`."""

    const = staticmethod(lambda v: _as_iv(v))
    add = staticmethod(iv_add)
    sub = staticmethod(iv_sub)
    mul = staticmethod(iv_mul)
    div = staticmethod(iv_div)
    neg = staticmethod(iv_neg)
    pow = staticmethod(iv_pow)
    sin = staticmethod(iv_sin)
    cos = staticmethod(iv_cos)
    exp = staticmethod(iv_exp)
    sqrt = staticmethod(iv_sqrt)
