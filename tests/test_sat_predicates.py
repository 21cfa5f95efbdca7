"""The bound predicates over x (satsynth/algebra/sat_predicates.py): every predicate is, on
every live pair, the comparison it names — checked by simulating its AIG on every cell code
against the relation's own per-pair boxes (SPEC §3 boxes, docs/sat-backend.md "Bound
predicates")."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from satsynth.abstraction import abstract
from satsynth.algebra.aig import AIG
from satsynth.algebra.encoding import Encoding
from satsynth.algebra.sat_circuits import Circuits
from support import load_example, random_abstraction


def _circuits(a):
    enc = Encoding(a)
    return enc, Circuits(enc, AIG())


def _on_cells(enc, c, lit) -> np.ndarray:
    """The value of a formula over x at every cell (by simulation on the cells' codes)."""
    codes = enc.code_of_cells(np.arange(enc.n_cells))
    values = {v: ((codes >> (v - 1)) & 1).astype(bool) for v in range(1, enc.n_index_bits + 1)}
    return c.aig.evaluate([lit], values)[0]


def _boxes(a, r, u, d):
    """Relation r's bounds of dimension d under input u per cell, canonical as the SAT
    backend reads them, and the live cells."""
    tables, canon = _circuits(a)[1]._canon[r]
    nu = a.n_inputs
    b = canon[d]
    return b.lo[u::nu], b.hi[u::nu], b.wrap[u::nu], tables.live[u::nu]


def _check_all(a, constants=None):
    enc, c = _circuits(a)
    p = c.preds
    for r in ("fo", "fu"):
        for u in range(a.n_inputs):
            for d in range(enc.dim):
                lo, hi, wrap, live = _boxes(a, r, u, d)
                cs = constants if constants is not None else range(-1, enc.n[d] + 1)
                for k in cs:
                    for side, vals in (("lo", lo), ("hi", hi)):
                        for op in ("≤", "≥"):
                            want = vals <= k if op == "≤" else vals >= k
                            got = _on_cells(enc, c, p.compare(r, u, d, side, op, k))
                            assert np.array_equal(got[live], want[live]), (r, u, d, side, op, k)
                got = _on_cells(enc, c, p.wrap(r, u, d))
                assert np.array_equal(got[live], wrap[live]), (r, u, d, "wrap")
    for u in range(a.n_inputs):
        for d in range(enc.dim):
            olo, ohi, _, _ = _boxes(a, "fo", u, d)
            ulo, uhi, _, ulive = _boxes(a, "fu", u, d)
            for side, want in (("lo", olo < ulo), ("hi", uhi < ohi)):
                got = _on_cells(enc, c, p.gap(u, d, side))
                assert np.array_equal(got[ulive], want[ulive]), ("gap", u, d, side)
    return enc, c


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.one_of(st.tuples(st.integers(3, 20)), st.tuples(st.integers(3, 7), st.integers(3, 7))),
       seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=2, max_size=2))
def test_predicates_are_the_comparisons_on_live_pairs(dims, seed, n_inputs, per):
    """Random boxes (bounds coupling dimensions, non-monotone, wrapping, empty, removed
    cells): every bound predicate, wrap flag and gap against brute force."""
    a = random_abstraction(np.random.default_rng(seed), "box", dims, per[:len(dims)], n_inputs)
    _check_all(a)


def test_robot_bounds_are_thresholds_of_one_dimension():
    """The robot (x⁺ = x + u): every bound depends on its own dimension only and is monotone,
    so each predicate is a comparator over that dimension's bits alone — and still the exact
    comparison on every live pair."""
    a = abstract(load_example("robot", [0.1]))
    enc, c = _check_all(a, constants=range(0, 22, 3))
    assert not c.coupled()
    for u in range(a.n_inputs):
        for d in range(enc.dim):
            lit = c.preds.compare("fo", u, d, "lo", "≤", 7)
            own = set(range(enc.offsets[d] + 1, enc.offsets[d] + enc.bits[d] + 1))
            assert set(c.aig.support([lit])) <= own
            assert c.aig.size([lit]) <= 3 * enc.bits[d]
    assert not c.relations_built       # nothing above needed the bound circuits


def test_coupled_bounds_are_seen():
    """A rotation-like map couples dimensions: the backend splits its queries into blocks."""
    a = abstract(load_example("vanderpol", [0.25]))
    _, c = _circuits(a)
    assert c.coupled()


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.one_of(st.tuples(st.integers(3, 20)), st.tuples(st.integers(3, 9), st.integers(3, 9))),
       seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=2, max_size=2), bits=st.integers(1, 2))
def test_block_predicates_are_the_comparisons_on_the_blocks_live_pairs(dims, seed, n_inputs,
                                                                       per, bits):
    """A predicate built in a block of the code space (from the block's own cells, over its
    free bits only) is the comparison it names on every live pair of the block — the wrap
    flag and the gaps too — against the relation's own boxes."""
    from satsynth.algebra.sat_circuits import code_blocks
    a = random_abstraction(np.random.default_rng(seed), "box", dims, per[:len(dims)], n_inputs)
    enc, c = _circuits(a)
    blocks = code_blocks(enc, bits)
    if blocks is None:
        return
    p, codes = c.preds, enc.code_of_cells(np.arange(a.n_cells))
    for lits, _sub in blocks:
        fixed = {abs(l) for l in lits}
        inb = np.all([((codes >> (abs(l) - 1)) & 1) == (l > 0) for l in lits], axis=0)

        def check(lit, want, live, what):
            assert not fixed & set(c.aig.support([lit])), (what, "depends on a block bit")
            got = _on_cells(enc, c, lit)
            assert np.array_equal(got[live & inb], want[live & inb]), (lits, what)
        for r in ("fo", "fu"):
            for u in range(a.n_inputs):
                for d in range(enc.dim):
                    lo, hi, wrap, live = _boxes(a, r, u, d)
                    for k in range(-1, enc.n[d] + 1):
                        for side, vals in (("lo", lo), ("hi", hi)):
                            for op in ("≤", "≥"):
                                want = vals <= k if op == "≤" else vals >= k
                                check(p.compare(r, u, d, side, op, k, lits), want, live,
                                      (r, u, d, side, op, k))
                    check(p.wrap(r, u, d, lits), wrap, live, (r, u, d, "wrap"))
        for u in range(a.n_inputs):
            for d in range(enc.dim):
                olo, ohi, _, _ = _boxes(a, "fo", u, d)
                ulo, uhi, _, ulive = _boxes(a, "fu", u, d)
                for side, want in (("lo", olo < ulo), ("hi", uhi < ohi)):
                    check(p.gap(u, d, side, lits), want, ulive, ("gap", u, d, side))
