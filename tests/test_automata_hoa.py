"""The HOA v1 reader and writer (satsynth.model.automata.hoa): exact automata after the SPEC §11
conversion, round trips, language equivalence with the LTL translator, and every refusal a
one-line SpecError."""
from __future__ import annotations

import os

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from automata_lasso import accepts, words
from satsynth.errors import SpecError
from satsynth.model.automata import ParityAutomaton, check_aps, read_hoa, read_hoa_file, \
    translate, write_hoa

DATA = Path(__file__).parent / "data" / "hoa"
EXAMPLES = Path(__file__).parent.parent / "examples"
GOOD = ["robot-patrol", "robot-reach-avoid", "robot-persist", "robot-response",
        "parity-min-even-states", "parity-min-odd-trans", "parity-max-even-states",
        "gen-buchi-trans", "implicit-alias", "all-accept", "none-accept"]


def load(name: str) -> ParityAutomaton:
    return read_hoa_file(DATA / f"{name}.hoa")


def test_state_based_buchi_keeps_its_states():
    a = load("robot-patrol")
    assert a.aps == ("a", "b") and a.init == 0
    assert a.names == ("wait a", "wait b", "patrolled")
    assert a.priority.tolist() == [1, 1, 2]
    assert a.delta.tolist() == [[0, 1, 0, 2], [1, 1, 2, 2], [0, 1, 0, 2]]


def test_max_even_state_based_is_kept_exactly():
    a = load("parity-max-even-states")
    assert a.init == 2 and a.priority.tolist() == [0, 3, 2]
    assert a.delta.tolist() == [[0, 1], [0, 2], [0, 0]]


def test_min_even_becomes_max_even_by_M_minus_pri():
    a = load("parity-min-even-states")
    assert a.n_states == 3 and a.priority.tolist() == [2, 1, 0]


def test_min_odd_on_transitions():
    a = load("parity-min-odd-trans")
    # colours 0, 1, 2 (min odd) → 2 − c (max odd) → + 1 (max even)
    by_name = dict(zip(a.names, a.priority.tolist()))
    assert by_name == {"q0/3": 3, "q0/2": 2, "q0/1": 1}
    assert not accepts(a, [], [{"a"}, {"b"}])
    assert accepts(a, [{"a"}], [{"b"}, set()])
    assert not accepts(a, [], [set()])


def test_transition_marks_move_to_the_target():
    a = load("robot-persist")     # co-Büchi Fin(0) on the !h edge
    assert sorted(a.priority.tolist()) == [0, 1]
    assert a.n_states == 2
    assert accepts(a, [set()], [{"h"}]) and not accepts(a, [], [{"h"}, set()])


def test_missing_edges_go_to_a_rejecting_sink():
    a = load("robot-reach-avoid")
    assert "sink" in a.names
    sink = a.names.index("sink")
    assert a.priority[sink] == 1 and (a.delta[sink] == sink).all()
    assert not accepts(a, [{"b"}, {"c"}], [set()])
    assert accepts(a, [set(), {"b"}], [set()])
    b = load("all-accept")          # t, but state 0 has no edge under !a
    assert b.priority.tolist() == [0, 1] and b.delta.tolist() == [[1, 0], [1, 1]]


def test_t_f_and_generalized_buchi():
    assert load("none-accept").priority.tolist() == [1]
    g = load("gen-buchi-trans")
    assert set(g.priority.tolist()) == {1, 2}
    assert accepts(g, [], [{"a"}, {"b", "c"}]) and not accepts(g, [], [{"a", "b"}])


def test_implicit_labels_and_aliases():
    a = load("implicit-alias")
    assert a.delta.tolist() == [[0, 0, 1, 1], [0, 0, 0, 1]]
    assert a.priority.tolist() == [1, 2]


@pytest.mark.parametrize("name", GOOD)
def test_round_trip(name):
    a = load(name)
    text = write_hoa(a)
    assert "acc-name: parity max even" in text and "state-acc deterministic complete" in text
    b = read_hoa(text)
    assert b.same_as(a) and b.names == a.names
    assert a.to_hoa() == text


def test_round_trip_of_translations():
    for f in ["GF a & GF b & FG c", "(GF a -> GF b) & F(a & F !b) & G(a | b)", "true"]:
        a = translate(f)
        assert read_hoa(a.to_hoa("x")).same_as(a)


@pytest.mark.parametrize("name,formula", [("robot-patrol", "GF a & GF b"),
                                          ("robot-reach-avoid", "F b & G !c"),
                                          ("robot-persist", "FG h"),
                                          ("robot-response", "GF a -> GF b")])
def test_examples_agree_with_the_translator(name, formula):
    hoa = read_hoa_file(EXAMPLES / f"{name}.hoa")
    assert (EXAMPLES / f"{name}.hoa").read_text() == (DATA / f"{name}.hoa").read_text()
    ltl = translate(formula)
    assert set(ltl.aps) == set(hoa.aps)
    for u, v in words(hoa.aps, 2, 3):
        assert accepts(hoa, u, v) == accepts(ltl, u, v), (u, v)


HEAD = 'HOA: v1\nStates: 2\nStart: 0\nAP: 1 "a"\nAcceptance: 1 Inf(0)\n--BODY--\n'
BODY = "State: 0\n[0] 1\n[!0] 0\nState: 1 {0}\n[t] 1\n--END--\n"


@pytest.mark.parametrize("text,words_in", [
    (HEAD.replace("1 Inf(0)", "4 (Fin(0) | Inf(1)) & (Fin(2) | Inf(3))") + BODY,
     "generic Emerson-Lei) is not parity"),
    (HEAD.replace("1 Inf(0)", "2 Fin(0) | Fin(1)") + BODY, "is not parity"),
    (HEAD.replace("Start: 0", "Start: 0\nStart: 1") + BODY, "2 Start"),
    (HEAD.replace("Start: 0", "Start: 0&1") + BODY, "alternation"),
    (HEAD + BODY.replace("[0] 1", "[0] 0&1"), "universal"),
    (HEAD + BODY.replace("[0] 1", "[t] 1"), "overlap"),
    (HEAD + BODY.replace("[0] 1", "[0] 7"), "state 7"),
    (HEAD + BODY.replace("State: 1", "State: 5"), "state 5"),
    (HEAD + BODY.replace("[0] 1", "[0 & ] 1"), "malformed label"),
    (HEAD + BODY.replace("[0] 1", "[3] 1"), "atomic proposition 3"),
    (HEAD + BODY.replace("[0] 1", "[@x] 1"), "alias @x"),
    (HEAD + BODY.replace("{0}", "{4}"), "acceptance set 4"),
    (HEAD.replace("States: 2", "States: 2\nFrobnicate: 3") + BODY, "unknown header"),
    (HEAD.replace("States: 2", "States: x") + BODY, "expected a number of states"),
    (HEAD.replace("HOA: v1", "HOA: v2") + BODY, "version"),
    (HEAD.replace('AP: 1 "a"', "AP: 17" + ' "p"' * 17) + BODY, "more than 16"),
    (HEAD.replace("Inf(0)", "Inf(!0)") + BODY, "Emerson-Lei"),
    (HEAD.replace("Inf(0)", "Inf(3)") + BODY, "uses set 3"),
    (HEAD.replace("Inf(0)", "Inf(0) &") + BODY, "header item ends too early"),
    (HEAD.replace("Inf(0)", "Inf(0) & Bad(1)") + BODY, "malformed acceptance"),
    (HEAD + BODY.replace("--END--\n", ""), "ends too early"),
    (HEAD + BODY + HEAD + BODY, "after --END--"),
    (HEAD + "/* open " + BODY, "never closed"),
    (HEAD.replace("--BODY--\n", "") + BODY, "--BODY--"),
    (HEAD + BODY.replace("State: 0", "State: [0] 0"), "state labels"),
    (HEAD + BODY.replace("[!0] 0", "0"), "mixes"),
    ("automaton", "not an HOA file"),
    ("", "not an HOA file"),
    (HEAD.replace('AP: 1 "a"\n', "") + BODY, "no AP"),
    (HEAD + BODY.replace("[0] 1", "[0] 1 $"), "unexpected character"),
])
def test_refusals_are_one_line_spec_errors(text, words_in):
    with pytest.raises(SpecError) as exc:
        read_hoa(text, "x.hoa")
    msg = str(exc.value)
    assert words_in in msg and "\n" not in msg and msg.startswith("x.hoa")


@pytest.mark.parametrize("name,words_in", [("bad-rabin", "Rabin"),
                                           ("bad-nondeterministic", "nondeterministic"),
                                           ("bad-universal", "universal")])
def test_bad_files(name, words_in):
    with pytest.raises(SpecError) as exc:
        load(name)
    assert words_in in str(exc.value)
    assert "autfilt --deterministic --parity=max-even" in exc.value.fix


def test_file_checks(tmp_path):
    with pytest.raises(SpecError, match="is a directory"):
        read_hoa_file(tmp_path)
    with pytest.raises(SpecError, match="no such file"):
        read_hoa_file(tmp_path / "missing.hoa")
    os.mkfifo(tmp_path / "fifo.hoa")        # said, never opened (it would block)
    with pytest.raises(SpecError, match="is not a regular file"):
        read_hoa_file(tmp_path / "fifo.hoa")
    bad = tmp_path / "latin1.hoa"
    bad.write_bytes(b'HOA: v1\nname: "caf\xe9"\n')
    with pytest.raises(SpecError, match="not UTF-8"):
        read_hoa_file(bad)


def test_check_aps():
    a = load("robot-patrol")
    check_aps(a, {"a", "b", "c"}, "spec.automaton")
    with pytest.raises(SpecError, match="proposition 'b' of the automaton is missing"):
        check_aps(a, {"a"}, "spec.automaton")


def test_unknown_lower_case_headers_are_ignored():
    extra = 'States: 2\ncontrollable-AP: 0\ntool: "spot" "2.11"'
    text = HEAD.replace("States: 2", extra) + BODY
    a = read_hoa(text)
    assert a.priority.tolist() == [1, 2] and np.array_equal(a.delta, [[0, 1], [1, 1]])


# ---- random HOA automata in every convention: the reader against HOA's own semantics ----

def parity_formula(k, kind_max, even):
    """HOA's canonical parity formula (https://adl.github.io/hoaf/), k ≥ 1, as a tree: the
    most significant set outermost (``Inf(2) | (Fin(1) & Inf(0))`` for max even 3)."""
    order = range(k) if kind_max else range(k - 1, -1, -1)   # least significant first
    tree = None
    for i in order:
        atom = ("Inf", i) if (i % 2 == 0) == even else ("Fin", i)
        tree = atom if tree is None else ("|" if atom[0] == "Inf" else "&", atom, tree)
    return tree


def test_parity_formulas_are_hoa_s():
    assert acc_text(parity_formula(3, True, True)) == "(Inf(2)) | ((Fin(1)) & (Inf(0)))"
    assert acc_text(parity_formula(3, False, False)) == "(Fin(0)) & ((Inf(1)) | (Fin(2)))"


def acc_text(t):
    if t[0] in ("t", "f"):
        return t[0]
    if t[0] in ("Inf", "Fin"):
        return f"{t[0]}({t[1]})"
    return f"({acc_text(t[1])}) {t[0]} ({acc_text(t[2])})"


def acc_holds(t, s):
    if t[0] in ("t", "f"):
        return t[0] == "t"
    if t[0] == "Inf":
        return t[1] in s
    if t[0] == "Fin":
        return t[1] not in s
    a, b = acc_holds(t[1], s), acc_holds(t[2], s)
    return a and b if t[0] == "&" else a or b


def random_hoa(rng):
    n, n_aps = rng.randint(1, 4), rng.randint(0, 2)
    kind = rng.choice(["pmaxe", "pmaxo", "pmine", "pmino", "buchi", "cobuchi", "gen", "t", "f"])
    k = rng.randint(1, 4)
    if kind.startswith("p"):
        tree = parity_formula(k, kind[1:4] == "max", kind[4] == "e")
    elif kind == "buchi":
        tree = ("Inf", k - 1)
    elif kind == "cobuchi":
        tree = ("Fin", k - 1)
    elif kind == "gen":
        k = max(k, 2)
        tree = ("Inf", 0)
        for i in range(1, k):
            tree = ("&", tree, ("Inf", i))
    else:
        k = rng.randint(0, 1)
        tree = (kind,)
    on_states = rng.random() < 0.5
    size = 1 << n_aps
    edges = {}
    smarks = {q: frozenset(x for x in range(k) if rng.random() < 0.35) for q in range(n)}
    lines = ["HOA: v1", f"States: {n}", "Start: 0",
             f"AP: {n_aps}" + "".join(f' "p{i}"' for i in range(n_aps)),
             f"Acceptance: {k} {acc_text(tree)}", "--BODY--"]
    for q in range(n):
        lines.append(f"State: {q}" + (" {" + " ".join(map(str, sorted(smarks[q]))) + "}"
                                      if on_states and smarks[q] else ""))
        for v in range(size):
            if rng.random() < 0.1:
                continue                      # a missing edge
            d = rng.randrange(n)
            m = frozenset() if on_states else frozenset(x for x in range(k) if rng.random() < .35)
            edges[q, v] = (d, (smarks[q] if on_states else m))
            lab = "&".join(("" if v >> i & 1 else "!") + str(i) for i in range(n_aps)) or "t"
            acc = " {" + " ".join(map(str, sorted(m))) + "}" if m else ""
            lines.append(f"[{lab}] {d}{acc}")
    lines.append("--END--")
    return "\n".join(lines) + "\n", edges, tree, n_aps


def raw_accepts(edges, tree, u, v):
    """HOA semantics: the marks on the cycle of the run decide; a missing edge rejects."""
    q = 0
    for x in u:
        if (q, x) not in edges:
            return False
        q = edges[q, x][0]
    seen, rounds = {}, []
    while q not in seen:
        seen[q] = len(rounds)
        marks = set()
        for x in v:
            if (q, x) not in edges:
                return False
            q, m = edges[q, x]
            marks |= m
        rounds.append(marks)
    return acc_holds(tree, set().union(*rounds[seen[q]:]))


def test_random_hoa_against_hoa_semantics():
    import random
    rng = random.Random(11)
    for _ in range(400):
        text, edges, tree, n_aps = random_hoa(rng)
        aut = read_hoa(text)
        for _ in range(25):
            u = [rng.randrange(1 << n_aps) for _ in range(rng.randint(0, 3))]
            v = [rng.randrange(1 << n_aps) for _ in range(rng.randint(1, 4))]
            lu = [{f"p{i}" for i in range(n_aps) if x >> i & 1} for x in u]
            lv = [{f"p{i}" for i in range(n_aps) if x >> i & 1} for x in v]
            assert accepts(aut, lu, lv) == raw_accepts(edges, tree, u, v), text
        assert read_hoa(aut.to_hoa()).same_as(aut)


def test_min_odd_with_unmarked_edges():
    # Owl's style for F(a & G b): min odd 2, min(∅) = 2 is even, so unmarked edges reject
    text = ('HOA: v1\nStart: 0\nacc-name: parity min odd 2\nAcceptance: 2 Fin(0) & Inf(1)\n'
            'AP: 2 "a" "b"\n--BODY--\nState: 0\n[0 & !1 | !0] 0\n[0 & 1] 1 {1}\n'
            'State: 1\n[!1] 0 {0}\n[1] 1 {1}\n--END--\n')
    a = read_hoa(text)
    assert not accepts(a, [], [set()]) and accepts(a, [{"a", "b"}], [{"b"}])
    assert not accepts(a, [], [{"a", "b"}, set()])


def test_acceptance_errors_name_the_acceptance_line():
    text = HEAD.replace("1 Inf(0)", "2 Fin(0) | Fin(1)") + BODY
    with pytest.raises(SpecError, match=r"x.hoa, line 5: the acceptance"):
        read_hoa(text, "x.hoa")


def test_mangled_files_give_spec_errors_only():
    import random
    rng = random.Random(5)
    texts = [p.read_text() for p in sorted(DATA.glob("*.hoa"))]
    alpha = list('0123456789&|!()[]{}@"tf: \n/*-Zaz\\') + ["Inf(", "Fin(", "State:", "--END--"]
    for _ in range(1500):
        t = rng.choice(texts)
        for _ in range(rng.randint(1, 3)):
            k, op = rng.randrange(len(t) + 1), rng.random()
            if op < 0.33:
                t = t[:k] + t[k + rng.randint(1, 5):]
            else:
                t = t[:k] + rng.choice(alpha) + t[k + (op > 0.66):]
        try:
            read_hoa(t)
        except SpecError:
            pass
    deep = HEAD + BODY.replace("[0] 1", "[" + "(" * 5000 + "0" + ")" * 5000 + "] 1")
    with pytest.raises(SpecError, match="nested too deeply"):
        read_hoa(deep)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 6), st.integers(0, 3), st.integers(0, 2**32 - 1))
def test_write_read_round_trip_of_random_automata(n, n_aps, seed):
    rng = np.random.default_rng(seed)
    aps = tuple(["a", 'b "q"', "c\\d", "e"][:n_aps])
    names = tuple(f'state "{k}" \\ {rng.integers(9)}' for k in range(n))
    a = ParityAutomaton(aps, int(rng.integers(n)), rng.integers(0, n, (n, 1 << n_aps)),
                        rng.integers(0, 6, n), names)
    b = read_hoa(write_hoa(a))
    assert b.same_as(a) and b.names == a.names and b.aps == a.aps
