"""Box relations: edges, cover counts and reverse adjacency against a brute force over members().

Random box relations on small 1-D…3-D grids, periodic dimensions with wrapped boxes, empty
boxes, and restrictions to a subset of pairs.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from satsynth.model.grid import Grid
from satsynth.abstraction.relation import BoxRelation


@st.composite
def box_relations(draw):
    dim = draw(st.integers(1, 3))
    n = [draw(st.integers(1, 5)) for _ in range(dim)]
    periodic = [draw(st.booleans()) for _ in range(dim)]
    grid = Grid(tuple([Fraction(0)] * dim), tuple(Fraction(k) for k in n), tuple(n), tuple(periodic))
    n_inputs = draw(st.integers(1, 3))
    P = grid.size * n_inputs
    lo = np.zeros((P, dim), dtype=np.int32)
    hi = np.zeros((P, dim), dtype=np.int32)
    for p in range(P):
        for d in range(dim):
            if periodic[d]:
                a = draw(st.integers(0, n[d] - 1))
                b = draw(st.integers(a - 1, a + n[d] - 1))    # a - 1: empty box
            else:
                a = draw(st.integers(0, n[d] - 1))
                b = draw(st.integers(a - 1, n[d] - 1))
            lo[p, d], hi[p, d] = a, b
    sink = np.array([draw(st.booleans()) for _ in range(P)])
    pairs = None
    if draw(st.booleans()):
        pairs = np.array(sorted(draw(st.sets(st.integers(0, P - 1)))), dtype=np.int64)
    return BoxRelation(grid, n_inputs, lo, hi, sink), pairs


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_relations())
def test_edges_cover_counts_reverse_brute_force(case):
    rel, pairs = case
    chosen = range(rel.n_pairs) if pairs is None else pairs.tolist()
    expect = {int(p): sorted(int(c) for c in rel.members(p)) for p in chosen}
    got: dict[int, list] = {int(p): [] for p in chosen}
    for ps, cells in rel.edges(pairs):
        for p, c in zip(ps.tolist(), cells.tolist()):
            got[p].append(c)
    assert {p: sorted(v) for p, v in got.items()} == expect      # every edge once
    counts = np.zeros(rel.n_cells, dtype=np.int64)
    for cells in expect.values():
        np.add.at(counts, np.array(cells, dtype=np.int64), 1)
    assert rel.cover_counts(pairs).tolist() == counts.tolist()
    indptr, rev = rel.reverse(pairs)
    for c in range(rel.n_cells):
        assert sorted(rev[indptr[c]:indptr[c + 1]].tolist()) == \
            sorted(p for p, cells in expect.items() if c in cells)
