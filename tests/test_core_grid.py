"""SPEC §2: cell counts, effective η, cell ids (dim 0 fastest), exact overlaps, the locator Q."""
from __future__ import annotations

import math
from fractions import Fraction as Fr

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from satsynth.model.grid import Grid
from satsynth.errors import SpecError
from satsynth.model.system import make_system


def g1(lo, hi, eta, periodic=False):
    return Grid.from_eta([Fr(lo)], [Fr(hi)], [Fr(eta)], [periodic])


@pytest.mark.parametrize("lo,hi,eta,n", [
    (0, 1, "0.25", 4),            # exact division
    (0, 1, "0.1", 10),            # 1/10 exactly (the decimal, not the double)
    (0, 1, "0.3", 4),             # 3.33… → 4, effective 0.25 (never larger than asked)
    (0, 2, "0.3", 7),             # 6.67 → 7
    (-5, 5, "0.02", 500),
    (0, 1, "5", 1),               # η larger than the box: one cell
    # within 1e-9 of an integer the count does not grow: 1/0.24999999999 = 4.00000000016
    (0, 1, "0.24999999999", 4),
    # ... but beyond it, it does: 1/0.2499999 = 4.0000016 → 5
    (0, 1, "0.2499999", 5),
])
def test_cell_count(lo, hi, eta, n):
    g = g1(lo, hi, eta)
    assert g.n == (n,)
    assert g.eta == (Fr(hi - lo, n),)
    # the SPEC formula, literally (in exact arithmetic)
    assert n == max(1, math.ceil((Fr(hi) - Fr(lo)) / Fr(eta) - Fr(1, 10 ** 9)))


def test_cell_count_via_make_system_float_eta():
    s = make_system(region=([0, 0, "-pi"], [2, 3, "pi"]), eta=0.1, inputs=[[0]],
                    noise=([-0.06] * 3, [0.06] * 3), target=([1.4, 2.4, "-pi"], [1.8, 2.8, "pi"]),
                    dynamics=["x1", "x2", "x3"])
    # 2/0.1 = 20, 3/0.1 = 30, 2π/0.1 = 62.83 → 63 (effective 2π/63 < 0.1)
    assert s.grid.n == (20, 30, 63)
    assert float(s.grid.eta[2]) == pytest.approx(2 * math.pi / 63, rel=1e-15)


def test_ids_dim0_fastest():
    g = Grid.from_eta([Fr(0)] * 3, [Fr(1)] * 3, [Fr(1, 2), Fr(1, 3), Fr(1, 4)], [False] * 3)
    assert g.n == (2, 3, 4)
    assert g.flat(np.array([1, 0, 0])) == 1
    assert g.flat(np.array([0, 1, 0])) == 2
    assert g.flat(np.array([0, 0, 1])) == 6
    assert g.flat(np.array([1, 2, 3])) == 1 + 2 * 2 + 6 * 3
    ids = np.arange(g.size)
    assert (g.flat(g.unflat(ids)) == ids).all()
    # to_grid puts id i0 + n0(i1 + n1 i2) at [i0, i1, i2]
    m = np.zeros(g.size, bool)
    m[1 + 2 * 2 + 6 * 3] = True
    assert g.to_grid(m)[1, 2, 3] and g.to_grid(m).sum() == 1
    # cell (1, 2, 3) spans [1/2, 1] × [2/3, 1] × [3/4, 1]
    lo, hi = g.cell_box(np.array([23]))
    assert lo[0, 0] == 0.5 and hi[0, 0] == 1.0 and lo[0, 2] == 0.75 and hi[0, 2] == 1.0
    assert lo[0, 1] <= 2 / 3 <= hi[0, 1] and hi[0, 1] >= 1.0


def test_cell_box_encloses_exact_cells():
    """Float cell bounds enclose the exact rational cell (outward) and are exact when they can be."""
    g = g1(Fr(-31, 10), Fr(27, 10), "0.07")
    ids = np.arange(g.size)
    lo, hi = g.cell_box(ids)
    for i in ids:
        assert Fr(float(lo[i, 0])) <= g.line(0, i) and Fr(float(hi[i, 0])) >= g.line(0, i + 1)
        assert hi[i, 0] - lo[i, 0] <= float(g.eta[0]) * (1 + 1e-12)
    g = g1(0, 1, "0.25")
    lo, hi = g.cell_box(np.arange(4))
    assert lo[:, 0].tolist() == [0, 0.25, 0.5, 0.75] and hi[:, 0].tolist() == [0.25, 0.5, 0.75, 1]


def test_cell_of_half_open_last_closed():
    g = g1(0, 1, "0.25")
    pts = np.array([[0.0], [0.2499999], [0.25], [0.5], [0.74], [0.75], [0.999], [1.0],
                    [-1e-300], [1.0000000000000002], [np.nan], [np.inf]])
    assert g.cell_of(pts).tolist() == [0, 0, 1, 2, 2, 3, 3, 3, -1, -1, -1, -1]


def test_cell_of_non_dyadic_lines():
    """Grid [0, 3/10] with 3 cells of 1/10. The double 0.1 is slightly ABOVE 1/10 → cell 1;
    the double 0.3 is slightly BELOW 3/10 → still inside, the last cell; the double nearest
    above 3/10 is outside."""
    g = g1(0, Fr(3, 10), "0.1")
    assert g.n == (3,)
    assert Fr(0.1) > Fr(1, 10) and Fr(0.3) < Fr(3, 10)
    above = math.nextafter(0.3, 1)
    assert Fr(above) > Fr(3, 10)
    assert g.cell_of(np.array([[0.1], [0.3], [above], [0.2]])).tolist() == [
        1, 2, -1, 2 if Fr(0.2) >= Fr(2, 10) else 1]


def test_cell_of_periodic_wraps():
    g = g1(0, 1, "0.25", periodic=True)
    pts = np.array([[1.0], [1.25], [-0.1], [-1.0], [7.6]])
    assert g.cell_of(pts).tolist() == [0, 1, 3, 0, 2]


def test_cell_of_2d_ids():
    g = Grid.from_eta([Fr(0), Fr(0)], [Fr(2), Fr(2)], [Fr(1, 10)] * 2, [False, False])
    # (1.05, 0.35) → (10, 3) → id 10 + 20·3 = 70;  (2, 2) → last cell (19, 19) = 399
    assert g.cell_of(np.array([[1.05, 0.35], [2.0, 2.0], [0.0, 2.5]])).tolist() == [70, 399, -1]


@settings(max_examples=100, deadline=None)
@given(st.fractions(min_value=-3, max_value=3, max_denominator=64),
       st.fractions(min_value=-3, max_value=3, max_denominator=64),
       st.booleans())
def test_overlap_matches_exact_definition(a, b, periodic):
    """overlap(a, b): the cells whose overlap with (a, b) has positive length — vs brute force
    in exact arithmetic, with many endpoints exactly on grid lines (η = 1/8 on [-1, 1])."""
    g = g1(-1, 1, "0.125", periodic)
    n = g.n[0]
    af, bf = float(a), float(b)   # dyadic with denominator ≤ 64: exact doubles
    first, last, out = (int(v[0]) for v in g.overlap(np.array([af]), np.array([bf]), 0))
    if a >= b:
        assert last < first and not out
        return
    if not periodic:
        want = {i for i in range(n) if min(b, g.line(0, i + 1)) > max(a, g.line(0, i))}
        got = set(range(first, last + 1))
        assert got == want
        assert out == (a < -1 or b > 1)
    else:
        # unwrap: cell k (any integer) = [line(k), line(k+1)] shifted by whole periods
        want = set()
        for k in range(-3 * n, 4 * n):
            lo_k = Fr(-1) + Fr(k, 8)
            if min(b, lo_k + Fr(1, 8)) > max(a, lo_k):
                want.add(k % n)
        got = {i % n for i in range(first, last + 1)}
        assert got == want and not out
        assert 0 <= first < n and last - first < n


@settings(max_examples=100, deadline=None)
@given(st.fractions(min_value=-1, max_value=1, max_denominator=40),
       st.fractions(min_value=-1, max_value=1, max_denominator=40))
def test_target_masks_exact(a, b):
    """B̲: cells whose closure lies inside [a, b]; B̄: cells whose closure meets it (η = 1/10,
    non-dyadic lines: exact rational comparisons needed)."""
    if a > b:
        a, b = b, a
    if a == b:   # a point target is refused (issue 19, C3): a null set is never visited a.s.
        with pytest.raises(SpecError, match="zero width"):
            make_system(region=([-1], [1]), eta=0.1, inputs=[[0]], noise=([-0.1], [0.1]),
                        target=([a], [b]), dynamics=["x1"])
        return
    s = make_system(region=([-1], [1]), eta=0.1, inputs=[[0]], noise=([-0.1], [0.1]),
                    target=([a], [b]), dynamics=["x1"])
    g = s.grid
    bu, bo = s.target_masks()
    inside = {i for i in range(g.n[0]) if a <= g.line(0, i) and g.line(0, i + 1) <= b}
    meets = {i for i in range(g.n[0]) if g.line(0, i) <= b and a <= g.line(0, i + 1)}
    assert set(np.flatnonzero(bu)) == inside
    assert set(np.flatnonzero(bo)) == meets


def test_obstacle_interior_exact():
    """Obstacle [0.3, 0.5] on η = 0.1 over [0, 1]: cells 3 and 4 ([0.3,0.4], [0.4,0.5]); cells
    2 and 5 only touch it. With 0.3 NOT exactly a double, the rational check must decide."""
    s = make_system(region=([0], [1]), eta=0.1, inputs=[[0]], noise=([-0.1], [0.1]),
                    target=([0], [0.1]), dynamics=["x1"], obstacles=[([0.3], [0.5])])
    assert set(np.flatnonzero(~s.valid_mask())) == {3, 4}
    bu, bo = s.target_masks()
    assert set(np.flatnonzero(bu)) == {0} and set(np.flatnonzero(bo)) == {0, 1}


near_lines = st.tuples(st.integers(-25, 25), st.integers(-2, 2)).map(
    lambda t: float(np.nextafter(float(Fr(t[0], 10)), np.inf if t[1] > 0 else -np.inf))
    if t[1] else float(Fr(t[0], 10)))


@settings(max_examples=150, deadline=None)
@given(st.one_of(near_lines, st.floats(-2.5, 2.5)), st.one_of(near_lines, st.floats(-2.5, 2.5)),
       st.booleans())
def test_overlap_non_dyadic_lines(a, b, periodic):
    """η = 1/10 on [-1, 1]: grid lines are not doubles; endpoints near them (the nearest double
    and its neighbours) must be classified by exact comparison with the rational line."""
    g = g1(-1, 1, "0.1", periodic)
    n = g.n[0]
    first, last, out = (int(v[0]) for v in g.overlap(np.array([a]), np.array([b]), 0))
    A, B = Fr(a), Fr(b)
    if not A < B:
        assert last < first and not out
        return
    want = set()
    for k in range(math.floor((A + 1) * 10) - 2, math.ceil((B + 1) * 10) + 2):
        lo_k, hi_k = Fr(-1) + Fr(k, 10), Fr(-1) + Fr(k + 1, 10)
        if min(B, hi_k) > max(A, lo_k):
            if periodic:
                want.add(k % n)
            elif 0 <= k < n:
                want.add(k)
    assert {i % n for i in range(first, last + 1)} == want
    assert out == (not periodic and (A < -1 or B > 1))


def test_wrap_keeps_non_finite_points_without_a_warning():
    """A stopped trajectory's state (NaN, or ±inf where it is located) wraps to itself, and
    no numpy warning leaks (issue 19 fuzz: simulate on a periodic spec warned)."""
    import warnings
    from fractions import Fraction
    from satsynth.model.grid import Grid
    g = Grid((Fraction(0), Fraction(0)), (Fraction(2), Fraction(2)), (8, 8), (True, False))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        w = g.wrap(np.array([[np.inf, 0.5], [np.nan, 1.0], [-np.inf, 1.0], [2.5, 1.0]]))
    assert np.isposinf(w[0, 0]) and np.isnan(w[1, 0]) and np.isneginf(w[2, 0])
    assert w[3, 0] == 0.5
    assert (g.cell_of(w[:3]) == -1).all()
