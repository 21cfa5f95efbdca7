"""The end-component check of SPEC §11 ("Independent check"; satsynth/verify/end_components.py).

Hand-made finite abstractions whose answer is known by hand, the robot's Büchi controller, and
two cross-tests on random games: against a brute force written here (every set of product
states tried as an end component) and, for Büchi, against the rank checker of ``check``
(:mod:`satsynth.verify.check_ranks` with :mod:`satsynth.verify.check_conditions`).
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
from support import EXAMPLES, example_run, random_abstraction

from satsynth.abstraction import finite, load
from satsynth.abstraction.relation import ListRelation
from satsynth.model.automata.parity import ParityAutomaton
from satsynth.verify.check_conditions import evaluate
from satsynth.verify.check_ranks import attractor_ranks
from satsynth.verify.end_components import (SINK, MDPGraph, buchi_automaton,
                                            check_buchi_by_end_components,
                                            check_product_controller,
                                            maximal_end_components, resolutions)


def buchi(a, table, cells, target=None, target_over=None):
    return check_buchi_by_end_components(a, target, np.asarray(table), np.asarray(cells, bool),
                                         target_over)


# -- (a) – (d): Büchi on hand-made abstractions ---------------------------------------------
def test_two_cell_buchi_controller_passes():
    a = load(EXAMPLES / "two-cell.toml")
    v = buchi(a, [0, 0], [True, True])
    assert v.ok and v.condition is None and v.losing == 0
    assert v.counts["states"] == 2          # (q0, other), (q1, target)


def test_two_cell_without_fair_progress_is_refused():
    # the same cells, but Fu(q0) = ∅: nature may stay in q0 forever
    a = finite(["q0", "q1"], ["a"], {("q0", "a"): ["q0", "q1"], ("q1", "a"): ["q1"]},
               {("q1", "a"): ["q1"]}, ["q1"])
    v = buchi(a, [0, 0], [True, True])
    assert not v.ok and v.condition == "end component"
    assert v.state == (0, 0) and v.cell_name == "q0" and v.end_component == [(0, 0)]
    assert v.ec_priority == 1
    assert buchi(a, [-1, 0], [False, True]).ok


def fair_cycle():
    # a: Fo = {a, b, t}, Fu = {b}; b: Fo = Fu = {a}; t: Fo = Fu = {t} (the target).
    # Fairness takes b from a infinitely often, and a from b: a ↔ b forever avoids t.
    return finite(["a", "b", "t"], ["u"],
                  {("a", "u"): ["a", "b", "t"], ("b", "u"): ["a"], ("t", "u"): ["t"]},
                  {("a", "u"): ["b"], ("b", "u"): ["a"], ("t", "u"): ["t"]}, ["t"])


def test_fair_cycle_avoiding_the_target_is_refused_with_the_end_component():
    a = fair_cycle()
    v = buchi(a, [0, 0, 0], [True, True, True])
    assert not v.ok and v.condition == "end component"
    assert v.state == (0, 0) and v.ec_priority == 1
    assert sorted(v.end_component) == [(0, 0), (1, 0)]
    assert "(0, other), (1, other)" in v.reason and "largest priority 1" in v.reason
    assert v.losing == 2 and v.path[0] == (0, 0)
    # from t alone it is won
    assert buchi(a, [-1, -1, 0], [False, False, True]).ok


def test_fair_progress_to_the_target_passes():
    # as fair_cycle, but b's Fu holds t: fairness forces t (b is visited infinitely often)
    a = finite(["a", "b", "t"], ["u"],
               {("a", "u"): ["a", "b", "t"], ("b", "u"): ["a", "t"], ("t", "u"): ["t", "a"]},
               {("a", "u"): ["b"], ("b", "u"): ["t"], ("t", "u"): ["a"]}, ["t"])
    v = buchi(a, [0, 0, 0], [True, True, True])
    assert v.ok, v.reason


def test_closure_failure_is_refused():
    a = fair_cycle()
    v = buchi(a, [0, 0, 0], [True, False, True])     # b is a successor of a, not claimed
    assert not v.ok and v.condition == "closure" and v.state == (0, 0)
    assert v.successor == (1, 0) and "not claimed" in v.reason
    # the sink
    s = finite(["a", "t"], ["u", "w"], {("a", "u"): ["t", "sink"], ("a", "w"): ["t"],
                                         ("t", "u"): ["t"]}, {("a", "w"): ["t"],
                                                              ("t", "u"): ["t"]}, ["t"])
    v = buchi(s, [0, 0], [True, True])
    assert not v.ok and v.condition == "closure" and v.successor == (SINK, -1)
    assert buchi(s, [1, 0], [True, True]).ok


def test_an_input_on_a_losing_state_is_refused():
    # for --controller the claimed domain is the states with an input: an input on a cell that
    # can only loop outside the target makes that state claimed, and it loses
    a = finite(["l", "t"], ["u"], {("l", "u"): ["l"], ("t", "u"): ["t"]},
               {("l", "u"): ["l"], ("t", "u"): ["t"]}, ["t"])
    v = check_buchi_by_end_components(a, None, np.array([0, 0]))   # claimed: has an input
    assert not v.ok and v.condition == "end component" and v.state == (0, 0)
    assert v.end_component == [(0, 0)] and v.losing == 1
    assert buchi(a, [-1, 0], [False, True]).ok
    # a claimed state without input is a domain failure
    v = buchi(a, [-1, 0], [True, True])
    assert not v.ok and v.condition == "domain" and v.state == (0, 0)


# -- (e) – (g): automata -----------------------------------------------------------------------
def labels_of(a, automaton_aps, cell_valuations):
    masks = np.zeros((1 << len(automaton_aps), a.n_cells), dtype=bool)
    for x, vs in enumerate(cell_valuations):
        masks[list(vs), x] = True
    return masks


def product_of(aut, masks, table):
    """Every product state (x, δ(q_init-free) reading) the label allows, the same input per q."""
    R = resolutions(aut, masks)
    claimed = R.any(axis=0) & (np.asarray(table) >= 0)[None, :]
    return np.tile(np.asarray(table), (aut.n_states, 1)), claimed


def test_flipped_priorities_are_refused():
    a = load(EXAMPLES / "two-cell.toml")
    masks = labels_of(a, ("target",), [{0}, {1}])
    good = buchi_automaton()
    flipped = ParityAutomaton(("target",), 0, good.delta, [2, 1])   # 1 on reading the target
    inp, cl = product_of(good, masks, [0, 0])
    assert check_product_controller(a, good, masks, inp, cl).ok
    v = check_product_controller(a, flipped, masks, inp, cl)
    assert not v.ok and v.condition == "end component" and v.end_component == [(1, 1)]
    assert v.state == (0, 0) and v.ec_priority == 1


def test_straddling_labels_nature_resolves():
    # q1 straddles the target (in B̄, not in B̲): it carries both valuations, nature reads "no"
    a = load(EXAMPLES / "two-cell.toml")
    v = buchi(a, [0, 0], [True, True], target=np.array([False, False]),
              target_over=np.array([False, True]))
    assert not v.ok and v.condition == "end component"
    assert v.counts["states"] == 3 and v.end_component == [(1, 0)]
    # a parity automaton where both readings of the straddling cell are fine passes, and one
    # where a reading leads to an odd state is refused. δ(q, v) = 1 + v
    masks = labels_of(a, ("p",), [{0}, {0, 1}])
    even = ParityAutomaton(("p",), 0, [[1, 2], [1, 2], [1, 2]], [1, 2, 0])   # 1, 2 even
    inp, cl = product_of(even, masks, [0, 0])
    assert cl.sum() == 3 and check_product_controller(a, even, masks, inp, cl).ok
    odd = ParityAutomaton(("p",), 0, [[1, 2], [1, 2], [1, 2]], [1, 3, 2])   # reading 0: odd
    v = check_product_controller(a, odd, masks, inp, cl)
    assert not v.ok and v.ec_priority == 3 and v.end_component == [(1, 1), (1, 2)]  # maximal
    # with q1 labelled exactly {p} nature has no choice and it passes
    exact = labels_of(a, ("p",), [{0}, {1}])
    inp, cl = product_of(odd, exact, [0, 0])
    assert check_product_controller(a, odd, exact, inp, cl).ok


def priority_game(fo, fu, prios):
    """Cells named by index; the automaton reads the cell's priority: δ(q, v) = v, pri(q) = q
    (two propositions: valuations 0..3)."""
    cells = [f"c{i}" for i in range(len(prios))]
    a = finite(cells, ["u"], {(cells[x], "u"): [cells[y] for y in ys] for x, ys in fo.items()},
               {(cells[x], "u"): [cells[y] for y in ys] for x, ys in fu.items()}, [])
    aut = ParityAutomaton(("b0", "b1"), 0, [[0, 1, 2, 3]] * 4, [0, 1, 2, 3])
    masks = labels_of(a, aut.aps, [{p} for p in prios])
    inp, cl = product_of(aut, masks, [0] * len(prios))
    return check_product_controller(a, aut, masks, inp, cl)


def test_parity_won_by_fair_progress_at_a_higher_odd_level():
    # S (0): Fo {S, X}, Fu {X}; X (1): Fo {X, W}, Fu {W}; W (3): Fo = Fu = {Z}; Z (2): {Z}.
    # X is won only by fair progress to W, whose priority 3 is odd and higher than X's; W is
    # then forced into Z for ever (largest priority seen infinitely often 2).
    fo = {0: [0, 1], 1: [1, 2], 2: [3], 3: [3]}
    fu = {0: [1], 1: [2], 2: [3], 3: [3]}
    v = priority_game(fo, fu, [0, 1, 3, 2])
    assert v.ok, v.reason
    # fairness leaves no end component among S, X (p = 1); for p = 3 only {Z}
    assert v.counts["ecs"] == {1: {"mecs": 0, "bad": 0}, 3: {"mecs": 1, "bad": 0}}
    # no fair progress from X: nature stays in X (priority 1)
    v = priority_game(fo, {0: [1], 1: [], 2: [3], 3: [3]}, [0, 1, 3, 2])
    assert not v.ok and v.ec_priority == 1 and v.end_component == [(1, 1)]
    assert v.state == (0, 0) and v.path[:2] == [(0, 0), (1, 1)]
    # Z leads back to X: X, W, Z are seen infinitely often, largest priority 3
    v = priority_game({**fo, 3: [1]}, {**fu, 3: [1]}, [0, 1, 3, 2])
    assert not v.ok and v.ec_priority == 3
    assert sorted(v.end_component) == [(1, 1), (2, 3), (3, 2)]
    # ... unless that loop also passes a priority-4-like even top: none here, but a fair exit
    # from W to an absorbing priority-2 cell beside the loop wins again
    v = priority_game({0: [0, 1], 1: [1, 2], 2: [3, 4], 3: [1], 4: [4]},
                      {0: [1], 1: [2], 2: [4], 3: [1], 4: [4]}, [0, 1, 3, 2, 2])
    assert v.ok, v.reason


# -- (h): the robot --------------------------------------------------------------------------
def test_robot_buchi_controller_and_a_flipped_input():
    _, run = example_run("robot")
    a, w, table = run.abstraction, run.sets["w_under"], run.controller.table
    v = buchi(a, table, w)
    assert v.ok, v.reason
    assert v.counts["states"] >= int(w.sum())
    flipped = None
    for x in np.flatnonzero(w):
        for u in range(a.n_inputs):
            if u == table[x]:
                continue
            p = int(x) * a.n_inputs + u
            if a.f_over.sink[p] or not w[a.f_over.members(p)].all():
                flipped = (int(x), u)
                break
        if flipped:
            break
    assert flipped is not None
    t2 = table.copy()
    t2[flipped[0]] = flipped[1]
    v = buchi(a, t2, w)
    assert not v.ok and v.condition == "closure" and v.state[0] == flipped[0]
    # flips that stay inside W̲: the verdict agrees with the rank checker's
    rng = np.random.default_rng(7)
    seen, passed = 0, 0
    for x in rng.permutation(np.flatnonzero(w)):
        for u in range(a.n_inputs):
            p = int(x) * a.n_inputs + u
            if u == table[x] or a.f_over.sink[p] or not w[a.f_over.members(p)].all():
                continue
            t2 = table.copy()
            t2[x] = u
            ok = buchi(a, t2, w).ok
            assert ok == rank_verdict(a, t2, w)[0]
            seen, passed = seen + 1, passed + ok
        if seen >= 60:
            break
    assert 0 < passed < seen          # on all 904 such flips: 388 pass, 516 refused


# -- cross-tests on random games ---------------------------------------------------------------
def rank_verdict(a, table, w):
    """``check``'s rank-based verdict: (ok, first failing condition)."""
    allowed = np.zeros((a.n_cells, a.n_inputs), dtype=bool)
    has = table >= 0
    allowed[np.flatnonzero(has), table[has]] = True
    ev = evaluate(a, w, allowed, attractor_ranks(a, w, allowed))
    for c in ("domain", "closure", "rank", "progress"):
        if len(ev.failing[c]):
            return False, c, int(ev.failing[c][0])
    return True, None, None


def closed_part(a, table, w):
    """The largest subset of ``w`` closed under Fo of the controller (no sink)."""
    w = w.copy()
    while True:
        keep = w.copy()
        for x in np.flatnonzero(w):
            u = table[x]
            if u < 0 or not a.valid[x]:
                keep[x] = False
                continue
            p = int(x) * a.n_inputs + int(u)
            if a.f_over.sink[p] or not w[a.f_over.members(p)].all():
                keep[x] = False
        if (keep == w).all():
            return w
        w = keep


@pytest.mark.parametrize("kind", ["finite", "box"])
def test_buchi_agrees_with_the_rank_checker(kind):
    rng = np.random.default_rng(11 if kind == "finite" else 12)
    agree = {True: 0, False: 0}
    for _ in range(150):
        dims = (int(rng.integers(2, 9)),) if kind == "finite" else (int(rng.integers(3, 8)),
                                                                    int(rng.integers(2, 4)))
        a = random_abstraction(rng, kind, dims=dims, n_inputs=int(rng.integers(1, 4)))
        table = rng.integers(-1, a.n_inputs, size=a.n_cells)
        w = (rng.random(a.n_cells) < 0.8)
        if rng.random() < 0.7:
            w = closed_part(a, table, w)
        v = buchi(a, table, w)
        ok, cond, cell = rank_verdict(a, table, w)
        assert v.ok == ok, (v.reason, cond, cell)
        if cond in ("domain", "closure"):
            assert v.condition == cond and v.state[0] == cell
        agree[ok] += 1
    assert agree[True] >= 10 and agree[False] >= 10, agree


def brute_force(a, aut, masks, inp, cl):
    """(condition, losing claimed states) by plain Python: closure, then every set T of product
    states tried as an end component (module docstring of the test)."""
    Q, U = aut.n_states, a.n_inputs
    R = {(q, x): {aut.step(q, v) for v in range(aut.n_valuations) if masks[v, x]}
         for q in range(Q) for x in range(a.n_cells)}
    states = [(x, q) for x in range(a.n_cells) for q in range(Q) if cl[q, x]]
    S = set(states)
    fo, fu = {}, {}
    for (x, q) in states:                 # domain, then closure: the first condition failing
        if inp[q, x] < 0 or not a.valid[x]:
            return "domain", (x, q)
    for (x, q) in states:
        p = x * U + int(inp[q, x])
        if a.f_over.sink[p]:
            return "closure", (x, q)
        fo[x, q] = [int(c) for c in a.f_over.members(p)]
        fu[x, q] = [int(c) for c in a.f_under.members(p)]
        if any(not a.valid[c] or (c, r) not in S for c in fo[x, q] for r in R[q, c]):
            return "closure", (x, q)
    bad_sets = []
    for k in range(1, len(states) + 1):
        for T in itertools.combinations(states, k):
            T = set(T)
            if max(aut.priority[q] for _, q in T) % 2 == 0:
                continue
            edges = {}
            for (x, q) in T:
                out = set()
                for j in fo[x, q]:
                    land = set(fu[x, q]) | {j}
                    if all(any((c, r) in T for r in R[q, c]) for c in land):
                        out |= {(c, r) for c in land for r in R[q, c] if (c, r) in T}
                if not out:
                    break
                edges[x, q] = out
            else:
                start = next(iter(T))
                for rev in (False, True):
                    seen, todo = {start}, [start]
                    while todo:
                        s = todo.pop()
                        nxt = edges[s] if not rev else {t for t in T if s in edges[t]}
                        for t in nxt - seen:
                            seen.add(t)
                            todo.append(t)
                    if seen != T:
                        break
                else:
                    bad_sets.append(T)
    bad = set().union(*bad_sets) if bad_sets else set()
    losing = set(bad)
    changed = True
    while changed:
        changed = False
        for (x, q) in states:
            if (x, q) in losing:
                continue
            if any((c, r) in losing for c in fo[x, q] for r in R[q, c]):
                losing.add((x, q))
                changed = True
    return ("end component" if losing else None), sorted(losing)


def test_parity_agrees_with_a_brute_force():
    rng = np.random.default_rng(5)
    outcomes = {None: 0, "domain": 0, "closure": 0, "end component": 0, "empty": 0}
    for _ in range(2000):               # until every outcome has been seen often enough
        if min(outcomes[k] for k in (None, "closure", "end component")) >= 25:
            break
        a = random_abstraction(rng, "finite", dims=(int(rng.integers(2, 5)),),
                               n_inputs=int(rng.integers(1, 3)), p_removed=0.05)
        Q = int(rng.integers(1, 4))
        n_aps = int(rng.integers(1, 3))
        aut = ParityAutomaton(tuple(f"p{i}" for i in range(n_aps)), 0,
                              rng.integers(0, Q, size=(Q, 1 << n_aps)),
                              rng.integers(0, 4, size=Q))
        masks = rng.random((1 << n_aps, a.n_cells)) < 0.4
        masks[rng.integers(0, 1 << n_aps, size=a.n_cells), np.arange(a.n_cells)] = True
        inp = rng.integers(-1, a.n_inputs, size=(Q, a.n_cells))
        safe = ~a.f_over.sink.reshape(a.n_cells, a.n_inputs)
        for q, x in zip(*np.nonzero(inp >= 0)):   # mostly an input that avoids φ, if any
            if safe[x].any() and rng.random() < 0.9:
                inp[q, x] = rng.choice(np.flatnonzero(safe[x]))
        cl = (inp >= 0) & (rng.random((Q, a.n_cells)) < 0.9)
        prune = rng.random() < 0.8      # mostly closed claims, so that end components matter
        while prune:
            keep = cl.copy()
            for q, x in zip(*np.nonzero(cl)):
                p = int(x) * a.n_inputs + int(inp[q, x])
                succ = a.f_over.members(p)
                if a.f_over.sink[p] or any(
                        not a.valid[c] or not cl[aut.step(int(q), v), c]
                        for c in succ for v in range(aut.n_valuations) if masks[v, c]):
                    keep[q, x] = False
            prune = bool((keep != cl).any())
            cl = keep
        if not cl.any():
            outcomes["empty"] += 1
            assert check_product_controller(a, aut, masks, inp, cl).ok
            continue
        cond, what = brute_force(a, aut, masks, inp, cl)
        v = check_product_controller(a, aut, masks, inp, cl)
        assert v.condition == cond, (v.reason, cond, what)
        if cond in ("domain", "closure"):
            assert v.state == what
        elif cond:
            assert v.losing == len(what) and v.state == what[0]
            assert set(v.end_component) <= set(what)
        outcomes[cond] += 1
    assert min(outcomes[k] for k in (None, "closure", "end component")) >= 20, outcomes


def test_bad_shapes_are_refused():
    a = load(EXAMPLES / "two-cell.toml")
    aut = buchi_automaton()
    from satsynth.errors import SpecError
    with pytest.raises(SpecError):
        check_product_controller(a, aut, np.ones((2, 3), bool), np.zeros((2, 2), int),
                                 np.ones((2, 2), bool))
    with pytest.raises(SpecError):     # a state cell without any valuation
        check_product_controller(a, aut, np.array([[True, False], [False, False]]),
                                 np.zeros((2, 2), int), np.ones((2, 2), bool))


def test_a_list_relation_built_directly():
    # Abstraction with ListRelation by hand, Fu = ∅ everywhere: a deterministic loop t → t
    from satsynth.abstraction import Abstraction
    fo = ListRelation.from_lists(2, 1, [[1], [1]], [False, False])
    fu = ListRelation.from_lists(2, 1, [[], []], [False, False])
    a = Abstraction(2, 1, np.ones(2, bool), np.array([False, True]), np.array([False, True]),
                    fo, fu)
    assert buchi(a, [0, 0], [True, True]).ok
    assert not buchi(a, [0, 0], [True, True], target=np.array([True, False])).ok


def naive_mecs(n, edges, alive):
    """MECs by the definition: mutual reachability in the alive nodes, drop the nodes that break
    their class (a required edge out of it, or no edge in it), repeat. ``edges``: (u, w, req)."""
    succ = {v: [(w, r) for u, w, r in edges if u == v] for v in range(n)}
    alive = set(alive)
    while True:
        reach = {}
        for v in alive:
            seen, todo = {v}, [v]
            while todo:
                for w, _ in succ[todo.pop()]:
                    if w in alive and w not in seen:
                        seen.add(w)
                        todo.append(w)
            reach[v] = seen
        cls = {v: frozenset(w for w in reach[v] if v in reach[w]) for v in alive}
        bad = {v for v in alive
               if not any(w in cls[v] for w, _ in succ[v])
               or any(r and w not in cls[v] for w, r in succ[v])}
        if not bad:
            return set(cls.values())
        alive -= bad


def test_maximal_end_components_agree_with_the_definition():
    rng = np.random.default_rng(3)
    found = 0
    for _ in range(400):
        n = int(rng.integers(1, 13 if rng.random() < 0.7 else 30))
        dens = rng.random() * 0.4
        random = rng.random(n) < 0.3            # every edge required
        mixed = rng.random(n) < 0.3             # some edges required
        edges = [(u, w, bool(random[u] or (mixed[u] and rng.random() < 0.5)))
                 for u in range(n) for w in range(n) if rng.random() < dens]
        alive = rng.random(n) < 0.85
        g = MDPGraph.from_edges([e[0] for e in edges], [e[1] for e in edges],
                                [e[2] for e in edges], np.zeros(n, dtype=np.int64))
        mec = maximal_end_components(g, alive)
        got = {frozenset(np.flatnonzero(mec == c).tolist()) for c in np.unique(mec[mec >= 0])}
        assert got == naive_mecs(n, edges, np.flatnonzero(alive).tolist())
        found += len(got)
    assert found > 100
