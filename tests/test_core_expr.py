"""The expression language (SPEC §1): parsing, precedence, folding, derivatives, conditions."""
from __future__ import annotations

from fractions import Fraction as Fr

import mpmath
import numpy as np
import pytest

from satsynth.model import expr as E
from satsynth.model import parse as P
from satsynth.errors import SpecError

N = ["x1", "x2", "u1", "tau"]


def val(text, **env):
    e = P.parse(text, N, "f")
    return E.evaluate(e, {k: float(v) for k, v in env.items()}, E.FloatOps)


@pytest.mark.parametrize("text,expected", [
    # ^ is a power with the precedence of ** (Python's ^ is XOR and binds looser than -)
    ("1 - x1^2", 1 - 3.0 ** 2),            # not (1 - 3)^2 = 4
    ("x1 - x1^2", 3.0 - 9.0),
    ("2*x1^2", 18.0),                      # not (2*3)^2 = 36
    ("-x1^2", -9.0),                       # -(x1^2), like -x1**2
    ("x1^2^2", 81.0),                      # right associative: x1^(2^2)
    ("x1^-1", 1 / 3),
    ("1 - x1**2", -8.0),
    ("x2 + tau*(-x1 + (1 - x1^2)*x2)", 2 + 0.5 * (-3 + (1 - 9) * 2)),
    ("x1/2/2", 0.75),                      # left associative
    ("x1 - 1 - 1", 1.0),
    ("pi", np.pi),
])
def test_precedence(text, expected):
    assert val(text, x1=3, x2=2, tau=0.5) == pytest.approx(expected, rel=1e-15)


def test_vanderpol_example_dynamics_are_the_spec_ones():
    """SPEC §6.2: x2⁺ = x2 + τ(−x1 + (1 − x1²) x2), checked at a point in exact arithmetic."""
    from support import load_example
    s = load_example("vanderpol", [0.25])
    x1, x2 = Fr(3, 2), Fr(-1, 4)
    tau = Fr(1, 10)
    exact = [x1 + tau * x2, x2 + tau * (-x1 + (1 - x1 ** 2) * x2)]
    for i, e in enumerate(s.dynamics[0]):
        got = E.substitute(e, {"x1": x1, "x2": x2})
        assert got.op == "const" and got.value == exact[i]


def test_constants_are_exact_decimals():
    e = P.parse("0.1 + 0.2", [], "f")
    assert e.op == "const" and e.value == Fr(3, 10)


def test_to_text_roundtrip():
    for text in ["x1 + 0.1*x2", "sin(x1)^3 - cos(x2)/(1 + x1^2)", "exp(-x1) * sqrt(x2 + 4)",
                 "x1 if u1 == 0 else x1/u1"]:
        e = P.parse(text, N, "f")
        assert P.parse(E.to_text(e), N, "f") == e


@pytest.mark.parametrize("text", ["x1 +", "x1 ** ", "sin(x1", "3 x1", ")"])
def test_syntax_error(text):
    with pytest.raises(SpecError) as ei:
        P.parse(text, N, "dynamics.x1")
    assert ei.value.field == "dynamics.x1"


@pytest.mark.parametrize("text,what", [
    ("y + 1", "unknown name"), ("x1 ** 0.5", "non-integer power"), ("x1 ^ x2", "non-integer"),
    ("abs(x1)", "not allowed"), ("__import__('os')", "not allowed"), ("x1 % 2", "not allowed"),
    ("x1 // 2", "not allowed"), ("'a'", "not allowed"), ("x1 < 2", "not allowed"),
    ("[x1]", "not allowed"), ("x1.real", "not allowed"), ("lambda: 1", "not allowed"),
    ("sin(x1, x2)", "one argument"),
])
def test_refused(text, what):
    with pytest.raises(SpecError) as ei:
        P.parse(text, N, "dynamics.x2")
    assert ei.value.field == "dynamics.x2"
    assert what in str(ei.value)


def test_division_by_constant_zero():
    with pytest.raises(SpecError, match="division by the constant 0"):
        P.parse("x1 / (1 - 1)", N, "f")
    with pytest.raises(SpecError, match="division by the constant 0"):
        E.substitute(P.parse("x1 / u1", N, "f"), {"u1": 0})


def test_condition_resolved_per_input():
    e = P.parse("x1 + tau*x2 if u1 == 0 else x1 / u1", N, "f")
    a = E.substitute(e, {"u1": 0, "tau": Fr(1, 2)})
    b = E.substitute(e, {"u1": 2, "tau": Fr(1, 2)})
    assert E.evaluate(a, {"x1": 1.0, "x2": 4.0}, E.FloatOps) == 3.0
    assert E.evaluate(b, {"x1": 1.0, "x2": 4.0}, E.FloatOps) == 0.5


def test_state_condition_refused():
    e = P.parse("x1 if x1 > 0 else -x1", N, "f")
    s = E.substitute(e, {})
    with pytest.raises(SpecError, match="condition"):
        E.evaluate(s, {"x1": 1.0}, E.FloatOps)


def test_trace_python_function():
    f = lambda x, u: [x[0] + u[0] * E.cos(x[1]), x[1] ** 2 - x[0] / 4]
    es = P.trace(f, 2, [Fr(1, 2)])
    v = [E.evaluate(e, {"x1": 1.0, "x2": 0.0}, E.FloatOps) for e in es]
    assert v == [1.5, -0.25]
    with pytest.raises(SpecError, match="condition on the state"):
        P.trace(lambda x, u: [x[0] if x[0] > 0 else -x[0]], 1, [])
    with pytest.raises(SpecError, match="not an integer"):
        P.trace(lambda x, u: [x[0] ** 0.5], 1, [])
    with pytest.raises(SpecError, match="components"):
        P.trace(lambda x, u: [x[0], x[0]], 1, [])


DIFF_CASES = ["x1^3 - 2*x1*x2", "sin(x1*x2) + cos(x1)^2", "exp(x1 - x2) / (2 + x1^2)",
              "sqrt(1 + x1^2 + x2^2)", "x1^-2 * x2", "-(x1 - x2)^5"]


@pytest.mark.parametrize("text", DIFF_CASES)
def test_derivative_against_mpmath(text):
    """∂f/∂x1 and ∂f/∂x2 symbolically vs mpmath's numerical derivative at a few points."""
    e = P.parse(text, ["x1", "x2"], "f")
    mpmath.mp.dps = 30
    for (p, q) in [(0.7, -0.3), (1.3, 0.4), (-0.9, 1.1)]:
        f = lambda a, b: _mp_eval(e, {"x1": a, "x2": b})
        for j, name in enumerate(["x1", "x2"]):
            d = E.evaluate(E.diff(e, name), {"x1": p, "x2": q}, E.FloatOps)
            ref = mpmath.diff(f, (mpmath.mpf(p), mpmath.mpf(q)), tuple(int(k == j) for k in range(2)))
            assert float(d) == pytest.approx(float(ref), rel=1e-12, abs=1e-12), (name, p, q)


def _mp_eval(e, env):
    from support import mp_ops
    return E.evaluate(e, env, mp_ops())


@pytest.mark.parametrize("name,V", [("dubins", 0.2), ("dubins-paper", 0.1)])
def test_dubins_example_dynamics_are_the_spec_ones(name, V):
    """SPEC §6.3: x1⁺ = x1 + (V/u)(sin(x3+uτ) − sin x3), x2⁺ = x2 − (V/u)(cos(x3+uτ) − cos x3),
    x3⁺ = x3 + uτ, τ = 1; for u = 0 the limit x1 + Vτ cos x3, x2 + Vτ sin x3."""
    import math
    from support import load_example
    s = load_example(name, [0.5])
    assert [float(u[0]) for u in s.inputs] == [-1, -0.5, 0, 0.5, 1]
    x = np.array([[0.3, 1.7, 0.9], [1.1, 0.2, -2.5]])
    for k, (u,) in enumerate(s.inputs):
        u = float(u)
        got = s.f_float(k, x)
        for row, (x1, x2, x3) in zip(got, x):
            if u == 0:
                exp = [x1 + V * math.cos(x3), x2 + V * math.sin(x3), x3]
            else:
                exp = [x1 + V / u * (math.sin(x3 + u) - math.sin(x3)),
                       x2 - V / u * (math.cos(x3 + u) - math.cos(x3)), x3 + u]
            assert row.tolist() == pytest.approx(exp, abs=1e-14)
    assert s.periodic == ((False, False, True) if name == "dubins" else (False, False, False))
