"""Operators as cell masks (``cpre_cells``, ``apre_cells``: satsynth/algebra/sat_cells.py, and
the product's per-group ones in satsynth/algebra/product.py) against the explicit backend's
operators, exactly: on random box abstractions (the structural formula evaluated on every cell
code), on finite ones (through the operators), on a refined run's partition (masks over
partition cells), and on product states, the frontier form ``since`` included."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.algebra import make_backend
from satsynth.algebra.product import ProductAlgebra, cells_of
from satsynth.model.automata.parity import ParityAutomaton

from support import random_abstraction


def _reference(a, rel_or_op, t, s, u, w):
    """The explicit backend's operator, decoded, on the cells of w."""
    ex = make_backend("explicit", a)
    T, W = ex.from_mask(t), ex.from_mask(w)
    if rel_or_op == "apre":
        got = ex.apre(T, ex.from_mask(s), u=u, within=W)
    else:
        got = ex.cpre(rel_or_op, T, u=u, within=W)
    return ex.to_mask(got) & w


def _check(a, rng, rounds=3):
    sat = make_backend("sat", a)
    seen = 0
    for _ in range(rounds):
        t, s, w = (rng.random(a.n_cells) < p for p in (0.7, 0.4, 0.8))
        t, s, w = t & a.valid, s & a.valid, w & a.valid
        T, S = sat.from_mask(t), sat.from_mask(s)
        for u in range(a.n_inputs):
            for rel in ("fo", "fu"):
                want = _reference(a, rel, t, None, u, w)
                assert np.array_equal(sat.cpre_cells(rel, T, u, w), want), (rel, u)
                seen += int(want.any())
            want = _reference(a, "apre", t, s, u, w)
            assert np.array_equal(sat.apre_cells(T, S, u, w), want), u
            seen += int(want.any())
    return seen


@pytest.mark.parametrize("dims,periodic", [((7,), None), ((5, 6), [True, False]),
                                           ((3, 4, 3), None)])
def test_box_abstractions(dims, periodic):
    rng = np.random.default_rng(sum(dims))
    seen = 0
    for k in range(4):
        a = random_abstraction(rng, "box", dims, periodic, n_inputs=3)
        assert make_backend("sat", a).structural
        seen += _check(a, rng)
    assert seen > 10   # not only empty answers


def test_finite_abstractions_go_through_the_operators():
    rng = np.random.default_rng(5)
    for k in range(4):
        a = random_abstraction(rng, "finite", (9,), n_inputs=2)
        assert not make_backend("sat", a).structural
        _check(a, rng, rounds=2)


def test_on_a_refined_partition():
    """Masks over the partition's cells (PartitionSat decodes by representatives)."""
    from satsynth.synthesis.refine import refine_run
    from test_partition_backends import partition_abstraction, system
    s = system("robot", "0.4")
    a = partition_abstraction(s, refine_run(s, 2, band=1).partition)
    assert _check(a, np.random.default_rng(2), rounds=1) > 0


def test_product_cells_and_the_frontier():
    """The product's per-group masks equal its decoded operators; ``since`` equals
    :meth:`ProductAlgebra.apre_since`; on sat and explicit bases alike."""
    rng = np.random.default_rng(9)
    # states 0 and 2 read alike (one group, one base call): the masks must split it again
    aut = ParityAutomaton(("a",), 0, np.array([[0, 1], [2, 1], [0, 1]]), np.array([1, 2, 1]))
    for k in range(3):
        a = random_abstraction(rng, "box", (4, 5), [False, True], n_inputs=2)
        lab = rng.random(a.n_cells) < 0.4
        masks = np.array([~lab | (rng.random(a.n_cells) < 0.2), lab]) & a.valid
        masks[0] |= ~masks.any(axis=0) & a.valid
        shape = (3, a.n_cells)
        t, s0, new, w = (rng.random(shape) < p for p in (0.8, 0.3, 0.3, 0.8))
        for backend in ("explicit", "sat"):
            alg = ProductAlgebra(make_backend(backend, a), aut, masks)
            T, S0 = alg.from_mask(t), alg.from_mask(s0)
            S = alg.union(S0, alg.from_mask(new))
            W = alg.from_mask(w)
            w_ = alg.to_mask(W)
            for u in range(a.n_inputs):
                want = alg.to_mask(alg.cpre("fo", T, u=u, within=W)) & w_
                assert np.array_equal(alg.cpre_cells("fo", T, u, w_), want), (backend, u)
                assert np.array_equal(cells_of(alg, "cpre", ("fo", T), u, w_), want)
                want = alg.to_mask(alg.apre(T, S, u=u, within=W)) & w_
                assert np.array_equal(alg.apre_cells(T, S, u, w_), want), (backend, u)
                want = alg.to_mask(alg.apre_since(T, S, S0, u=u, within=W)) & w_
                assert np.array_equal(alg.apre_cells(T, S, u, w_, since=S0), want), (backend, u)


@pytest.mark.parametrize("seed", range(6))
def test_buchi_controller_by_masks_is_the_controller_by_sets(seed):
    """``fixpoints.controller`` on the SAT backend answers its per-input questions as cell
    masks (``apre_cells``/``cpre_cells``): the same per-input sets and the same ranks as the
    replay by the backend's own sets (the view without the mask operators), and as the
    explicit backend's (SPEC §5's canonical controller; separable and coupled bounds)."""
    from satsynth.algebra.sat import SatAlgebra
    from satsynth.synthesis import fixpoints as fp
    from satsynth.synthesis.certificate import LevelRanks
    from support import separable_abstraction
    rng = np.random.default_rng(seed)
    a = (separable_abstraction(rng, (7, 6), [False, seed % 2 == 1], 3) if seed % 3
         else random_abstraction(rng, "box", (7, 6), [False, True], 3))

    class BySets(SatAlgebra):
        apre_cells = cpre_cells = None      # no mask operators: the replay by sets

    def run(alg, masks=False):
        bu = alg.from_mask(a.b_under)
        wu = fp.w_under(alg, bu).set
        ranks = LevelRanks(a.n_cells, alg.to_mask)
        per_input = fp.controller(alg, bu, wu, levels=ranks, masks=masks)
        return [s if masks else alg.to_mask(s) for s in per_input], ranks.rank

    masks, ranks = run(make_backend("sat", a))
    # masks=True (what the pipeline takes): the same cells, as masks, on either view
    for want in (run(BySets(a)), run(make_backend("explicit", a)), run(BySets(a), True),
                 run(make_backend("sat", a), True), run(make_backend("explicit", a), True)):
        assert len(want[0]) == len(masks)
        assert all(np.array_equal(x, y) for x, y in zip(masks, want[0]))
        assert np.array_equal(ranks, want[1])
