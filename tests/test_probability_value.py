"""The interval-MDP value iteration of step two (SPEC §9; synthesis/value.py): a closed form,
random finite IMDPs against exact vertex enumeration + LP, the controller's own value, the
tie that a literal "maximiser of the last iteration" would get wrong, and sort = bucket."""
from __future__ import annotations

import itertools
from fractions import Fraction

import numpy as np
import pytest
from scipy.optimize import linprog

from satsynth.abstraction import finite
from satsynth.errors import SpecError
from satsynth.synthesis import pipeline
from satsynth.synthesis.controller import NO_INPUT
from satsynth.synthesis.value import reach_probability

from support import example_run, load_example

F = Fraction


def three_state():
    """a → {a [0, .4], b [.5, .9], φ [.1, .3]}, b → {g [.5, .8], a [.2, .5]}, g → g (target).
    The adversary sends a's slack to φ then a, b's to a: V(a) = .2 V(a) + .5 V(b),
    V(b) = .5 + .5 V(a), so V(a) = 5/11, V(b) = 8/11."""
    fo = {("a", "u0"): ["a", "b", "sink"], ("b", "u0"): ["g", "a"], ("g", "u0"): ["g"]}
    fu = {("a", "u0"): ["b"], ("b", "u0"): ["g", "a"], ("g", "u0"): ["g"]}
    lo = {("a", "u0"): [F(0), F(1, 2), F(1, 10)], ("b", "u0"): [F(1, 2), F(1, 5)],
          ("g", "u0"): [F(1)]}
    hi = {("a", "u0"): [F(2, 5), F(9, 10), F(3, 10)], ("b", "u0"): [F(4, 5), F(1, 2)],
          ("g", "u0"): [F(1)]}
    return finite(["a", "b", "g"], ["u0"], fo, fu, ["g"], p_lo=lo, p_hi=hi)


def test_closed_form():
    r = pipeline.run(three_state(), probability=True, tolerance=1e-13)
    v = r.probability.v_lower
    assert list(r.sets["w_under"]) == [False, False, True]
    assert v[2] == 1.0
    assert 5 / 11 - 1e-11 < v[0] <= 5 / 11 and 8 / 11 - 1e-11 < v[1] <= 8 / 11
    assert r.probability.converged and r.probability.iterations > 10


def test_every_iterate_is_a_lower_bound():
    """Capped early, the iterates rise monotonically towards the closed form from below."""
    a = three_state()
    r = pipeline.run(a, probability=False)
    prev = np.zeros(3)
    for k in (1, 2, 5, 20):
        v = reach_probability(a, r.sets["w_under"], r.sets["l_over"], None,
                              max_iterations=k).v_lower
        assert (v >= prev).all() and v[0] <= 5 / 11 and v[1] <= 8 / 11
        prev = v
    assert prev[0] > 0.45


def test_tie_keeps_the_input_that_makes_progress():
    """x: input a loops on x with probability 1, input b reaches the target with probability
    1/2 (else φ). From iteration 2 both give V(x) = 1/2; the lowest-index maximiser of the last
    iteration would be a, whose true probability is 0. The step-two controller keeps b."""
    fo = {("x", "a"): ["x"], ("x", "b"): ["g", "sink"], ("g", "a"): ["g"], ("g", "b"): ["g"]}
    fu = {("x", "a"): ["x"], ("x", "b"): ["g", "sink"], ("g", "a"): ["g"], ("g", "b"): ["g"]}
    half = [F(1, 2), F(1, 2)]
    lo = {("x", "a"): [F(1)], ("x", "b"): half, ("g", "a"): [F(1)], ("g", "b"): [F(1)]}
    a = finite(["x", "g"], ["a", "b"], fo, fu, ["g"], p_lo=lo, p_hi=lo)
    r = pipeline.run(a, probability=True)
    assert r.probability.iterations >= 2
    assert r.probability.v_lower[0] == pytest.approx(0.5, abs=1e-12)
    assert r.probability.table[0] == 1 and r.probability.table[1] == NO_INPUT


# -- random finite IMDPs against an exact reference -------------------------------------------
def random_imdp(rng, n=6, n_inputs=2, n_targets=1):
    """n cells, the first ``n_targets`` absorbing targets; the others move to 1–3 random cells,
    and to φ too with probability 0.6, with random rational intervals around a distribution."""
    cells = [f"q{i}" for i in range(n)]
    inputs = [f"u{k}" for k in range(n_inputs)]
    fo, fu, lo, hi = {}, {}, {}, {}
    for i, c in enumerate(cells):
        for u in inputs:
            if i < n_targets:
                fo[(c, u)] = fu[(c, u)] = [c]
                lo[(c, u)] = hi[(c, u)] = [F(1)]
                continue
            k = int(rng.integers(1, 4))
            succ = [str(t) for t in rng.choice(cells, size=k, replace=False)]
            if rng.random() < 0.6:
                succ.append("sink")
                k += 1
            w = [int(x) for x in rng.integers(1, 10, size=k)]
            q = [F(x, sum(w)) for x in w]          # a distribution, exactly
            a_ = [x * F(int(rng.integers(0, 4)), 4) for x in q]   # some exactly 0
            b_ = [min(F(1), x + (1 - x) * F(int(rng.integers(0, 4)), 8)) for x in q]
            fo[(c, u)] = succ
            fu[(c, u)] = [t for t, x in zip(succ, a_) if x > 0]
            lo[(c, u)], hi[(c, u)] = a_, b_
    return finite(cells, inputs, fo, fu, cells[:n_targets], p_lo=lo, p_hi=hi), (fo, lo, hi)


def vertices(lo, hi):
    """The vertices of {lo ≤ p ≤ hi, Σ p = 1}: all coordinates but one at a bound."""
    k = len(lo)
    out = set()
    for free in range(k):
        others = [i for i in range(k) if i != free]
        for pick in itertools.product((0, 1), repeat=k - 1):
            p = [F(0)] * k
            for i, b in zip(others, pick):
                p[i] = hi[i] if b else lo[i]
            p[free] = 1 - sum(p)
            if lo[free] <= p[free] <= hi[free]:
                out.add(tuple(p))
    return [list(p) for p in out]


def policy_value(cells, inputs, spec, mid, one, sigma):
    """min over the adversary of P(◇W̲) under the positional ``sigma``, by LP over the
    vertices of each polytope (V = 1 on W̲, 0 elsewhere outside ``mid``)."""
    fo, lo, hi = spec
    index = {c: i for i, c in enumerate(cells)}
    acts = {}
    for x in mid:
        key = (cells[x], inputs[sigma[x]])
        acts[x] = [(fo[key], p) for p in vertices(lo[key], hi[key])]
    # the states the adversary can keep away from W̲ for ever (value 0)
    zero = set(mid)
    changed = True
    while changed:
        changed = False
        for x in list(zero):
            if not any(all(p_j == 0 or (t != "sink" and (index[t] in zero or
                           (index[t] not in mid and not one[index[t]])))
                           for t, p_j in zip(succ, p)) for succ, p in acts[x]):
                zero.discard(x)
                changed = True
    var = [x for x in mid if x not in zero]
    col = {x: i for i, x in enumerate(var)}
    A, b = [], []
    for x in var:          # V_x − Σ_j p_j V_j ≤ Σ_{j ∈ W̲} p_j, for every vertex p
        for succ, p in acts[x]:
            row = np.zeros(len(var))
            row[col[x]] += 1
            rhs = 0.0
            for t, p_j in zip(succ, p):
                if t == "sink":
                    continue
                j = index[t]
                if j in col:
                    row[col[j]] -= float(p_j)
                elif one[j]:
                    rhs += float(p_j)
            A.append(row)
            b.append(rhs)
    v = np.zeros(len(cells))
    v[one] = 1
    if var:
        res = linprog(-np.ones(len(var)), A_ub=np.array(A), b_ub=np.array(b),
                      bounds=[(0, 1)] * len(var), method="highs")
        assert res.status == 0
        v[var] = res.x
    return v


def compare_with_reference(seed):
    """Step two on a random IMDP against the exact optimum (max over positional controllers of
    the LP value over the polytopes' vertices) and against its own controller's value; returns
    the number of cells with 0 < V < 1."""
    rng = np.random.default_rng(seed)
    a, spec = random_imdp(rng)
    r = pipeline.run(a, probability=True, tolerance=1e-12)
    pr = r.probability
    wu, lov = r.sets["w_under"], r.sets["l_over"]
    cells, inputs = a.cell_names, a.inputs
    mid = [x for x in range(len(cells)) if not wu[x] and not lov[x]]
    best = np.zeros(len(cells))
    for choice in itertools.product(range(len(inputs)), repeat=len(mid)):
        sigma = dict(zip(mid, choice))
        best = np.maximum(best, policy_value(cells, inputs, spec, mid, wu, sigma))
    assert np.all(pr.v_lower <= best + 1e-9), (pr.v_lower, best)
    assert np.all(pr.v_lower >= best - 1e-8), (pr.v_lower, best)
    # the controller returned achieves its bound (its own value, not only the optimum's)
    own = {x: int(pr.table[x]) if pr.table[x] != NO_INPUT else 0 for x in mid}
    mine = policy_value(cells, inputs, spec, mid, wu, own)
    assert np.all(pr.v_lower <= mine + 1e-9), (pr.v_lower, mine)
    return int(np.count_nonzero((pr.v_lower > 0) & (pr.v_lower < 1)))


def test_random_imdps_against_vertex_enumeration_and_lp():
    """12 random IMDPs; most have cells with 0 < V < 1 (so the comparison bites)."""
    found = [compare_with_reference(seed) for seed in range(12)]
    assert sum(k > 0 for k in found) >= 8, found


def test_sort_and_bucket_agree():
    s, r = example_run("spiral", [0.1])
    a = r.abstraction
    out = [reach_probability(a, r.sets["w_under"], r.sets["l_over"], s.noise_model,
                             method=m) for m in ("sort", "bucket")]
    assert out[0].iterations == out[1].iterations
    assert np.abs(out[0].v_lower - out[1].v_lower).max() < 1e-12
    assert 0 < np.median(out[0].v_lower[~r.sets["w_under"] & ~r.sets["l_over"]]) < 1


def test_bounds_and_controller_on_the_grid():
    """Spiral: V = 1 exactly on W̲, 0 on L̄; an input exactly where 0 < V < 1 (and V = 1 of a
    cell outside W̲ never); the controller gives the almost-sure input inside W̲."""
    s, r = example_run("spiral", [0.1])
    pr = pipeline.step_two(r, s.noise_model)
    wu, lov = r.sets["w_under"], r.sets["l_over"]
    v = pr.v_lower
    assert (v[wu] == 1).all() and (v[lov] == 0).all() and (v[~wu] < 1).all()
    assert np.array_equal(pr.table != NO_INPUT, (v > 0) & ~wu)
    ids = np.flatnonzero((v > 0) & ~wu)[:50]
    c = r.controller
    pts = s.grid.cell_center(ids)
    assert np.array_equal(c.input_index(pts), pr.table[ids])
    inside = np.flatnonzero(wu)[:50]
    assert np.array_equal(c.input_index(s.grid.cell_center(inside)), c.table[inside])
    assert c(s.grid.cell_center(np.flatnonzero(lov)[:1])[0]) is None


@pytest.mark.parametrize("kw,field", [({"tolerance": 0.0}, "--tolerance"),
                                      ({"tolerance": 1.0}, "--tolerance"),
                                      ({"max_iterations": 0}, "--max-iterations"),
                                      ({"vi_method": "heap"}, "--vi-method")])
def test_bad_options(kw, field):
    with pytest.raises(SpecError) as e:
        pipeline.run(load_example("robot", [0.1]), probability=True, **kw)
    assert e.value.field == field


def test_finite_without_probabilities_is_refused():
    with pytest.raises(SpecError) as e:
        pipeline.run(finite(["q0", "q1"], ["a"], {("q0", "a"): ["q0", "q1"], ("q1", "a"): ["q1"]},
                            {("q0", "a"): ["q0", "q1"], ("q1", "a"): ["q1"]}, ["q1"]),
                     probability=True)
    assert e.value.field == "--probability"
