"""Guided covers of the SAT backend (satsynth/algebra/sat_guide.py): the bit-parallel values
are the AIG's, the guided and the SAT-enumerated engines give the explicit backend's sets and
controller, and a wrong proposed cover is refuted by the solver's two checks (and the result
stays exact)."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra import sat_guide
from satsynth.algebra.aig import bits_as_int
from satsynth.algebra.sat import SatAlgebra
from satsynth.synthesis.pipeline import synthesize

from support import random_abstraction

dims_st = st.one_of(st.tuples(st.integers(3, 30)),
                    st.tuples(st.integers(3, 9), st.integers(3, 9)),
                    st.tuples(st.integers(2, 4), st.integers(2, 4), st.integers(2, 5)))


def _same(ref, r):
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1))
def test_values_are_the_aig_simulation(dims, seed):
    """``CellSim.value`` of set formulas is the AIG's own simulation on every cell code."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.25)
    alg = SatAlgebra(a)
    sim = alg.covers.sim
    assert sim is not None
    m1, m2 = rng.random(a.n_cells) < 0.5, rng.random(a.n_cells) < 0.5
    s1, s2 = alg.from_mask(m1), alg.from_mask(m2)
    lits = (s1, alg.aig.XOR(s1, s2), alg.c.meets("fo", 1, tuple(((0, 1),) for _ in dims)),
            alg.c.fix_u(alg.c.sink["fu"], 0), alg.c.valid_x)
    for max_memo in (sim.max_memo, 0):        # memoised, and cones simulated on their own
        sim.max_memo = max_memo
        for lit in lits:
            got = sim.value(lit)
            want = alg.aig.evaluate([lit], alg._cell_codes())[0]
            assert got is not None
            assert [bool((got >> i) & 1) for i in range(a.n_cells)] == want.tolist()
    assert sim.value(alg.aig.var(alg.enc.input_var(0))) is None     # not a state bit


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1))
def test_a_blocks_simulator_is_the_whole_one_on_its_cells(dims, seed):
    """A simulator on some cells (a block's, ``Covers.sim_of``) gives the whole simulator's
    values on those cells, ``spread`` puts them back at their cells and nowhere else, and its
    cube masks are the whole ones' on its cells."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.25)
    alg = SatAlgebra(a)
    whole = alg.covers.sim
    assert whole is not None
    cells = np.flatnonzero(rng.random(a.n_cells) < 0.4)
    part = sat_guide.CellSim(alg.enc, alg.aig, 1 << 16, cells)
    s1 = alg.from_mask(rng.random(a.n_cells) < 0.5)
    inside = np.zeros(a.n_cells, dtype=bool)
    inside[cells] = True
    for lit in (s1, alg.aig.XOR(s1, alg.c.valid_x), alg.c.fix_u(alg.c.nonempty["fo"], 1)):
        w, p = whole.value(lit), part.value(lit)
        assert w is not None and p is not None
        assert [bool((p >> i) & 1) for i in range(len(cells))] == \
            [bool((w >> int(c)) & 1) for c in cells]
        assert whole.spread([(part, p)]) == w & bits_as_int(inside)
    cube = next(iter(alg.enc.mask_cubes(rng.random(a.n_cells) < 0.5)), ())
    assert whole.spread([(part, part.cube_mask(cube))]) == whole.cube_mask(cube) & bits_as_int(inside)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), blocks=st.booleans())
def test_guided_and_enumerated_agree_with_explicit(dims, seed, n_inputs, per, blocks):
    """Guided covers (default) and the SAT enumeration (``guide=False``), with and without
    the per-block solvers, give the explicit backend's sets and canonical controller."""
    a = random_abstraction(np.random.default_rng(seed), "box", dims, per[:len(dims)], n_inputs)
    ref = synthesize(a, "explicit")
    opts = {"block_gates": 0, "block_bits": 1} if blocks else {"block_gates": None}
    g = synthesize(a, "sat", backend_options=opts)
    _same(ref, g)
    assert g.stats["guided"] > 0 and g.stats["guide_fallbacks"] == 0
    s = synthesize(a, "sat", backend_options={**opts, "guide": False})
    _same(ref, s)
    assert s.stats["guided"] == 0


def test_wrong_covers_are_refuted(monkeypatch):
    """A proposed cover with a cube too many (every code) or a cube too few fails the solver's
    soundness or completeness check; the engine falls back to SAT enumeration and the results
    stay the explicit backend's."""
    a = random_abstraction(np.random.default_rng(7), "box", (9, 8), [False, True], 3)
    ref = synthesize(a, "explicit")
    real = sat_guide.CellSim.cover
    for sabotage in ("extra", "missing"):
        def cover(self, good, universe, covered, fixed, _how=sabotage):
            cubes = real(self, good, universe, covered, fixed)
            if _how == "extra":
                return cubes + [tuple(fixed)]
            return cubes[:-1]
        monkeypatch.setattr(sat_guide.CellSim, "cover", cover)
        r = synthesize(a, "sat")
        _same(ref, r)
        assert r.stats["guide_fallbacks"] > 0, sabotage


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1))
def test_proposed_cubes_are_boxes(dims, seed):
    """``CellSim.cover`` keeps every higher bit of a dimension once a lower one must stay, so
    each cube is one index interval per dimension (one comparator pair in ``meets``), and the
    cubes cover exactly the set's cells."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.25)
    alg = SatAlgebra(a)
    sim = alg.covers.sim
    m = rng.random(a.n_cells) < 0.6
    good = sim.value(alg.aig.AND(alg.c.valid_x, alg.from_mask(m)))
    cubes = sim.cover(good, sim.all, 0, ())
    for cube in cubes:
        rr = alg.enc.cube_ranges(cube)
        assert rr is not None and all(len(r) == 1 for r in rr), (cube, rr)
    assert np.array_equal(alg.to_mask(alg.aig.cover(cubes)), m & a.valid)
