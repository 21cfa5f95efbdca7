"""z3-certified reachable boxes (issue 4): proofs, refutations, exact numbers, Taylor models."""
from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path

import mpmath
import numpy as np
import pytest
import z3
from hypothesis import given, settings, strategies as st

from satsynth import cli
from satsynth.abstraction import load
from satsynth.errors import SpecError
from satsynth.model import expr as E
from satsynth.verify import pool
from satsynth.verify.enclosures import binary_fraction, exp_at, sin_cos_at, taylor_model
from satsynth.verify.prove import Status, cell_rational_box, check_face
from satsynth.verify.reach import verify, verify_before_run
from satsynth.verify.sampling import phi_for, samples_for, select_pairs
from satsynth.verify.tighten import tighten_pairs, tightened_phi
from satsynth.verify.z3ops import mp_value, rval, z3_to_fraction

EX = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def vdp():
    return load(EX / "vanderpol.toml").with_eta([0.1])


@pytest.fixture(scope="module")
def dubins():
    return load(EX / "dubins.toml")


@pytest.fixture(scope="module")
def robot():
    return load(EX / "robot.toml")


# -- exact numbers -------------------------------------------------------------------------------
@given(st.floats(allow_nan=False, allow_infinity=False))
def test_float_enters_z3_exactly(x):
    v = z3.simplify(rval(x))
    assert z3_to_fraction(v) == Fraction(x)


def test_decimal_float_is_its_binary_value():
    # 0.1 as a double is not 1/10: the z3 numeral must be the double's exact value
    v = z3_to_fraction(z3.simplify(rval(0.1)))
    assert v == Fraction(3602879701896397, 36028797018963968) != Fraction(1, 10)
    s = z3.Solver()
    s.add(rval(0.1) == z3.RealVal("1/10"))
    assert s.check() == z3.unsat


def test_binary_and_decimal_fractions_are_two_conversions():
    # the double 0.1 as the computer holds it (proofs) vs as the user wrote it (specs)
    assert binary_fraction(0.1) == Fraction(3602879701896397, 36028797018963968)
    assert E.decimal_fraction(0.1) == Fraction(1, 10)
    assert binary_fraction(np.float64(0.25)) == Fraction(1, 4) == binary_fraction(Fraction(1, 4))
    with pytest.raises(ValueError):
        binary_fraction(float("inf"))


def test_status_compares_prints_and_serialises_as_its_string():
    assert Status.PROVED == "proved" and {"refuted": 1}[Status.REFUTED] == 1
    assert f"{Status.UNKNOWN}" == str(Status.UNKNOWN) == "unknown"
    assert json.dumps([Status.TRIVIAL]) == '["trivial"]'


def test_bad_face_side_is_a_spec_error():
    with pytest.raises(SpecError):
        check_face(E.var("x1"), ["x1"], [Fraction(0)], [Fraction(1)], "upper", 1.0, timeout=1)


# -- Taylor models ------------------------------------------------------------------------------
@settings(max_examples=60, deadline=None)
@given(st.sampled_from(["sin", "cos", "exp"]),
       st.floats(-6, 6), st.floats(0, 1.5), st.integers(3, 40), st.data())
def test_taylor_model_contains_high_precision_values(fname, a, w, tol_exp, data):
    lo, hi = Fraction(a), Fraction(a) + Fraction(w)
    tm = taylor_model(fname, lo, hi, Fraction(1, 10 ** tol_exp) if w else Fraction(1))
    assert lo <= tm.centre <= hi
    ts = [lo, hi] + [lo + (hi - lo) * Fraction(data.draw(st.integers(0, 1000)), 1000)
                     for _ in range(5)]
    with mpmath.workdps(80):
        f = getattr(mpmath, fname)
        for t in ts:
            exact = f(mpmath.mpf(t.numerator) / t.denominator)
            p = tm.poly(t)
            err = abs(exact - mpmath.mpf(p.numerator) / p.denominator)
            R = mpmath.mpf(tm.remainder.numerator) / tm.remainder.denominator
            assert err <= R, (fname, float(lo), float(hi), float(t), err, R)


@settings(max_examples=40, deadline=None)
@given(st.floats(-20, 20))
def test_point_enclosures_contain_the_value(c):
    q = Fraction(c)
    (sl, sh), (cl, ch) = sin_cos_at(q)
    el, eh = exp_at(q)
    with mpmath.workdps(80):
        x = mpmath.mpf(q.numerator) / q.denominator
        for (l, h), v in (((sl, sh), mpmath.sin(x)), ((cl, ch), mpmath.cos(x)),
                          ((el, eh), mpmath.exp(x))):
            assert mpmath.mpf(l.numerator) / l.denominator <= v <= mpmath.mpf(h.numerator) / h.denominator
            assert h - l < Fraction(1, 2 ** 100) * max(1, abs(h))


def test_tight_transcendental_bound_is_proved_and_a_lower_one_refuted():
    # sin on [0, 1/10]: the maximum sin(1/10) lies on the corner; a bound 1e-15 above it holds
    e = E.sin(E.var("x1"))
    top = float(mpmath.sin(mpmath.mpf(1) / 10))
    lo, hi = [Fraction(0)], [Fraction(1, 10)]
    r = check_face(e, ["x1"], lo, hi, "hi", top + 1e-15, timeout=10, hint=1e-15)
    assert r["status"] == Status.PROVED
    r = check_face(e, ["x1"], lo, hi, "hi", top - 1e-12, timeout=10, hint=-1e-12)
    assert r["status"] == Status.REFUTED
    assert Fraction(r["point"][0]) <= Fraction(1, 10)
    assert mpmath.mpf(r["value"]) > top - 1e-12


def test_sqrt_and_division_are_exact():
    x = E.var("x1")
    e = E.sqrt(x) / (x + 1)             # on [1, 4]: sqrt(x)/(x+1) ≤ 1/2, maximal at x = 1
    lo, hi = [Fraction(1)], [Fraction(4)]
    assert check_face(e, ["x1"], lo, hi, "hi", 0.5, timeout=10)["status"] == Status.PROVED
    r = check_face(e, ["x1"], lo, hi, "hi", 0.4999, timeout=10)
    assert r["status"] == Status.REFUTED


# -- the examples' boxes -----------------------------------------------------------------------
@pytest.mark.parametrize("name,k", [("vdp", 40), ("dubins", 6), ("robot", 40)])
def test_sampled_boxes_are_proved(name, k, request):
    system = request.getfixturevalue(name)
    rep = verify(system, sample=k, seed=1, jobs=1)
    assert rep.boxes == k
    assert len(rep.results) == k * 2 * system.dim
    assert rep.all_proved, rep.format(system.state_names)
    assert rep.refuted == 0 and rep.unknown == 0


def test_parallel_matches_serial(robot):
    a = verify(robot, sample=30, seed=3, jobs=1)
    b = verify(robot, sample=30, seed=3, jobs=2)
    assert [(r.cell, r.input, r.dim, r.side, r.status) for r in a.results] == \
           [(r.cell, r.input, r.dim, r.side, r.status) for r in b.results]


def test_inline_run_leaves_no_worker_state(robot):
    # the inline path builds its own worker; only pool processes hold one (set by the initializer)
    verify(robot, sample=2, seed=0, jobs=1)
    assert pool._PROCESS_WORKER is None


@pytest.mark.parametrize("name,face", [("vdp", (1, "hi")), ("vdp", (0, "lo")),
                                       ("dubins", (0, "hi")), ("dubins", (1, "lo")),
                                       ("robot", (1, "hi"))])
def test_shrunk_face_is_refuted_with_a_counterexample(name, face, request):
    system = request.getfixturevalue(name)
    rep = verify(system, sample=5, seed=2, jobs=1, mutation=face)
    assert len(rep.results) == 5
    assert rep.all_refuted, rep.format(system.state_names)
    d, side = face
    for r in rep.results:
        lo, hi = cell_rational_box(system.grid, r.cell)
        p = [Fraction(v) for v in r.point]
        assert all(a <= v <= b for a, v, b in zip(lo, p, hi))          # in the closed cell
        f = mp_value(system.dynamics[r.input][d], system.state_names, p)
        assert (f > r.bound) if side == "hi" else (f < r.bound)        # really outside Φ


def test_unknown_is_a_failure(dubins):
    # a 1 ms budget for degree-8 Taylor queries: z3 gives up, which must not count as proved
    rep = verify(dubins, sample=3, seed=0, jobs=1, timeout=0.001)
    assert rep.unknown > 0
    assert not rep.all_proved
    assert rep.proved + rep.refuted + rep.unknown == len(rep.results)
    assert rep.proved < len(rep.results)
    assert all(r.reason.startswith("z3:") for r in rep.results if r.status == Status.UNKNOWN)
    assert "UNKNOWN" in rep.format(dubins.state_names)


def test_verify_before_run_refuses_on_unknown(dubins, capsys):
    small = dubins.with_eta([1.0])      # few cells, wide boxes
    assert verify_before_run(small, timeout=0.001, jobs=1) is False
    assert "unknown" in capsys.readouterr().out


# -- tightening ---------------------------------------------------------------------------------
def test_tightened_boxes_are_inside_and_certified(vdp):
    pairs = select_pairs(vdp, sample=6, seed=4)
    P_lo, P_hi = phi_for(vdp, pairs)
    S_lo, S_hi = samples_for(vdp, pairs)
    T_lo, T_hi, stats = tighten_pairs(vdp, pairs, P_lo, P_hi, S_lo, S_hi, steps=6, jobs=1)
    assert stats["proofs"] > 0
    assert (T_lo >= P_lo).all() and (T_hi <= P_hi).all()
    assert (T_lo <= S_lo).all() and (T_hi >= S_hi).all()
    assert ((T_hi - T_lo) < (P_hi - P_lo)).any()
    # the tightened boxes pass an independent verification
    rep = verify(vdp, cells=pairs[:, 0], jobs=1,
                 phi_fn=lambda k, ids, lo, hi: _lookup(pairs, T_lo, T_hi, ids))
    assert rep.all_proved


def _lookup(pairs, T_lo, T_hi, ids):
    index = {int(c): j for j, (c, _) in enumerate(pairs)}
    j = [index[int(i)] for i in ids]
    return T_lo[j], T_hi[j]


def test_tightened_phi_override_builds_an_abstraction(robot):
    from satsynth.abstraction import abstract
    ov = tightened_phi(robot, sample=5, seed=0, steps=3, jobs=1)
    a = abstract(robot, phi_override=ov)
    assert ov.stats["cells"] == 5 and ov.stats["pairs"] == 5 * len(robot.inputs)
    assert np.isfinite(a.phi_lo[robot.valid_mask()]).all()


# -- command line -----------------------------------------------------------------------------------
def _run(argv, capsys):
    try:
        code = cli.main(argv)
    except SystemExit as exc:      # argparse's own usage errors exit 2 through SystemExit
        code = exc.code
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("extra", [["--timeout", "0"], ["--timeout", "-3"], ["--timeout", "nan"],
                                   ["--sample", "0"], ["--sample", "-2"], ["--jobs", "-1"],
                                   ["--mutate", "x9:hi"], ["--mutate", "x1:up"],
                                   ["--mutate", "nope"], ["--eta", "0"],
                                   ["--all", "--sample", "3"], ["--seed", "-1"],
                                   ["--show", "-1"]])
def test_bad_options_exit_2(extra, capsys):
    code, out, err = _run(["verify-reach", str(EX / "robot.toml")] + extra, capsys)
    assert code == 2, (extra, out, err)
    assert "Traceback" not in out + err
    assert err.strip()


def test_cli_proves_and_mutation_check_passes(capsys):
    code, out, _ = _run(["verify-reach", str(EX / "robot.toml"), "--sample", "10", "--jobs", "1",
                         "-q"], capsys)
    assert code == 0 and "proved 40, refuted 0, unknown 0" in out
    code, out, _ = _run(["verify-reach", str(EX / "vanderpol.toml"), "--eta", "0.1", "--sample",
                         "4", "--jobs", "1", "-q", "--mutate", "x2:lo"], capsys)
    assert code == 0 and "REFUTED" in out and "counterexample" in out and "PASS" in out


def test_cli_unknown_exits_1(capsys):
    code, out, _ = _run(["verify-reach", str(EX / "dubins.toml"), "--sample", "2", "--jobs", "1",
                         "-q", "--timeout", "0.001"], capsys)
    assert code == 1 and "NOT all boxes proved" in out


def test_verified_phi_is_the_abstractions_phi(vdp):
    from satsynth.abstraction import abstract
    a = abstract(vdp)
    pairs = select_pairs(vdp, sample=50, seed=7)
    P_lo, P_hi = phi_for(vdp, pairs)
    assert np.array_equal(P_lo, a.phi_lo[pairs[:, 0], pairs[:, 1]])
    assert np.array_equal(P_hi, a.phi_hi[pairs[:, 0], pairs[:, 1]])


def test_useful_tightening_is_certified_and_inside(vdp):
    from satsynth.abstraction import abstract
    ov = tightened_phi(vdp, jobs=1, steps=4)
    t = abstract(vdp, phi_override=ov)
    d = abstract(vdp)
    v = vdp.valid_mask()
    assert (t.phi_lo[v] >= d.phi_lo[v]).all() and (t.phi_hi[v] <= d.phi_hi[v]).all()
    changed = np.flatnonzero(((t.phi_lo != d.phi_lo) | (t.phi_hi != d.phi_hi)).any(axis=(1, 2)))
    assert ov.stats["selection"] == "useful"
    if len(changed):   # every shrunk box passes an independent proof
        rep = verify(vdp, cells=changed, jobs=1,
                     phi_fn=lambda k, ids, lo, hi: (t.phi_lo[ids, k], t.phi_hi[ids, k]))
        assert rep.all_proved


@pytest.mark.parametrize("kw", [dict(where="some"), dict(steps=0), dict(timeout=0),
                                dict(sample=0)])
def test_tightening_bad_options(kw, robot):
    with pytest.raises(SpecError):
        tightened_phi(robot, **kw)


def test_spurious_model_is_neither_a_pass_nor_a_refutation():
    # sin(x) - x/2 on [0, 1/10] is maximal at 1/10; with a deliberately loose Taylor model
    # (hint = 1) z3 finds a model of the relaxation that is no real violation
    x = E.var("x1")
    e = E.sin(x) - x / 2
    top = float(mpmath.sin(mpmath.mpf(1) / 10) - mpmath.mpf(1) / 20)
    lo, hi = [Fraction(0)], [Fraction(1, 10)]
    r = check_face(e, ["x1"], lo, hi, "hi", top + 1e-15, timeout=10, hint=1.0, retries=0,
                   split_depth=0)
    assert r["status"] == Status.UNKNOWN and "spurious" in r["reason"]
    r = check_face(e, ["x1"], lo, hi, "hi", top + 1e-15, timeout=10, hint=1.0)
    assert r["status"] == Status.PROVED and r["attempts"] >= 2      # a tighter model settles it
