"""The BDD backend gives exactly the explicit backend's sets and controllers (and the SAT
backend's, where it is registered and the abstraction is small enough for it)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from satsynth.synthesis import pipeline
from satsynth.abstraction import load
from satsynth.abstraction import Abstraction
from satsynth.algebra import backend_names, make_backend
from satsynth.algebra.bdd import BddAlgebra
from satsynth.model.grid import Grid
from satsynth.abstraction.relation import BoxRelation, ListRelation

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
HAS_SAT = "sat" in backend_names()


def _system(name, eta=None):
    s = load(EXAMPLES / f"{name}.toml")
    return s.with_eta(eta) if eta else s


def _abstraction(name, eta=None):
    return pipeline.build_abstraction(_system(name, eta))[0]


def assert_same(a, backends):
    runs = {b: pipeline.synthesize(a, backend=b) for b in backends}
    ref = runs[backends[0]]
    for b in backends[1:]:
        r = runs[b]
        assert set(r.sets) == set(ref.sets)
        for k in ref.sets:
            diff = np.flatnonzero(ref.sets[k] != r.sets[k])
            assert len(diff) == 0, f"{k}: {backends[0]} and {b} differ at cells {diff[:10]}"
        diff = np.flatnonzero(ref.controller.table != r.controller.table)
        assert len(diff) == 0, f"controllers of {backends[0]} and {b} differ at cells {diff[:10]}"
    return ref


# -- the examples --------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["two-cell", "two-cell-no-epsilon"])
def test_two_cell_all_backends(name):
    a = _abstraction(name)
    r = assert_same(a, ["explicit", "bdd"] + (["sat"] if HAS_SAT else []))
    q0q1 = [True, True] if name == "two-cell" else [False, True]
    assert r.sets["almost_sure_reach"].tolist() == q0q1       # SPEC §6.1
    assert r.sets["worst_case_reach"].tolist() == [False, True]


@pytest.mark.parametrize("name,eta", [("robot", [0.1]), ("robot", [0.05]), ("dubins", [0.2]),
                                      ("dubins-paper", [0.2]), ("vanderpol", [0.25])])
def test_examples_explicit_vs_bdd(name, eta):
    a = _abstraction(name, eta)
    r = assert_same(a, ["explicit", "bdd"])
    assert r.sets["w_over"].any()


def test_robot_nontrivial():
    """Not a vacuous agreement: W̲ covers almost all free cells, worst-case Büchi is empty."""
    a = _abstraction("robot", [0.1])
    r = pipeline.synthesize(a, backend="bdd")
    assert r.sets["w_under"].sum() == 372 and r.sets["worst_case"].sum() == 0


@pytest.mark.parametrize("mode", ["auto", "off", "once", "dynamic"])
def test_reordering_changes_nothing(mode):
    a = _abstraction("robot", [0.1])
    ref = pipeline.synthesize(a, backend="explicit")
    r = pipeline.synthesize(a, backend="bdd", backend_options={"reorder": mode})
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)


def test_not_incremental_same():
    a = _abstraction("dubins", [0.2])
    ref = pipeline.synthesize(a, backend="bdd")
    r = pipeline.synthesize(a, backend="bdd", backend_options={"incremental": False})
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k


# -- the encoding: masks and relations -------------------------------------------------------
@pytest.mark.parametrize("name,eta", [("robot", [0.1]), ("dubins", [0.2])])
def test_relation_is_the_boxes(name, eta):
    """Every pair's successor set in the BDD is exactly its index box (wrapped) plus φ."""
    a = _abstraction(name, eta)
    alg = BddAlgebra(a)
    enc = alg.enc
    rng = np.random.default_rng(0)
    pairs = rng.choice(a.n_cells * a.n_inputs, size=200, replace=False)
    for key, rel in (("fo", a.f_over), ("fu", a.f_under)):
        R = alg._rel[key]
        for p in pairs.tolist():
            cell, u = divmod(p, a.n_inputs)
            if not a.valid[cell]:
                continue
            lits = alg.mgr.lits(enc.cell_cube(cell)) | alg.mgr.lits(enc.input_cube(u))
            lits.pop("s")
            f = alg.bdd.let(lits, R)
            sink_code = {"sp": True, **{v: False for v in alg.next_index_vars}}
            assert (alg.bdd.let(sink_code, f) == alg.bdd.true) == bool(rel.sink[p])
            got = alg.mgr.to_table(alg.bdd.let({"sp": False}, f), alg.next_index_vars)
            want = np.zeros(enc.code_space, dtype=bool)
            want[enc.code_of_cells(rel.members(p))] = True
            assert np.array_equal(got, want), (key, p, rel.lo[p], rel.hi[p])


def test_masks_round_trip_and_count():
    a = _abstraction("dubins", [0.2])
    alg = BddAlgebra(a)
    rng = np.random.default_rng(1)
    for density in (0.0, 0.01, 0.5, 1.0):
        m = rng.random(a.n_cells) < density
        s = alg.from_mask(m)
        assert np.array_equal(alg.to_mask(s), m & a.valid)
        assert alg.count(s) == int((m & a.valid).sum())
    assert alg.count(alg.full()) == int(a.valid.sum())
    assert alg.is_empty(alg.difference(alg.full(), alg.full()))


# -- random abstractions -----------------------------------------------------------------------
@st.composite
def box_abstractions(draw):
    dim = draw(st.integers(1, 3))
    n = tuple(draw(st.integers(1, 6)) for _ in range(dim))
    periodic = tuple(draw(st.booleans()) for _ in range(dim))
    from fractions import Fraction
    grid = Grid(tuple(Fraction(0) for _ in n), tuple(Fraction(k) for k in n), n, periodic)
    N = grid.size
    U = draw(st.integers(1, 3))
    P = N * U
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    valid = rng.random(N) < draw(st.sampled_from([1.0, 0.8, 0.5]))
    if not valid.any():
        valid[0] = True
    fo_lo = np.zeros((P, dim), np.int32)
    fo_hi = np.zeros((P, dim), np.int32)
    fu_lo = np.zeros((P, dim), np.int32)
    fu_hi = np.full((P, dim), -1, np.int32)
    for d, k in enumerate(n):
        lo = rng.integers(0, k, P)
        ext = rng.integers(1, k + 1, P)
        hi = lo + ext - 1
        if not periodic[d]:
            hi = np.minimum(hi, k - 1)
        fo_lo[:, d], fo_hi[:, d] = lo, hi
        # Fu inside Fo: a sub-range, sometimes empty
        a = lo + rng.integers(0, np.maximum(hi - lo + 1, 1))
        b = a + rng.integers(0, np.maximum(hi - a + 1, 1))
        fu_lo[:, d], fu_hi[:, d] = a, np.minimum(b, hi)
    fo_empty = rng.random(P) < 0.1
    fo_lo[fo_empty], fo_hi[fo_empty] = 0, -1
    fu_empty = fo_empty | (rng.random(P) < 0.3)
    fu_lo[fu_empty], fu_hi[fu_empty] = 0, -1
    # wrap Fu's lo into [0, n) like the abstraction does (unwrapped: lo < n)
    for d, k in enumerate(n):
        shift = (fu_lo[:, d] // k) * k
        fu_lo[:, d] -= shift
        fu_hi[:, d] -= shift
    fo_sink = rng.random(P) < 0.3
    fo_sink |= fo_empty
    fu_sink = fo_sink & (rng.random(P) < 0.5)
    fo = BoxRelation(grid, U, fo_lo, fo_hi, fo_sink)
    fu = BoxRelation(grid, U, fu_lo, fu_hi, fu_sink)
    bo = valid & (rng.random(N) < 0.4)
    bu = bo & (rng.random(N) < 0.6)
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=grid,
                       inputs=[[float(i)] for i in range(U)])


@st.composite
def list_abstractions(draw):
    N = draw(st.integers(1, 9))
    U = draw(st.integers(1, 3))
    seed = draw(st.integers(0, 2 ** 31))
    rng = np.random.default_rng(seed)
    valid = rng.random(N) < 0.85
    if not valid.any():
        valid[-1] = True
    fo, fu, fos, fus = [], [], [], []
    for _ in range(N * U):
        s = [int(c) for c in np.flatnonzero(rng.random(N) < 0.35)]
        t = [c for c in s if rng.random() < 0.6]
        sk = bool(rng.random() < 0.25) or not s
        fo.append(s)
        fu.append(t)
        fos.append(sk)
        fus.append(sk and bool(rng.random() < 0.5))
    bo = valid & (rng.random(N) < 0.5)
    bu = bo & (rng.random(N) < 0.7)
    return Abstraction(N, U, valid, bu, bo, ListRelation.from_lists(N, U, fo, fos),
                       ListRelation.from_lists(N, U, fu, fus), inputs=[f"u{i}" for i in range(U)],
                       cell_names=[f"q{i}" for i in range(N)])


def _random_ops_agree(a, backends, seed):
    """Every operator, with and without u and within, on random sets: identical masks."""
    algs = {b: make_backend(b, a) for b in backends}
    rng = np.random.default_rng(seed)
    for _ in range(4):
        t, s, w = (rng.random(a.n_cells) < p for p in (0.6, 0.4, 0.7))
        res = {}
        for b, alg in algs.items():
            T, S, W = alg.from_mask(t), alg.from_mask(s), alg.from_mask(w)
            out = []
            for u in [None] + list(range(a.n_inputs)):
                for within in (None, W):
                    out.append(alg.to_mask(alg.cpre("fo", T, u=u, within=within)))
                    out.append(alg.to_mask(alg.cpre("fu", T, u=u, within=within)))
                    out.append(alg.to_mask(alg.pre("fo", T, u=u, within=within)))
                    out.append(alg.to_mask(alg.pre("fu", T, u=u, within=within)))
                    out.append(alg.to_mask(alg.pre("fo-fu", T, u=u, within=within)))
                    out.append(alg.to_mask(alg.apre(T, S, u=u, within=within)))
                    out.append(alg.to_mask(alg.upre(T, S, u=u, within=within)))
            res[b] = out
        ref = res[backends[0]]
        for b in backends[1:]:
            for i, (x, y) in enumerate(zip(ref, res[b])):
                assert np.array_equal(x, y), (b, i, np.flatnonzero(x != y))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_abstractions(), st.integers(0, 1000))
def test_random_box_abstractions(a, seed):
    _random_ops_agree(a, ["explicit", "bdd"], seed)
    assert_same(a, ["explicit", "bdd"])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(list_abstractions(), st.integers(0, 1000))
def test_random_list_abstractions(a, seed):
    _random_ops_agree(a, ["explicit", "bdd"], seed)
    assert_same(a, ["explicit", "bdd"])


def _spec_well_formed(a):
    """SPEC §3: a successor set that contains a removed cell also contains φ (the grid
    abstraction always guarantees it). A copy of ``a`` with the sink flag set where needed."""
    import copy
    b = copy.deepcopy(a)
    for rel in (b.f_over, b.f_under):
        hits = rel.count_in(~b.valid) > 0
        rel.sink = rel.sink | hits
    b.f_over.sink |= b.f_under.sink          # keep Fu ⊆ Fo
    return b


@pytest.mark.skipif(not HAS_SAT, reason="the SAT backend is not registered")
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(list_abstractions())
def test_random_list_abstractions_sat(a):
    assert_same(a, ["explicit", "bdd", "sat"])


@pytest.mark.skipif(not HAS_SAT, reason="the SAT backend is not registered")
def test_sat_removed_cell_as_successor():
    """A removed cell in a successor list without φ is a successor outside every set: Fo(q0) =
    {q0, q1} with q1 removed is not inside {q0}. (Found by the random tests: `sat` used to
    answer Cpre_Fo({q0}) = {q0}.)"""
    a = Abstraction(2, 1, np.array([True, False]), np.array([True, False]),
                    np.array([True, False]),
                    ListRelation.from_lists(2, 1, [[0, 1], [0]], [False, True]),
                    ListRelation.from_lists(2, 1, [[0], []], [False, False]), inputs=["a"])
    got = {}
    for b in ("explicit", "bdd", "sat"):
        alg = make_backend(b, a)
        got[b] = alg.to_mask(alg.cpre("fo", alg.from_mask(np.array([True, False])))).tolist()
    assert got["explicit"] == got["bdd"] == [False, False]
    assert got["sat"] == got["explicit"]


@pytest.mark.skipif(not HAS_SAT, reason="the SAT backend is not registered")
@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(box_abstractions().filter(lambda a: a.n_cells <= 12))
def test_random_box_abstractions_sat(a):
    assert_same(_spec_well_formed(a), ["explicit", "bdd", "sat"])


def test_core_reverse_without_edges():
    """A relation without a single edge (Fu = ∅ everywhere); Relation.reverse() used to raise
    IndexError on it (found by the random tests, fixed in the core)."""
    a = Abstraction(1, 2, np.array([True]), np.array([False]), np.array([False]),
                    ListRelation.from_lists(1, 2, [[0], [0]], [False, False]),
                    ListRelation.from_lists(1, 2, [[], []], [False, False]), inputs=["a", "b"])
    assert_same(a, ["explicit", "bdd"])


def test_autoref_fallback(monkeypatch):
    """Without dd.cudd the backend runs on dd.autoref, warns, and still agrees."""
    import dd.autoref
    from satsynth.algebra import bdd_manager as bm
    monkeypatch.setattr(bm, "_dd", dd.autoref)
    monkeypatch.setattr(bm, "HAVE_CUDD", False)
    a = _abstraction("robot", [0.2])
    with pytest.warns(RuntimeWarning, match="dd.cudd is not available"):
        r = pipeline.synthesize(a, backend="bdd")
    assert r.stats["library"].startswith("dd.autoref")
    e = pipeline.synthesize(a)
    for k in e.sets:
        assert np.array_equal(r.sets[k], e.sets[k]), k
    assert np.array_equal(r.controller.table, e.controller.table)
