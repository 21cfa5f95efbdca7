"""The BDD backend's own behaviour: reordering, incremental parts and the frontier μ-loops
change nothing, relations are exactly the index boxes, masks round-trip, the pure-Python
fallback agrees (agreement with every other backend: tests/test_backends.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.synthesis import fixpoints as fp, pipeline
from satsynth.abstraction import load
from satsynth.algebra.bdd import BddAlgebra
from satsynth.errors import InternalError

from support import abstractions

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _system(name, eta=None):
    s = load(EXAMPLES / f"{name}.toml")
    return s.with_eta(eta) if eta else s


def _abstraction(name, eta=None):
    return pipeline.build_abstraction(_system(name, eta))[0]


@pytest.mark.parametrize("mode", ["auto", "off", "once", "dynamic"])
def test_reordering_changes_nothing(mode):
    a = _abstraction("robot", [0.1])
    ref = pipeline.synthesize(a, backend="explicit")
    r = pipeline.synthesize(a, backend="bdd", backend_options={"reorder": mode})
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)


@pytest.mark.parametrize("order", ["interleaved", "blocks"])
def test_variable_order_changes_nothing(order):
    """Both initial orders (dubins: three dimensions of different bit widths) give the explicit
    backend's sets and controller; the order is the one asked for."""
    a = _abstraction("dubins", [0.2])
    ref = pipeline.synthesize(a, backend="explicit")
    r = pipeline.synthesize(a, backend="bdd", backend_options={"order": order, "reorder": "off"})
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)
    alg = BddAlgebra(a, order=order, reorder="off")
    levels = [alg.mgr.level(v) for v in alg.mgr.order]
    assert levels == list(range(len(levels)))
    top = [v for v in alg.mgr.order if v.startswith("x")][:4]
    assert top == (["x3_4", "x3_4p", "x1_3", "x1_3p"] if order == "interleaved"
                   else ["x1_3", "x1_3p", "x1_2", "x1_2p"])


def test_not_incremental_same():
    a = _abstraction("dubins", [0.2])
    ref = pipeline.synthesize(a, backend="bdd")
    r = pipeline.synthesize(a, backend="bdd", backend_options={"incremental": False})
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k


@pytest.mark.parametrize("name,eta", [("robot", [0.1]), ("dubins", [0.2]), ("vanderpol", [0.1])])
def test_frontier_lfp_is_the_kleene_iteration(name, eta):
    """Whole μ-loops by frontiers: every set, every fixed point's outer and inner iteration
    count and the controller equal the generic Kleene loop's (``lfp=False``)."""
    a = _abstraction(name, eta)
    kleene = pipeline.synthesize(a, backend="bdd", backend_options={"lfp": False})
    r = pipeline.synthesize(a, backend="bdd")
    assert r.stats["operator_calls"].get("lfp", 0) > 0
    assert "lfp" not in kleene.stats["operator_calls"]
    for k in kleene.sets:
        assert np.array_equal(kleene.sets[k], r.sets[k]), k
    assert r.iterations == kleene.iterations
    assert np.array_equal(kleene.controller.table, r.controller.table)


_TERMS = [("cpre", "fo"), ("cpre", "fu"), ("pre", "fo"), ("pre", "fu"), ("pre", "fo-fu"),
          ("apre", None), ("upre", None)]


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(abstractions("box", max_cells=60), st.integers(0, 2 ** 31 - 1),
       st.lists(st.sampled_from(_TERMS), min_size=1, max_size=3))
def test_frontier_lfp_random_steps(a, seed, terms):
    """Random μ-steps (seed, terms with random within and fixed sets): the frontier loop's
    set and number of F-evaluations are the Kleene loop's."""
    rng = np.random.default_rng(seed)
    alg = BddAlgebra(a)
    mask = lambda p: alg.from_mask(rng.random(a.n_cells) < p)   # noqa: E731
    step = fp.Step(mask(0.05), tuple(
        fp.Term(op, mask(0.8), rel=rel, t=None if rel else mask(0.7)) for op, rel in terms))
    got = alg.lfp(step)
    want = fp.mu(alg, step, keep=[])          # keep: the generic Kleene loop
    assert got is not None and got[1] == want[1]
    assert alg.equal(got[0], want[0])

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


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), m=st.integers(0, 9), n_sets=st.integers(1, 4),
       order=st.sampled_from(["interleaved", "blocks"]))
def test_from_code_sets_is_from_table(seed, m, n_sets, order):
    """The sparse build (the codes present only) gives, node for node, the BDD of the truth
    table true exactly at those codes — on any subset of the variables, in any order, several
    sets at once (empty sets and duplicated codes included)."""
    from satsynth.algebra.bdd_manager import BddManager
    from satsynth.algebra.encoding import Encoding
    enc = Encoding(_abstraction("robot", [0.25]))
    mgr = BddManager(enc, order_kind=order)
    rng = np.random.default_rng(seed)
    names = [str(v) for v in rng.permutation(enc.all_vars)[:m]]
    sets, tables = [], []
    for k in range(n_sets):
        codes = rng.integers(0, 1 << m, size=int(rng.integers(0, 1 << m)) if k else 0)
        t = np.zeros(1 << m, dtype=bool)
        t[codes] = True
        sets.append(np.concatenate([codes, codes[:3]]))
        tables.append(t)
    got = mgr.from_code_sets(sets, names)
    assert got == [mgr.from_table(t, names) for t in tables]
    assert mgr.from_codes(sets[-1], names) == got[-1]
    with pytest.raises(InternalError):
        mgr.from_codes(np.array([1 << m]), names)

