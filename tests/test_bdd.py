"""The BDD backend's own behaviour: reordering and incremental parts change nothing, relations
are exactly the index boxes, masks round-trip, the pure-Python fallback agrees (agreement with
every other backend: tests/test_backends.py)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from satsynth.synthesis import pipeline
from satsynth.abstraction import load
from satsynth.algebra.bdd import BddAlgebra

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
