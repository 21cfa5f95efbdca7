"""A μ-loop's within cut from the last one (satsynth/algebra/sat.py ``_compact_meet``,
sat_covers.py ``Covers.cut``/``disjoint``): ``W ∩ ¬(Z₀ ∪ d)`` keeps the cubes of the cover of
``W ∩ ¬Z₀`` that are disjoint from d's cover and enumerates only the rest. The covers are
cell-exact, the rule never fires for a union, and the backend still agrees with explicit."""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra.sat import SatAlgebra
from satsynth.algebra.sat_guide import CellSim

from support import random_abstraction, sat_as_explicit


def _alg(seed: int, dims=(7, 6), **options):
    """A random abstraction and its SAT backend without blocks (with blocks a meet is never
    compacted, so never cut) unless ``options`` say otherwise."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.2)
    return a, SatAlgebra(a, compact_gates=0, **{"block_gates": None, **options}), rng


def _cover_mask(alg, cubes) -> np.ndarray:
    """The cells of a list of cubes, by evaluating each literal on every cell's code."""
    codes = alg.enc.code_of_cells(np.arange(alg.n_cells))
    out = np.zeros(alg.n_cells, dtype=bool)
    for cube in cubes:
        inside = np.ones(alg.n_cells, dtype=bool)
        for lit in cube:
            v = abs(lit)
            if v > alg.enc.n_index_bits:          # the sink bit: a cell has it 0
                inside &= lit < 0
                continue
            inside &= ((codes >> (v - 1)) & 1).astype(bool) == (lit > 0)
        out |= inside
    return out & alg.enc.valid


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cubes=st.lists(st.dictionaries(st.integers(1, 6), st.booleans(), max_size=4),
                      min_size=1, max_size=6),
       others=st.lists(st.dictionaries(st.integers(1, 6), st.booleans(), max_size=4),
                       max_size=6),
       wide=st.booleans())
def test_disjoint_keeps_exactly_the_cubes_sharing_no_point(cubes, others, wide):
    """Against the points of {0,1}^6 (or with the variables shifted past 64, the word-free
    path): a cube is kept iff no point lies in it and in any of the others."""
    a, alg, _ = _alg(1)
    shift = 64 if wide else 0
    as_cube = [tuple(sorted((v + shift) * (1 if b else -1) for v, b in c.items()))
               for c in cubes]
    as_other = [tuple(sorted((v + shift) * (1 if b else -1) for v, b in c.items()))
                for c in others]

    def points(c):
        return {p for p in itertools.product((0, 1), repeat=6)
                if all(p[abs(l) - shift - 1] == (l > 0) for l in c)}
    want = [c for c in as_cube if all(not (points(c) & points(o)) for o in as_other)]
    assert alg.covers.disjoint(as_cube, as_other) == want


def test_the_next_within_is_cut_and_cell_exact():
    """W₁ = T ∩ ¬(Z₀ ∪ d) after W₀ = T ∩ ¬Z₀: one cut, W₁'s cover is exactly T ∖ Z₁'s cells,
    and W₁ decodes to the same cells."""
    a, alg, rng = _alg(5, dims=(12, 10))
    t_m, z_m, d_m = (rng.random(a.n_cells) < p for p in (0.8, 0.3, 0.2))
    t, z0, d = alg.from_mask(t_m), alg.from_mask(z_m), alg.from_mask(d_m)
    w0 = alg.intersection(t, alg.difference(alg.full(), z0))
    assert w0 in alg.covers.of
    alg.compact_gates = 0          # every compaction raises the bound: force each one
    z1 = alg.union(z0, d)
    before = alg.counters["cuts"]
    alg.compact_gates = 0
    w1 = alg.intersection(t, alg.difference(alg.full(), z1))
    assert alg.counters["cuts"] == before + 1
    want = t_m & ~(z_m | d_m) & a.valid
    assert np.array_equal(alg.to_mask(w1), want)
    assert np.array_equal(_cover_mask(alg, alg.covers.of[w1]), want)


def test_a_compacted_set_takes_its_querys_cells_and_they_are_its_own():
    """A compaction's formula (enumerated, and cut) gets its value in the simulator from the
    query it was enumerated as (``Covers.share_cells``): that value is the formula's own, as
    a fresh simulator computes it gate by gate."""
    a, alg, rng = _alg(7, dims=(12, 10))
    t_m, z_m, d_m = (rng.random(a.n_cells) < p for p in (0.8, 0.3, 0.2))
    t, z0, d = alg.from_mask(t_m), alg.from_mask(z_m), alg.from_mask(d_m)
    alg.compact_gates = 0
    w0 = alg.intersection(t, alg.difference(alg.full(), z0))
    alg.compact_gates = 0
    z1 = alg.union(z0, d)
    alg.compact_gates = 0
    w1 = alg.intersection(t, alg.difference(alg.full(), z1))
    assert alg.counters["cuts"] == 1
    fresh = CellSim(alg.enc, alg.aig)
    sim = alg.covers.sim
    for lit in (w0, z1, w1):
        assert lit >> 1 in sim.memo
        want = fresh.value(lit)
        got = sim.memo[lit >> 1] ^ (sim.all if lit & 1 else 0)
        assert got == want, lit


@pytest.mark.parametrize("blocks", [False, True])
def test_an_operators_cover_takes_its_queries_cells(blocks):
    """A structural query's result (one query, or one per block of the code space, each
    inside its block's cube) takes the union of its queries' simulated cells: the formula's
    own value, gate by gate."""
    rng = np.random.default_rng(8)
    a = random_abstraction(rng, "box", (12, 10), [False, True], 3, p_removed=0.2)
    alg = SatAlgebra(a, block_gates=0 if blocks else None, block_bits=2)
    assert (alg.contexts.blocks is not None) == blocks
    t, s, w = (alg.from_mask(rng.random(a.n_cells) < p) for p in (0.7, 0.4, 0.8))
    fresh = CellSim(alg.enc, alg.aig)
    sim = alg.covers.sim
    shared = 0
    for r in (alg.pre("fo", t, within=w), alg.apre(t, s, within=w), alg.upre(t, s, u=1),
              alg.cpre("fu", t, within=w)):
        if r >> 1 in sim.memo and r >> 1 not in sim.pinned:
            shared += 1
            assert sim.memo[r >> 1] ^ (sim.all if r & 1 else 0) == fresh.value(r)
    assert shared >= 2


def test_a_union_is_never_cut():
    """``T ∪ ¬Z₁`` with the same records as above is a union: compacted as one, not cut as if
    it were ``T ∩ ¬Z₁``."""
    a, alg, rng = _alg(6, dims=(12, 10))
    t_m, z_m, d_m = (rng.random(a.n_cells) < p for p in (0.5, 0.3, 0.2))
    t, z0, d = alg.from_mask(t_m), alg.from_mask(z_m), alg.from_mask(d_m)
    alg.intersection(t, alg.difference(alg.full(), z0))
    alg.compact_gates = 0          # every compaction raises the bound: force each one
    z1 = alg.union(z0, d)
    before = alg.counters["cuts"]
    alg.compact_gates = 0
    u = alg.union(t, alg.difference(alg.full(), z1))
    assert alg.counters["compactions"] == 3       # w0, z1 and u
    assert alg.counters["cuts"] == before
    assert np.array_equal(alg.to_mask(u), (t_m | ~(z_m | d_m)) & a.valid)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1))
def test_cut_runs_agree_with_explicit(seed):
    """Every set and the controller with compaction from the start (``compact_gates`` 0; each
    compaction raises the bound, so not every step compacts, but many μ-steps' withins are
    cut: :func:`test_a_run_cuts`), on random box abstractions."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", (8, 7), [False, bool(seed % 2)], 3, p_removed=0.1)
    sat_as_explicit(a, {"compact_gates": 0, "block_gates": None})


def test_a_run_cuts():
    """A run without blocks (the robot's kind: no bound couples dimensions) does take the cut
    (else the tests above test nothing)."""
    rng = np.random.default_rng(11)
    a = random_abstraction(rng, "box", (10, 9), [False, False], 3, p_removed=0.1)
    r = sat_as_explicit(a, {"compact_gates": 0, "block_gates": None})
    assert r.stats["cuts"] > 0
