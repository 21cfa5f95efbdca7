"""Storm checks product runs (issue 22 for SPEC §11; docs/checking.md, "Checking with Storm"):
robot-patrol, robot-reach-avoid (η = 0.1) and parity-three certified by ``check --storm``; the
issue's mutants — a flipped input, W̲_product grown by one state, a swapped or changed priority — refused by
Storm and by the end-component check alike; a DRN export read back by stormpy."""
from __future__ import annotations

import json

import numpy as np
import pytest

from satsynth.model.automata.parity import ParityAutomaton
from satsynth.synthesis.explicit_product import closed_loop_product, parity_ltl
from satsynth.synthesis.product_run import labels_of
from satsynth.verify.end_components import check_product_controller

from support import EXAMPLES, example_run, one_error, run_cli

stormpy = pytest.importorskip("stormpy")
from satsynth.verify import storm  # noqa: E402

PRODUCT = ("robot-patrol", "robot-reach-avoid", "parity-three")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("storm-product")
    from satsynth.cli import main
    for name in PRODUCT:
        assert main(["run", str(EXAMPLES / f"{name}.toml"), "--out", str(d / name), "-q"]) == 0
    return d


def parts(name):
    """(abstraction, automaton, valuation masks, W̲_product, input_product) of a product run."""
    s, r = example_run(name, eta=None)
    a, aut = r.abstraction, r.automaton
    masks = labels_of(a, s.omega).valuation_masks(aut.aps)
    return (a, aut, masks, np.asarray(r.product_sets["w_under_product"], bool),
            np.asarray(r.controller.input_product, np.int64))


def storm_fails(a, aut, masks, w, inp, losing=None):
    """The properties Storm refutes on the product closed loop of (W̲_product, input_product);
    with ``losing`` (the end-component check's count), the parity property fails on exactly
    that many product states."""
    m = closed_loop_product(a, aut, masks, w, inp)
    vs = storm.check_product_closed_loop(m)
    if losing is not None:
        assert vs[-1].failing == losing, (vs[-1].failing, losing)
    return [v.property for v in vs if v.status == storm.FAILS]


@pytest.mark.parametrize("name", PRODUCT)
def test_product_runs_are_certified_by_storm(name, runs, capsys):
    extra = ["--storm-exact"] if name != "robot-patrol" else []
    rc, out, err = run_cli(capsys, ["check", str(EXAMPLES / f"{name}.toml"), "--run",
                                    str(runs / name), "--storm", "--json", *extra])
    rep = json.loads(out)
    assert rc == 0 and rep["verdict"] == "certified", out
    props = [p["property"] for p in rep["properties"]]
    a, aut, masks, w, inp = parts(name)
    want = ['Pmin>=1 [G !"sink"]', 'Pmin>=1 [G !"leaveW"]', f"Pmin>=1 [{parity_ltl(aut)}]"]
    assert props == want + [p + " (Rational)" for p in want] * bool(extra)
    assert all(p["states"] == int(w.sum()) and p["failing"] == 0 for p in rep["properties"])
    assert rep["stats"]["product_states"] == int(w.sum())
    assert check_product_controller(a, aut, masks, inp, w).ok


def test_the_parity_formula_and_labels():
    a, aut, masks, w, inp = parts("parity-three")
    assert parity_ltl(aut) == '(G F "p0" & F G "le_0") | (G F "p2" & F G "le_2")'
    m = closed_loop_product(a, aut, masks, w, inp)
    assert m.n_states == 9 + 2 and m.info["reading_states"] == 0
    pri = aut.priority[m.space.qs[:9]]
    for p in (0, 1, 2):
        assert np.array_equal(m.labels[f"p{p}"][:9], pri == p)
    assert np.array_equal(m.labels["le_0"][:9], pri <= 0)
    assert not any(m.labels[k][9:].any() for k in ("p0", "p1", "p2", "le_0", "le_2", "init"))
    assert m.names[0] == "(a, saw a)"
    # robot-patrol: cells whose label is undecided get reading states, nature resolving them
    a, aut, masks, w, inp = parts("robot-patrol")
    m = closed_loop_product(a, aut, masks, w, inp)
    n, k = m.info["product_states"], m.info["reading_states"]
    assert n == w.sum() and k > 0 and m.n_states == n + k + 2
    read = np.flatnonzero(m.labels["reading"])
    assert list(read) == list(range(n, n + k))
    assert all(m.labels["le_2"][read]) and not m.labels["p2"][read].any()
    for s in read[:5].tolist():      # one deterministic action per resolution, at least two
        rows = range(int(m.groups[s]), int(m.groups[s + 1]))
        assert len(rows) >= 2 and all(m.row_ptr[r + 1] - m.row_ptr[r] == 1 for r in rows)


def _flipped(a, aut, masks, w, inp):
    """Flipped inputs: (one whose Fo leaves W̲_product, one that stalls inside it)."""
    leave = stall = None
    for q, x in zip(*np.nonzero(w)):
        for u in range(a.n_inputs):
            if u == inp[q, x]:
                continue
            i2 = inp.copy()
            i2[q, x] = u
            v = check_product_controller(a, aut, masks, i2, w)
            if leave is None and v.condition == "closure":
                leave = i2
            if stall is None and v.condition == "end component":
                stall = i2
            if leave is not None and stall is not None:
                return leave, stall
    return leave, stall


@pytest.mark.parametrize("name", ["robot-patrol", "robot-reach-avoid"])
def test_mutants_are_refused_by_storm_and_by_end_components(name):
    a, aut, masks, w, inp = parts(name)
    assert storm_fails(a, aut, masks, w, inp) == []
    leave, stall = _flipped(a, aut, masks, w, inp)
    assert leave is not None and stall is not None
    assert 'Pmin>=1 [G !"leaveW"]' in storm_fails(a, aut, masks, w, leave)
    # an input that keeps the run inside W̲_product but loses the parity condition: Storm
    # refutes it on exactly the states the end-component check finds losing
    v = check_product_controller(a, aut, masks, stall, w)
    assert v.condition == "end component" and v.losing > 0
    assert storm_fails(a, aut, masks, w, stall, v.losing) == [f"Pmin>=1 [{parity_ltl(aut)}]"]
    # W̲_product grown by one state (any input): refused by both
    q, x = next((q, x) for x in np.flatnonzero(a.valid) for q in range(aut.n_states)
                if not w[q, x])
    w2, i2 = w.copy(), inp.copy()
    w2[q, x], i2[q, x] = True, 0
    assert not check_product_controller(a, aut, masks, i2, w2).ok
    assert storm_fails(a, aut, masks, w2, i2)
    # a changed priority: the accepting state's (largest, even) made odd — the same
    # controller loses on that automaton. (Swapping robot-patrol's priorities [1, 1, 2] loses
    # nothing: every state is visited infinitely often, so the largest is 2 in any order.)
    pri = aut.priority.copy()
    pri[int(np.argmax(pri))] += 1
    bad = ParityAutomaton(aut.aps, aut.init, aut.delta, pri, aut.names)
    v = check_product_controller(a, bad, masks, inp, w)
    assert not v.ok and v.condition == "end component"
    assert storm_fails(a, bad, masks, w, inp, v.losing) == [f"Pmin>=1 [{parity_ltl(bad)}]"]


def test_parity_three_mutants():
    a, aut, masks, w, inp = parts("parity-three")
    # the fairness example: priority 2 of the absorbing c swapped with a's 1
    pri = aut.priority.copy()
    pri[0], pri[2] = pri[2], pri[0]
    bad = ParityAutomaton(aut.aps, aut.init, aut.delta, pri, aut.names)
    assert not check_product_controller(a, bad, masks, inp, w).ok
    assert storm_fails(a, bad, masks, w, inp) == [f"Pmin>=1 [{parity_ltl(bad)}]"]
    # without fairness's Fu edge b → c (Fu(b) = ∅): nature alternates a, b (largest priority 1)
    from satsynth.abstraction import finite
    a2 = finite(["a", "b", "c"], ["u"], {("a", "u"): ["b"], ("b", "u"): ["a", "c"],
                                         ("c", "u"): ["c"]},
                {("a", "u"): ["b"], ("c", "u"): ["c"]}, [])
    assert not check_product_controller(a2, aut, masks, inp, w).ok
    assert storm_fails(a2, aut, masks, w, inp) == [f"Pmin>=1 [{parity_ltl(aut)}]"]


def test_drn_round_trip_of_a_product_run(runs, tmp_path, capsys):
    out = tmp_path / "patrol.drn"
    rc, text, err = run_cli(capsys, ["export", str(EXAMPLES / "robot-patrol.toml"), "--run",
                                     str(runs / "robot-patrol"), "--what", "closed-loop",
                                     "-o", str(out)])
    assert rc == 0, err
    m = stormpy.build_model_from_drn(str(out))
    ours = closed_loop_product(*parts("robot-patrol"))
    assert (m.nr_states, m.nr_choices, m.nr_transitions) == \
        (ours.n_states, ours.n_choices, ours.n_transitions)
    assert f"{ours.n_states} states, {ours.n_choices} choices" in text
    for lab in ("init", "p1", "p2", "le_2", "reading", "sink", "leaveW"):
        assert m.labeling.get_states(lab).get_number_of_set_bits() == int(ours.labels[lab].sum())
    res = stormpy.model_checking(m, stormpy.parse_properties(
        f"Pmin>=1 [{parity_ltl(ours.space.automaton)}]")[0], only_initial_states=False)
    true = set(res.get_truth_values_vector())
    assert set(np.flatnonzero(ours.labels["init"]).tolist()) <= true
    side = json.loads(out.with_suffix(".json").read_text())
    assert side["product_states"] == ours.info["product_states"]
    assert side["states"][0]["automaton_state"] == ours.space.automaton.names[ours.space.qs[0]]
    # PRISM: the automaton state is a variable of .sta
    rc, _, err = run_cli(capsys, ["export", str(EXAMPLES / "parity-three.toml"), "--run",
                                  str(runs / "parity-three"), "--what", "closed-loop",
                                  "--format", "prism", "-o", str(tmp_path / "three")])
    assert rc == 0, err
    sta = (tmp_path / "three.sta").read_text().splitlines()
    assert sta[0] == "(cell,q)" and sta[1] == "0:(0,0)" and sta[2] == "1:(0,1)"


def test_bad_input_on_a_product_run(runs, capsys, tmp_path):
    rc, _, err = run_cli(capsys, ["export", str(EXAMPLES / "parity-three.toml"), "--run",
                                  str(runs / "parity-three"), "--what", "imdp",
                                  "-o", str(tmp_path / "x.drn")])
    one_error(rc, err, "--probability", "p_lo")     # a finite spec without bounds
    rc, _, err = run_cli(capsys, ["check", str(EXAMPLES / "robot-reach-avoid.toml"), "--run",
                                  str(runs / "robot-patrol"), "--storm"])
    one_error(rc, err, "--run")


def test_a_claimed_state_without_an_input_is_refuted_by_every_command(runs, tmp_path, capsys):
    """W̲_product holding a state the controller gives no input (the resealed mutant of
    tests/test_check_product.py): ``check``, ``check --storm`` and ``export --what closed-loop``
    all exit 1 (a refuted claim, not bad input), each naming that state."""
    import shutil
    from satsynth.formats import manifest
    from support import reseal
    spec = str(EXAMPLES / "robot-reach-avoid.toml")
    d = tmp_path / "mut"
    shutil.copytree(runs / "robot-reach-avoid", d)
    ctl = dict(np.load(d / "controller.npz"))
    w = manifest.open_run(runs / "robot-reach-avoid").product_sets()["w_under_product"]
    q, x = (int(v) for v in np.argwhere(w)[0])
    ctl["input_product"][q, x] = -1
    np.savez(d / "controller.npz", **ctl)
    reseal(d)
    rc, out, err = run_cli(capsys, ["check", spec, "--run", str(d), "--no-z3", "--json", "-q"])
    [f] = [c["failure"] for c in json.loads(out)["conditions"] if c["condition"] == "domain"]
    assert rc == 1 and (f["cell"], f["automaton_state"]) == (x, q), out
    rc, out, err = run_cli(capsys, ["check", spec, "--run", str(d), "--storm", "--json", "-q"])
    rep = json.loads(out)
    assert rc == 1 and rep["verdict"] == "refuted", (out, err)
    [row] = rep["properties"]
    assert (row["property"], row["status"], row["failing"], row["states"]) == \
        ("domain", "fails", 1, int(w.sum()))
    assert (row["first"][0]["cell"], row["first"][0]["automaton_state"]) == (x, q)
    rc, out, err = run_cli(capsys, ["export", spec, "--run", str(d), "--what", "closed-loop",
                                    "-o", str(tmp_path / "x.drn"), "-q"])
    assert rc == 1 and err.startswith("satsynth: refuted: --run: 1 claimed state") and \
        len(err.strip().splitlines()) == 1, err
    assert f"cell {x} " in err and "internal error" not in err
    assert not (tmp_path / "x.drn").exists()
