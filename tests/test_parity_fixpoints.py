"""The ω-regular fixed points of SPEC §11 on the product algebra, on every backend.

* W̲ against a brute-force solution (``parity_brute``: every memoryless controller on the
  product, each checked by end components; see its docstring for why that is the ground truth)
  on a few hundred random small games — straddling cells (several valuations), sinks, removed
  cells, 1–4 automaton states, 3–5 priorities — on explicit, bdd, sat and (fewer) sat-qe;
* the two look-alike readings of the inner union ("only j = i", "every odd j") each disagree
  with brute force on some game of the same set, so this test would catch either;
* the controller with memory wins a.s. from every state of W̲ (the brute-force check) and is
  the same on every backend; W̲ ⊆ W̄, the warm start gives the same W̲, L̄ ∩ W̲ = ∅;
* the product operators against their definition over Python sets;
* Büchi (``GF b``, b = the target) is exactly eq. 4 on robot and on random abstractions;
* labels of unions of boxes, decided exactly.
"""
from __future__ import annotations

import os
from fractions import Fraction as Fr
from functools import lru_cache

import numpy as np
import pytest

from satsynth.abstraction import abstract
from satsynth.abstraction.labels import Labels
from satsynth.algebra import make_backend
from satsynth.algebra.product import ProductAlgebra
from satsynth.errors import SpecError
from satsynth.model.automata.parity import ParityAutomaton
from satsynth.model.grid import Grid
from satsynth.synthesis import fixpoints as F
from satsynth.synthesis import parity as P
from satsynth.synthesis.parity_controller import parity_controller

import parity_brute as B
from support import load_example, random_abstraction, table

N_GAMES = 300
BUCHI = ParityAutomaton(("b",), 0, np.array([[0, 1], [0, 1]]), np.array([1, 2]))


def labels_of(a, props) -> Labels:
    names = [f"p{k}" for k in range(len(props))]
    return Labels(a.n_cells, a.valid.copy(), {n: t & a.valid for n, (t, _) in zip(names, props)},
                  {n: f & a.valid for n, (_, f) in zip(names, props)})


def product(a, labels: Labels, aut, backend="explicit"):
    alg = ProductAlgebra(make_backend(backend, a), aut, labels.valuation_masks(aut.aps))
    return alg, P.priority_classes(alg)


def states(alg, s) -> set:
    qs, xs = np.nonzero(alg.to_mask(s))
    return {(int(x), int(q)) for q, x in zip(qs, xs)}


@lru_cache(maxsize=None)
def games() -> list:
    """(abstraction, props, automaton, game, brute W̲) for N_GAMES feasible random games, every
    other one "dense" (priorities 0, 1, 2 in the automaton, few sinks, many Fu successors)."""
    rng = np.random.default_rng(20261223)
    out = []
    while len(out) < N_GAMES:
        a, props, aut = B.random_game(rng, dense=len(out) % 2 == 1)
        g = B.game_of(a, B.valuation_sets(props, a.n_cells), aut)
        w = B.brute_w_under(g, budget=256)
        if w is not None:
            out.append((a, props, aut, g, w))
    return out


# -- W̲ against brute force ------------------------------------------------------------------
@pytest.mark.parametrize("backend,n", [("explicit", N_GAMES), ("bdd", 100), ("sat", 60),
                                       ("sat-qe", 15)])
def test_w_under_matches_brute_force(backend, n):
    bad = []
    for k, (a, props, aut, g, w) in enumerate(games()[:n]):
        alg, C = product(a, labels_of(a, props), aut, backend)
        got = states(alg, P.w_under_parity(alg, C).set)
        if got != w:
            bad.append((k, sorted(got ^ w)))
    assert not bad, f"{len(bad)} of {n} games differ: {bad[:5]}"


def test_w_under_on_box_abstractions():
    """The same on index-box abstractions (grid successors, periodic dimension, removed cells,
    sink flags), explicit and bdd."""
    rng = np.random.default_rng(11)
    n = 0
    while n < 40:
        a = random_abstraction(rng, "box", (int(rng.integers(2, 4)), int(rng.integers(1, 3))),
                               periodic=[bool(rng.integers(2)), False],
                               n_inputs=int(rng.integers(1, 3)))
        n_aps = int(rng.integers(1, 3))
        aut = B.random_automaton(rng, n_aps, dense=bool(n % 2))
        props = B.random_labels(rng, a.n_cells, n_aps)
        g = B.game_of(a, B.valuation_sets(props, a.n_cells), aut)
        w = B.brute_w_under(g, budget=256)
        if w is None:
            continue
        n += 1
        for backend in ("explicit", "bdd"):
            alg, C = product(a, labels_of(a, props), aut, backend)
            assert states(alg, P.w_under_parity(alg, C).set) == w, (n, backend)


def _reading(alg, C, which: str) -> set:
    """W̲ with a wrong inner union: "only j = i" or "every odd j"."""
    d = len(C) - 1

    def body(env, within):
        out = alg.empty()
        for i in range(d + 1):
            if not ne[i]:
                continue
            w = C[i] if within is None else alg.intersection(C[i], within)
            got = alg.cpre("fo", env[i], within=w)
            js = ([i] if i % 2 == 1 and i < d else []) if which == "only" else range(1, d, 2)
            for j in js:
                got = alg.union(got, alg.apre(env[j + 1], env[j], within=w))
            out = alg.union(out, alg.intersection(got, w))
        return out

    ne = [not alg.is_empty(c) for c in C]
    used = P.w_under_spec(alg, C).matters   # every variable "only j = i" reads, and more
    if which == "every":
        used = [m or (any(ne) and lv >= 1) for lv, m in enumerate(used)]
    spec = P.Nested([P.NU if i % 2 == 0 else P.MU for i in range(d + 1)], used, body)
    return states(alg, P.nested(alg, which, spec).set)


def test_wrong_readings_are_caught():
    """SPEC §11: both look-alike readings give wrong answers on small random games; the
    comparison above must be able to see that."""
    wrong = {"only": 0, "every": 0}
    for a, props, aut, g, w in games():
        alg, C = product(a, labels_of(a, props), aut)
        for which in wrong:
            wrong[which] += _reading(alg, C, which) != w
    print(f"\nof {len(games())} games: 'only j = i' wrong on {wrong['only']}, "
          f"'every odd j' wrong on {wrong['every']}")
    assert wrong["only"] > 0 and wrong["every"] > 0, wrong


def test_low_even_state_needs_a_higher_odd_level():
    """The game behind "every odd level j ≥ i": cells a, b, c with one input, Fo(a) = Fu(a) =
    {b}, Fo(b) = {a, c}, Fu(b) = {c}, c absorbing; the labels drive the automaton to a state of
    priority 1 in a, 0 in b, 2 in c. From b nature could alternate a, b forever (largest
    priority 1), but fairness takes it to c: b wins only through Apre(Y_2, Y_1) at j = 1 > 0."""
    from satsynth.abstraction import finite
    a = finite(["a", "b", "c"], ["u"], {("a", "u"): ["b"], ("b", "u"): ["a", "c"],
                                        ("c", "u"): ["c"]},
               {("a", "u"): ["b"], ("b", "u"): ["c"], ("c", "u"): ["c"]}, [])
    props = [(np.array([False, True, False]), np.array([True, False, True])),
             (np.array([False, False, True]), np.array([True, True, False]))]
    aut = ParityAutomaton(("p0", "p1"), 0, np.array([[0, 1, 2, 2]] * 3), np.array([1, 0, 2]))
    g = B.game_of(a, B.valuation_sets(props, 3), aut)
    w = B.brute_w_under(g)
    alg, C = product(a, labels_of(a, props), aut)
    assert states(alg, P.w_under_parity(alg, C).set) == w
    assert (1, 1) in w and (1, 1) not in _reading(alg, C, "only")


# -- the controller, W̄, warm start, L̄ ---------------------------------------------------------
def test_controller_wins_and_is_canonical():
    """The controller wins a.s. from every state of W̲ (nature's MDP, end components), has
    exactly W̲ as its domain, and is the same, with the same ranks, on bdd (and sat)."""
    for k, (a, props, aut, g, w) in enumerate(games()[:60]):
        alg, C = product(a, labels_of(a, props), aut)
        wu = P.w_under_parity(alg, C).set
        c = parity_controller(alg, C, wu)
        ctrl = {(x, q): max(int(c.input_product[q, x]), 0) for x, q in g.states}
        assert w <= B.won(g, ctrl)
        assert ((c.input_product >= 0) == alg.to_mask(wu)).all()
        for backend in ("bdd",) + (("sat",) if k < 3 else ()):
            algb, Cb = product(a, labels_of(a, props), aut, backend)
            cb = parity_controller(algb, Cb, P.w_under_parity(algb, Cb).set)
            assert np.array_equal(c.input_product, cb.input_product), backend
            assert np.array_equal(c.ranks, cb.ranks), backend


def test_over_warm_start_and_l_over():
    for a, props, aut, g, w in games()[:60]:
        alg, C = product(a, labels_of(a, props), aut)
        wu = P.w_under_parity(alg, C).set
        wo = P.w_over_parity(alg, C).set
        assert alg.subset(wu, wo)
        assert alg.equal(P.w_under_parity(alg, C, start=wo).set, wu)
        assert alg.subset(P.worst_case_parity(alg, C).set, wu)
        lo = P.l_over_parity(alg, wu).set
        assert alg.is_empty(alg.intersection(lo, wu))
        cu, co = P.cells_under(alg, wu), P.cells_over(alg, wo)
        assert alg.base.subset(cu, co)
        vs = B.valuation_sets(props, a.n_cells)
        for x in g.cells:   # SPEC §11 "Cells", literally
            under = all((x, g.delta[aut.init, v]) in w for v in vs[x])
            assert bool(alg.base.to_mask(cu)[x]) == under


# -- the operators against their definition -----------------------------------------------------
def _direct(g: B.Game, T: set, S: set, W: set, u):
    def all_(T, q, y):
        return all((y, q2) in T for q2 in g.resolutions(q, y))

    def some(T, q, y):
        return any((y, q2) in T for q2 in g.resolutions(q, y))

    ops = {k: set() for k in ("cpre_fo", "cpre_fu", "pre_fu", "pre_all_fu", "apre", "upre")}
    for (x, q) in g.states:
        if (x, q) not in W:
            continue
        for uu in (range(g.n_inputs) if u is None else [u]):
            (oc, os_), (uc, us) = g.fo[(x, uu)], g.fu[(x, uu)]
            if not os_ and all(all_(T, q, y) for y in oc):
                ops["cpre_fo"].add((x, q))
            if not us and all(all_(T, q, y) for y in uc):
                ops["cpre_fu"].add((x, q))
            if any(some(T, q, y) for y in uc):
                ops["pre_fu"].add((x, q))
            if any(all_(T, q, y) for y in uc):
                ops["pre_all_fu"].add((x, q))
            if not os_ and all(all_(T, q, y) for y in oc) and any(all_(S, q, y) for y in uc):
                ops["apre"].add((x, q))
            if not us and all(some(T, q, y) for y in uc) and any(some(S, q, y) for y in oc):
                ops["upre"].add((x, q))
    return ops


@pytest.mark.parametrize("backend", ["explicit", "bdd", "sat"])
def test_product_operators(backend):
    rng = np.random.default_rng(7)
    for k in range(30 if backend != "sat" else 8):
        a, props, aut = B.random_game(rng)
        if k % 3 == 2:      # index boxes on a grid (periodic, removed cells) instead of lists
            a = random_abstraction(rng, "box", (int(rng.integers(2, 5)), int(rng.integers(1, 4))),
                                   periodic=[bool(rng.integers(2)), False], n_inputs=2)
            props = B.random_labels(rng, a.n_cells, len(aut.aps))
        g = B.game_of(a, B.valuation_sets(props, a.n_cells), aut)
        alg, _ = product(a, labels_of(a, props), aut, backend)
        shape = (aut.n_states, a.n_cells)
        t, s, w = (rng.random(shape) < p for p in (0.6, 0.4, 0.7))
        T, S, W = alg.from_mask(t), alg.from_mask(s), alg.from_mask(w)
        for u in [None] + list(range(a.n_inputs)):
            want = _direct(g, states(alg, T), states(alg, S), states(alg, W), u)
            got = {"cpre_fo": alg.cpre("fo", T, u=u, within=W),
                   "cpre_fu": alg.cpre("fu", T, u=u, within=W),
                   "pre_fu": alg.pre("fu", T, u=u, within=W),
                   "pre_all_fu": alg.pre_all("fu", T, u=u, within=W),
                   "apre": alg.apre(T, S, u=u, within=W), "upre": alg.upre(T, S, u=u, within=W)}
            for k, v in got.items():
                assert states(alg, alg.intersection(v, W)) == want[k], (k, u)


# -- Büchi is eq. 4 ---------------------------------------------------------------------------
SLOW = pytest.mark.skipif(not os.environ.get("SATSYNTH_SLOW_TESTS"),
                          reason="slow SAT case (robot η = 0.1 on sat): SATSYNTH_SLOW_TESTS=1")


@pytest.mark.parametrize("eta,backend", [(0.1, "explicit"), (0.1, "bdd"),
                                         pytest.param(0.1, "sat", marks=SLOW),
                                         (0.05, "explicit")])
def test_buchi_is_eq4_on_robot(eta, backend):
    s = load_example("robot", [eta])
    a = abstract(s)
    lab = Labels.from_boxes(s.grid, a.valid, {"b": [s.target]})
    assert np.array_equal(lab.may_true["b"], a.b_over)
    assert np.array_equal(lab.may_false["b"], a.valid & ~a.b_under)
    alg, C = product(a, lab, BUCHI, backend)
    base = alg.base
    wu = P.w_under_parity(alg, C).set
    cells = base.to_mask(P.cells_under(alg, wu))
    eq4 = base.to_mask(F.w_under(base, base.from_mask(a.b_under)).set)
    assert np.array_equal(cells, eq4)
    if eta == 0.05:
        assert cells.sum() == 1488
        assert base.to_mask(P.cells_over(alg, P.w_over_parity(alg, C).set)).sum() == 1500
    parity_controller(alg, C, wu)


def test_buchi_is_eq4_on_random_abstractions():
    rng = np.random.default_rng(3)
    for k in range(60):
        kind = "finite" if k % 2 else "box"
        a = random_abstraction(rng, kind, (int(rng.integers(2, 9)),) if kind == "finite"
                               else (int(rng.integers(2, 6)), int(rng.integers(1, 5))),
                               n_inputs=int(rng.integers(1, 4)))
        alg, C = product(a, Labels.from_target(a, "b"), BUCHI)
        base = alg.base
        cells = base.to_mask(P.cells_under(alg, P.w_under_parity(alg, C).set))
        eq4 = base.to_mask(F.w_under(base, base.from_mask(a.b_under)).set)
        assert np.array_equal(cells, eq4), k
        over = base.to_mask(P.cells_over(alg, P.w_over_parity(alg, C).set))
        eq5 = base.to_mask(F.w_over(base, base.from_mask(a.b_over)).set)
        assert not (over & ~eq5).any(), k   # SPEC §11: inside eq. 5's W̄, maybe smaller
        assert not (eq4 & ~over).any(), k


def _patrol():
    """GF a ∧ GF b as a parity automaton (v: bit 0 = a, bit 1 = b): q0 waits for a, q1 for b
    (priority 1), q2 has just seen both (priority 2) and waits for a again."""
    def d(q, v):
        a_, b_ = v & 1, v >> 1 & 1
        if q in (0, 2):
            return 2 if a_ and b_ else 1 if a_ else 0
        return 2 if b_ else 1
    return ParityAutomaton(("a", "b"), 0, np.array([[d(q, v) for v in range(4)] for q in range(3)]),
                           np.array([1, 1, 2]))


@pytest.mark.parametrize("eta", [0.25, 0.1])
def test_robot_patrol(eta):
    """Robot patrolling the target and the corner [0,0.4]²: W̲ as large as for the target
    alone (the corner is reachable a.s. from everywhere the target is), the worst case empty,
    explicit and bdd equal, and at η = 0.25 the controller checked by end components."""
    s = load_example("robot", [eta])
    a = abstract(s)
    corner = ((Fr(0), Fr(0)), (Fr(2, 5), Fr(2, 5)))
    lab = Labels.from_boxes(s.grid, a.valid, {"a": [s.target], "b": [corner]})
    out = {}
    for backend in ("explicit", "bdd"):
        alg, C = product(a, lab, _patrol(), backend)
        wo = P.w_over_parity(alg, C).set
        wu = P.w_under_parity(alg, C, start=wo).set
        c = parity_controller(alg, C, wu)
        out[backend] = (alg.to_mask(wu), c.input_product, alg.base.to_mask(P.cells_under(alg, wu)))
        assert alg.is_empty(P.worst_case_parity(alg, C).set)
    assert all(np.array_equal(x, y) for x, y in zip(out["explicit"], out["bdd"]))
    base = make_backend("explicit", a)
    eq4 = base.to_mask(F.w_under(base, base.from_mask(a.b_under)).set)
    assert np.array_equal(out["explicit"][2], eq4)
    if eta == 0.25:
        aut = _patrol()
        vs = {x: {v for v in range(4) if lab.valuation_masks(aut.aps)[v, x]} for x in range(a.n_cells)}
        g = B.game_of(a, vs, aut)
        table_ = out["explicit"][1]
        ctrl = {(x, q): max(int(table_[q, x]), 0) for x, q in g.states}
        assert states_of_mask(out["explicit"][0]) <= B.won(g, ctrl)


def states_of_mask(m) -> set:
    qs, xs = np.nonzero(m)
    return {(int(x), int(q)) for q, x in zip(qs, xs)}


# -- labels ---------------------------------------------------------------------------------------
def test_labels_of_a_union_of_boxes():
    """Four cells of width 1 on [0,4]: P = [0,1.5] ∪ [1.5,2] covers cells 0 and 1 (cell 1 only
    by both boxes together), touches cell 2 at the line 2 (may be true there), not cell 3."""
    g = Grid((Fr(0),), (Fr(4),), (4,), (False,))
    lab = Labels.from_boxes(g, np.ones(4, bool),
                            {"p": [((Fr(0),), (Fr(3, 2),)), ((Fr(3, 2),), (Fr(2),))]})
    assert lab.may_true["p"].tolist() == [True, True, True, False]
    assert lab.may_false["p"].tolist() == [False, False, True, True]
    assert lab.valuation_masks(("p",)).tolist() == [[False, False, True, True],
                                                     [True, True, True, False]]
    with pytest.raises(SpecError):
        lab.valuation_masks(("p", "q"))


def test_two_dimensional_cover():
    """A cell covered by two boxes that each cover half of it (in 2-D)."""
    g = Grid((Fr(0), Fr(0)), (Fr(2), Fr(2)), (2, 2), (False, False))
    half = [((Fr(0), Fr(0)), (Fr(1), Fr(1, 2))), ((Fr(0), Fr(1, 2)), (Fr(1), Fr(1)))]
    lab = Labels.from_boxes(g, np.ones(4, bool), {"p": half})
    assert lab.may_false["p"].tolist() == [False, True, True, True]
    lab = Labels.from_boxes(g, np.ones(4, bool), {"p": half[:1]})
    assert lab.may_false["p"].tolist() == [True, True, True, True]


def test_table_is_the_one_of_support():
    """The brute force reads the successor sets through support.table (no satsynth operator)."""
    a, props, aut, g, w = games()[0]
    assert g.fo == {k: v[0] for k, v in table(a).items()}


def test_labels_of_a_finite_abstraction():
    """A finite cell's label is exact: one valuation per cell (names or masks)."""
    a = B.random_finite(np.random.default_rng(1), 4, 1, 0.0, 0.5)
    lab = Labels.from_cells(a.valid, {"p": ["c1", "c3"], "q": np.array([1, 1, 0, 0], bool)},
                            a.cell_names)
    L = lab.valuation_masks(("p", "q"))
    assert L.sum(axis=0).tolist() == [1, 1, 1, 1]
    assert [int(np.flatnonzero(L[:, x])[0]) for x in range(4)] == [2, 3, 0, 1]
    with pytest.raises(SpecError):
        Labels.from_cells(a.valid, {"p": ["nowhere"]}, a.cell_names)


def test_a_state_cell_needs_a_valuation():
    a = B.random_finite(np.random.default_rng(2), 3, 1, 0.0, 0.5)
    masks = np.array([[True, True, False], [False, False, False]])
    with pytest.raises(SpecError):
        ProductAlgebra(make_backend("explicit", a), BUCHI, masks)


def test_parity_three_needs_every_odd_level_above():
    """examples/parity-three.toml (its comment): §11's W̲ is all 9 product states, cells
    {a, b, c}; "only j = i" keeps only c's three states."""
    from pathlib import Path
    from satsynth.abstraction import load
    from satsynth.synthesis.product_run import labels_of as labels_of_spec
    a = load(Path(__file__).resolve().parents[1] / "examples" / "parity-three.toml")
    aut = a.omega.automaton
    alg = ProductAlgebra(make_backend("explicit", a), aut,
                         labels_of_spec(a, a.omega).valuation_masks(aut.aps))
    C = P.priority_classes(alg)
    right = alg.to_mask(P.w_under_parity(alg, C).set)
    assert right.all()
    only = _reading(alg, C, "only")
    c = a.cell_names.index("c")
    assert only == {(c, q) for q in range(aut.n_states)}, only


@pytest.mark.parametrize("name,eta", [("dubins", 0.1)])
def test_buchi_is_eq4_on_dubins(name, eta):
    """Issue 18 item 10: ``GF b`` with b = the target gives eq. 4's W̲ exactly on dubins (3-D,
    a periodic heading; 28,372 of 36,792 cells), and the product W̄ lies between it and eq. 5's
    W̄. (VdP's W̲ is empty below η = 0.02; there benchmarks/bench_parity.py compares the two:
    169,970 cells each.)"""
    s = load_example(name, [eta])
    a = abstract(s)
    lab = Labels.from_boxes(s.grid, a.valid, {"b": [s.target]})
    alg, C = product(a, lab, BUCHI, "explicit")
    base = alg.base
    cells = base.to_mask(P.cells_under(alg, P.w_under_parity(alg, C).set))
    eq4 = base.to_mask(F.w_under(base, base.from_mask(a.b_under)).set)
    assert eq4.any() and np.array_equal(cells, eq4)
    over = base.to_mask(P.cells_over(alg, P.w_over_parity(alg, C).set))
    eq5 = base.to_mask(F.w_over(base, base.from_mask(a.b_over)).set)
    assert not (eq4 & ~over).any() and not (over & ~eq5).any()
