"""sat-qe's per-dimension eliminations (satsynth/algebra/sat_qe_dims.py, docs/sat-backend.md).

The product form of a box relation is checked on its circuits, not assumed; where it holds,
∃x′ against a target's exact cover is one z3 elimination per (dimension, cube factor). These
tests hold that route to the explicit backend on every operator (random grids with periodic,
wrapping boxes and removed cells), and to sat-qe's own whole-formula elimination part by part.
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra import make_backend
from satsynth.algebra.aig import neg

from support import abstractions, assert_operators_agree


def examples(n: int):
    return settings(max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@examples(10)
@given(abstractions("box", max_cells=30, max_inputs=3, sink_on_removed=st.booleans()),
       st.integers(0, 1000))
def test_dimension_route_agrees_with_explicit(a, seed):
    """Every operator (Cpre, Pre of Fo, Fu and Fo ∖ Fu, Apre, Upre; with and without u and
    within) on random sets: sat-qe on the per-dimension route gives the explicit masks."""
    alg = make_backend("sat-qe", a)
    assert alg.dims.product == {"fo", "fu", "fo-fu"}
    assert_operators_agree(a, ("explicit", "sat-qe"), seed, rounds=2)


@examples(8)
@given(abstractions("box", max_cells=30, max_inputs=3), st.integers(0, 1000))
def test_dimension_route_equals_whole_elimination(a, seed):
    """Part by part: ``∃x′. F_u ∧ T`` and ``∃x′. F_u ∧ (cells ∖ T)`` per dimension equal the
    one whole-formula z3 elimination of the same body (the route of relations without the
    product form), on the valid codes, for Fo, Fu and Fo ∖ Fu."""
    alg = make_backend("sat-qe", a)
    rng = np.random.default_rng(seed)
    valid = alg.enc.valid_code_mask()
    c, aig = alg.c, alg.aig
    for _ in range(2):
        t = alg.from_mask(rng.random(a.n_cells) < 0.5)
        for rel in ("fo", "fu", "fo-fu"):
            for u in range(a.n_inputs):
                got = alg._exists(rel, u, t, False)
                whole = alg._table(alg._hit_part(rel, u, t))
                assert np.array_equal(got & valid, whole & valid), (rel, u)
                bad = alg._exists(rel, u, t, True)
                outside = aig.and_all([c.fix_u(c.box[rel], u), c.cell_xp,
                                       neg(aig.AND(alg.prime(t), c.valid_xp))])
                ref = alg._table(alg._qe_of(outside, forall=False))
                assert np.array_equal(bad & valid, ref & valid), (rel, u, "outside")


@examples(4)
@given(abstractions("finite", max_inputs=3))
def test_finite_relations_keep_the_whole_elimination(a):
    """A finite abstraction's relation is one decision diagram over (x, u, x′): the product
    check fails and every elimination is the whole formula's."""
    alg = make_backend("sat-qe", a)
    assert alg.dims.product == set()


@examples(10)
@given(abstractions("box", max_cells=30, max_inputs=2), st.integers(0, 1000),
       st.sampled_from([1024, 10 ** 6]))
def test_incremental_tables_equal_simulation(a, seed, limit):
    """The incremental truth tables (sat_qe_tables.py: node values kept between formulas, the
    memory started afresh past its bound) equal the AIG's plain simulation on random
    formulas built from random sets by ∧, ∨, ¬; emptiness from them equals a SAT call's."""
    alg = make_backend("sat-qe", a)
    alg.tables._limit = limit
    rng = np.random.default_rng(seed)
    aig = alg.aig
    lits = [alg.from_mask(rng.random(a.n_cells) < 0.5) for _ in range(4)]
    for _ in range(30):
        x, y = (lits[i] for i in rng.integers(0, len(lits), size=2))
        lits.append([aig.AND(x, y), aig.OR(x, neg(y)), aig.XOR(x, y)][rng.integers(0, 3)])
        got = alg.tables.table(lits[-1])
        assert np.array_equal(got, aig.evaluate([lits[-1]], alg._all_codes)[0])
        # emptiness from the table, against a SAT call on the same formula
        assert alg.is_empty(lits[-1]) == (not alg.satisfiable([alg.c.valid_x, lits[-1]]))
