"""SPEC §4-5 on small finite abstractions: hand-computed fixed points and the canonical
controller; the explicit backend's options and its one-pass μ-loops against the reference and
the Kleene loop (every backend against the reference: tests/test_backends.py)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st, HealthCheck

from satsynth.synthesis import fixpoints as fp
from satsynth.synthesis import pipeline
from satsynth.abstraction import finite
from satsynth.algebra import make_backend
from satsynth.synthesis.controller import NO_INPUT

from support import RefSolver, abstractions, assert_same, load_example, mask_set

CELLS = ["a", "b", "c", "d", "e", "t", "t2"]
A, B, C, D, E_, T, T2 = range(7)


def hand_case():
    """Seven cells, three inputs u0 < u1 < u2, B̲ = B̄ = {t, t2}. Pairs not listed: Fo = {φ}, Fu = ∅.

      t : u0 Fo {t,c} Fu {t};   u1 Fo {t} Fu {t};   u2 Fo {t} Fu {t}
      t2: every input Fo {φ} Fu {φ}                (a target cell that cannot be left safely)
      b : u0 Fo {φ};            u1 Fo {t} Fu {t};   u2 Fo {t} Fu {t}
      a : u0 Fo {a,b} Fu {b};   u1 Fo {a,t} Fu {t}
      e : u0 Fo {e,b} Fu {b};   u1 Fo {b} Fu {b}
      d : u0 Fo {d,t,c} Fu {t}
      c : nothing (every input: Fo = {φ})

    W̲ = νY.μZ.(¬B ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ (B ∩ Cpre_Fo(Y)):
      outer 1, Y = all:  Z1 = {t}  (t by u0: {t,c} ⊆ Y; t2 never: φ)
                         Z2 = Z1 + b (u1: {t} ⊆ Z1) + a (u1: {a,t} ⊆ Y, {t} ∩ Z1) + d (u0: {d,t,c} ⊆ Y, {t} ∩ Z1)
                         Z3 = Z2 + e (u0: {e,b} ⊆ Y, {b} ∩ Z2)        → Y1 = {a,b,d,e,t}
      outer 2, Y1:       Z1 = {t} (now only by u1: c ∉ Y1), Z2 = {t,b,a} (d: c ∉ Y1), Z3 = + e
                                                                       → Y2 = {a,b,e,t}
      outer 3:           the same                                     → W̲ = {a,b,e,t}
    controller (last outer iteration): t ∈ B̲: lowest u with Fo ⊆ W̲ → u1 (u0 reaches c);
      b enters at Z2 by u1 (u0 → φ); a enters at Z2 by u1 — NOT u0, which qualifies only one
      step later (Fu(a,u0) = {b} misses Z1 = {t}); e enters at Z3, u0 and u1 both qualify → u0.
    W̄ = νY.μZ.(¬B̄ ∩ Upre(Y,Z)) ∪ (B̄ ∩ (Cpre_Fu(Y) ∪ Pre_{Fo∖Fu}(Y))):
      Z1 = {t} (Fu(t,u0) = {t} ⊆ Y; t2: Fu = {φ}, Fo∖Fu has no cell);
      Z2 = + a, b, d (Fu ⊆ Y, Fo ∋ t);  Z3 = + e (Fo(e,u0) ∋ b);  c never  → {a,b,d,e,t},
      and again from Y1 = {a,b,d,e,t} (d: Fu(d,u0) = {t} ⊆ Y1)        → W̄ = {a,b,d,e,t} ⊋ W̲.
    L̄ = ¬ μX.(Pre_Fu(X) ∪ W̲): X = W̲ + d (Fu(d,u0) = {t}); c, t2 have no Fu cells → L̄ = {c, t2}.
    almost-sure reach: like W̲ but every B̲ cell is in: outer 1 {a,b,d,e,t,t2}, outer 2 drops d
      (c ∉ Y)                                                         → {a,b,e,t,t2}.
    worst-case reach μZ.Cpre_Fo(Z) ∪ B̲: {t,t2}, + b (u1), + e (u1: {b}); a never ({a,..} ⊄ Z),
      d never (c)                                                     → {b,e,t,t2}.
    worst-case Büchi: Y = all: Z = {t} (u0), + b, + e → Y1 = {b,e,t}; again the same → {b,e,t}.
    """
    fo = {("t", "u0"): ["t", "c"], ("t", "u1"): ["t"], ("t", "u2"): ["t"],
          ("t2", "u0"): ["sink"], ("t2", "u1"): ["sink"], ("t2", "u2"): ["sink"],
          ("b", "u0"): ["sink"], ("b", "u1"): ["t"], ("b", "u2"): ["t"],
          ("a", "u0"): ["a", "b"], ("a", "u1"): ["a", "t"],
          ("e", "u0"): ["e", "b"], ("e", "u1"): ["b"], ("d", "u0"): ["d", "t", "c"]}
    fu = {("t", "u0"): ["t"], ("t", "u1"): ["t"], ("t", "u2"): ["t"],
          ("t2", "u0"): ["sink"], ("t2", "u1"): ["sink"], ("t2", "u2"): ["sink"],
          ("b", "u1"): ["t"], ("b", "u2"): ["t"], ("a", "u0"): ["b"], ("a", "u1"): ["t"],
          ("e", "u0"): ["b"], ("e", "u1"): ["b"], ("d", "u0"): ["t"]}
    return finite(CELLS, ["u0", "u1", "u2"], fo, fu, ["t", "t2"])


HAND = dict(w_under={A, B, E_, T}, w_over={A, B, D, E_, T}, l_over={C, T2},
            almost_sure_reach={A, B, E_, T, T2}, worst_case_reach={B, E_, T, T2},
            worst_case={B, E_, T}, b_under={T, T2}, b_over={T, T2})
HAND_CONTROLLER = [1, 1, NO_INPUT, NO_INPUT, 0, 1, NO_INPUT]


@pytest.mark.parametrize("warm", [True, False])
@pytest.mark.parametrize("budget", [None, -1])
def test_hand_case(warm, budget):
    opts = {} if budget is None else {"reverse_budget": budget}
    r = pipeline.synthesize(hand_case(), warm_start=warm, backend_options=opts)
    for k, v in HAND.items():
        assert mask_set(r.sets[k]) == v, k
    assert r.controller.table.tolist() == HAND_CONTROLLER


def test_hand_case_reference_agrees():
    """The reference solver (support.RefSolver) reproduces the hand computation (it is independent)."""
    ref = RefSolver.from_abstraction(hand_case())
    wu = ref.w_under()
    assert wu == HAND["w_under"]
    assert ref.w_over() == HAND["w_over"]
    assert ref.l_over(wu) == HAND["l_over"]
    assert ref.as_reach() == HAND["almost_sure_reach"]
    assert ref.wc_reach() == HAND["worst_case_reach"]
    assert ref.wc_buchi() == HAND["worst_case"]
    c = ref.controller(wu)
    assert [c.get(x, NO_INPUT) for x in range(7)] == HAND_CONTROLLER


def test_hand_case_iterates():
    """The outer iterates of W̲ from Y = all are {all} → {a,b,d,e,t} → {a,b,e,t} (fixed)."""
    a = hand_case()
    alg = make_backend("explicit", a)
    res = fp.w_under(alg, alg.from_mask(a.b_under), keep_iterates=True)
    ys = [mask_set(alg.to_mask(it["Y"])) for it in res.iterates]
    assert ys == [set(range(7)), {A, B, D, E_, T}, {A, B, E_, T}]
    zs = [mask_set(alg.to_mask(z)) for z in res.iterates[0]["Z"]]
    assert zs == [{T}, {T, A, B, D}, {T, A, B, D, E_}]


@pytest.mark.parametrize("backend", ["explicit", "bdd", "sat"])
def test_hand_case_certificate_ranks(backend):
    """The certificate's ranks (SPEC §10) from the controller replay's μ-levels, now written
    into one rank array as they come (certificate.LevelRanks): in the last outer iteration
    (Y = W̲ = {a,b,e,t}) t ∈ B̲ has rank 0, a and b enter Z at Kleene iteration 2, e at 3;
    c, d, t2 are outside W̲ (−1). The hand values of hand_case's docstring."""
    r = pipeline.synthesize(hand_case(), backend=backend)
    assert r.certificate.rank.tolist() == [2, 2, -1, -1, 3, 0, -1]


def test_level_ranks_refuse_a_cell_ranked_twice():
    """from_levels by masks and by LevelRanks give one certificate; a cell entering Z at two
    levels, a level cell of B̲ ∩ W̲ or one outside W̲ is an internal error, never a rank."""
    from satsynth.errors import InternalError
    from satsynth.synthesis.certificate import LevelRanks, from_levels
    w = np.array([1, 1, 1, 0], dtype=bool)
    b = np.array([1, 0, 0, 0], dtype=bool)
    table = np.array([0, 0, 0, -1])
    levels = [np.array([0, 1, 0, 0], dtype=bool), np.array([0, 0, 1, 0], dtype=bool)]
    got = LevelRanks(4)
    for m in levels:
        got.append(m)
    assert from_levels(w, b, table, got).rank.tolist() == [0, 1, 2, -1]
    assert from_levels(w, b, table, levels).rank.tolist() == [0, 1, 2, -1]
    with pytest.raises(InternalError, match="twice"):
        from_levels(w, b, table, levels + [levels[0]])
    with pytest.raises(InternalError, match="B̲ ∩ W̲"):
        from_levels(w, b, table, [np.array([1, 1, 1, 0], dtype=bool)])
    with pytest.raises(InternalError, match="outside W̲"):
        from_levels(w, b, table, levels + [np.array([0, 0, 0, 1], dtype=bool)])


def test_explicit_records_live_only_with_their_result():
    """The explicit backend's union/difference records (what lets the counters update by a
    delta) hold the result and its base weakly: a record goes with its result, so a ν-loop
    keeps no mask per outer iteration alive (issue 21); while both live the hint is exact."""
    import gc
    a = hand_case()
    alg = make_backend("explicit", a)
    base = alg.from_mask(np.array([1, 0, 0, 0, 0, 1, 0], dtype=bool))
    cells = alg.from_mask(np.array([0, 1, 0, 0, 0, 0, 0], dtype=bool))
    before = len(alg._provenance)
    out = alg.union(base, cells)
    got = alg._hint(out)
    assert got[0] is base and got[1] is cells and got[2] is True
    del out, got
    gc.collect()
    assert len(alg._provenance) == before
    out = alg.difference(base, cells)
    del base
    gc.collect()
    assert alg._hint(out) is None      # its base is gone: no counter slot can start from it
    results = [alg.union(cells, alg.from_mask(np.eye(7, dtype=bool)[k])) for k in range(7)]
    del results
    gc.collect()
    assert len(alg._provenance) <= before + 1


def test_apre_needs_progress_cell_in_z():
    """A chain q0 → q1 → q2 = target with self-loops (Fo = Fu = {qi, qi+1}): Cpre_Fo never
    holds outside B (each cell may stay), Apre makes progress one cell per inner step.
    W̲ = {q0,q1,q2}; worst-case reach = {q2}; the controller is input 0 everywhere."""
    a = finite(["q0", "q1", "q2"], ["s"],
               {("q0", "s"): ["q0", "q1"], ("q1", "s"): ["q1", "q2"], ("q2", "s"): ["q2"]},
               {("q0", "s"): ["q0", "q1"], ("q1", "s"): ["q1", "q2"], ("q2", "s"): ["q2"]},
               ["q2"])
    r = pipeline.synthesize(a)
    assert mask_set(r.sets["w_under"]) == {0, 1, 2}
    assert mask_set(r.sets["worst_case_reach"]) == {2}
    assert r.controller.table.tolist() == [0, 0, 0]
    alg = make_backend("explicit", a)
    res = fp.w_under(alg, alg.from_mask(a.b_under), keep_iterates=True)
    assert [mask_set(alg.to_mask(z)) for z in res.iterates[-1]["Z"]] == [{2}, {1, 2}, {0, 1, 2}]


def test_removed_cells_never_in_sets():
    """A removed cell is φ: never in any set, even if its (ignored) transitions look good."""
    a = finite(["q0", "q1"], ["a"], {("q0", "a"): ["q0"], ("q1", "a"): ["q1"]},
               {("q0", "a"): ["q0"], ("q1", "a"): ["q1"]}, ["q0"], removed=["q1"])
    r = pipeline.synthesize(a)
    for k, v in r.sets.items():
        assert not v[1], k
    assert mask_set(r.sets["w_under"]) == {0}


def test_empty_fo_refused():
    """Fo(x,u) = ∅ (not even φ) cannot come from a kernel; accepting it made Cpre_Fo(∅) hold
    vacuously, so W̲ = {q0} ⊄ W̄ = ∅ and the warm-started W̲ differed from the cold one."""
    from satsynth.errors import SpecError
    with pytest.raises(SpecError) as ei:
        finite(["q0", "q1"], ["u0"], {("q0", "u0"): [], ("q1", "u0"): ["q0", "sink"]},
               {("q1", "u0"): ["q0"]}, [])
    assert ei.value.field == "abstraction.f_over"


def test_relation_without_edges():
    """q0 with Fo = {φ}, Fu = ∅: a valid abstraction whose Fu has no edge. Expected: W̲ = W̄ = ∅,
    L̄ = {q0} (relation.reverse() once crashed on a relation without edges)."""
    a = finite(["q0"], ["u0"], {("q0", "u0"): ["sink"]}, {}, [])
    r = pipeline.synthesize(a)
    assert mask_set(r.sets["w_under"]) == set() and mask_set(r.sets["l_over"]) == {0}


def test_relation_without_edges_reverse_direct():
    from satsynth.abstraction.relation import ListRelation
    r = ListRelation.from_lists(2, 1, [[], [1]], [True, False])
    indptr, pairs = r.reverse()
    assert indptr.tolist() == [0, 0, 1] and pairs.tolist() == [1]


# -- the explicit backend's options against the reference ------------------------------------
def check_against_reference(a, **opts):
    """Every set and the controller, warm and cold, against the reference (support.RefSolver)."""
    for warm in (True, False):
        assert_same(a, ("explicit",), reference=True, warm_start=warm, backend_options=opts)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(abstractions("finite"))
def test_random_finite_vs_reference_no_reverse(a):
    """The explicit backend's full-recount path (no reverse adjacency) gives the same sets."""
    check_against_reference(a, reverse_budget=-1)     # -1: never build a reverse adjacency


@pytest.mark.parametrize("name,eta", [("robot", [0.2]), ("robot", [0.1]), ("vanderpol", [0.25]),
                                      ("vanderpol", [0.5])])
def test_grid_examples_vs_reference(name, eta):
    """Box relations from real abstractions (incremental counters exercised) vs the reference."""
    from satsynth.abstraction import abstract
    a = abstract(load_example(name, eta))
    check_against_reference(a)


def test_finite_removed_successor_is_sink():
    """SPEC §2: a removed cell belongs to φ, so a pair listing it as a successor has φ in its
    successor set (the sink flag), as the grid abstraction does for obstacle cells."""
    a = finite(["q0", "q1", "q2"], ["u0"],
               {("q1", "u0"): ["q0"], ("q2", "u0"): ["q0", "q1", "q2"]},
               {("q2", "u0"): ["q2"]}, [], removed=["q0"])
    assert a.f_over.sink.tolist() == [True, True, True]      # q0: missing pair → {φ}
    assert a.f_under.sink.tolist() == [False, False, False]
    r = pipeline.synthesize(a)
    assert mask_set(r.sets["w_over"]) == set() and mask_set(r.sets["l_over"]) == {1, 2}


# -- the explicit backend's one-pass μ (a worklist) against the generic Kleene loop ----------
def _all_fixpoints(a, **opts):
    """Every fixed point's set and iteration counts on one backend configuration."""
    alg = make_backend("explicit", a, **opts)
    bu, bo = alg.from_mask(a.b_under), alg.from_mask(a.b_over)
    out = {}
    wo = fp.w_over(alg, bo)
    for r in (wo, fp.w_under(alg, bu), fp.w_under(alg, bu, start=wo.set),
              fp.almost_sure_reach(alg, bu), fp.worst_case_reach(alg, bu),
              fp.worst_case_buchi(alg, bu), fp.l_over(alg, fp.w_under(alg, bu).set)):
        out.setdefault(r.name, []).append((mask_set(alg.to_mask(r.set)), r.outer, r.inner))
    return out, alg.stats()


def check_worklist_is_kleene(a):
    kleene, _ = _all_fixpoints(a, worklist=False)
    for mode in ("auto", "push", "pull", "guided"):
        one_pass, stats = _all_fixpoints(a, lfp_mode=mode)
        assert one_pass == kleene, mode  # same sets, same outer AND inner iteration counts
        if mode in ("push", "pull"):   # a forced mode is the only one used
            assert stats["lfp"]["pull" if mode == "push" else "push"] == 0, stats["lfp"]
            assert stats["lfp"]["guided"] == 0, stats["lfp"]
    return stats


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(abstractions("finite"))
def test_seed_asked_once_keeps_every_iterate(a):
    """The Kleene loop asks the seed at its first step only (module doc of fixpoints): every
    fixed point's Kleene iterates — each one, not only the last — its counts, and the
    controller replay's table are those of the loop that asks the seed at every step."""
    def run():
        alg = make_backend("explicit", a, worklist=False)
        bu, bo = alg.from_mask(a.b_under), alg.from_mask(a.b_over)
        out = []
        wu = fp.w_under(alg, bu, keep_iterates=True)
        for r in (fp.w_over(alg, bo, keep_iterates=True), wu,
                  fp.almost_sure_reach(alg, bu, keep_iterates=True),
                  fp.worst_case_reach(alg, bu, keep_iterates=True)):
            its = [mask_set(alg.to_mask(z)) for z in r.iterates] if r.name.startswith("worst") \
                else [[mask_set(alg.to_mask(z)) for z in it["Z"]] for it in r.iterates]
            out.append((r.name, r.outer, r.inner, its))
        levels: list = []
        per_input = fp.controller(alg, bu, wu.set, levels=levels)
        return out, [[mask_set(alg.to_mask(s)) for s in sets] for sets in (per_input, levels)]
    asked_once = run()
    real = fp.apply
    fp.apply = lambda alg, step, z, within, seed=True: real(alg, step, z, within)
    try:
        assert run() == asked_once
    finally:
        fp.apply = real


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(abstractions("finite"))
def test_worklist_lfp_equals_kleene_random(a):
    stats = check_worklist_is_kleene(a)
    assert stats["lfp"]["calls"] > 0


@pytest.mark.parametrize("name,eta", [("robot", [0.1]), ("vanderpol", [0.1]), ("dubins", [0.4])])
def test_worklist_lfp_equals_kleene_grid(name, eta):
    """Box relations of real abstractions, periodic wrap and obstacles included (dubins)."""
    from satsynth.abstraction import abstract
    check_worklist_is_kleene(abstract(load_example(name, eta)))


def test_worklist_restricted_reverse_adjacency():
    """A Cpre term whose pairs hold few of the relation's edges gets a restricted reverse
    adjacency; the set and the count still equal Kleene's."""
    every = ["q0", "q1", "q2", "q3"]
    a = finite(every, ["s"],
               {("q0", "s"): every, ("q1", "s"): every, ("q2", "s"): ["q3"], ("q3", "s"): every},
               {("q0", "s"): ["q0"], ("q1", "s"): ["q2"], ("q2", "s"): ["q3"],
                ("q3", "s"): ["q3"]}, ["q3"])
    alg = make_backend("explicit", a, lfp_mode="push")
    q2, q3 = (alg.from_mask(np.arange(4) == i) for i in (2, 3))
    step = fp.Step(q3, (fp.Term("cpre", q2, rel="fo"),))     # μZ. {q3} ∪ ({q2} ∩ Cpre_Fo(Z))
    z, n = alg.lfp(step)
    assert (mask_set(z), n) == ({2, 3}, 3)
    assert alg._counts["fo"]._restricted is not None        # 1 of 13 edges: restricted
    kleene = make_backend("explicit", a, worklist=False)
    z, n = fp.mu(kleene, step)
    assert (mask_set(kleene.to_mask(z)), n) == ({2, 3}, 3)


def test_worklist_mixes_push_and_pull(monkeypatch):
    """Alternating push and pull levels (Cpre counters refreshed after a pull) stays exact."""
    from satsynth.algebra.explicit_lfp import LfpTerm
    from satsynth.abstraction import abstract
    a = abstract(load_example("robot", [0.1]))
    kleene, _ = _all_fixpoints(a, worklist=False)
    flip = iter(range(10 ** 6))
    # a cost model that prefers pull on every other level
    monkeypatch.setattr(LfpTerm, "prefer_pull", lambda self, frontier: next(flip) % 2 == 1)
    mixed, stats = _all_fixpoints(a)
    assert mixed == kleene
    assert stats["lfp"]["push"] > 0 and stats["lfp"]["pull"] > 0


def test_guided_levels_used_by_nu_loops():
    """A ν-loop's later μ-loops are bounded by the earlier ones: the guided pass runs (and the
    sets and counts equal Kleene's, checked above for every mode)."""
    from satsynth.abstraction import abstract
    a = abstract(load_example("vanderpol", [0.1]))
    for formula in (fp.w_under, fp.almost_sure_reach, fp.worst_case_buchi):
        alg = make_backend("explicit", a, lfp_mode="guided")
        r = formula(alg, alg.from_mask(a.b_under))
        assert r.outer > 1 and alg.stats()["lfp"]["guided"] > 0, formula.__name__
        kleene = make_backend("explicit", a, worklist=False)
        k = formula(kleene, kleene.from_mask(a.b_under))
        assert (k.outer, k.inner) == (r.outer, r.inner) and (k.set == r.set).all()
