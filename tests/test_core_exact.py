"""model/exact.py and model/rational.py: exact rational evaluation of f at rational points, and
the rigorous enclosures of sin, cos, exp, sqrt the abstraction decides faces with (SPEC §3)."""
from __future__ import annotations

from fractions import Fraction as Fr

import mpmath
import numpy as np
from hypothesis import example, given, settings, strategies as st

from satsynth.model import expr as E
from satsynth.model.exact import ExactOps, QArray, QInterval
from satsynth.model.parse import parse
from satsynth.model.rational import sqrt_at

_Q = st.fractions(min_value=-4, max_value=4, max_denominator=1000)


def _eval(text, xs):
    e = parse(text, {"x1", "x2"}, {})
    env = {name: QInterval(QArray(np.array([v.numerator for v in col], dtype=object),
                                  np.array([v.denominator for v in col], dtype=object)))
           for name, col in zip(("x1", "x2"), zip(*xs))}
    v = E.evaluate(e, env, ExactOps)
    m = len(xs)
    bad = np.broadcast_to(np.asarray(v.bad, dtype=bool), (m,))
    return v.lo.fractions(m), v.hi.fractions(m), bad, v.exact


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(_Q, _Q), min_size=1, max_size=6))
def test_rational_expressions_are_exact(xs):
    """+ − × ÷ and integer powers: one exact rational per point, equal to Fraction arithmetic;
    a zero divisor is marked bad."""
    lo, hi, bad, exact = _eval("x2 + (1/10)*(-x1 + (1 - x1^2)*x2) - x1^-2 / (x2 - 1/3)", xs)
    assert exact
    for (a, b), l_, h, z in zip(xs, lo, hi, bad):
        if a == 0 or b == Fr(1, 3):
            assert z
            continue
        v = b + Fr(1, 10) * (-a + (1 - a * a) * b) - a ** -2 / (b - Fr(1, 3))
        assert not z and l_ == h == v


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(_Q, _Q), min_size=1, max_size=4))
@example(xs=[(Fr(3, 241), Fr(0)), (Fr(-6, 241), Fr(0))])   # an exact rational value (x2 = 0)
def test_transcendental_enclosures_contain_the_value(xs):
    """sin, cos, exp, sqrt: rational enclosures at most 2^-100 wide that contain the value
    (mpmath's interval arithmetic at 60 digits, itself a rigorous enclosure V of the value: the
    value lies in both, so they meet — a point estimate fails when the value is a rational such
    as x1 − 1 at x2 = 0, rounded once by mpmath); sqrt of a negative number is bad."""
    lo, hi, bad, exact = _eval("x1 + sin(x2) * cos(x1 + 1/2) - exp(x2/3) + sqrt(x2)", xs)
    assert not exact
    iv = mpmath.iv
    iv.dps = 60
    q = (lambda f: iv.mpf(f.numerator) / f.denominator)
    for (a, b), l_, h, z in zip(xs, lo, hi, bad):
        if b < 0:
            assert z
            continue
        v = q(a) + iv.sin(q(b)) * iv.cos(q(a) + iv.mpf(1) / 2) - iv.exp(q(b) / 3) + iv.sqrt(q(b))
        assert v.delta < mpmath.mpf(2) ** -150          # V is far narrower than [l, h] may be
        assert not z and l_ <= h and h - l_ < Fr(1, 2 ** 100)
        assert q(l_).a <= v.b and v.a <= q(h).b


def test_sqrt_of_a_square_is_exact():
    """√(9/4) = 3/2 exactly (a tie on a line must be seen as one); √2 is enclosed."""
    assert sqrt_at(Fr(9, 4)) == (Fr(3, 2), Fr(3, 2))
    a, b = sqrt_at(Fr(2))
    assert a * a < 2 < b * b and b - a == Fr(1, 2 ** 120)
