"""Interval primitives (satsynth.interval) against exact rationals and mpmath.

+ − × ÷ are checked against :class:`fractions.Fraction` (exact): the result must contain the
true range and, in the normal floating-point range, be the tightest directed rounding (the two
doubles around the exact bound; the double itself when it is exact). sqrt is checked exactly
through squares; sin, cos, exp against mpmath at 120 digits (true range via endpoints and the
critical points in between).
"""
from __future__ import annotations

import math
from fractions import Fraction as Fr

import mpmath
import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from satsynth.model import interval as I
mpmath.mp.dps = 120
SET = settings(max_examples=120, deadline=None)


def down(q: Fr) -> float:
    """The largest double ≤ q."""
    f = float(q)
    return f if Fr(f) <= q else math.nextafter(f, -math.inf)


def up(q: Fr) -> float:
    f = float(q)
    return f if Fr(f) >= q else math.nextafter(f, math.inf)


normal = st.floats(min_value=-1e100, max_value=1e100, allow_nan=False, allow_infinity=False
                   ).filter(lambda x: x == 0 or abs(x) > 1e-100)
anyfloat = st.floats(allow_nan=False, allow_infinity=False)
small = st.floats(min_value=-50, max_value=50, allow_nan=False, allow_infinity=False)


def iv(a, b=None):
    return I.Interval(np.array([a]), np.array([a if b is None else b]))


def bounds(x):
    return float(x.lo[0]), float(x.hi[0])


def encl(x, q: Fr):
    lo, hi = bounds(x)
    return (lo == -math.inf or Fr(lo) <= q) and (hi == math.inf or q <= Fr(hi))


def in_normal(*qs):
    return all(q == 0 or Fr(1, 2 ** 900) < abs(q) < Fr(2 ** 900) for q in qs)


# -- add / sub / mul / div: exact and tight ----------------------------------------------------
@SET
@given(normal, normal)
def test_add_sub_points_tight(a, b):
    for op, q in ((I.iv_add, Fr(a) + Fr(b)), (I.iv_sub, Fr(a) - Fr(b))):
        assert bounds(op(iv(a), iv(b))) == (down(q), up(q))


@SET
@given(normal, normal)
def test_mul_points_tight(a, b):
    q = Fr(a) * Fr(b)
    assume(in_normal(q))
    assert bounds(I.iv_mul(iv(a), iv(b))) == (down(q), up(q))


@SET
@given(normal, normal)
def test_div_points_tight(a, b):
    assume(b != 0)
    q = Fr(a) / Fr(b)
    assume(in_normal(q))
    assert bounds(I.iv_div(iv(a), iv(b))) == (down(q), up(q))


@pytest.mark.parametrize("a,b,q", [(0.1, 0.2, None), (0.5, 0.25, 0.125), (3.0, 7.0, 21.0),
                                   (2.0 ** 40, 2.0 ** -70, 2.0 ** -30), (-0.375, 8.0, -3.0)])
def test_exact_products_stay_exact(a, b, q):
    lo, hi = bounds(I.iv_mul(iv(a), iv(b)))
    if q is None:            # 0.1·0.2 is not a double: two adjacent doubles around it
        assert lo < hi and math.nextafter(lo, 1) == hi
        assert Fr(lo) < Fr(0.1) * Fr(0.2) < Fr(hi)
    else:
        assert lo == hi == q


def test_exact_quotients_and_sums_stay_exact():
    assert bounds(I.iv_div(iv(1.0), iv(4.0))) == (0.25, 0.25)
    assert bounds(I.iv_div(iv(-3.0), iv(0.5))) == (-6.0, -6.0)
    assert bounds(I.iv_add(iv(0.25), iv(0.5))) == (0.75, 0.75)
    assert bounds(I.iv_add(iv(1e16), iv(1.0))) == (1e16, math.nextafter(1e16, 2e16))
    lo, hi = bounds(I.iv_div(iv(1.0), iv(3.0)))
    assert Fr(lo) < Fr(1, 3) < Fr(hi) and math.nextafter(lo, 1) == hi


@SET
@given(anyfloat, anyfloat, anyfloat, anyfloat)
def test_mul_div_intervals_contain_any_float(a1, a2, b1, b2):
    """Interval × and ÷ over the whole double range (overflow, underflow, subnormals)."""
    a1, a2 = sorted((a1, a2))
    b1, b2 = sorted((b1, b2))
    prods = [Fr(x) * Fr(y) for x in (a1, a2) for y in (b1, b2)]
    m = I.iv_mul(iv(a1, a2), iv(b1, b2))
    assert encl(m, min(prods)) and encl(m, max(prods))
    if in_normal(*prods) and all(abs(v) < 1e290 for v in (a1, a2, b1, b2)):
        assert bounds(m) == (down(min(prods)), up(max(prods)))
    d = I.iv_div(iv(a1, a2), iv(b1, b2))
    if b1 <= 0 <= b2:
        assert bounds(d) == (-math.inf, math.inf)
    else:
        quots = [Fr(x) / Fr(y) for x in (a1, a2) for y in (b1, b2)]
        assert encl(d, min(quots)) and encl(d, max(quots))
        assert bounds(d)[0] <= bounds(d)[1]


@SET
@given(anyfloat, anyfloat)
def test_add_any_float(a, b):
    q = Fr(a) + Fr(b)
    s = I.iv_add(iv(a), iv(b))
    assert encl(s, q)
    if abs(q) < Fr(2 ** 1000):
        assert bounds(s) == (down(q), up(q))


@SET
@given(normal, normal, st.floats(0, 1), st.floats(0, 1))
def test_interval_add_mul_contain_interior(a1, a2, s, t):
    a1, a2 = sorted((a1, a2))
    x = Fr(a1) + Fr(s) * (Fr(a2) - Fr(a1))
    y = Fr(a1) + Fr(t) * (Fr(a2) - Fr(a1))
    assert encl(I.iv_mul(iv(a1, a2), iv(a1, a2)), x * y)
    assert encl(I.iv_add(iv(a1, a2), iv(-a2, -a1)), x - y)
    assert encl(I.iv_sub(iv(a1, a2), iv(a1, a2)), x - y)


# -- pow -------------------------------------------------------------------------------------
@SET
@given(st.floats(-1e20, 1e20), st.floats(-1e20, 1e20), st.integers(-5, 7))
def test_pow_contains_true_range(a, b, k):
    a, b = sorted((a, b))
    p = I.iv_pow(iv(a, b), k)
    if k < 0 and a <= 0 <= b:
        assert bounds(p) == (-math.inf, math.inf)
        return
    pts = [Fr(a), Fr(b)] + ([Fr(0)] if a < 0 < b else [])
    vals = [q ** k for q in pts]
    assert encl(p, min(vals)) and encl(p, max(vals))
    if k % 2 == 0 and k > 0:
        assert bounds(p)[0] >= 0


@pytest.mark.parametrize("a,b,k,exp", [
    (0.5, 0.5, 3, (0.125, 0.125)), (-0.5, 0.25, 2, (0.0, 0.25)), (-2.0, -1.0, 3, (-8.0, -1.0)),
    (-2.0, 3.0, 3, (-8.0, 27.0)), (2.0, 4.0, -2, (0.0625, 0.25)), (-1.0, 2.0, 0, (1.0, 1.0)),
    (-3.0, -2.0, 2, (4.0, 9.0)),
])
def test_pow_exact_cases(a, b, k, exp):
    assert bounds(I.iv_pow(iv(a, b), k)) == exp


# -- sqrt ------------------------------------------------------------------------------------
@SET
@given(st.floats(0, 1e300))
def test_sqrt_point_tight(x):
    lo, hi = bounds(I.iv_sqrt(iv(x)))
    assert Fr(lo) ** 2 <= Fr(x) <= Fr(hi) ** 2
    if 1e-290 < x < 1e290:     # (beyond, the code pads by design: still sound)
        r = math.sqrt(x)
        if Fr(r) ** 2 == Fr(x):
            assert lo == hi == r
        else:
            assert math.nextafter(lo, math.inf) == hi


@pytest.mark.parametrize("x,r", [(0.25, 0.5), (4.0, 2.0), (0.0, 0.0), (2.0 ** -100, 2.0 ** -50),
                                 (1e10 ** 2, 1e10)])
def test_sqrt_exact(x, r):
    assert bounds(I.iv_sqrt(iv(x))) == (r, r)


# -- sin, cos, exp against mpmath -------------------------------------------------------------
def _mp_range(f, a, b, crit):
    """True [min, max] of f on [a, b] (mpmath), f having extrema only at the crit points."""
    A, B = mpmath.mpf(a), mpmath.mpf(b)
    vals = [f(A), f(B)]
    if crit is not None:
        phase, period = crit
        k = mpmath.ceil((A - phase) / period)
        while phase + k * period <= B and len(vals) < 8:
            vals.append(f(phase + k * period))
            k += 1
    return min(vals), max(vals)


def _check_transcendental(op, f, crit, a, b, ulps=12):
    a, b = sorted((a, b))
    lo, hi = bounds(op(iv(a, b)))
    tlo, thi = _mp_range(f, a, b, crit)
    assert mpmath.mpf(lo) <= tlo and thi <= mpmath.mpf(hi), (a, b, lo, hi, tlo, thi)
    # and not loose: within a few ulps of the true range
    tol = ulps * 2.0 ** -52 * max(1.0, abs(float(tlo)), abs(float(thi)))
    assert float(tlo) - lo <= tol and hi - float(thi) <= tol, (a, b, lo, hi, tlo, thi)


PI = mpmath.pi


#: widths below one period of sin/cos (drawn directly: filtering two independent endpoints by
#: |b - a| < 6.2 rejected ~88 % of the draws and tripped hypothesis's filter health check)
width = st.floats(min_value=0, max_value=6.2, exclude_max=True)


@SET
@given(small, width)
def test_sin_range(a, w):
    # the extrema of sin sit at π/2 + kπ; two families, both checked
    _check_transcendental(I.iv_sin, mpmath.sin, (PI / 2, PI), a, a + w)


@SET
@given(small, width)
def test_cos_range(a, w):
    _check_transcendental(I.iv_cos, mpmath.cos, (mpmath.mpf(0), PI), a, a + w)


@SET
@given(st.floats(-700, 700), st.floats(-700, 700))
def test_exp_range(a, b):
    _check_transcendental(I.iv_exp, mpmath.exp, None, a, b)


@settings(max_examples=200, deadline=None)
@given(st.floats(-1e9, 1e9))
def test_sin_cos_points_large_arguments(x):
    for op, f in ((I.iv_sin, mpmath.sin), (I.iv_cos, mpmath.cos)):
        lo, hi = bounds(op(iv(x)))
        v = f(mpmath.mpf(x))
        assert mpmath.mpf(lo) <= v <= mpmath.mpf(hi), (x, lo, hi, v)


def test_transcendental_exact_points_and_wide():
    assert bounds(I.iv_sin(iv(0.0))) == (0.0, 0.0)
    assert bounds(I.iv_cos(iv(0.0))) == (1.0, 1.0)
    assert bounds(I.iv_exp(iv(0.0))) == (1.0, 1.0)
    assert bounds(I.iv_sin(iv(-1.0, 6.0))) == (-1.0, 1.0)
    assert bounds(I.iv_cos(iv(-100.0, 100.0))) == (-1.0, 1.0)
    assert bounds(I.iv_sin(iv(-np.inf, 0.0))) == (-1.0, 1.0)
    lo, hi = bounds(I.iv_exp(iv(-np.inf, 1000.0)))
    assert lo == 0.0 and hi == math.inf


def test_fraction_bounds():
    assert I.fraction_bounds(Fr(1, 4)) == (0.25, 0.25)
    lo, hi = I.fraction_bounds(Fr(1, 10))
    assert Fr(lo) < Fr(1, 10) < Fr(hi) and math.nextafter(lo, 1) == hi
    lo, hi = I.fraction_bounds(Fr(-1, 3))
    assert Fr(lo) < Fr(-1, 3) < Fr(hi) and math.nextafter(lo, 1) == hi


def _log_uniform(rng, n):
    """Doubles of every magnitude, subnormals included, both signs."""
    m = rng.uniform(1, 2, n) * rng.choice([-1.0, 1.0], n)
    return np.ldexp(m, rng.integers(-1074, 1023, n))


@pytest.mark.parametrize("seed", [0, 1])
def test_every_magnitude_contains_exact(seed):
    """Vectorised stress: + × ÷ sqrt on 4000 pairs of log-uniform doubles (subnormal to huge)
    always enclose the exact rational result. (Found: ÷ with a subnormal numerator, e.g.
    2^-1023 / -1.009e-163, was rounded the wrong way: the residual a - q·b underflowed.)"""
    rng = np.random.default_rng(seed)
    a, b = _log_uniform(rng, 4000), _log_uniform(rng, 4000)
    a[:50] = 2.0 ** -1023
    checks = [("add", I.iv_add, lambda x, y: Fr(x) + Fr(y)),
              ("mul", I.iv_mul, lambda x, y: Fr(x) * Fr(y)),
              ("div", I.iv_div, lambda x, y: Fr(x) / Fr(y))]
    for name, op, exact in checks:
        r = op(I.Interval(a), I.Interval(b))
        for x, y, lo, hi in zip(a, b, r.lo, r.hi):
            q = exact(float(x), float(y))
            assert (lo == -np.inf or Fr(float(lo)) <= q) and (hi == np.inf or q <= Fr(float(hi))), \
                (name, float(x).hex(), float(y).hex(), lo, hi)
    x = np.abs(a)
    r = I.iv_sqrt(I.Interval(x))
    for v, lo, hi in zip(x, r.lo, r.hi):
        assert Fr(float(lo)) ** 2 <= Fr(float(v)) and (hi == np.inf or Fr(float(v)) <= Fr(float(hi)) ** 2)


def test_div_subnormal_numerator_regression():
    a, b = 1.1125369292536007e-308, -1.009168055999505e-163
    r = I.iv_div(iv(a), iv(b))
    assert encl(r, Fr(a) / Fr(b))


# -- the fast primitives against their plain references, bit for bit ------------------------
def _bits(x):
    """int64 bit patterns, every NaN mapped to one pattern (payloads are not compared)."""
    x = np.asarray(x, dtype=float)
    return np.where(np.isnan(x), np.nan, x).view(np.int64)


def _ref_ulps(x, move, steps):
    r = np.asarray(x, dtype=float)
    with np.errstate(over="ignore", invalid="ignore"):
        for _ in range(abs(steps)):
            r = np.nextafter(r, math.inf if steps > 0 else -math.inf)
    return np.where(move, r, x)


_SPECIAL = np.concatenate([
    np.array([0.0, -0.0, math.inf, -math.inf, math.nan, 1.0, -1.0, 2.0, 0.5,
              np.finfo(float).max, -np.finfo(float).max, np.finfo(float).tiny,
              -np.finfo(float).tiny, np.finfo(float).eps]),
    np.arange(-6, 7) * 5e-324,                                  # subnormals around zero
    np.nextafter(np.finfo(float).max, 0) * np.array([1.0, -1.0]),
    # NaN payloads whose integer neighbours wrap (0x7FF…1, 0x7FF…F, 0xFFF…F, 0xFFF8…)
    np.array([0x7FF0000000000001, 0x7FFFFFFFFFFFFFFF, -1, -0x8000000000000, -0x7FFFFFFFFFFFF],
             dtype=np.int64).view(np.float64)])


@pytest.mark.parametrize("n", [1, 100, 5000])
@pytest.mark.parametrize("steps", [1, -1, 4, -4, 2, -3])
def test_ulps_equals_nextafter(n, steps):
    """_ulps moves by integer steps on the bit pattern; it must equal np.nextafter applied
    |steps| times, where ``move`` says so, on doubles of every magnitude and sign, subnormals,
    ±0, ±max, ±inf and NaNs (both the small-array and the integer path: n < / ≥ 512)."""
    rng = np.random.default_rng(n * 10 + steps)
    x = np.concatenate([_log_uniform(rng, n), _SPECIAL])
    rng.shuffle(x)
    for move in (rng.random(len(x)) < 0.6, True, False):
        got = I._ulps(x, move, steps)
        assert np.array_equal(_bits(got), _bits(_ref_ulps(x, move, steps))), (steps, move)
    for v in _SPECIAL:                                           # 0-d
        assert _bits(I._ulps(np.float64(v), True, steps)) == _bits(_ref_ulps(v, True, steps))


@SET
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True, width=64), min_size=1,
                max_size=700), st.sampled_from([1, -1, 4, -4]))
def test_ulps_equals_nextafter_hypothesis(xs, steps):
    x = np.array(xs)
    move = np.arange(len(x)) % 3 != 0
    assert np.array_equal(_bits(I._ulps(x, move, steps)), _bits(_ref_ulps(x, move, steps)))


def _ref_directed(s, e, ok):
    """The directed rounding as first written: np.nextafter on whole arrays, then np.where."""
    bad = ~ok | ~np.isfinite(e)
    with np.errstate(over="ignore", invalid="ignore"):
        return (np.where(bad | (e < 0), np.nextafter(s, -math.inf), s),
                np.where(bad | (e > 0), np.nextafter(s, math.inf), s))


def _ref_mul_bounds(a, b):
    with np.errstate(invalid="ignore", over="ignore", under="ignore"):
        p, e = I._two_prod(a, b)
        ok = (np.isfinite(p) & ((np.abs(p) > I._TINY) | (p == 0)) & (np.abs(a) < 1e290)
              & (np.abs(b) < 1e290))
        ok &= ~((p == 0) & (a != 0) & (b != 0))
        lo, hi = _ref_directed(p, e, ok)
        nan = np.isnan(p)
        return np.where(nan, -math.inf, lo), np.where(nan, math.inf, hi)


def _ref_mul(a, b):
    los, his = [], []
    for x in (a.lo, a.hi):
        for y in (b.lo, b.hi):
            lo, hi = _ref_mul_bounds(x, y)
            los.append(lo)
            his.append(hi)
    return (np.minimum(np.minimum(los[0], los[1]), np.minimum(los[2], los[3])),
            np.maximum(np.maximum(his[0], his[1]), np.maximum(his[2], his[3])))


def _random_intervals(rng, n, kind):
    if kind == "moderate":
        a = rng.uniform(-3, 3, n) * 2.0 ** rng.integers(-60, 60, n)
    elif kind == "dyadic":   # exact products and ties between the four products
        a = rng.integers(-8, 9, n) / 4.0
    else:                    # every magnitude, outside the fast path too
        a = _log_uniform(rng, n)
    b = a + np.abs(rng.uniform(-3, 3, n) * 2.0 ** rng.integers(-60, 3, n))
    a[rng.random(n) < 0.1] = 0.0
    b[rng.random(n) < 0.05] = -0.0
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return I.Interval(lo, hi)


@pytest.mark.parametrize("kind", ["moderate", "dyadic", "any"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_mul_equals_reference(kind, seed):
    """iv_mul's fast path (minimum of the float products, one ulp down iff a product attaining
    it has a negative error) gives the same doubles — zero signs included — as rounding each of
    the four products (the reference: nextafter on whole arrays), for intervals, point
    intervals (lo is hi), 0-d constants, and broadcast shapes; so does add_down / add_up."""
    rng = np.random.default_rng(seed)
    n = 3000
    a, b = _random_intervals(rng, n, kind), _random_intervals(rng, n, kind)
    pt = I.Interval(rng.integers(-9, 9, n) / 8.0)        # a point: lo is hi
    assert pt.lo is pt.hi
    const = I._as_iv(Fr(1, 10))                           # a 0-d constant, lo < hi
    col = I.Interval(a.lo[:50, None], a.hi[:50, None])    # broadcasting (50, 1) x (n,)
    for x, y in ((a, b), (a, pt), (pt, b), (pt, pt), (const, a), (b, const), (col, b),
                 (a, a)):
        got = I.iv_mul(x, y)
        ref = _ref_mul(x, y)
        assert np.array_equal(_bits(got.lo), _bits(ref[0]))
        assert np.array_equal(_bits(got.hi), _bits(ref[1]))
    with np.errstate(invalid="ignore", over="ignore"):
        s, e = I._two_sum(a.lo, b.hi)
        ref = _ref_directed(s, e, np.isfinite(s))
    assert np.array_equal(_bits(I.add_down(a.lo, b.hi)), _bits(ref[0]))
    assert np.array_equal(_bits(I.add_up(a.lo, b.hi)), _bits(ref[1]))


def test_moderate_bounds():
    assert I._moderate(np.array([0.0, -0.0, 2.0 ** 470, -(2.0 ** -470), 1.0]))
    for bad in (2.0 ** 471, 2.0 ** -471, math.inf, math.nan, 5e-324):
        assert not I._moderate(np.array([1.0, bad]))
