"""The SAT and SAT-QE backends against the explicit one: identical sets and controllers.

Random abstractions are built directly (BoxRelation on 1-D/2-D/3-D grids with sizes that are not
powers of two, removed cells, periodic dimensions, empty boxes, sink flags; ListRelation on
finite abstractions), with Fu ⊆ Fo. Every set of the pipeline and the canonical controller
must agree cell by cell.
"""
from __future__ import annotations

import os
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.abstraction import Abstraction, abstract
from satsynth.model.grid import Grid
from satsynth.synthesis.pipeline import synthesize
from satsynth.abstraction.relation import BoxRelation, ListRelation
from satsynth.abstraction import load

EX = Path(__file__).resolve().parents[1] / "examples"

#: the larger cases (robot at η = 0.025, 6,016 cells) take a while: SATSYNTH_SLOW_TESTS=1
slow = pytest.mark.skipif(not os.environ.get("SATSYNTH_SLOW_TESTS"),
                          reason="slow SAT case: set SATSYNTH_SLOW_TESTS=1")


def random_box_abstraction(rng: np.random.Generator, dims, periodic, n_inputs,
                           p_removed=0.1, sink_on_removed=True) -> Abstraction:
    grid = Grid(tuple(Fraction(0) for _ in dims), tuple(Fraction(k) for k in dims),
                tuple(dims), tuple(periodic))
    N, U, D = grid.size, n_inputs, len(dims)
    valid = rng.random(N) >= p_removed
    if not valid.any():
        valid[0] = True
    P = N * U
    idx = grid.unflat(np.repeat(np.arange(N), U))
    lo_o = np.empty((P, D), dtype=np.int64)
    hi_o = np.empty((P, D), dtype=np.int64)
    lo_u = np.empty((P, D), dtype=np.int64)
    hi_u = np.empty((P, D), dtype=np.int64)
    for d, n in enumerate(dims):
        shift = rng.integers(-2, 3, size=P)
        ext = rng.integers(1, min(n, 4) + 1, size=P)
        a = idx[:, d] + shift - ext // 2
        b = a + ext - 1
        if periodic[d]:
            a2 = np.mod(a, n)
            b = a2 + (b - a)
            a = a2
        else:
            a, b = np.clip(a, 0, n - 1), np.clip(b, 0, n - 1)
        lo_o[:, d], hi_o[:, d] = a, b
        # Fu: a sub-box (possibly empty)
        ia = a + rng.integers(0, 2, size=P)
        ib = b - rng.integers(0, 2, size=P)
        lo_u[:, d], hi_u[:, d] = np.minimum(ia, b + 1), ib
        if periodic[d]:
            # keep the convention lo in [0, n) (the relation's documented form)
            sh = np.where(lo_u[:, d] >= n, n, 0)
            lo_u[:, d] -= sh
            hi_u[:, d] -= sh
    empty_o = rng.random(P) < 0.05
    hi_o[empty_o, 0] = lo_o[empty_o, 0] - 1
    empty_u = (hi_u < lo_u).any(axis=1) | empty_o | (rng.random(P) < 0.1)
    lo_u[empty_u, 0] = 1
    hi_u[empty_u, 0] = 0
    sink_o = rng.random(P) < 0.15
    sink_u = sink_o & (rng.random(P) < 0.5)
    sink_o |= empty_o          # Fo(x,u) is never empty: noise has a density (SPEC §3)
    removed_pair = ~np.repeat(valid, U)
    lo_o[removed_pair], hi_o[removed_pair] = 1, 0
    lo_u[removed_pair], hi_u[removed_pair] = 1, 0
    sink_o |= removed_pair
    sink_u |= removed_pair
    fo = BoxRelation(grid, U, lo_o.astype(np.int32), hi_o.astype(np.int32), sink_o)
    fu = BoxRelation(grid, U, lo_u.astype(np.int32), hi_u.astype(np.int32), sink_u)
    if sink_on_removed:
        for rel, other in ((fo, None), (fu, None)):
            bad = rel.count_in(~valid) > 0
            rel.sink |= bad
        fo.sink |= fu.sink
    bu = (rng.random(N) < 0.2) & valid
    bo = (bu | (rng.random(N) < 0.1)) & valid
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=grid, inputs=list(range(U)))


def random_list_abstraction(rng, N, U) -> Abstraction:
    valid = rng.random(N) >= 0.1
    valid[0] = True
    succ_o, succ_u, sink_o, sink_u = [], [], [], []
    for x in range(N):
        for u in range(U):
            if not valid[x]:
                succ_o.append([]); succ_u.append([]); sink_o.append(True); sink_u.append(True)
                continue
            k = int(rng.integers(0, 4))
            so = sorted(set(rng.integers(0, N, size=k).tolist()))
            su = [c for c in so if rng.random() < 0.6]
            sk = bool(rng.random() < 0.15) or any(not valid[c] for c in so) or not so
            succ_o.append(so); succ_u.append(su)
            sink_o.append(sk); sink_u.append(sk and bool(rng.random() < 0.5))
    fo = ListRelation.from_lists(N, U, succ_o, sink_o)
    fu = ListRelation.from_lists(N, U, succ_u, sink_u)
    bu = (rng.random(N) < 0.25) & valid
    bo = (bu | (rng.random(N) < 0.15)) & valid
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=None, inputs=list(range(U)))


def assert_same(a: Abstraction, backends=("sat",)):
    ref = synthesize(a, "explicit")
    for b in backends:
        r = synthesize(a, b)
        for k, m in ref.sets.items():
            diff = np.flatnonzero(m != r.sets[k])
            assert len(diff) == 0, f"{b}: set {k} differs at cells {diff[:10]}"
        diff = np.flatnonzero(ref.controller.table != r.controller.table)
        assert len(diff) == 0, f"{b}: controller differs at cells {diff[:10]}"
    return ref


# -- the examples ----------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["two-cell", "two-cell-no-epsilon"])
def test_two_cell(name):
    a = load(EX / f"{name}.toml")
    ref = assert_same(a, ("sat", "sat-qe"))
    expected = {"two-cell": 2, "two-cell-no-epsilon": 1}[name]
    assert ref.sets["almost_sure_reach"].sum() == expected


@pytest.fixture(scope="module")
def robot_01():
    return abstract(load(EX / "robot.toml"))


def test_robot_01(robot_01):
    ref = assert_same(robot_01, ("sat",))
    assert ref.sets["w_under"].sum() > 0 and ref.sets["worst_case"].sum() == 0


def test_robot_005():
    a = abstract(load(EX / "robot.toml").with_eta([0.05]))
    ref = assert_same(a, ("sat",))
    assert ref.sets["w_under"].sum() > 0 and ref.sets["worst_case"].sum() == 0


@slow
def test_robot_0025():
    a = abstract(load(EX / "robot.toml").with_eta([0.025]))
    assert_same(a, ("sat",))


# -- random abstractions ---------------------------------------------------------------------
dims_st = st.one_of(
    st.tuples(st.integers(2, 40)),
    st.tuples(st.integers(2, 11), st.integers(2, 11)),
    st.tuples(st.integers(2, 5), st.integers(2, 5), st.integers(2, 6)),
)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 5),
       per=st.lists(st.booleans(), min_size=3, max_size=3), sink_on_removed=st.booleans())
def test_random_box_abstractions(dims, seed, n_inputs, per, sink_on_removed):
    rng = np.random.default_rng(seed)
    a = random_box_abstraction(rng, dims, per[:len(dims)], n_inputs,
                               sink_on_removed=sink_on_removed)
    assert_same(a, ("sat",))


def test_random_few_hundred_cells():
    rng = np.random.default_rng(20261214)
    a = random_box_abstraction(rng, (7, 6, 9), [False, False, True], 3)    # 378 cells
    assert_same(a, ("sat",))


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 60), u=st.integers(1, 4), seed=st.integers(0, 2**31 - 1))
def test_random_list_abstractions(n, u, seed):
    a = random_list_abstraction(np.random.default_rng(seed), n, u)
    assert_same(a, ("sat",))


@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.one_of(st.tuples(st.integers(2, 11)), st.tuples(st.integers(2, 5), st.integers(2, 4))),
       seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=2, max_size=2))
def test_random_qe(dims, seed, n_inputs, per):
    a = random_box_abstraction(np.random.default_rng(seed), dims, per[:len(dims)], n_inputs)
    assert_same(a, ("sat", "sat-qe"))


@settings(max_examples=5, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(n=st.integers(1, 12), u=st.integers(1, 3), seed=st.integers(0, 2**31 - 1))
def test_random_qe_lists(n, u, seed):
    a = random_list_abstraction(np.random.default_rng(seed), n, u)
    assert_same(a, ("sat", "sat-qe"))
