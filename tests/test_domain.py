"""Issue 10 §1: dynamics must be defined where they are used (SPEC §3, "f must be defined on
the whole working region"), in the abstraction and in the z3 proofs; overflow is bad input;
powers are computed by squaring and capped at parse time."""
from __future__ import annotations

import time
from fractions import Fraction as Fr

import numpy as np
import pytest

from satsynth.abstraction import abstract
from satsynth.cli import main
from satsynth.errors import SpecError
from satsynth.model import interval as I
from satsynth.model.parse import parse
from satsynth.model.system import make_system
from satsynth.verify.prove import Status, check_face
from satsynth.verify.reach import verify

from support import run_cli


def system(x1, region=((0, 0), (2, 2)), eta=0.2, x2="x2", target=((1.5, 1.5), (2, 2)), **kw):
    dyn = x1 if callable(x1) else [x1, x2]
    return make_system(region=region, eta=eta, inputs=[[]], noise=([-0.1, -0.1], [0.1, 0.1]),
                       target=target, dynamics=dyn, **kw)


def toml(tmp_path, x1, lo="[0, 0]", hi="[2, 2]", target_lo="[1.5, 1.5]", x2="x2", name="d"):
    p = tmp_path / f"{name}.toml"
    p.write_text(f'name = "{name}"\n[region]\nlo = {lo}\nhi = {hi}\n[grid]\neta = 0.2\n'
                 '[inputs]\nvalues = [[]]\n[noise]\nlo = [-0.1, -0.1]\nhi = [0.1, 0.1]\n'
                 f'[target]\nlo = {target_lo}\nhi = {hi}\n[dynamics]\nx1 = "{x1}"\nx2 = "{x2}"\n')
    return p


# -- the failing case of the issue ---------------------------------------------------------------
def test_sqrt_undefined_everywhere_is_refused(tmp_path, capsys):
    """x1 + sqrt(x2 - 5) on x2 ∈ [0, 2]: defined nowhere. It ran with exit 0 and W̄ = 100 %."""
    p = toml(tmp_path, "x1 + sqrt(x2 - 5)")
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert rc == 2, err
    assert err.startswith("satsynth: error: dynamics.x1: ") and len(err.splitlines()) == 1
    assert "sqrt((x2 - 5))" in err and "cell 0 ([0, 0.2] × [0, 0.2])" in err
    assert "the (only) input" in err and "must be ≥ 0" in err
    assert not (tmp_path / "o").exists()


def test_sqrt_undefined_verify_reach_cli(tmp_path, capsys):
    """verify-reach printed "all boxes proved" (and leaked an All-NaN warning)."""
    p = toml(tmp_path, "x1 + sqrt(x2 - 5)")
    rc, out, err = run_cli(capsys, ["verify-reach", str(p), "--sample", "3", "--jobs", "1"])
    assert rc == 2 and "dynamics.x1" in err and "all boxes proved" not in out


def test_z3_refutes_a_box_where_f_is_undefined():
    """The proof of a face of sqrt(x2 - 5) was vacuous (y² = a has no solution for a < 0)."""
    e = parse("x1 + sqrt(x2 - 5)", ["x1", "x2"], "f")
    r = check_face(e, ["x1", "x2"], [Fr(0), Fr(0)], [Fr(1, 5), Fr(1, 5)], "hi", 1.0, 10)
    assert r["status"] == Status.REFUTED
    assert r["value"].startswith("undefined") and "sqrt of" in r["value"]
    x2 = Fr(r["point"][1])
    assert 0 <= x2 <= Fr(1, 5)                       # a point of the box, where x2 - 5 < 0


@pytest.mark.parametrize("text,lo,hi,side,bound,status", [
    # part of the box is outside the domain: refuted, at a point where f is undefined
    ("x1 + sin(sqrt(x2 - 1))", [0, 0], [Fr(1, 5), 2], "hi", 2.0, Status.REFUTED),
    ("x1 + 1/(x2 - 1)", [0, 0], [Fr(1, 5), 2], "hi", 1e9, Status.REFUTED),
    ("x1 + x2**-2", [0, -1], [Fr(1, 5), 1], "lo", -1e9, Status.REFUTED),
    ("x1 + 1/sin(x2)", [0, 0], [Fr(1, 5), 2], "lo", -1e9, Status.REFUTED),
    # defined on the whole box: the domain conditions do not stop a true face from a proof
    ("x1 + sin(sqrt(x2 - 1))", [0, 1], [Fr(1, 5), 2], "hi", 2.0, Status.PROVED),
    ("x1 + 1/(x2 - 1)", [0, 2], [Fr(1, 5), 3], "hi", 1.25, Status.PROVED),
    ("x1 + sqrt(x2)", [0, 0], [Fr(1, 5), 1], "lo", 0.0, Status.PROVED),
])
def test_z3_domain_conditions(text, lo, hi, side, bound, status):
    e = parse(text, ["x1", "x2"], "f")
    r = check_face(e, ["x1", "x2"], [Fr(v) for v in lo], [Fr(v) for v in hi], side, bound, 10)
    assert r["status"] == status, r
    if status == Status.REFUTED:
        assert r["value"].startswith("undefined")


def test_verify_api_refutes_undefined_boxes():
    """verify() itself (no domain check in front of it) refutes every box where f is undefined."""
    s = system("x1 + sqrt(x2 - 5)")
    rep = verify(s, sample=4, jobs=1)
    assert not rep.all_proved and rep.refuted > 0
    assert all(r.status == Status.REFUTED for r in rep.results if r.dim == 0)


# -- what the abstraction refuses -------------------------------------------------------------------
@pytest.mark.parametrize("x1,lo,hi,words", [
    ("x1 + 1/(x2 - 1)", "[0, 0]", "[2, 2]", ["denominator of (1 / (x2 - 1))", "cell 40",
                                              "it is 0 at (x1 = 0.0, x2 = 1.0)"]),
    ("x1 + 1/(x2 - 0.1)", "[0, 0.1]", "[2, 2]", ["denominator", "cell 0", "x2 = 0.1)"]),
    ("x1 + x2**-2", "[0, -1]", "[2, 2]", ["base of (x2 ** -2)", "x2 = 0.0"]),
    ("x1 + sqrt(x2 - 1)", "[0, 0]", "[2, 2]", ["argument of sqrt((x2 - 1))", "cell 0"]),
    ("x1 + sqrt(sqrt(x2) - 1)", "[0, 0]", "[2, 2]", ["argument of sqrt((sqrt(x2) - 1))"]),
])
def test_undefined_on_some_cells(tmp_path, capsys, x1, lo, hi, words):
    p = toml(tmp_path, x1, lo=lo, hi=hi)
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert rc == 2 and err.startswith("satsynth: error: dynamics.x1: "), err
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize("x1,words", [
    ("1e308*1e308*x1", ["is not finite", "overflows"]),
    ("x1 + exp(1000*x2)", ["is not finite", "[3.77302e+260, inf]"]),
])
def test_overflow_is_bad_input(tmp_path, capsys, x1, words):
    """1e308*1e308*x1 was an internal error (OverflowError converting the constant)."""
    p = toml(tmp_path, x1)
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert rc == 2 and "dynamics.x1" in err and "internal error" not in err, err
    for w in words:
        assert w in err


@pytest.mark.parametrize("x1,x2,region", [
    # the argument touches 0 exactly on the region's boundary: decided by exact values at the
    # monotone extreme (rounded intervals alone cannot: 0.1 is not a double)
    ("x1 + sqrt(x2 - 0.1)", "x2", ((0, 0.1), (2, 2))),
    ("x1 + 0.01*sqrt(0.01 - x2^2)", "x2", ((0, -0.1), (2, 0.1))),
    # non-monotone on a cell, 0 inside it: decided after bisection
    ("x1 + 0.1*sqrt(x1^2 - 2*x1 + 1)", "x2", ((0, 0), (2, 2))),
    ("x1 + 0.1/(x2 - 0.1)", "x2", ((0, 0.2), (2, 2))),
    ("x1 + 0.1*x2**-3", "x2", ((0, 0.5), (2, 2))),
    ("x1 + 0.01*sqrt(sin(x2))", "x2", ((0, 0), (2, "pi"))),
])
def test_defined_on_the_region_is_accepted(x1, x2, region):
    """The domain check is exact where it must be: no false refusal, and Φ finite everywhere."""
    tgt = ((1.5, region[0][1]), (2, region[1][1]))
    s = system(x1, x2=x2, region=region, target=tgt,
               eta=[0.2, Fr(1, 10) if region[1][1] != "pi" else 0.2])
    a = abstract(s)
    v = a.valid
    assert np.isfinite(a.phi_lo[v]).all() and np.isfinite(a.phi_hi[v]).all()


def test_python_api_refuses_too():
    with pytest.raises(SpecError) as ei:
        abstract(system("x1 + sqrt(x2 - 5)"))
    assert ei.value.field == "dynamics.x1" and "sqrt" in ei.value.problem


def test_obstacle_cells_need_no_domain():
    """A removed cell is the sink: f need not be defined there (the working region is the
    region minus the obstacles)."""
    s = system("x1 + 0.1/(x2 - 1)", obstacles=[((0, 0.8), (2, 1.2))])
    a = abstract(s)
    assert np.isfinite(a.phi_hi[a.valid]).all()


def test_partial_operations_listed_innermost_first():
    from satsynth.abstraction.domain import partial_operations
    e = parse("sqrt(1/x1 + x2**-2)", ["x1", "x2"], "f")
    assert [k for _, k, _ in partial_operations(e)] in (["div", "pow", "sqrt"],
                                                        ["pow", "div", "sqrt"])


# -- bounded compute: powers --------------------------------------------------------------------------
def test_huge_power_refused_at_parse_time(tmp_path, capsys):
    """x2**100000000 hung: the interval power multiplied once per unit of the exponent."""
    p = toml(tmp_path, "x1 + x2**100000000")
    t = time.process_time()
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o")])
    assert rc == 2 and "dynamics.x1" in err and "exponent 100000000" in err
    assert time.process_time() - t < 5


@pytest.mark.parametrize("text,what", [
    ("x1**(2**7)", "exponent 128"), ("9**9**9*x1", "exponent 387420489"),
    ("((1e308**100)**100)**100*x1", "bits"), ("(" * 300 + "x1" + ")" * 300, "dynamics.x1"),
    ("-" * 20000 + "x1", "characters"), ("x1+" * 3000 + "x1", "dynamics.x1"),
])
def test_expression_caps(text, what):
    with pytest.raises(SpecError) as ei:
        parse(text, ["x1"], "dynamics.x1")
    assert ei.value.field == "dynamics.x1" and what in str(ei.value)


def test_node_cap_on_traced_dynamics():
    def balanced(xs):
        return xs[0] if len(xs) == 1 else balanced(xs[:len(xs) // 2]) + balanced(xs[len(xs) // 2:])

    with pytest.raises(SpecError, match="subexpressions") as ei:
        system(lambda x, u: [balanced([x[0] * (i + 1) for i in range(4000)]), x[1]])
    assert ei.value.field == "dynamics.x1"


def test_traced_power_capped():
    from satsynth.model.expr import var
    with pytest.raises(SpecError, match="exponent 1000"):
        var("x1") ** 1000


@pytest.mark.parametrize("k", [17, 37, 64, 99, 100])
def test_power_by_squaring_encloses(k):
    """Above POW_LINEAR_MAX the power is computed by squaring: still an enclosure of the exact
    rational power at every point (checked at the ends and a middle point)."""
    lo, hi = 0.9, 1.1
    p = I.iv_pow(I.Interval(np.array([lo, -hi, -hi]), np.array([hi, -lo, lo])), k)
    for j, pts in enumerate(([lo, 1.0, hi], [-hi, -1.0, -lo], [-hi, 0.0, lo])):
        for x in pts:
            exact = Fr(x) ** k
            assert Fr(float(p.lo[j])) <= exact <= Fr(float(p.hi[j])), (k, j, x)


def test_power_by_squaring_is_fast():
    t = time.process_time()
    p = I.iv_pow(I.Interval(np.array([0.5, 1.0, -1.0]), np.array([1.5, 1.0, 1.0])), 10 ** 8 + 1)
    assert time.process_time() - t < 1
    assert p.lo.tolist() == [0.0, 1.0, -1.0] and p.hi[1:].tolist() == [1.0, 1.0]
    assert p.hi[0] == np.inf


def test_small_powers_unchanged():
    """Up to POW_LINEAR_MAX the result is the old k−1 multiplications bit for bit (digests of
    valid runs stay the same)."""
    x = I.Interval(np.array([0.3, -0.7]), np.array([0.7, 0.2]))
    for k in range(2, I.POW_LINEAR_MAX + 1):
        m_lo, m_hi = np.array([0.3, 0.0]), np.array([0.7, 0.7])
        lo, hi = m_lo, m_hi
        for _ in range(k - 1):
            lo = I._mul_bounds(lo, m_lo)[0]
            hi = I._mul_bounds(hi, m_hi)[1]
        got = I._pow_nonneg(m_lo, m_hi, k)
        assert np.array_equal(got[0], np.maximum(lo, 0.0)) and np.array_equal(got[1], hi)
    assert I.iv_pow(x, 2).lo[1] == 0.0 and I.iv_pow(x, 2).hi[1] >= 0.49


def test_huge_constant_enclosed_not_overflowing():
    lo, hi = I.fraction_bounds(Fr(10) ** 400)
    assert lo == np.finfo(float).max and hi == np.inf
    lo, hi = I.fraction_bounds(-Fr(10) ** 400)
    assert lo == -np.inf and hi == -np.finfo(float).max
    assert I.fraction_bounds(Fr(1, 10 ** 400)) == (0.0, 5e-324)
