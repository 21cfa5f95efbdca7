"""The warm starts of a product run's fixed points (satsynth/synthesis/parity.py
``w_over_start``, ``w_under_start``): supersets of W̄ and W̲, so the sets are exactly those
from the full set — W̲ against brute force on the random games of test_parity_fixpoints.py, W̄
against the run from the full set — and on robot η = 0.05 patrol they make the first outer pass
the last."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.abstraction import abstract
from satsynth.algebra import make_backend
from satsynth.algebra.product import ProductAlgebra
from satsynth.synthesis import parity as P
from satsynth.synthesis.product_run import labels_of as run_labels
from satsynth.synthesis.product_run import synthesize_product

from support import load_example
from test_parity_fixpoints import games, labels_of, product, states


@pytest.mark.parametrize("backend,n", [("explicit", 300), ("bdd", 60), ("sat", 15)])
def test_starts_are_supersets_and_change_nothing(backend, n):
    bad = []
    for k, (a, props, aut, g, w) in enumerate(games()[:n]):
        alg, C = product(a, labels_of(a, props), aut, backend)
        wo = P.w_over_parity(alg, C).set
        so = P.w_over_start(alg)
        wo2 = P.w_over_parity(alg, C, start=so).set
        su = P.w_under_start(alg, wo2)
        wu = P.w_under_parity(alg, C, start=su).set
        if not (alg.subset(wo, so) and alg.equal(wo2, wo) and states(alg, su) >= w
                and states(alg, wu) == w):
            bad.append(k)
    assert not bad, f"{len(bad)} of {n} games: {bad[:10]}"


def test_the_starts_cut_passes_on_robot_patrol():
    """W̄ and W̲ in one outer pass each (from the full set and from W̄ they take two), the same
    sets and controller as without the starts."""
    s = load_example("robot-patrol", ["0.05"])
    a = abstract(s)
    aut = s.omega.automaton
    alg = ProductAlgebra(make_backend("explicit", a), aut,
                         run_labels(a, s.omega).valuation_masks(aut.aps))
    C = P.priority_classes(alg)
    plain_o = P.w_over_parity(alg, C)
    plain_u = P.w_under_parity(alg, C, start=plain_o.set)
    assert plain_o.outer == 2 and plain_u.outer == 2
    run = synthesize_product(a, s.omega, "explicit")
    assert run.iterations["w_over"]["outer"] == 1 and run.iterations["w_under"]["outer"] == 1
    assert np.array_equal(run.product["w_over_product"], alg.to_mask(plain_o.set))
    assert np.array_equal(run.product["w_under_product"], alg.to_mask(plain_u.set))
