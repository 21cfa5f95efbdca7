"""Issue 21, a refined round's abstraction computed faster with the same bits: Φ of a split's
sibling blocks on broadcast axes (:func:`~satsynth.abstraction.phi.cells_phi`), the grid lines
of the face windows read from a table (:mod:`satsynth.abstraction.successors`), and the finest
level's sources taking their own level boxes as fine boxes (:mod:`satsynth.abstraction.refine`).
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

from satsynth.abstraction.core import abstract
from satsynth.abstraction.finite import load
from satsynth.abstraction.phi import (METHODS, cell_parts, cells_phi, jacobian, phi_vars,
                                      sibling_blocks)
from satsynth.abstraction.refine import level_system, partition_abstraction
from satsynth.abstraction.successors import _line_low, _line_lows
from satsynth.model.grid import Grid
from satsynth.model.partition import Partition

from support import EXAMPLES


def system(name, eta):
    return load(EXAMPLES / f"{name}.toml").with_eta([eta])


def test_sibling_blocks_of_a_hand_made_list():
    """Grid 4 × 2, both dimensions halved: the four children of parent (0, 0) (ids 0, 1, 4, 5)
    form a block, in rank order (bit 0: the offset along x, bit 1: along y); of parent (1, 0)
    only three children are given (2, 3, 6): no block."""
    g = Grid((Fraction(0), Fraction(0)), (Fraction(4), Fraction(2)), (4, 2), (False, False))
    ids = np.array([5, 2, 0, 3, 4, 6, 1])
    pos, lo, hi = sibling_blocks(g, ids, (True, True))
    assert pos.tolist() == [2, 6, 4, 0]          # ids 0, 1, 4, 5
    assert [v.shape for v in lo] == [(1, 1, 2), (1, 2, 1)]
    assert lo[0].reshape(-1).tolist() == [0.0, 1.0] and hi[0].reshape(-1).tolist() == [1.0, 2.0]
    assert lo[1].reshape(-1).tolist() == [0.0, 1.0] and hi[1].reshape(-1).tolist() == [1.0, 2.0]
    # only x halved: (0, 0)+(1, 0) and (0, 1)+(1, 1) and (2, 0)+(3, 0) pair up; 6 stays alone
    pos, lo, _ = sibling_blocks(g, ids, (True, False))
    assert pos.tolist() == [2, 6, 1, 3, 4, 0]    # ids 0, 1 | 2, 3 | 4, 5
    assert [v.shape for v in lo] == [(3, 2), (3, 1)]
    assert sibling_blocks(g, np.array([0, 4]), (True, False)) is None


def _refined(name, eta, seed=3):
    s = system(name, eta)
    rng = np.random.default_rng(seed)
    p = Partition.uniform(s.grid)
    p, _ = p.split((rng.random(p.size) < 0.4) & s.valid_mask())
    return s, p


def test_cells_phi_by_blocks_is_the_list_bit_for_bit():
    """Dubins and VdP, level-1 cells of a random split, given in a shuffled order and with some
    blocks cut (every fifth cell left out): Φ and the exact-corner extremes by blocks are those
    of :func:`phi_vars` on the list, bit for bit."""
    for name, eta in (("dubins", "0.2"), ("vanderpol", "0.1")):
        s, p = _refined(name, eta)
        s1 = level_system(s, p, 1)
        ids = s1.grid.flat(p.index[p.level == 1])
        ids = np.random.default_rng(4).permutation(ids)
        ids = np.delete(ids, np.arange(0, len(ids), 5))
        blocks = sibling_blocks(s1.grid, ids, p.dims)
        assert blocks is not None and 0 < len(blocks[0]) < len(ids)
        lo, hi = s1.grid.cell_box(ids)
        n = s1.dim
        cells = cell_parts(s1.grid, ids, p.dims)
        for k in range(len(s.inputs)):
            jac = jacobian(s.dynamics[k], s.state_names)
            ext: dict = {}
            a, b = phi_vars(s.dynamics[k], s.state_names, [lo[:, j] for j in range(n)],
                            [hi[:, j] for j in range(n)], METHODS, jac, extremes=ext)
            got_lo, got_hi, got_ext = cells_phi(s1, k, cells, METHODS, jac)
            for i in range(n):
                assert np.broadcast_to(a[i], len(ids)).tobytes() == got_lo[:, i].tobytes()
                assert np.broadcast_to(b[i], len(ids)).tobytes() == got_hi[:, i].tobytes()
            for key in set(ext) | set(got_ext):
                want = np.broadcast_to(ext[key][0], len(ids)) if key in ext else \
                    np.zeros(len(ids), bool)
                point = got_ext[key][0] if key in got_ext else np.zeros(len(ids), bool)
                assert np.array_equal(point, want), (name, k, key)
                for j in range(n):       # the corner, where there is one
                    assert np.array_equal(got_ext[key][1][j][point],
                                          np.broadcast_to(ext[key][1][j], len(ids))[point])


def test_line_table_is_line_bounds():
    """The face windows' grid lines: the doubles of ``Grid.line_bounds``, inside the table's
    range and beyond it."""
    g = system("dubins", "0.1").grid
    for d in range(g.dim):
        k0, t = _line_lows(g, d)
        ks = np.arange(k0 - 3, k0 + len(t) + 3)
        assert _line_low(g, d, ks).tobytes() == g.line_bounds(d, ks)[0].tobytes()
        inner = np.arange(k0, k0 + len(t) - 1).reshape(-1, 2)     # (2-D, as a slab gives)
        assert _line_low(g, d, inner).tobytes() == g.line_bounds(d, inner)[0].tobytes()


def test_finest_sources_have_the_uniform_fine_boxes():
    """A source of the finest level: its boxes on that level are the uniform abstraction's of
    that level's grid (the same rule on the same grid), whatever coarser cells lie around."""
    for name, eta in (("dubins", "0.2"), ("vanderpol", "0.1")):
        s, p = _refined(name, eta)
        a = partition_abstraction(s, p)
        s1 = level_system(s, p, 1)
        u = abstract(s1)
        U, n = a.n_inputs, s1.dim
        cells = np.flatnonzero(p.level == 1)
        pairs = (cells[:, None] * U + np.arange(U)).reshape(-1)
        upairs = (s1.grid.flat(p.index[cells])[:, None] * U + np.arange(U)).reshape(-1)
        k1 = a.f_over.levels.index(1)
        for rel, urel in ((a.f_over, u.f_over), (a.f_under, u.f_under)):
            b = rel.boxes[k1]
            want_lo, want_hi = urel.lo[upairs], urel.hi[upairs]
            empty = (want_hi < want_lo).any(axis=1)      # (Fu cut to Fo: the same, Fu ⊆ Fo)
            assert np.array_equal((b.hi[pairs] < b.lo[pairs]).any(axis=1), empty), name
            same = ~empty
            assert np.array_equal(b.lo[pairs][same], want_lo[same]), name
            assert np.array_equal(b.hi[pairs][same], want_hi[same]), name


def test_boxes_meeting_a_removed_cell_reach_the_sink():
    """Dubins' obstacle on a mixed partition (levels 0–2): every pair whose Fo or Fu lists a
    removed cell has φ (the level-0 boxes against the obstacle's index box, checked here by
    every level's count), and a pair of Fo whose box holds only states and lies inside the
    region does not."""
    s = system("dubins", "0.2")
    p = Partition.uniform(s.grid)
    rng = np.random.default_rng(5)
    for _ in range(2):
        removed = np.zeros(p.size, dtype=bool)
        removed[p.level == 0] = ~s.valid_mask()[p.base.flat(p.index[p.level == 0])]
        p, _ = p.split((rng.random(p.size) < 0.5) & ~removed)
    a = partition_abstraction(s, p, lists=True)
    pv = np.repeat(a.valid, a.n_inputs)
    for rel in (a.f_over, a.f_under):
        meets = rel.count_in(~a.valid) > 0
        assert meets[pv].sum() > 50
        assert rel.sink[pv & meets].all()
    assert not a.f_over.sink[pv & ~(a.f_over.count_in(~a.valid) > 0)].all()


def test_blocks_where_a_function_has_fewer_variables():
    """Dubins (sin x3, cos x3 of the heading alone) gets Φ by blocks; Van der Pol and the robot
    (polynomials) keep the list."""
    from satsynth.abstraction.phi import blocks_pay
    assert blocks_pay(system("dubins", "0.2"))
    assert not blocks_pay(system("vanderpol", "0.1"))
    assert not blocks_pay(system("robot", "0.2"))
