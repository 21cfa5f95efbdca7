"""The built-in LTL fragment (satsynth.model.automata.ltl): the translator against a direct
evaluation of the formula on ultimately periodic words, exact small automata, and every
construct outside the fragment a SpecError."""
from __future__ import annotations

import random

import pytest
from hypothesis import given, settings, strategies as st

from automata_lasso import accepts, letters, words
from satsynth.errors import SpecError
from satsynth.model.automata import translate
from satsynth.model.automata.ltl import MAX_PAIRS

APS = ["a", "b", "c"]


# ---- formulas as the test's own trees, printed to text and evaluated directly ----

def holds(t, word, i, loop):
    """t at position i of the lasso ``word`` (positions ≥ loop repeat)."""
    kind = t[0]
    if kind == "ap":
        return t[1] in word[i]
    if kind == "const":
        return t[1]
    if kind == "!":
        return not holds(t[1], word, i, loop)
    if kind == "&":
        return holds(t[1], word, i, loop) and holds(t[2], word, i, loop)
    if kind == "|":
        return holds(t[1], word, i, loop) or holds(t[2], word, i, loop)
    if kind == "->":
        return not holds(t[1], word, i, loop) or holds(t[2], word, i, loop)
    future = set(range(i, len(word))) | set(range(loop, len(word)))
    vals = [holds(t[1], word, j, loop) for j in sorted(future)]
    return all(vals) if kind == "G" else any(vals)


def text(t):
    kind = t[0]
    if kind == "ap":
        return t[1]
    if kind == "const":
        return "true" if t[1] else "false"
    if kind in ("!", "G", "F"):
        return f"{kind} ({text(t[1])})"
    return f"({text(t[1])}) {kind} ({text(t[2])})"


def rand_prop(rng, depth=2):
    r = rng.random()
    if depth == 0 or r < 0.4:
        return ("ap", rng.choice(APS)) if rng.random() < 0.9 else ("const", rng.random() < 0.5)
    if r < 0.6:
        return ("!", rand_prop(rng, depth - 1))
    return (rng.choice(["&", "|"]), rand_prop(rng, depth - 1), rand_prop(rng, depth - 1))


def rand_conjunct(rng):
    p = rand_prop(rng)
    kind = rng.choice(["G", "F", "GF", "FG", "seq", "resp", "resp"])
    if kind == "G":
        return ("G", p)
    if kind == "F":
        return ("F", p)
    if kind == "GF":
        return ("G", ("F", p))
    if kind == "FG":
        return ("F", ("G", p))
    if kind == "seq":
        t = ("F", rand_prop(rng))
        for _ in range(rng.randint(1, 2)):
            t = ("F", ("&", rand_prop(rng), t))
        return t
    return ("->", ("G", ("F", p)), ("G", ("F", rand_prop(rng))))


def rand_formula(rng):
    t = rand_conjunct(rng)
    for _ in range(rng.randint(0, 3)):
        t = ("&", t, rand_conjunct(rng))
    return t


def rand_word(rng):
    ls = letters(APS)
    u = [rng.choice(ls) for _ in range(rng.randint(0, 4))]
    v = [rng.choice(ls) for _ in range(rng.randint(1, 4))]
    return u, v


def agree(tree, lassos):
    aut = translate(text(tree))
    for u, v in lassos:
        want = holds(tree, u + v, 0, len(u))
        assert accepts(aut, u, v) == want, (text(tree), u, v)
    return aut


def test_random_formulas_against_direct_evaluation():
    rng = random.Random(20261223)
    for _ in range(300):
        tree = rand_formula(rng)
        agree(tree, [rand_word(rng) for _ in range(40)])


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_hypothesis_formulas_against_direct_evaluation(seed):
    rng = random.Random(seed)
    agree(rand_formula(rng), [rand_word(rng) for _ in range(30)])


def test_many_streett_pairs_exhaustively():
    # three response pairs, a GF group and an FG: the record has 5! orders
    tree = ("&", ("->", ("G", ("F", ("ap", "a"))), ("G", ("F", ("ap", "b")))),
            ("&", ("->", ("G", ("F", ("ap", "b"))), ("G", ("F", ("ap", "c")))),
             ("&", ("->", ("G", ("F", ("ap", "c"))), ("G", ("F", ("!", ("ap", "a"))))),
              ("&", ("G", ("F", ("|", ("ap", "a"), ("ap", "c")))),
               ("F", ("G", ("!", ("&", ("ap", "a"), ("ap", "b")))))))))
    agree(tree, words(APS, 1, 3))


@pytest.mark.parametrize("formula,n,pris", [
    ("GF a", 2, [1, 2]),           # Büchi {1, 2}
    ("GF a & GF b", 3, [1, 2]),    # the patrol: wait a, wait b, both seen
    ("FG a", 2, [0, 1]),
    ("GF a -> GF b", 3, [0, 1, 2]),
    ("G a", 2, [0, 1]),            # start/ok, sink
    ("F a", 2, [0, 1]),
    ("true", 1, [0]),
])
def test_small_automata(formula, n, pris):
    a = translate(formula)
    assert a.n_states == n and sorted(set(a.priority.tolist())) == pris


def test_syntax_variants_and_names():
    a = translate("[]<> a && <>[] !b")
    b = translate("G F a & F G ! b")
    assert a.same_as(b) and a.aps == ("a", "b")
    s = translate("F (goal & F (home & F goal)) & G !wall")
    assert s.aps == ("goal", "home", "wall")
    assert any("F[goal ; home ; goal]:3/3" in x for x in s.names)
    assert "sink (G violated)" in s.names
    t = translate('GF "x y" & G(a -> b) & G(a <-> !c) & GF 1')
    assert t.aps == ("x y", "a", "b", "c")


@pytest.mark.parametrize("formula,words_in", [
    ("X a", "X (next)"), ("a U b", "U (until)"), ("a R b", "R (release)"),
    ("a W b", "W (weak until)"), ("G(a M b)", "M (strong release)"), ("GF a ^ b", "^"),
    ("GF a | GF b", "disjunction"), ("!GF a", "negation"), ("F(G a & b)", "F("),
    ("G(a -> F b)", "inside G only"), ("FG(F a)", "inside FG"), ("a & GF b", "proposition a"),
    ("GF a -> FG b", "implication"), ("GF a <-> GF b", "<->"), ("", "empty"),
    ("GF (a", "not closed"), ("GF a b", "after the formula"), ("G F", "ends too early"),
    ("G a $", "unexpected"), ("F 2", "number 2"), ("GF a &", "ends too early"),
    (" & ".join(f"(GF p{i} -> GF q{i})" for i in range(MAX_PAIRS + 1)), "more than"),
    (" & ".join(f"GF p{i}" for i in range(17)), "more than 16"),
])
def test_outside_the_fragment(formula, words_in):
    with pytest.raises(SpecError) as exc:
        translate(formula)
    assert words_in in str(exc.value) and exc.value.field == "spec.ltl"
    assert "\n" not in str(exc.value)


def test_temporal_refusals_point_to_hoa():
    with pytest.raises(SpecError) as exc:
        translate("a U b")
    assert "give an HOA file instead" in exc.value.fix and "ltl2tgba -D -P" in exc.value.fix


def test_random_text_gives_spec_errors_only():
    rng = random.Random(9)
    toks = ["G", "F", "X", "U", "GF", "FG", "a", "b", "(", ")", "!", "&", "|", "->", "<->",
            "true", "[]", "<>", '"q"', "1", "~", "^"]
    for _ in range(3000):
        try:
            translate(" ".join(rng.choice(toks) for _ in range(rng.randint(1, 10))))
        except SpecError:
            pass
    with pytest.raises(SpecError, match="nested too deeply"):
        translate("(" * 5000 + "G a" + ")" * 5000)
