"""The explicit backend asked about a few cells (issue 21 item 5): an operator whose ``within``
holds few cells counts those cells' pairs alone (``PairCounts.at``, no slot of all pairs), on a
partition's relation as on a uniform one — the same cells as SPEC §4's definitions over Python
sets (``support.RefSolver``), per input and for ∃u; and the summed-area helper behind every
count against numpy's cumsum."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.abstraction.finite import load
from satsynth.abstraction.refine import partition_abstraction
from satsynth.abstraction.relation import prefix_sums
from satsynth.algebra.protocol import make_backend
from satsynth.model.partition import Partition
from satsynth.synthesis.pipeline import build_abstraction

from support import EXAMPLES, RefSolver, mask_set


def refined(name, eta, seed=1):
    """A partition with a third of the valid cells split once (mixed levels)."""
    s = load(EXAMPLES / f"{name}.toml").with_eta([eta])
    p = Partition.uniform(s.grid)
    valid = s.valid_mask()
    rng = np.random.default_rng(seed)
    p, _ = p.split((rng.random(p.size) < 0.3) & valid[p.base.flat(p.index)])
    return partition_abstraction(s, p)


def uniform(name, eta):
    a = build_abstraction(load(EXAMPLES / f"{name}.toml").with_eta([eta]))
    return a[0] if isinstance(a, tuple) else a


def expected(ref, op, t, s, u):
    """SPEC §4's operator on Python sets, at input u (None: some input)."""
    inputs = ref.U if u is None else [u]
    sub, meet = ref._sub, ref._meet
    test = {"cpre_fo": lambda x, v: sub(ref.fo, x, v, t),
            "cpre_fu": lambda x, v: sub(ref.fu, x, v, t),
            "pre_fo": lambda x, v: meet(ref.fo, x, v, t),
            "pre_fu": lambda x, v: meet(ref.fu, x, v, t),
            "pre_fo-fu": lambda x, v: bool((ref.fo[x][v][0] - ref.fu[x][v][0]) & t),
            "apre": lambda x, v: sub(ref.fo, x, v, t) and meet(ref.fu, x, v, s),
            "upre": lambda x, v: sub(ref.fu, x, v, t) and meet(ref.fo, x, v, s)}[op]
    return frozenset(x for x in ref.X if any(test(x, v) for v in inputs))


def ask(alg, op, T, S, u, W):
    if op.startswith("cpre_"):
        return alg.cpre(op[5:], T, u=u, within=W)
    if op.startswith("pre_"):
        return alg.pre(op[4:], T, u=u, within=W)
    return getattr(alg, op)(T, S, u=u, within=W)


OPS = ("cpre_fo", "cpre_fu", "pre_fo", "pre_fu", "pre_fo-fu", "apre", "upre")


@pytest.mark.parametrize("make", [lambda: refined("dubins", "0.5"),
                                  lambda: refined("vanderpol", "0.25"),
                                  lambda: uniform("robot", "0.2")])
def test_operators_within_a_few_cells_are_the_definitions(make):
    a = make()
    ref = RefSolver.from_abstraction(a)
    rng = np.random.default_rng(5)
    for round_ in range(3):
        alg = make_backend("explicit", a)          # fresh: no slot of T or S yet
        t, s = rng.random(a.n_cells) < 0.7, rng.random(a.n_cells) < 0.3
        w = np.zeros(a.n_cells, dtype=bool)
        w[rng.choice(a.n_cells, max(1, a.n_cells // 30), replace=False)] = True
        T, S, W = alg.from_mask(t), alg.from_mask(s), w
        ts, ss, ws = mask_set(T), mask_set(S), mask_set(w)
        for op in OPS:
            for u in [None] + list(range(a.n_inputs)):
                got = mask_set(alg.to_mask(ask(alg, op, T, S, u, W)))
                assert got == expected(ref, op, ts, ss, u) & ws, (op, u)
        for rel in ("fo", "fu"):    # they were counted at W's pairs alone, no slot kept
            assert not any(sl[0] is T or sl[0] is S for sl in alg.pair_counts(rel).slots)


@pytest.mark.parametrize("shape,order", [((3, 300, 7), "C"), ((40, 60, 126), "C"),
                                         ((41, 61, 253), "F"), ((600, 2), "C"),
                                         ((2, 600), "F"), ((9,), "C"), ((300, 300), "F")])
def test_prefix_sums_are_cumsums_along_every_axis(shape, order):
    rng = np.random.default_rng(len(shape))
    a = np.asarray(rng.integers(-3, 4, shape), dtype=np.int64, order=order)
    want = a.copy()
    for d in range(a.ndim):
        want = np.cumsum(want, axis=d)
    got = prefix_sums(a)
    assert got is a and np.array_equal(got, want)
