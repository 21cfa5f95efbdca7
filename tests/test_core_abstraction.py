"""SPEC §2-3 by hand: Φ, S1, S2, Fo/Fu index boxes and sink flags, cell by cell.

Every expected value below is computed by hand in the comments, with dyadic numbers so that
floating point is exact and the positive-volume rule of SPEC §3 is exercised on grid lines.
Notation: cell i of dimension d is [lo + iη, lo + (i+1)η]; S1 = [Φlo + dlo, Φhi + dhi],
S2 = [Φhi + dlo, Φlo + dhi]; a cell is a successor iff its overlap with S has positive volume.
"""
from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import pytest

from satsynth.abstraction import abstract, phi
from satsynth.errors import SpecError
from satsynth.model.system import make_system

from support import succ, table

S = frozenset


def system1d(f, noise, region=(0, 1), eta=0.25, periodic=(), target=(0.75, 1), obstacles=()):
    return make_system(region=([region[0]], [region[1]]), eta=eta, inputs=[[]],
                       noise=([noise[0]], [noise[1]]), target=([target[0]], [target[1]]),
                       dynamics=[f], periodic=periodic,
                       obstacles=[([a], [b]) for a, b in obstacles])


def rows(a, u=0):
    """[(Fo cells, Fo sink, Fu cells, Fu sink)] per valid cell (by id)."""
    t = table(a)
    return {x: (fo[0], fo[1], fu[0], fu[1]) for (x, uu), (fo, fu) in t.items() if uu == u}


def test_1d_grid_aligned_shift():
    """region [0,1], η = 0.25 (n = 4), f = x + 0.25, D = [-0.25, 0.25].

    cell i = [i/4, (i+1)/4];  Φ = [(i+1)/4, (i+2)/4]  (exact: dyadic);
    S1 = [i/4, (i+3)/4]: overlaps cells i, i+1, i+2 with positive length; its faces i/4 and
         (i+3)/4 lie ON grid lines, so cells i-1 and i+3 (which only touch) are NOT successors.
         sink iff S1_hi = (i+3)/4 > 1, i.e. i >= 2 (i = 1: S1_hi = 1 = hi exactly: no sink).
    S2 = [(i+2)/4 - 1/4, (i+1)/4 + 1/4] = [(i+1)/4, (i+2)/4] = exactly cell i+1;
         sink iff (i+2)/4 > 1, i.e. i = 3 (then S2 = [1, 1.25] lies wholly outside: Fu = {φ}).
      i   Fo             Fu
      0   {0,1,2}        {1}
      1   {1,2,3}        {2}
      2   {2,3} + φ      {3}
      3   {3} + φ        {} + φ
    """
    a = abstract(system1d("x1 + 0.25", (-0.25, 0.25)))
    assert rows(a) == {
        0: (S({0, 1, 2}), False, S({1}), False),
        1: (S({1, 2, 3}), False, S({2}), False),
        2: (S({2, 3}), True, S({3}), False),
        3: (S({3}), True, S(), True),
    }
    # Φ exactly [(i+1)/4, (i+2)/4]
    assert a.phi_lo[:, 0, 0].tolist() == [0.25, 0.5, 0.75, 1.0]
    assert a.phi_hi[:, 0, 0].tolist() == [0.5, 0.75, 1.0, 1.25]
    # the boxes themselves (inclusive index ranges)
    assert a.f_over.lo[:, 0].tolist() == [0, 1, 2, 3]
    assert a.f_over.hi[:, 0].tolist() == [2, 3, 3, 3]
    assert a.f_under.lo[:3, 0].tolist() == [1, 2, 3]
    assert a.f_under.hi[:3, 0].tolist() == [1, 2, 3]
    assert a.f_under.empty()[3]


def test_1d_periodic_wrap():
    """As above but the dimension wraps (period 1): nothing reaches φ.
    S1 = [i/4, (i+3)/4] → cells i, i+1, i+2 (mod 4); S2 = cell i+1 (mod 4).
      i = 2: S1 = [0.5, 1.25] → cells 2, 3, and [1, 1.25] ≡ [0, 0.25] = cell 0
      i = 3: S1 = [0.75, 1.5] → cells 3, 0, 1;  S2 = [1, 1.25] ≡ cell 0
    """
    a = abstract(system1d("x1 + 0.25", (-0.25, 0.25), periodic=[0]))
    assert rows(a) == {
        0: (S({0, 1, 2}), False, S({1}), False),
        1: (S({1, 2, 3}), False, S({2}), False),
        2: (S({2, 3, 0}), False, S({3}), False),
        3: (S({3, 0, 1}), False, S({0}), False),
    }
    # unwrapped boxes: lo in [0, n), hi < lo + n
    assert a.f_over.lo[:, 0].tolist() == [0, 1, 2, 3]
    assert a.f_over.hi[:, 0].tolist() == [2, 3, 4, 5]


def test_1d_periodic_whole_circle():
    """A wrapping S1 longer than the period covers every cell exactly once, no φ:
    f = x, D = [-0.5, 0.5], period 1: S1 = [i/4 - 1/2, (i+1)/4 + 1/2], length 1.25 > 1 → all 4;
    (This also checks the Fu ⊆ Fo sanity check accepts a wrapped Fu inside a full-circle Fo.)"""
    a = abstract(system1d("x1", (-0.5, 0.5), periodic=[0]))
    r = rows(a)
    for i in range(4):
        assert r[i][:2] == (S({0, 1, 2, 3}), False)
        assert a.f_over.sizes()[i] == 4
    # S2 = [(i+1)/4 - 2/4, i/4 + 2/4] = [(i-1)/4, (i+2)/4] → cells i-1, i, i+1 (mod 4)
    for i in range(4):
        assert r[i][2:] == (S({(i - 1) % 4, i, (i + 1) % 4}), False)


def test_1d_s2_empty_fu_per_point():
    """f = x, D = [-0.1, 0.1] narrower than the cell (η = 0.25): Φ = cell i = [i/4, (i+1)/4];
    S1 = [i/4 - 0.1, (i+1)/4 + 0.1] → cells i-1, i, i+1; sink at i = 0 (S1_lo = -0.1 < 0) and
    i = 3 (S1_hi = 1.1 > 1).
    S2 = [(i+1)/4 - 0.1, i/4 + 0.1] is EMPTY (lower > upper), but Fu is not (SPEC §3, the
    per-point rule): cell j is in Fu iff Φhi - 0.1 < b_j and Φlo + 0.1 > a_j, i.e.
    (i+1)/4 - 0.1 < b_j and i/4 + 0.1 > a_j — exactly j = i: every point's noise box
    [x - 0.1, x + 0.1] meets its own cell with length ≥ 0.1. No φ: Φlo + 0.1 > 1 never, and
    Φhi - 0.1 < 0 never (i = 0: 0.15)."""
    a = abstract(system1d("x1", (-0.1, 0.1)))
    assert rows(a) == {
        0: (S({0, 1}), True, S({0}), False),
        1: (S({0, 1, 2}), False, S({1}), False),
        2: (S({1, 2, 3}), False, S({2}), False),
        3: (S({2, 3}), True, S({3}), False),
    }
    assert not a.f_under.sink.any()


def test_1d_contraction_s2_on_grid_lines():
    """f = x/2 + 1/4, D = [-1/4, 1/4], η = 1/4 on [0,1].
    Φ(i) = [i/8 + 2/8, i/8 + 3/8];  S1 = [i/8, i/8 + 5/8];  S2 = [i/8 + 1/8, i/8 + 4/8].
      i = 0: S1 = [0, 5/8]   → cells 0, 1, 2          S2 = [1/8, 4/8] → cells 0, 1 (4/8 on a line)
      i = 1: S1 = [1/8, 6/8] → cells 0, 1, 2 (6/8 on a line)   S2 = [2/8, 5/8] → cells 1, 2
      i = 2: S1 = [2/8, 7/8] → cells 1, 2, 3          S2 = [3/8, 6/8] → cells 1, 2
      i = 3: S1 = [3/8, 1]   → cells 1, 2, 3 (S1_hi = 1 = hi: no φ)   S2 = [4/8, 7/8] → 2, 3
    """
    a = abstract(system1d("x1/2 + 1/4", (-0.25, 0.25)))
    assert rows(a) == {
        0: (S({0, 1, 2}), False, S({0, 1}), False),
        1: (S({0, 1, 2}), False, S({1, 2}), False),
        2: (S({1, 2, 3}), False, S({1, 2}), False),
        3: (S({1, 2, 3}), False, S({2, 3}), False),
    }
    assert a.phi_lo[:, 0, 0].tolist() == [0.25, 0.375, 0.5, 0.625]
    assert a.phi_hi[:, 0, 0].tolist() == [0.375, 0.5, 0.625, 0.75]


def test_1d_square():
    """f = x², D = [-1/16, 1/16], η = 1/4: Φ(i) = [i²/16, (i+1)²/16] exactly (x ≥ 0, monotone).
    Fu per point (SPEC §3): cell j with Φhi - 1/16 < b_j and Φlo + 1/16 > a_j.
      i = 0: Φ = [0, 1/16]     S1 = [-1/16, 2/16] → cell 0 + φ   S2 = [1/16 - 1/16, 0 + 1/16]
                                                                 = [0, 1/16] → cell 0
      i = 1: Φ = [1/16, 4/16]  S1 = [0, 5/16]     → cells 0, 1   S2 = [3/16, 2/16]: empty, but
             Fu = {0}: 3/16 < b_0 = 4/16 and 2/16 > a_0 = 0 (cell 1: 2/16 > 4/16 fails)
      i = 2: Φ = [4/16, 9/16]  S1 = [3/16, 10/16] → cells 0,1,2  S2 = [8/16, 5/16]: empty; Fu:
             cell 1 needs 8/16 < b_1 = 8/16 (a tie: x = 3/4 only touches it), cell 2 needs
             5/16 > a_2 = 8/16: Fu = ∅
      i = 3: Φ = [9/16, 1]     S1 = [8/16, 17/16] → cells 2,3 + φ  S2: empty; Fu: cell 2 needs
             15/16 < 12/16, cell 3 needs 10/16 > 12/16: ∅; no φ (10/16 > 1 fails)
    """
    a = abstract(system1d("x1^2", (-0.0625, 0.0625)))
    assert rows(a) == {
        0: (S({0}), True, S({0}), False),
        1: (S({0, 1}), False, S({0}), False),
        2: (S({0, 1, 2}), False, S(), False),
        3: (S({2, 3}), True, S(), False),
    }
    assert a.phi_lo[:, 0, 0].tolist() == [0, 1 / 16, 4 / 16, 9 / 16]
    assert a.phi_hi[:, 0, 0].tolist() == [1 / 16, 4 / 16, 9 / 16, 1.0]


def test_1d_obstacle_removes_cell_and_feeds_sink():
    """Obstacle [0.5, 0.6] meets the interior of cell 2 = [0.5, 0.75] only (cell 1 = [0.25, 0.5]
    merely touches it at 0.5): cell 2 is removed (→ φ). f = x + 1/4, D = [-1/4, 1/4]:
      cell 0: S1 = [0, 3/4] overlaps removed cell 2 → Fo = {0, 1} + φ; S2 = cell 1 → Fu = {1}
      cell 1: S1 = [1/4, 1] → {1, 3} + φ (cell 2 removed);    S2 = cell 2 (removed) → Fu = {φ}
      cell 3: S1 = [3/4, 3/2] → {3} + φ;                      S2 = [1, 5/4] outside → Fu = {φ}
    """
    s = system1d("x1 + 0.25", (-0.25, 0.25), obstacles=[(0.5, 0.6)])
    assert s.valid_mask().tolist() == [True, True, False, True]
    a = abstract(s)
    assert rows(a) == {
        0: (S({0, 1}), True, S({1}), False),
        1: (S({1, 3}), True, S(), True),
        3: (S({3}), True, S(), True),
    }


def test_1d_flat_obstacle_removes_nothing():
    """An obstacle of zero width, or one lying on a grid line, has no interior to meet."""
    s = system1d("x1", (-0.1, 0.1), obstacles=[(0.5, 0.5)])
    assert s.valid_mask().all()
    s = system1d("x1", (-0.1, 0.1), obstacles=[(0.25, 0.5)])   # exactly cell 1
    assert s.valid_mask().tolist() == [True, False, True, True]


# -- 2-D: obstacle, a periodic dimension, two inputs -----------------------------------------
def system2d():
    """region [0,1]², η = 1/4 (4×4 cells, id = i + 4j), x2 periodic, obstacle
    [1/4,1/2]×[1/4,1/2] = exactly cell (1,1) = id 5; f = x + u, U = {(0,0), (1/4, 1/2)},
    D = [-1/4, 1/4]²."""
    return make_system(region=([0, 0], [1, 1]), eta=0.25, periodic=[1],
                       obstacles=[([0.25, 0.25], [0.5, 0.5])],
                       inputs=[[0, 0], [0.25, 0.5]], noise=([-0.25, -0.25], [0.25, 0.25]),
                       target=([0.3, 0.5], [0.75, 1]), dynamics=["x1 + u1", "x2 + u2"])


def _hand_2d(i, j, a, b):
    """Per SPEC §3, for cell (i,j) and the input shifting by (a, b) cells:
    Φ = [(i+a)/4, (i+a+1)/4] × [(j+b)/4, (j+b+1)/4];
    S1 = [(i+a-1)/4, (i+a+2)/4] × [(j+b-1)/4, (j+b+2)/4]   (faces on grid lines)
       → dim 0: cells i+a-1 .. i+a+1 clipped to 0..3, φ if i+a-1 < 0 or i+a+1 > 3;
         dim 1: cells j+b-1 .. j+b+1 mod 4 (periodic);
    S2 = [(i+a)/4, (i+a+1)/4] × [(j+b)/4, (j+b+1)/4] = the single cell (i+a, j+b mod 4),
       φ if i+a > 3 (then S2 lies outside the box).
    Any successor box touching removed cell (1,1) (id 5) also gets φ (and loses that cell)."""
    i0 = [k for k in range(i + a - 1, i + a + 2) if 0 <= k <= 3]
    out1 = (i + a - 1 < 0) or (i + a + 1 > 3)
    j0 = [k % 4 for k in range(j + b - 1, j + b + 2)]
    fo = {p + 4 * q for p in i0 for q in j0}
    fo_sink = out1 or 5 in fo
    if i + a > 3:
        fu, fu_sink = set(), True
    else:
        fu = {(i + a) + 4 * ((j + b) % 4)}
        fu_sink = 5 in fu
    return (S(fo - {5}), fo_sink, S(fu - {5}), fu_sink)


def test_2d_hand_cells():
    a = abstract(system2d())
    assert a.valid.sum() == 15 and not a.valid[5]
    r0, r1 = rows(a, 0), rows(a, 1)
    # cell (0,0) = id 0, u = (0,0): S1 = [-1/4, 1/2] × [-1/4, 1/2]
    #   dim 0: cells 0, 1 and φ (S1_lo < 0); dim 1 wraps: [-1/4, 0] ≡ cell 3, then 0, 1
    #   → {(0,3),(1,3),(0,0),(1,0),(0,1),(1,1)} = ids {12, 13, 0, 1, 4, 5}; 5 is removed → φ
    #   S2 = [0, 1/4]² = cell (0,0) → Fu = {0}
    assert r0[0] == (S({12, 13, 0, 1, 4}), True, S({0}), False)
    # cell (3,3) = id 15, u = (1/4,1/2) (a=1, b=2): Φ = [1, 5/4] × [5/4, 3/2]
    #   S1 = [3/4, 3/2] × [1, 7/4]: dim 0 cell 3 + φ; dim 1 cells 4,5,6 ≡ 0,1,2 → ids 3, 7, 11
    #   S2 = [1, 5/4] × [5/4, 3/2]: wholly outside in dim 0 → Fu = {φ}
    assert r1[15] == (S({3, 7, 11}), True, S(), True)
    # cell (0,3) = id 12, u = (1/4,1/2): Φ = [1/4, 1/2] × [5/4, 3/2]
    #   S1 = [0, 3/4] × [1, 7/4] → dim 0 cells 0,1,2 (no φ: S1_lo = 0 = lo), dim 1 cells 0,1,2
    #   → 9 cells, one of them the removed (1,1) → φ; S2 = cell (1, 5 mod 4 = 1) = removed → {φ}
    assert r1[12] == (S({0, 1, 2, 4, 6, 8, 9, 10}), True, S(), True)
    # cell (2,1) = id 6, u = (0,0): S1 = [1/4, 1] × [0, 3/4] → dim 0 cells 1,2,3 (S1_hi = 1:
    #   no φ), dim 1 cells 0,1,2 → includes (1,1) → φ.  S2 = cell (2,1) = {6}
    #   = {(1,0),(2,0),(3,0),(1,1),(2,1),(3,1),(1,2),(2,2),(3,2)} = ids {1,2,3,5,6,7,9,10,11}
    assert r0[6] == (S({1, 2, 3, 6, 7, 9, 10, 11}), True, S({6}), False)


def test_2d_all_cells_match_hand_formula():
    a = abstract(system2d())
    r = [rows(a, 0), rows(a, 1)]
    for j in range(4):
        for i in range(4):
            x = i + 4 * j
            if x == 5:
                assert x not in r[0]
                continue
            assert r[0][x] == _hand_2d(i, j, 0, 0), (i, j)
            assert r[1][x] == _hand_2d(i, j, 1, 2), (i, j)


def test_2d_targets():
    """B = [0.3, 0.75] × [0.5, 1] on the 4×4 grid of system2d.
    dim 0: closure inside [0.3, 0.75]: cell 2 = [0.5, 0.75] only (cell 1 starts at 0.25 < 0.3);
           closure meets it: cells 1 ([.25,.5] ∋ 0.3), 2, 3 ([.75, 1] touches 0.75).
    dim 1: inside [0.5, 1]: cells 2, 3;  meets: cells 1 (touches 0.5), 2, 3, and 0: x2 is
           periodic, so 1 ≡ 0 and cell 0 = [0, .25] holds the target's point 1.
    B̲ = {(2,2), (2,3)} = {10, 14};  B̄ = {1,2,3} × {0,1,2,3} minus removed (1,1) = id 5."""
    s = system2d()
    bu, bo = s.target_masks()
    assert set(np.flatnonzero(bu)) == {10, 14}
    assert set(np.flatnonzero(bo)) == {1, 2, 3, 6, 7, 9, 10, 11, 13, 14, 15}
    a = abstract(s)
    assert set(np.flatnonzero(a.b_under)) == {10, 14}
    assert set(np.flatnonzero(a.b_over)) == {1, 2, 3, 6, 7, 9, 10, 11, 13, 14, 15}


def test_point_target():
    """B = the point (1/2, 1/2) is refused (issue 19, C3: a null set is never visited almost
    surely, at any η). The exact geometry it used to exercise stays: no closure lies inside
    the point (B̲ = ∅); the closures that meet it are the four cells around it, (1,1)
    (removed here: id 5 dropped), (2,1), (1,2), (2,2)."""
    kw = dict(region=([0, 0], [1, 1]), eta=0.25, obstacles=[([0.25, 0.25], [0.5, 0.5])],
              inputs=[[0]], noise=([-0.25, -0.25], [0.25, 0.25]), dynamics=["x1", "x2"])
    with pytest.raises(SpecError, match=r"target.lo\[0\]/target.hi\[0\].*zero width"):
        make_system(target=([0.5, 0.5], [0.5, 0.5]), **kw)
    s = make_system(target=([0.5, 0.5], [0.75, 0.75]), **kw)
    g, half = s.grid, Fr(1, 2)
    bu = g.box_mask([g.inside_exact(half, half, d) for d in range(2)]) & s.valid_mask()
    bo = g.box_mask([g.meet_closed_exact(half, half, d) for d in range(2)]) & s.valid_mask()
    assert not bu.any()
    assert set(np.flatnonzero(bo)) == {6, 9, 10}


def test_fu_subset_fo_everywhere():
    """SPEC §3: Fu ⊆ Fo (cells and φ) for every pair of a non-trivial 2-D system."""
    s = make_system(region=([-1, -1], [1, 1]), eta=[0.25, 0.2], periodic=[0],
                    obstacles=[([0.1, -0.3], [0.4, 0.2])], inputs=[[0.3], [-0.7], [0]],
                    noise=([-0.3, -0.2], [0.3, 0.2]), target=([0, 0], [1, 1]),
                    dynamics=["x1 + u1*cos(x2)", "0.8*x2 + 0.2*sin(3*x1) + u1*x1*x2"])
    a = abstract(s)
    for (x, u), (fo, fu) in table(a).items():
        assert fu[0] <= fo[0], (x, u)
        assert fo[1] or not fu[1], (x, u)


# -- Φ by the three methods, by hand ---------------------------------------------------------
def _phi1(f, lo, hi):
    s = system1d(f, (-0.25, 0.25), region=(-4, 4))
    p_lo, p_hi = phi(s, 0, np.array([[lo]]), np.array([[hi]]))
    return float(p_lo[0, 0]), float(p_hi[0, 0])


def test_phi_monotone_beats_natural():
    """f = x - x² on [0, 1/4]: natural extension [0 - 1/16, 1/4 - 0] = [-1/16, 1/4];
    f' = 1 - 2x ∈ [1/2, 1] > 0 → monotone: [f(0), f(1/4)] = [0, 3/16] exactly (the true range)."""
    assert _phi1("x1 - x1^2", 0.0, 0.25) == (0.0, 0.1875)


def test_phi_centred_beats_natural():
    """f = x(1 - x) on [1/4, 3/4] (true range [3/16, 1/4]); f' = 1 - 2x ∈ [-1/2, 1/2] has no sign.
    natural: [1/4·1/4, 3/4·3/4] = [1/16, 9/16]; centred at c = 1/2: f(c) = 1/4,
    J·(X - c) = [-1/2, 1/2]·[-1/4, 1/4] = [-1/8, 1/8] → [1/8, 3/8]; intersection [1/8, 3/8]."""
    assert _phi1("x1*(1 - x1)", 0.25, 0.75) == (0.125, 0.375)


def test_phi_even_power_through_zero():
    """x² over [-1/4, 1/2]: [0, 1/4] exactly (natural extension of an even power)."""
    assert _phi1("x1^2", -0.25, 0.5) == (0.0, 0.25)


def test_phi_2d_exact_product():
    """f1 = x1·x2 on [1/4,1/2]×[1/2,3/4]: both partials positive → [1/8, 3/8] exactly;
    f2 = x1 - x2: [1/4 - 3/4, 1/2 - 1/2] = [-1/2, 0]."""
    s = make_system(region=([-1, -1], [1, 1]), eta=0.25, inputs=[[]],
                    noise=([-0.1, -0.1], [0.1, 0.1]), target=([0, 0], [1, 1]),
                    dynamics=["x1*x2", "x1 - x2"])
    p_lo, p_hi = phi(s, 0, np.array([[0.25, 0.5]]), np.array([[0.5, 0.75]]))
    assert p_lo[0].tolist() == [0.125, -0.5]
    assert p_hi[0].tolist() == [0.375, 0.0]


def test_effective_eta_in_info():
    """n = ceil(1/0.3 - 1e-9) = 4 cells of effective size 1/4, reported."""
    a = abstract(system1d("x1", (-0.1, 0.1), eta=0.3))
    assert a.info["grid_n"] == [4]
    assert a.info["eta_effective"] == [0.25]


# -- random affine systems vs an exact rational reference ----------------------------------
from hypothesis import given, settings, strategies as st, HealthCheck  # noqa: E402


def _ref_overlap(a, b, lo, eta, n, periodic):
    """Cells (indices) of one dimension overlapping [a, b] with positive length, + outside flag,
    straight from the definition (exact rationals): every candidate cell k near [a, b] is
    tested for min(b, line(k+1)) > max(a, line(k)); on a periodic dimension cell k is k mod n."""
    if not a < b:
        return set(), False
    cells = set()
    import math as _m
    for k in range(_m.floor((a - lo) / eta) - 2, _m.ceil((b - lo) / eta) + 2):
        c_lo = lo + k * eta
        if min(b, c_lo + eta) > max(a, c_lo):
            if periodic:
                cells.add(k % n)
            elif 0 <= k < n:
                cells.add(k)
    return cells, (not periodic and (a < lo or b > lo + n * eta))


def _ref_fu(a, b, lo, eta, n, periodic):
    """Cells of one dimension with a < b_k and b > a_k (the per-point rule of SPEC §3: every
    point's noise box meets the cell with positive length), + the sink flag (b > hi or a < lo
    on a non-periodic dimension), straight from the definition in exact rationals."""
    import math as _m
    cells = set()
    for k in range(_m.floor((min(a, b) - lo) / eta) - 2, _m.ceil((max(a, b) - lo) / eta) + 2):
        c_lo = lo + k * eta
        if a < c_lo + eta and b > c_lo:
            if periodic:
                cells.add(k % n)
            elif 0 <= k < n:
                cells.add(k)
    return cells, (not periodic and (b > lo + n * eta or a < lo))


@st.composite
def affine_systems(draw):
    n = draw(st.integers(1, 2))
    quarter = st.integers(-6, 6).map(lambda k: Fr(k, 4))
    A = [[draw(quarter) for _ in range(n)] for _ in range(n)]
    b = [draw(st.integers(-8, 8).map(lambda k: Fr(k, 8))) for _ in range(n)]
    eta = [Fr(1, draw(st.sampled_from([2, 4, 8]))) for _ in range(n)]
    hi = [Fr(1)] * n
    lo = [-h for h in hi]
    noise = [Fr(draw(st.integers(1, 6)), 8) for _ in range(n)]
    periodic = [d for d in range(n) if draw(st.booleans())]
    obstacles = []
    if draw(st.booleans()):
        c = [draw(st.integers(-4, 3).map(lambda k: Fr(k, 4))) for _ in range(n)]
        obstacles.append((c, [x + Fr(1, 4) for x in c]))
    return A, b, eta, lo, hi, noise, periodic, obstacles


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(affine_systems())
def test_affine_abstraction_vs_exact_reference(sysdef):
    """f(x) = A x + b with dyadic data: Φ is exact in floating point, so Fo/Fu must match the
    definitions of SPEC §3 computed in exact rationals (Fo: positive-volume overlap with S1;
    Fu: the per-point rule) — with many faces on grid lines, obstacles (removed cells → φ) and
    wrapping dimensions."""
    A, b, eta, lo, hi, noise, periodic, obstacles = sysdef
    n = len(b)
    names = [f"x{i + 1}" for i in range(n)]
    dyn = [" + ".join([f"({A[i][j]})*{names[j]}" for j in range(n)] + [f"({b[i]})"])
           for i in range(n)]
    s = make_system(region=(lo, hi), eta=eta, inputs=[[]], noise=([-v for v in noise], noise),
                    target=(lo, hi), dynamics=dyn, periodic=periodic, obstacles=obstacles)
    a = abstract(s)
    g = s.grid
    valid = s.valid_mask()
    got = table(a)
    for x in range(g.size):
        if not valid[x]:
            continue
        idx = g.unflat(np.array(x))
        c_lo = [g.line(d, int(idx[d])) for d in range(n)]
        c_hi = [g.line(d, int(idx[d]) + 1) for d in range(n)]
        # exact image of the box under the affine map
        p_lo = [b[i] + sum(min(A[i][j] * c_lo[j], A[i][j] * c_hi[j]) for j in range(n))
                for i in range(n)]
        p_hi = [b[i] + sum(max(A[i][j] * c_lo[j], A[i][j] * c_hi[j]) for j in range(n))
                for i in range(n)]
        assert a.phi_lo[x, 0].tolist() == [float(v) for v in p_lo]
        assert a.phi_hi[x, 0].tolist() == [float(v) for v in p_hi]
        exp = []
        import itertools
        # Fo: S1 = [Φlo - D, Φhi + D] overlapping with positive volume
        s_lo = [p_lo[i] - noise[i] for i in range(n)]
        s_hi = [p_hi[i] + noise[i] for i in range(n)]
        per_dim = [_ref_overlap(s_lo[d], s_hi[d], g.lo[d], g.eta[d], g.n[d], g.periodic[d])
                   for d in range(n)]
        ids = {sum(t[d] * int(g.strides[d]) for d in range(n))
               for t in itertools.product(*[sorted(c) for c, _ in per_dim])}
        sink = any(o for _, o in per_dim) or any(not valid[i] for i in ids)
        exp.append((S(i for i in ids if valid[i]), sink))
        # Fu, per point (SPEC §3): Φhi - D < b_j and Φlo + D > a_j in every dimension
        per_dim = [_ref_fu(p_hi[d] - noise[d], p_lo[d] + noise[d], g.lo[d], g.eta[d], g.n[d],
                           g.periodic[d]) for d in range(n)]
        ids = {sum(t[d] * int(g.strides[d]) for d in range(n))
               for t in itertools.product(*[sorted(c) for c, _ in per_dim])}
        sink = any(o for _, o in per_dim) or any(not valid[i] for i in ids)
        exp.append((S(i for i in ids if valid[i]), sink))
        assert got[(x, 0)] == tuple(exp), (x, [str(v) for v in c_lo])


def test_noise_under_shrinks_s2_only():
    """SPEC §1/§3 with a smaller D̲ = [-1/4, 1/4] inside D = [-1/2, 1/2]; f = x + 1/4, η = 1/4 on
    [0, 2] (8 cells). Φ(i) = [(i+1)/4, (i+2)/4].
    S1 = [Φlo - 1/2, Φhi + 1/2] = [(i-1)/4, (i+4)/4] → cells i-1 .. i+3 (uses D̄ = D)
    S2 = [Φhi - 1/4, Φlo + 1/4] = [(i+1)/4, (i+2)/4] → cell i+1 (uses D̲)
    (with D̲ = D it would be [i/4, (i+3)/4] → cells i, i+1, i+2)."""
    kw = dict(region=([0], [2]), eta=0.25, inputs=[[]], noise=([-0.5], [0.5]),
              target=([1.5], [2]), dynamics=["x1 + 0.25"])
    a = abstract(make_system(noise_under=([-0.25], [0.25]), **kw))
    b = abstract(make_system(**kw))
    ra, rb = rows(a), rows(b)
    for i in range(1, 4):
        assert ra[i] == (S(range(i - 1, i + 4)), False, S({i + 1}), False)
        assert rb[i] == (S(range(i - 1, i + 4)), False, S({i, i + 1, i + 2}), False)
    # cell 0: S1 = [-1/4, 1] → φ; cell 7: S2 (D̲) = [2, 9/4] wholly outside → Fu = {φ}
    assert ra[0] == (S({0, 1, 2, 3}), True, S({1}), False)
    assert ra[7] == (S({6, 7}), True, S(), True)


# -- the grid evaluation (broadcast over slabs) against the per-cell evaluation -------------
def _check_slabs_equal_per_cell(s, slab):
    """abstract() with slabs of ``slab`` elements gives the same bits as the per-cell path:
    Φ, Fo/Fu boxes and sink flags."""
    import satsynth.abstraction.core as A
    old = A._SLAB
    A._SLAB = slab
    try:
        a = abstract(s)
    finally:
        A._SLAB = old
    ref = abstract(s, phi_override=lambda k, ids, lo, hi: phi(s, k, lo, hi))
    assert np.array_equal(a.phi_lo, ref.phi_lo, equal_nan=True)
    assert np.array_equal(a.phi_hi, ref.phi_hi, equal_nan=True)
    for r, q in ((a.f_over, ref.f_over), (a.f_under, ref.f_under)):
        assert np.array_equal(r.lo, q.lo) and np.array_equal(r.hi, q.hi)
        assert np.array_equal(r.sink, q.sink)


_TERMS = ["x1", "x2", "x1*x2", "x1^2", "sin(x2)", "cos(x1 + u1)", "u1*x2", "exp(x1/4)",
          "x2/(3 + x1^2)", "sqrt(1 + x2^2)"]


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.sampled_from(_TERMS), min_size=1, max_size=3),
       st.lists(st.sampled_from(_TERMS), min_size=1, max_size=3),
       st.integers(1, 40), st.booleans(), st.booleans())
def test_slab_evaluation_equals_per_cell(t1, t2, slab, periodic, obstacle):
    """abstract() evaluates Φ on slabs of the grid with the variables on broadcast axes (a
    subexpression of x1 alone is computed once per x1 column); the per-cell path
    (``phi_override`` = :func:`phi` on each cell's box, the code path of z3 tightening) must
    give the same bits: Φ, Fo/Fu boxes and sink flags, also when a slab is smaller than a row
    and with removed cells."""
    f1 = "x1 + 0.1*(" + " + ".join(t1) + ")"
    f2 = "x2 - 0.1*(" + " - ".join(t2) + ")"
    s = make_system(region=([-1, -1], [1, 1]), eta=[0.25, 0.2], inputs=[[0], [0.5]],
                    noise=([-0.15, -0.3], [0.15, 0.3]), target=([0, 0], [0.5, 0.5]),
                    dynamics=[f1, f2], periodic=[1] if periodic else [],
                    obstacles=[([-0.5, -0.4], [0, 0.1])] if obstacle else [])
    _check_slabs_equal_per_cell(s, slab)


def test_slab_evaluation_3d_dubins_equals_per_cell():
    """The same on the 3-D dubins example (periodic heading, obstacle, five inputs, u = 0
    limit) on a coarse grid split into several slabs."""
    from support import load_example
    s = load_example("dubins").with_eta([0.25])
    _check_slabs_equal_per_cell(s, 200)


# -- exact location of floats on grid lines (Grid._floor_ratio, used by every overlap) -------
def _exact_floor(g, a, d, ceil):
    t = (Fr(float(a)) - g.lo[d]) * g.n[d] / (g.hi[d] - g.lo[d])
    return -((-t.numerator) // t.denominator) if ceil else t.numerator // t.denominator


@pytest.mark.parametrize("lo,hi,n", [
    (Fr(-5), Fr(5), 500),                                    # VdP: lines k/50, inexact
    (Fr(-314159265358979, 10 ** 14), Fr(314159265358979, 10 ** 14), 63),   # a heading
    (Fr(0), Fr(2), 16),                                      # dyadic: exact lines
    (Fr(10 ** 9) + Fr(1, 3), Fr(10 ** 9) + Fr(4, 3), 10),   # far from 0: float(lo) is off by
    (Fr(10 ** 15) + Fr(1, 3), Fr(10 ** 15) + Fr(4, 3), 100),  # more than 1e-9 of a cell
])
def test_floor_ratio_exact_near_lines(lo, hi, n):
    """floor/ceil((a - lo)/η) for doubles on, and a few ulps around, every grid line (and
    random ones) must equal the exact rational floor/ceil. The last grid is where a float
    estimate within 1e-9 of a cell is not enough: float(lo) itself is 6e-8 = 6e-7 cells off
    (and on the last the estimate may be off by more than a quarter cell: all exact)."""
    from satsynth.model.grid import Grid
    g = Grid(lo=(lo,), hi=(hi,), n=(n,), periodic=(False,))
    lines = np.array([float(g.line(0, k)) for k in range(-2, n + 3)])
    a = np.concatenate([lines + 0.0] + [np.nextafter(lines, s * np.inf) for s in (1, -1)] +
                       [lines + s * np.spacing(lines) * m for s in (1, -1) for m in (2, 3)] +
                       [np.random.default_rng(n).uniform(float(lo) - 1, float(hi) + 1, 300)])
    for ceil in (False, True):
        got = g._floor_ratio(a, 0, ceil=ceil)
        exp = [_exact_floor(g, v, 0, ceil) for v in a]
        assert got.tolist() == exp, ceil


def test_check_fu_in_fo_catches_violations():
    """The Fu ⊆ Fo assertion of abstract() (blocks of pairs, int32): boxes inside (also wrapped
    on a periodic dimension, and inside a whole-circle Fo) pass; a Fu cell outside Fo, a
    wrapped Fu box sticking out, or φ in Fu but not in Fo raise — in any block."""
    import satsynth.abstraction.core as A
    from satsynth.model.grid import Grid
    from satsynth.abstraction.relation import BoxRelation
    g = Grid(lo=(Fr(0), Fr(0)), hi=(Fr(1), Fr(1)), n=(4, 6), periodic=(False, True))
    P = g.size

    def rel(lo, hi, sink):
        lo_a = np.tile(np.array(lo, dtype=np.int32), (P, 1))
        hi_a = np.tile(np.array(hi, dtype=np.int32), (P, 1))
        return lo_a, hi_a, np.full(P, sink)

    valid = np.ones(P, dtype=bool)
    ok_cases = [(([0, 4], [2, 7], False), ([1, 5], [2, 6], False)),   # wrapped, inside
                (([0, 4], [2, 7], False), ([1, 0], [2, 1], False)),   # inside after wrapping
                (([0, 0], [3, 5], True), ([3, 5], [3, 6], True)),     # whole circle in dim 1
                (([1, 1], [2, 2], False), ([0, 0], [-1, -1], False))]  # Fu empty
    bad_cases = [(([1, 1], [2, 2], False), ([0, 1], [1, 2], False)),  # a cell left of Fo
                 (([0, 4], [2, 7], False), ([1, 3], [2, 5], False)),  # wraps outside
                 (([1, 1], [2, 2], False), ([1, 1], [2, 2], True))]   # φ ∈ Fu only
    old = A._CHECK_PAIRS
    A._CHECK_PAIRS = 7    # several blocks, the violation in a later one
    try:
        for o, u in ok_cases:
            A.check_fu_in_fo(BoxRelation(g, 1, *rel(*o)), BoxRelation(g, 1, *rel(*u)), valid, "t")
        for o, u in bad_cases:
            fo, fu = BoxRelation(g, 1, *rel(*o)), BoxRelation(g, 1, *rel(*u))
            with pytest.raises(SpecError, match="is not a subset of Fo"):
                A.check_fu_in_fo(fo, fu, valid, "t")
            only = np.zeros(P, dtype=bool)
            only[17] = True                    # one valid pair, in the third block
            with pytest.raises(SpecError, match=r"Fu\(cell 17, input 0\)"):
                A.check_fu_in_fo(fo, fu, only, "t")
            A.check_fu_in_fo(fo, fu, np.zeros(P, dtype=bool), "t")   # removed cells: not checked
    finally:
        A._CHECK_PAIRS = old
