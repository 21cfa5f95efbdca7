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


@settings(max_examples=40, deadline=None)
@given(cubes=st.lists(st.lists(st.sampled_from([1, -1, 2, -2, 3, -3, 4, -4, 5, -5]),
                               min_size=1, max_size=4, unique_by=abs),
                      min_size=2, max_size=6),
       guard=st.booleans(), inside=st.booleans())
def test_native_cover_encoding_is_the_cover(cubes, guard, inside):
    """A union of cubes encoded natively by the solver (AIG.tseitin's ``native``: one clause
    per cube and selectors) is, under every assignment of its variables, the union: the root
    literal is forced to the cover's value (either polarity), alone or inside a gate."""
    from itertools import product

    from pysat.solvers import Solver
    aig = AIG()
    cover = aig.cover(cubes)
    root = aig.AND(cover, aig.var(6)) if inside else cover
    nxt = [10]

    def fresh():
        nxt[0] += 1
        return nxt[0]
    clauses: list = []
    const = fresh()
    g = fresh() if guard else 0
    var_of: dict = {}
    lit, = aig.tseitin([root], var_of, fresh, clauses.append, const, -g if guard else 0,
                       native=True)
    assert (cover >> 1) in aig.covers or cover in (0, 1)
    with Solver(name="minisat22", bootstrap_with=[[const]] + clauses) as s:
        for bits in product([False, True], repeat=6):
            assign = [v if b else -v for v, b in zip(range(1, 7), bits)]
            want = any(all((l > 0) == bits[abs(l) - 1] for l in c) for c in cubes)
            if inside:
                want = want and bits[5]
            extra = [g] if guard else []
            assert s.solve(assumptions=assign + extra + [lit]) == want
            assert s.solve(assumptions=assign + extra + [-lit]) == (not want)


def test_constant_comparators_are_the_comparator_chain():
    """``AIG.leq_const`` folds the comparison with a constant by hand: the very nodes of the
    general XOR/MUX chain ``leq`` against constant bits, and ``a ≤ c`` on every value."""
    from satsynth.algebra.aig import FALSE, TRUE
    for nb in range(1, 7):
        g = AIG()
        bits = [g.var(i + 1) for i in range(nb)]
        for c in range(-1, (1 << nb) + 1):
            got = g.leq_const(bits, c)
            if 0 <= c < (1 << nb) - 1:
                assert got == g.leq(bits, [TRUE if (c >> k) & 1 else FALSE for k in range(nb)])
            values = {i + 1: np.array([(x >> i) & 1 for x in range(1 << nb)], dtype=bool)
                      for i in range(nb)}
            want = np.arange(1 << nb) <= c
            assert np.array_equal(g.evaluate([got], values)[0], want), (nb, c)
            assert np.array_equal(g.evaluate([g.geq_const(bits, c)], values)[0],
                                  np.arange(1 << nb) >= c), (nb, c)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.tuples(st.integers(3, 9), st.integers(3, 9)), seed=st.integers(0, 2**31 - 1),
       n_inputs=st.integers(1, 2), per=st.lists(st.booleans(), min_size=2, max_size=2),
       n_cubes=st.integers(1, 12))
def test_hits_is_the_union_of_meets(dims, seed, n_inputs, per, n_cubes):
    """``Circuits.hits`` (two dimensions: target ranges merged per group, groups merged by
    their other dimension's union) is, on every live pair, whether the successor box meets
    the union of the target cubes — against the boxes and the cubes' cells directly."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, per, n_inputs)
    enc, c = _circuits(a)
    idx = enc.unflat(np.arange(enc.n_cells))
    codes = enc.code_of_cells(np.arange(enc.n_cells))
    nb = enc.n_index_bits
    cubes = []
    for _ in range(n_cubes):
        cell = int(rng.integers(enc.n_cells))
        keep = rng.random(nb) < 0.6
        cubes.append(tuple((v if (codes[cell] >> (v - 1)) & 1 else -v)
                           for v in range(1, nb + 1) if keep[v - 1]))
    member = np.zeros(enc.n_cells, dtype=bool)
    for cube in cubes:
        member |= np.all([((codes >> (abs(l) - 1)) & 1) == (l > 0) for l in cube], axis=0)
    tables, canon = c._canon["fo"]
    for u in range(a.n_inputs):
        got = _on_cells(enc, c, c.hits("fo", u, cubes))
        live = tables.live[u::a.n_inputs]
        for x in np.flatnonzero(live):
            inside = np.ones(enc.n_cells, dtype=bool)
            for d in range(enc.dim):
                b = canon[d]
                lo, hi, w = b.lo[x * a.n_inputs + u], b.hi[x * a.n_inputs + u], b.wrap[x * a.n_inputs + u]
                col = idx[:, d]
                inside &= ((col >= lo) | (col <= hi)) if w else ((col >= lo) & (col <= hi))
            assert got[x] == bool((inside & member).any()), (u, x)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.one_of(st.tuples(st.integers(3, 17)), st.tuples(st.integers(3, 9), st.integers(3, 9)),
                      st.tuples(st.integers(3, 5), st.integers(3, 5), st.integers(3, 5))),
       seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), monotone=st.booleans(),
       wrap=st.booleans())
def test_separable_bounds_predicates_and_sets(dims, seed, n_inputs, per, monotone, wrap):
    """Bounds that each read one dimension (monotone or not, periodic, wrapping or not):
    every predicate against the tables, and the SAT backend's sets and controller are the
    explicit backend's (the one-dimension shortcuts, and Pre_{Fo∖Fu} structural on periodic
    grids when no box wraps)."""
    from satsynth.synthesis.pipeline import synthesize
    from support import separable_abstraction
    a = separable_abstraction(np.random.default_rng(seed), dims, per[:len(dims)], n_inputs,
                              monotone=monotone, wrap=wrap)
    _check_all(a, constants=range(-1, max(dims) + 1, 2))
    ref, got = synthesize(a, "explicit"), synthesize(a, "sat")
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], got.sets[k]), k
    assert np.array_equal(ref.controller.table, got.controller.table)


def test_native_covers_through_retiring_solvers():
    """Native unions of cubes inside gates, and the cover's own inner nodes, through a
    solver that retires and rebuilds often: every encoded literal is its formula under
    random assignments (both polarities)."""
    import random

    from satsynth.algebra.sat_solver import SolverContext
    nv = 6
    rnd = random.Random(1)
    values = {v: np.array([(x >> (v - 1)) & 1 for x in range(1 << nv)], dtype=bool)
              for v in range(1, nv + 1)}

    def cube():
        return tuple(v if rnd.random() < .5 else -v for v in rnd.sample(range(1, nv + 1),
                                                                         rnd.randint(1, 3)))
    for _ in range(30):
        aig = AIG()
        pool = [aig.var(v) for v in range(1, nv + 1)]
        for _ in range(25):
            k = rnd.random()
            if k < 0.4:
                pool.append(aig.cover([cube() for _ in range(rnd.randint(2, 5))]))
            elif k < 0.7:
                x, y = rnd.sample(pool, 2)
                pool.append(aig.AND(x ^ rnd.randint(0, 1), y ^ rnd.randint(0, 1)))
            elif aig.covers:
                n = rnd.choice(list(aig.covers))
                pool.append(2 * (aig.left[n] >> 1) ^ rnd.randint(0, 1))
        counters = {"sat_calls": 0, "lift_calls": 0, "solver_rebuilds": 0}
        ctx = SolverContext(aig, lambda: [pool[-1]], nv, counters, "minisat22", None,
                            retire_limit=60)
        for _ in range(30):
            lit = rnd.choice(pool) ^ rnd.randint(0, 1)
            want = aig.evaluate([lit], values)[0]
            (cl,) = ctx.encode([lit])
            for x in rnd.sample(range(1 << nv), 6):
                assign = [v if (x >> (v - 1)) & 1 else -v for v in range(1, nv + 1)]
                assert ctx.solve(assign + [cl]) == bool(want[x])
                assert ctx.solve(assign + [-cl]) == (not want[x])
            ctx.refresh(5)
        assert counters["solver_rebuilds"] > 0 or counters.get("retired_groups", 0) > 0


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
