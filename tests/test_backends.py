"""One suite for every backend: the same sets and the same canonical controller (SPEC §4–§5).

Each backend implements the set-algebra interface its own way (numpy masks, SAT formulas, z3
quantifier elimination, BDDs); these tests hold them all to the same answers — exact ones on
the paper's two-cell example, each other's on the grid examples, and the naive reference
(``support.RefSolver``) on random abstractions. Backend-specific behaviour (reordering, solver
internals, formula export) is tested in the backend's own test module.
"""
from __future__ import annotations

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.abstraction import Abstraction, abstract
from satsynth.abstraction.relation import ListRelation
from satsynth.algebra import backend_names, make_backend

from support import abstractions, assert_operators_agree, assert_same, load_example

ALL = ("explicit", "bdd", "sat", "sat-qe")


def examples(n: int):
    """Hypothesis settings: ``n`` examples, no deadline (SAT calls vary in time)."""
    return settings(max_examples=n, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def test_every_backend_is_registered():
    assert set(ALL) <= set(backend_names())


# -- exact answers ------------------------------------------------------------------------------
@pytest.mark.parametrize("name,reach", [("two-cell", [True, True]),
                                        ("two-cell-no-epsilon", [False, True])])
def test_two_cell_exact(name, reach):
    """SPEC §6.1: with Fu(q0) = {q0, q1} the almost-sure reach set is {q0, q1}; with Fu(q0) = ∅
    (no uniform ε) it is {q1}; the worst-case reach set is {q1} either way."""
    r = assert_same(load_example(name), ALL, reference=True)
    assert r.sets["almost_sure_reach"].tolist() == reach
    assert r.sets["worst_case_reach"].tolist() == [False, True]


def test_removed_cell_as_successor():
    """A removed cell in a successor list without φ is a successor outside every set: Fo(q0) =
    {q0, q1} with q1 removed is not inside {q0} (the SAT backend once answered Cpre_Fo({q0}) =
    {q0})."""
    a = Abstraction(2, 1, np.array([True, False]), np.array([True, False]),
                    np.array([True, False]),
                    ListRelation.from_lists(2, 1, [[0, 1], [0]], [False, True]),
                    ListRelation.from_lists(2, 1, [[0], []], [False, False]), inputs=["a"])
    for b in ALL:
        alg = make_backend(b, a)
        got = alg.to_mask(alg.cpre("fo", alg.from_mask(np.array([True, False]))))
        assert got.tolist() == [False, False], b


def test_subset_of_the_empty_set():
    """``F(x,u) ⊆ ∅`` holds only for an empty F: Cpre_Fu(∅), Upre(∅, S) and Apre(∅, S) on one
    cell with Fo = {q0, φ}, Fu = {q0}. (The SAT backend's enumeration of successors outside an
    empty target found none, so it answered {q0} to all three; found by the operator test.)"""
    a = Abstraction(1, 1, np.array([True]), np.array([False]), np.array([False]),
                    ListRelation.from_lists(1, 1, [[0]], [True]),
                    ListRelation.from_lists(1, 1, [[0]], [False]), inputs=["u0"])
    for b in ALL:
        alg = make_backend(b, a)
        none, q0 = alg.empty(), alg.from_mask(np.array([True]))
        assert alg.to_mask(alg.cpre("fu", none)).tolist() == [False], b
        assert alg.to_mask(alg.upre(none, q0)).tolist() == [False], b
        assert alg.to_mask(alg.apre(none, q0)).tolist() == [False], b
        assert alg.to_mask(alg.upre(q0, q0)).tolist() == [True], b


def test_relation_without_edges():
    """Fu = ∅ everywhere (a relation without a single edge)."""
    a = Abstraction(1, 2, np.array([True]), np.array([False]), np.array([False]),
                    ListRelation.from_lists(1, 2, [[0], [0]], [False, False]),
                    ListRelation.from_lists(1, 2, [[], []], [False, False]), inputs=["a", "b"])
    assert_same(a, ALL, reference=True)


# -- the grid examples -------------------------------------------------------------------------
@pytest.mark.parametrize("name,eta,backends", [
    ("robot", [0.1], ("explicit", "bdd", "sat")),
    ("robot", [0.25], ALL),
    ("robot", [0.05], ("explicit", "bdd", "sat")),
    ("vanderpol", [0.25], ("explicit", "bdd", "sat")),
    ("dubins", [0.2], ("explicit", "bdd", "sat")),
    ("dubins-paper", [0.2], ("explicit", "bdd")),
])
def test_grid_examples_agree(name, eta, backends):
    r = assert_same(abstract(load_example(name, eta)), backends)
    assert r.sets["w_over"].any()


@pytest.mark.skipif(not os.environ.get("SATSYNTH_SLOW_TESTS"),
                    reason="slow SAT case (robot η = 0.025, 6,016 cells): SATSYNTH_SLOW_TESTS=1")
def test_robot_0025_sat():
    assert_same(abstract(load_example("robot", [0.025])), ("explicit", "sat"))


def test_robot_is_not_vacuous():
    """W̲ covers almost all free cells while the worst-case Büchi region is empty (SPEC §6.4)."""
    r = assert_same(abstract(load_example("robot", [0.1])), ("explicit", "bdd", "sat"))
    assert r.sets["w_under"].sum() == 372 and r.sets["worst_case"].sum() == 0


# -- random abstractions against the reference ------------------------------------------------
@examples(40)
@given(abstractions("box", max_cells=60))
def test_random_boxes_explicit_bdd(a):
    assert_same(a, ("explicit", "bdd"), reference=True)


@examples(60)
@given(abstractions("finite"))
def test_random_finite_explicit_bdd(a):
    assert_same(a, ("explicit", "bdd"), reference=True)
    assert_same(a, ("explicit",), warm_start=False)


@examples(15)
@given(abstractions("box", max_cells=240, max_inputs=5,
                    sink_on_removed=st.booleans()))
def test_random_boxes_sat(a):
    assert_same(a, ("explicit", "sat"))


@examples(12)
@given(abstractions("finite", max_inputs=4))
def test_random_finite_sat(a):
    assert_same(a, ("explicit", "sat"), reference=True)


@examples(6)
@given(abstractions("box", max_cells=24, max_inputs=3))
def test_random_boxes_sat_qe(a):
    assert_same(a, ("explicit", "sat", "sat-qe"))


@examples(5)
@given(abstractions("finite", max_inputs=3))
def test_random_finite_sat_qe(a):
    assert_same(a, ("explicit", "sat-qe"), reference=True)


@examples(25)
@given(abstractions("box", max_cells=40), st.integers(0, 1000))
def test_random_operators_agree(a, seed):
    assert_operators_agree(a, ("explicit", "bdd"), seed)


@examples(8)
@given(abstractions("finite"), st.integers(0, 1000))
def test_random_operators_agree_sat(a, seed):
    assert_operators_agree(a, ("explicit", "bdd", "sat"), seed, rounds=2)


# -- where the time goes (issue 20) ---------------------------------------------------------
@pytest.mark.parametrize("backend", ALL)
def test_run_profile_prints_phases_and_operators(backend, tmp_path, capsys):
    """``satsynth run --profile`` prints the CPU/wall seconds of every phase and the backend's
    operator records (OperatorTimes), whose calls are those in summary.json."""
    import json

    from support import EXAMPLES, run_cli
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "two-cell.toml"), "--backend", backend,
                                    "--profile", "--out", str(tmp_path / "r")])
    assert rc == 0, err
    assert "profile: phases" in out and "w_under" in out and "controller" in out
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    ops = s["backend_stats"]["operators"]
    assert ops and all({"calls", "seconds", "cpu_seconds"} <= set(r) for r in ops.values())
    assert f"profile: operators of backend {backend}" in out
    for name, r in ops.items():
        assert any(line.split()[:2] == [name, str(r["calls"])] for line in out.splitlines())
    if backend.startswith("sat"):
        assert "sat calls" in out


def test_sat_operators_on_a_grid_with_and_without_within():
    """sat's semi-naive memory (``SatAlgebra._increment``) once recorded a call without
    ``within`` and then met one with it: ``neg(None)``, a TypeError. The random-operator tests
    above ran sat only on finite abstractions, where the structural engine (and its memory) is
    not used; robot at η = 0.4 is a box abstraction."""
    a = abstract(load_example("robot", [0.4]))
    assert_operators_agree(a, ("explicit", "sat"), seed=3, rounds=2)


def test_each_builtin_backend_loads_only_its_own_modules():
    """make_backend("explicit") imports neither bdd, sat nor z3 (≈ 0.2 s of every run), and the
    per-name module map covers every built-in module and registers what it names."""
    import subprocess
    import sys
    from satsynth.algebra import protocol
    assert set(protocol.BUILTIN_BACKENDS) == {m for ms in protocol.BUILTIN_MODULES.values()
                                              for m in ms}
    code = ("import sys\n"
            "from satsynth.algebra import protocol\n"
            "from satsynth.abstraction import finite\n"
            "a = finite(['q0', 'q1'], ['a'], {('q0', 'a'): ['q1'], ('q1', 'a'): ['q1']},\n"
            "           {('q0', 'a'): ['q1'], ('q1', 'a'): ['q1']}, ['q1'])\n"
            "protocol.make_backend('explicit', a)\n"
            "print(sorted(m for m in ('satsynth.algebra.sat', 'satsynth.algebra.bdd', "
            "'satsynth.algebra.sat_qe', 'z3', 'pysat') if m in sys.modules))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
    assert set(protocol.backend_names()) == set(protocol.BUILTIN_MODULES)
