"""Φ soundness (SPEC §3): Φ(box, u) ⊇ f(box, u), checked on dense samples of f evaluated in
high precision (mpmath, 200 bits; a float evaluation could itself fall an ulp outside an exact
enclosure), for random boxes of the examples' dynamics and for random expressions."""
from __future__ import annotations

import math
from types import SimpleNamespace

import mpmath
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings, strategies as st

from satsynth.model import expr as E
from satsynth.model import parse as P
from satsynth.abstraction import METHODS, phi

from support import load_example, mp_ops

MP = mp_ops()


def samples(lo, hi, rng, k=5, extra=16):
    """A k^n lattice over [lo, hi] (corners and faces included) plus random interior points."""
    n = len(lo)
    axes = [np.linspace(lo[d], hi[d], k) for d in range(n)]
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, n)
    rnd = lo + (hi - lo) * rng.random((extra, n))
    pts = np.concatenate([mesh, rnd])
    return np.clip(pts, lo, hi)    # linspace may round a hair outside


def check_phi(system, k, lo, hi, rng, methods=METHODS):
    p_lo, p_hi = phi(system, k, lo[None, :], hi[None, :], methods)
    p_lo, p_hi = p_lo[0], p_hi[0]
    names = system.state_names
    mpmath.mp.prec = 160
    checked = 0
    for pt in samples(lo, hi, rng):
        env = {x: mpmath.mpf(float(v)) for x, v in zip(names, pt)}
        for i, e in enumerate(system.dynamics[k]):
            try:
                v = E.evaluate(e, env, MP)
            except (ZeroDivisionError, ValueError):
                continue                   # f undefined at this point
            if isinstance(v, mpmath.mpc):
                continue
            assert mpmath.mpf(float(p_lo[i])) <= v <= mpmath.mpf(float(p_hi[i])), (
                f"f{i + 1}{tuple(pt)} = {mpmath.nstr(v, 20)} outside Φ = "
                f"[{p_lo[i]!r}, {p_hi[i]!r}] on box {lo}..{hi} (input {k})")
            checked += 1
    return p_lo, p_hi, checked


def boxes(n, centre, width):
    return st.tuples(
        st.lists(st.floats(-centre, centre), min_size=n, max_size=n),
        st.lists(st.floats(1e-7, width), min_size=n, max_size=n))


FAST = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

VDP = load_example("vanderpol", [0.25])
DUBINS = load_example("dubins", [0.2])
ROBOT = load_example("robot", [0.1])


@FAST
@given(boxes(2, 5.0, 0.5), st.integers(0, 2 ** 32 - 1))
def test_phi_vanderpol(box, seed):
    c, w = np.array(box[0]), np.array(box[1])
    check_phi(VDP, 0, c, c + w, np.random.default_rng(seed))


@FAST
@given(boxes(3, 3.2, 0.3), st.integers(0, 4), st.integers(0, 2 ** 32 - 1))
def test_phi_dubins(box, k, seed):
    c, w = np.array(box[0]), np.array(box[1])
    check_phi(DUBINS, k, c, c + w, np.random.default_rng(seed))


@FAST
@given(boxes(2, 2.0, 0.2), st.integers(0, 4), st.integers(0, 2 ** 32 - 1))
def test_phi_robot(box, k, seed):
    c, w = np.array(box[0]), np.array(box[1])
    p_lo, p_hi, _ = check_phi(ROBOT, k, c, c + w, np.random.default_rng(seed))
    u = [float(v) for v in ROBOT.inputs[k]]
    # x + u is monotone: Φ must be the exact image rounded outward by at most one ulp
    for d in range(2):
        assert p_lo[d] <= c[d] + u[d] <= p_hi[d] and p_lo[d] <= (c + w)[d] + u[d] <= p_hi[d]
        assert p_hi[d] - p_lo[d] <= w[d] + 4 * np.spacing(abs(c[d]) + abs(u[d]) + w[d])


def test_phi_each_method_sound_on_real_cells():
    """Each method alone is sound too (not just their intersection), on the cells of the
    examples' grids; and the intersection is no wider than any single method."""
    rng = np.random.default_rng(7)
    for s in (VDP, DUBINS):
        g = s.grid
        ids = rng.choice(np.flatnonzero(s.valid_mask()), 2, replace=False)
        lo, hi = g.cell_box(ids)
        for k in range(len(s.inputs)):
            for j in range(len(ids)):
                widths = []
                for m in (("natural",), ("centred",), ("monotone",), METHODS):
                    p_lo, p_hi, n = check_phi(s, k, lo[j], hi[j], rng, m)
                    assert n > 0
                    widths.append(p_hi - p_lo)
                assert (widths[-1] <= np.min(widths[:-1], axis=0)).all()


# -- random expressions ---------------------------------------------------------------------
LEAVES = st.one_of(st.sampled_from([E.var("x1"), E.var("x2")]),
                   st.fractions(-3, 3, max_denominator=10).map(E.const))


def _or_first(build, first):
    try:                  # the smart constructors refuse 1/0, 0^-1, sqrt(-1): keep the child
        return build()
    except Exception:
        return first


def _tree(children):
    unary = st.tuples(st.sampled_from(["sin", "cos", "exp", "sqrt", "neg"]), children).map(
        lambda t: _or_first(lambda: E.neg(t[1]) if t[0] == "neg" else E.func(t[0], t[1]), t[1]))
    binary = st.tuples(st.sampled_from(["add", "sub", "mul", "div"]), children, children).map(
        lambda t: _or_first(lambda: {"add": E.add, "sub": E.sub, "mul": E.mul,
                                     "div": E.div}[t[0]](t[1], t[2]), t[1]))
    power = st.tuples(children, st.integers(-3, 4)).map(
        lambda t: _or_first(lambda: E.power(t[0], t[1]), t[0]))
    return st.one_of(unary, binary, power)


def _safe(e):
    """Keep exp from overflowing to meaningless infinities: bound nesting of exp."""
    return sum(1 for n in E.postorder(e) if n.op == "exp") <= 2


EXPRS = st.recursive(LEAVES, _tree, max_leaves=8).filter(_safe)


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.filter_too_much])
@given(EXPRS, EXPRS, boxes(2, 2.0, 0.6), st.integers(0, 2 ** 32 - 1))
def test_phi_random_expressions(e1, e2, box, seed):
    sys = SimpleNamespace(state_names=["x1", "x2"], dynamics=[(e1, e2)])
    c, w = np.array(box[0]), np.array(box[1])
    check_phi(sys, 0, c, c + w, np.random.default_rng(seed))


@pytest.mark.parametrize("text,lo,hi", [
    ("sqrt(x1)", [-1.0, 0.0], [1.0, 1.0]),            # defined on part of the box only
    ("1/(x1 - 0.5)", [0.0, 0.0], [1.0, 1.0]),         # a pole inside the box
    ("x1^-2", [-1.0, 0.0], [1.0, 1.0]),
    ("sin(x1)/x1 + x2", [1e-9, 0.0], [1e-3, 1.0]),
    ("exp(exp(x1))", [2.0, 0.0], [6.0, 1.0]),           # overflow
    ("x2^-1", [0.0, 5e-324], [0.5, 0.5]),               # 1/x2 up to 2e323 > max float
    ("cos(x1*x2)^3 - sin(x1 + x2)^2", [-40.0, 3.0], [-39.0, 3.5]),
])
def test_phi_hard_cases(text, lo, hi):
    e = P.parse(text, ["x1", "x2"], "f")
    sys = SimpleNamespace(state_names=["x1", "x2"], dynamics=[(e, E.var("x2"))])
    p_lo, p_hi, _ = check_phi(sys, 0, np.array(lo), np.array(hi), np.random.default_rng(0))
    assert not np.isnan(p_lo).any() and not np.isnan(p_hi).any()


# -- the fast Φ against the straightforward one ---------------------------------------------
def _reference_phi(system, k, lo, hi, methods=METHODS):
    """Φ as first written (commit f164137): every method on every box, per box, nothing
    shared or skipped. The fast :func:`phi` (shared subexpressions, broadcast axes, the
    centred form skipped on face boxes that are points) must give the same values."""
    from satsynth.model.interval import Interval, IntervalOps, iv_add, iv_mul, iv_sub
    names = system.state_names
    fs = system.dynamics[k]
    n, M = len(names), lo.shape[0]

    def env_of(a, b):
        return {x: Interval(a[:, j], b[:, j]) for j, x in enumerate(names)}

    def ev(e, env):
        return E.evaluate(e, env, IntervalOps)

    X = env_of(lo, hi)
    out_lo, out_hi = np.full((M, n), -np.inf), np.full((M, n), np.inf)
    jac_exprs = [[E.diff(f, x) for x in names] for f in fs]

    def centred(i, env, box_lo, box_hi, jrow):
        cc = np.clip(box_lo + (box_hi - box_lo) / 2, box_lo, box_hi)
        val = ev(fs[i], env_of(cc, cc))
        for j in range(n):
            if jac_exprs[i][j].op == "const" and jac_exprs[i][j].value == 0:
                continue
            val = iv_add(val, iv_mul(jrow[j], iv_sub(env[names[j]], Interval(cc[:, j]))))
        return val

    jac = [[ev(jac_exprs[i][j], X) for j in range(n)] for i in range(n)]
    for i in range(n):
        cands = []
        if "natural" in methods:
            cands.append(("both", ev(fs[i], X)))
        if "centred" in methods:
            cands.append(("both", centred(i, X, lo, hi, jac[i])))
        if "monotone" in methods:
            inc = np.stack([np.broadcast_to(jac[i][j].lo >= 0, (M,)) for j in range(n)], 1)
            dec = np.stack([np.broadcast_to(jac[i][j].hi <= 0, (M,)) for j in range(n)], 1)
            for side in ("lo", "hi"):
                f0, f1 = (lo, hi) if side == "lo" else (hi, lo)
                a = np.where(inc, f0, np.where(dec, f1, lo))
                b = np.where(inc, f0, np.where(dec, f1, hi))
                env = env_of(a, b)
                cands.append((side, ev(fs[i], env)))
                if "centred" in methods:
                    jr = [ev(jac_exprs[i][j], env) for j in range(n)]
                    cands.append((side, centred(i, env, a, b, jr)))
        for side, iv in cands:
            if side in ("both", "lo"):
                out_lo[:, i] = np.fmax(out_lo[:, i], np.broadcast_to(iv.lo, (M,)))
            if side in ("both", "hi"):
                out_hi[:, i] = np.fmin(out_hi[:, i], np.broadcast_to(iv.hi, (M,)))
    return (np.nan_to_num(out_lo, nan=-np.inf, posinf=np.inf, neginf=-np.inf),
            np.nan_to_num(out_hi, nan=np.inf, posinf=np.inf, neginf=-np.inf))


def _same_phi(system, k, lo, hi, methods=METHODS):
    got = phi(system, k, lo, hi, methods)
    ref = _reference_phi(system, k, lo, hi, methods)
    assert np.array_equal(got[0], ref[0]) and np.array_equal(got[1], ref[1]), (
        np.flatnonzero((got[0] != ref[0]).any(1) | (got[1] != ref[1]).any(1))[:5])


@pytest.mark.parametrize("name,eta", [("vanderpol", [0.1]), ("dubins", [0.25]),
                                      ("dubins-paper", [0.25]), ("robot", [0.1])])
def test_phi_equals_reference_on_cells(name, eta):
    """All cells of the examples (the Jacobian's sign fixed on most, changing on some, so the
    centred form on face boxes runs on a subset), every input, each method subset."""
    s = load_example(name, eta)
    lo, hi = s.grid.cell_box(np.flatnonzero(s.valid_mask()))
    for k in range(len(s.inputs)):
        for m in (METHODS, ("natural", "monotone"), ("centred", "monotone")):
            _same_phi(s, k, lo, hi, m)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.filter_too_much])
@given(EXPRS, EXPRS, st.floats(1e-3, 0.5), st.integers(0, 2 ** 32 - 1))
def test_phi_equals_reference_random(e1, e2, width, seed):
    sys = SimpleNamespace(state_names=["x1", "x2"], dynamics=[(e1, e2)])
    rng = np.random.default_rng(seed)
    lo = rng.uniform(-2, 2, (64, 2))
    hi = lo + width * rng.uniform(0.1, 1, (64, 2))
    with np.errstate(all="ignore"):
        _same_phi(sys, 0, lo, hi)


# -- issue 19 D1: a constant or one-variable component meeting a vectorised one ---------------
@pytest.mark.parametrize("dyn", [
    ("sin(exp(x1))", "x2"),                       # the report: one-variable f1 beside x2
    ("1.5", "x1 * x2"),                           # a constant component
    ("x2 * 0 + sin(x1)", "x2"),                   # a Jacobian entry that is not a literal 0
    ("exp(x1) - x1 ** 3", "x1 + 0.1 * x2"),
    ("sin(exp(x1))", "x2", "x3 * cos(x1)"),       # 3-D
    ("0.25", "x2 + x3 ** 2", "sin(exp(x2))"),
])
def test_phi_slab_with_few_variable_components(dyn):
    """Φ of a grid slab (variables on broadcast axes, as the abstraction evaluates it) equals
    Φ box by box; a component of fewer variables than its neighbours' broadcast shape crashed
    with a broadcast ValueError (issue 19 D1)."""
    from satsynth.abstraction.index_boxes import slab_vars
    from satsynth.abstraction.phi import phi_vars
    from satsynth.model.system import make_system
    n = len(dyn)
    s = make_system(region=([0] * n, [2] * n), eta=0.1 if n == 2 else 0.25, inputs=[[]],
                    noise=([-0.01] * n, [0.01] * n), target=([0] * n, [1] * n),
                    dynamics=list(dyn))
    g = s.grid
    lo, hi = slab_vars(g, 0, g.n[-1])
    with np.errstate(all="ignore"):
        p_lo, p_hi = phi_vars(s.dynamics[0], s.state_names, lo, hi)
        shape = tuple(reversed(g.n))
        got_lo = np.stack([np.broadcast_to(v, shape).reshape(-1) for v in p_lo], 1)
        got_hi = np.stack([np.broadcast_to(v, shape).reshape(-1) for v in p_hi], 1)
        blo, bhi = g.cell_box(np.arange(g.size))
        ref = _reference_phi(s, 0, blo, bhi)
    assert np.array_equal(got_lo, ref[0]) and np.array_equal(got_hi, ref[1])


def test_run_one_variable_component_2d(tmp_path):
    """``x1 = sin(exp(x1))``, ``x2 = x2`` on [0, 2]² runs (it was an internal error)."""
    from satsynth.cli.main import main
    spec = tmp_path / "d1.toml"
    spec.write_text('name = "d1"\n[region]\nlo = [0, 0]\nhi = [2, 2]\n[grid]\neta = 0.1\n'
                    '[inputs]\nvalues = [[]]\n[noise]\nlo = [-0.01, -0.01]\nhi = [0.01, 0.01]\n'
                    '[target]\nlo = [0, 0]\nhi = [1, 1]\n'
                    '[dynamics]\nx1 = "sin(exp(x1))"\nx2 = "x2"\n')
    assert main(["run", str(spec), "--out", str(tmp_path / "r"), "-q"]) == 0
