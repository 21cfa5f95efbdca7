"""The canonical controller of SPEC §11 "Controller" against a literal reference over Python sets.

:func:`reference_controller` reads the rule as SPEC §11 states it, on the game of
``parity_brute`` (no set algebra, no rewrite): W̲'s nested fixed point replayed in its last
pass — Y_d = W̲, every ν level at its fixed point given the levels above, every μ level iterate
by iterate, the whole body (every class, every term of SPEC §11) evaluated at every iterate —
and a state gets, at the first evaluation that contains it, the vector of the μ counts at the
odd levels (outermost first) and the lowest-index input realising a term of its class there.

:func:`~satsynth.synthesis.parity_controller.parity_controller` replays the lowest μ level by
the μ-step of W̲'s own iteration and asks, per input, only the terms that can add a state at
that iterate (docs/method.md "The controller with memory"); these tests show that it gives
the reference's inputs and ranks, byte for byte, on explicit, bdd and sat, on random games with
up to three inputs (where the lowest-index rule has ties to break).
"""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.abstraction.labels import Labels
from satsynth.algebra import make_backend
from satsynth.algebra.product import ProductAlgebra
from satsynth.synthesis import parity as P
from satsynth.synthesis.parity_controller import parity_controller

import parity_brute as B


# -- the reference ------------------------------------------------------------------------------
def _all(g, T, q, y) -> bool:
    return all((y, q2) in T for q2 in g.resolutions(q, y))


def _holds(g, op, args, s, u) -> bool:
    """SPEC §11's Cpre(T) / Apre(T, S) at the product state s for input u, by definition."""
    x, q = s
    (oc, osink), (uc, _) = g.fo[(x, u)], g.fu[(x, u)]
    if osink or not all(_all(g, args[0], q, y) for y in oc):
        return False
    return op == "cpre" or any(_all(g, args[1], q, y) for y in uc)


def reference_controller(g: B.Game, w: set):
    """(input per state of w, rank per state of w) by the literal rule (module doc)."""
    d = int(g.priority.max())
    d += d % 2
    pri = {s: int(g.priority[s[1]]) for s in g.states}
    every = frozenset(g.states)

    def terms(i):
        return [("cpre", (i,))] + [("apre", (j + 1, j)) for j in range(i + (i % 2 == 0), d, 2)]

    def realises(env, s, u) -> bool:
        return any(_holds(g, op, [env[k] for k in lv], s, u) for op, lv in terms(pri[s]))

    def body(env) -> frozenset:
        return frozenset(s for s in g.states
                         if any(realises(env, s, u) for u in range(g.n_inputs)))

    def solve(level, env) -> frozenset:
        if level < 0:
            return body(env)
        y = every if level % 2 == 0 else frozenset()
        while True:
            env[level] = y
            y2 = solve(level - 1, env)
            if y2 == y:
                return y
            y = y2

    inputs, ranks = {}, {}
    odd = list(range(d - 1, 0, -2))

    def replay(level, env, rank) -> frozenset:
        if level < 0:
            out = body(env)
            for s in out - inputs.keys():
                inputs[s] = min(u for u in range(g.n_inputs) if realises(env, s, u))
                ranks[s] = tuple(rank.get(lv, 0) for lv in odd)
            return out
        if level % 2 == 0:
            y = frozenset(w) if level == d else solve(level, env)
            env[level] = y
            replay(level - 1, env, rank)
            env[level] = y
            return y
        y = frozenset()
        k = 0
        while True:
            k += 1
            env[level] = y
            y2 = replay(level - 1, env, {**rank, level: k})
            if y2 == y:
                return y
            y = y2

    replay(d, [None] * (d + 1), {})
    return inputs, ranks


# -- the games ----------------------------------------------------------------------------------
def _labels(a, props) -> Labels:
    names = [f"p{k}" for k in range(len(props))]
    return Labels(a.n_cells, a.valid.copy(), {n: t & a.valid for n, (t, _) in zip(names, props)},
                  {n: f & a.valid for n, (_, f) in zip(names, props)})


def _games(n: int, seed: int = 20261224) -> list:
    """n random games with 1–3 inputs and a non-empty W̲ (W̲ by explicit: its agreement with
    brute force is tests/test_parity_fixpoints.py's)."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        dense = len(out) % 2 == 1
        a, props, aut = B.random_game(rng, dense=dense)
        if len(out) % 3 == 2:   # three inputs: ties for the lowest-index rule to break
            a = B.random_finite(rng, a.n_cells, 3, 0.05 if dense else 0.2, 0.5)
        alg = ProductAlgebra(make_backend("explicit", a), aut,
                             _labels(a, props).valuation_masks(aut.aps))
        wu = P.w_under_parity(alg, P.priority_classes(alg)).set
        if alg.count(wu):
            out.append((a, props, aut))
    return out


def _run(a, props, aut, backend):
    alg = ProductAlgebra(make_backend(backend, a), aut, _labels(a, props).valuation_masks(aut.aps))
    C = P.priority_classes(alg)
    return alg, parity_controller(alg, C, P.w_under_parity(alg, C).set)


@pytest.mark.parametrize("backend,n", [("explicit", 150), ("bdd", 40), ("sat", 12)])
def test_controller_is_the_literal_rule(backend, n):
    """Inputs and ranks of every state of W̲ are the reference's (module doc)."""
    bad = []
    for k, (a, props, aut) in enumerate(_games(n)):
        alg, c = _run(a, props, aut, backend)
        g = B.game_of(a, B.valuation_sets(props, a.n_cells), aut)
        qs, xs = np.nonzero(c.input_product >= 0)
        w = {(int(x), int(q)) for q, x in zip(qs, xs)}
        inputs, ranks = reference_controller(g, w)
        got_in = {s: int(c.input_product[s[1], s[0]]) for s in w}
        got_rk = {s: tuple(int(r) for r in c.ranks[s[1], s[0]]) for s in w}
        if inputs.keys() != w or got_in != inputs or got_rk != ranks:
            bad.append(k)
    assert not bad, f"{len(bad)} of {n} games differ from the literal rule: {bad[:10]}"


def test_the_games_have_ties_and_deep_levels():
    """The games above exercise what the rewrites are about: states whose lowest realising
    input is not input 0, μ counts beyond 2, and lowest μ levels below a higher odd level."""
    seen = {"input>0": 0, "rank>2": 0, "two odd levels": 0}
    for a, props, aut in _games(150):
        alg, c = _run(a, props, aut, "explicit")
        ip = c.input_product
        seen["input>0"] += bool((ip > 0).any())
        seen["rank>2"] += bool((c.ranks > 2).any())
        seen["two odd levels"] += c.ranks.shape[-1] >= 2 and bool((ip >= 0).any())
    assert all(v >= 5 for v in seen.values()), seen
