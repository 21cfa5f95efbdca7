"""Set facts of the SAT backend (satsynth/algebra/sat_facts.py): subset and disjointness shown
from the records of a set's construction are true of the cells (checked against the masks),
the μ-loop's semi-naive preconditions are shown without a SAT call, and emptiness is read off
a proved cover (Covers.known_empty); a repeated query is answered once (Covers.enum_cells)."""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.algebra.sat import SatAlgebra

from support import random_abstraction


def _alg(seed: int, dims=(7, 6)):
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.2)
    return a, SatAlgebra(a), rng


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), ops=st.lists(st.tuples(st.integers(0, 3),
                                                              st.integers(0, 99),
                                                              st.integers(0, 99)),
                                                    min_size=4, max_size=25))
def test_shown_facts_are_true_of_the_cells(seed, ops):
    """Random unions, intersections, differences and complements of random sets: every
    subset / disjointness the records show holds on the masks (the rules are sound)."""
    a, alg, rng = _alg(seed)
    sets = [alg.from_mask(rng.random(a.n_cells) < p) for p in (0.2, 0.5, 0.8)]
    sets += [alg.full(), alg.empty()]
    for op, i, j in ops:
        x, y = sets[i % len(sets)], sets[j % len(sets)]
        sets.append((alg.union, alg.intersection, alg.difference,
                     lambda p, q: alg.difference(alg.full(), p))[op](x, y))
    masks = [alg.to_mask(s) for s in sets]
    for s, ms in zip(sets, masks):
        for t, mt in zip(sets, masks):
            if alg.facts.subset(s, t):
                assert not (ms & ~mt).any()
            if alg.facts.disjoint(s, t):
                assert not (ms & mt).any()


def test_the_mu_loop_preconditions_are_shown():
    """The shape of a μ-loop's semi-naive step: Z₁ = Z₀ ∪ N with R₀ ⊆ N, W = T ∩ ¬Z:
    ``W₁ ⊆ W₀`` and ``W₁ ∩ R₀ = ∅`` are shown (no SAT call), ``W₀ ⊆ W₁`` is not (it is
    false), and the answers are the masks'."""
    a, alg, rng = _alg(3)
    t = alg.from_mask(rng.random(a.n_cells) < 0.9)
    z0 = alg.from_mask(rng.random(a.n_cells) < 0.3)
    w0 = alg.intersection(t, alg.difference(alg.full(), z0))
    r0 = alg.intersection(alg.from_mask(rng.random(a.n_cells) < 0.3), w0)
    seed_part = alg.intersection(alg.from_mask(rng.random(a.n_cells) < 0.1), w0)
    z1 = alg.union(z0, alg.union(seed_part, r0))
    w1 = alg.intersection(t, alg.difference(alg.full(), z1))
    calls = alg.counters["sat_calls"]
    assert alg.facts.subset(w1, w0)
    assert alg.facts.disjoint(w1, r0)
    assert alg.counters["sat_calls"] == calls
    m0, m1 = alg.to_mask(w0), alg.to_mask(w1)
    assert (m0 & ~m1).any()                      # W₀ ⊄ W₁ here, so it must not be shown
    assert not alg.facts.subset(w0, w1)
    assert not alg.facts.disjoint(w1, alg.difference(alg.full(), z1))


def test_emptiness_from_a_proved_cover():
    """A predecessor result's proved cover decides its emptiness: no cube iff no cell."""
    a, alg, rng = _alg(5)
    full = alg.pre("fo", alg.full())
    none = alg.pre("fo", alg.empty())
    assert alg.covers.known_empty(full) is (not alg.to_mask(full).any())
    assert none == alg.empty() and alg.covers.known_empty(none) is True
    assert alg.covers.known_empty(alg.from_mask(np.ones(a.n_cells, bool))) is None   # no cover


def test_a_repeated_query_is_answered_once():
    """The same query literal in the same solver gets its proved cover again, no SAT call."""
    a, alg, rng = _alg(7)
    m = rng.random(a.n_cells) < 0.5
    q = alg.aig.AND(alg.c.valid_x, alg.from_mask(m))
    first = alg.covers.enum_cells(q, "sets")
    calls = alg.counters["sat_calls"]
    assert calls > 0 and alg.counters["cover_hits"] == 0
    assert alg.covers.enum_cells(q, "sets") == first
    assert alg.counters["sat_calls"] == calls and alg.counters["cover_hits"] == 1
    assert np.array_equal(alg.to_mask(alg.aig.cover(first)), m & a.valid)
