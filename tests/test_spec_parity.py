"""ω-regular specifications end to end (issue 18; SPEC §11): ``[labels]`` and ``[spec]`` in both
kinds of spec file, the product run on every backend, its files (``sets.npz`` product sets,
``controller.npz`` ``input_product``, ``automaton.hoa``), ``load_run``, ``satsynth automaton``,
the examples, and ``GF b`` with b = the target equal to eq. 4's W̲."""
from __future__ import annotations

import json
import re

import numpy as np
import pytest

from satsynth.formats import manifest
from satsynth.formats.run_dir import load_run
from satsynth.model import spec as S
from satsynth.model.automata.hoa import read_hoa
from satsynth.synthesis import pipeline
from support import EXAMPLES, load_example, one_error, reseal, run_cli

ROBOT = (EXAMPLES / "robot.toml").read_text()
PATROL_LABELS = ('[labels]\na = { lo = [0, 1.6], hi = [0.4, 2] }\n'
                 'b = { lo = [1.6, 1.6], hi = [2, 2] }\n')


def robot_spec(tmp_path, labels: str = PATROL_LABELS, spec: str = '[spec]\nltl = "GF a & GF b"\n',
               target: bool = False, name: str = "r.toml"):
    """The robot with the target replaced by ``labels`` and ``spec`` (the text of both tables)."""
    text = ROBOT
    if not target:
        text = re.sub(r"\[target\]\nlo = \[1.6, 1.6\]\nhi = \[2, 2\]\n", "", text)
    if not labels.startswith("[labels]"):
        labels = "[labels]\n" + labels
    text = text.replace("[dynamics]", labels + "\n" + spec + "\n[dynamics]")
    p = tmp_path / name
    p.write_text(text)
    return p


# -- the spec format: every bad case is exit 2 with one line ------------------------------------
BAD_SYSTEM = [
    ("outside", 'a = { lo = [0, 1.6], hi = [0.4, 2.5] }\nb = { lo = [1.6, 1.6], hi = [2, 2] }\n',
     None, ["labels.a", "outside the working region"]),
    ("zero volume", 'a = { lo = [0, 1.6], hi = [0, 2] }\nb = { lo = [1.6, 1.6], hi = [2, 2] }\n',
     None, ["labels.a", "zero volume", "lo < hi"]),
    ("missing", 'a = { lo = [0, 1.6], hi = [0.4, 2] }\n', None, ["labels", "'b'", "[labels]"]),
    ("list item", 'a = [{ lo = [0, 1.6], hi = [0.4, 2] }, { lo = [1, 1] }]\n'
     'b = { lo = [1.6, 1.6], hi = [2, 2] }\n', None, ["labels.a[1]", "lo and hi"]),
    ("empty list", 'a = []\nb = { lo = [1.6, 1.6], hi = [2, 2] }\n', None,
     ["labels.a", "empty list"]),
    ("dimension", 'a = { lo = [0], hi = [0.4] }\nb = { lo = [1.6, 1.6], hi = [2, 2] }\n', None,
     ["labels.a.lo", "expected 2"]),
    ("both forms", PATROL_LABELS, '[spec]\nltl = "GF a"\nautomaton = "x.hoa"\n',
     ["spec", "exactly one"]),
    ("neither form", PATROL_LABELS, '[spec]\n', ["spec", "exactly one"]),
    ("no file", PATROL_LABELS, '[spec]\nautomaton = "nope.hoa"\n',
     ["spec.automaton", "no such file"]),
    ("outside fragment", PATROL_LABELS, '[spec]\nltl = "a U b"\n', ["HOA"]),
    ("unknown key", PATROL_LABELS, '[spec]\nformula = "GF a"\n', ["spec.formula"]),
]


@pytest.mark.parametrize("what,labels,spec,words", BAD_SYSTEM, ids=[b[0] for b in BAD_SYSTEM])
def test_bad_system_specs_exit_2(tmp_path, capsys, what, labels, spec, words):
    p = robot_spec(tmp_path, labels, spec or '[spec]\nltl = "GF a & GF b"\n')
    rc, out, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "out"), "-q"])
    one_error(rc, err, *words)
    assert not (tmp_path / "out").exists()


def test_spec_and_target_refused_and_neither_refused(tmp_path, capsys):
    p = robot_spec(tmp_path, target=True)
    rc, _, err = run_cli(capsys, ["automaton", str(p)])
    one_error(rc, err, "spec", "[target]")
    q = tmp_path / "none.toml"
    q.write_text(re.sub(r"\[target\]\nlo = \[1.6, 1.6\]\nhi = \[2, 2\]\n", "", ROBOT))
    rc, _, err = run_cli(capsys, ["run", str(q), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, "target", "[spec]")
    r = tmp_path / "labels-only.toml"
    r.write_text(ROBOT.replace("[dynamics]", PATROL_LABELS + "\n[dynamics]"))
    rc, _, err = run_cli(capsys, ["run", str(r), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, "labels", "[spec]")


def test_bad_hoa_file_exit_2(tmp_path, capsys):
    (tmp_path / "bad.hoa").write_text((EXAMPLES / "robot-patrol.hoa").read_text()
                                      .replace("[0&1] 2\nState: 1", "[0] 2\nState: 1"))
    p = robot_spec(tmp_path, spec='[spec]\nautomaton = "bad.hoa"\n')
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, "bad.hoa")
    assert not (tmp_path / "o").exists()


def test_probability_on_a_product(tmp_path, capsys):
    """Step two on the product is built (issue 18 item 8; tests/test_spec_memory.py): the run
    writes probability.npz with the product arrays. A finite product without probability
    bounds is still refused, before any work."""
    rc, _, err = run_cli(capsys, ["run", str(robot_spec(tmp_path)), "--probability",
                                  "--out", str(tmp_path / "o"), "-q"])
    assert rc == 0, err
    pr = load_run(tmp_path / "o").probability
    assert pr.v_product is not None and pr.v_product.shape[0] == 3
    rc, _, err = run_cli(capsys, ["run", str(EXAMPLES / "parity-three.toml"), "--probability",
                                  "--out", str(tmp_path / "f"), "-q"])
    one_error(rc, err, "--probability", "p_lo")
    assert not (tmp_path / "f").exists()


FINITE = (EXAMPLES / "parity-three.toml").read_text()


@pytest.mark.parametrize("edit,words", [
    (("c = [\"p1\"]", "d = [\"p1\"]"), ["labels.d", "not a cell"]),
    (("c = [\"p1\"]", "c = []"), ["labels", "'p1'"]),
    (("c = [\"p1\"]", "c = \"p1\""), ["labels.c", "list of proposition names"]),
    (("inputs = [\"u\"]", "inputs = [\"u\"]\ntarget = [\"c\"]"), ["spec", "target"]),
])
def test_bad_finite_specs_exit_2(tmp_path, capsys, edit, words):
    (tmp_path / "parity-three.hoa").write_text((EXAMPLES / "parity-three.hoa").read_text())
    p = tmp_path / "f.toml"
    p.write_text(FINITE.replace(*edit))
    rc, _, err = run_cli(capsys, ["run", str(p), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, *words)


def test_labels_are_exact_and_a_union():
    """Labels are exact rationals; a list of boxes is their union (SPEC §11 "Labels")."""
    sys_ = S.from_dict({**_robot_doc(), "labels": {"a": [{"lo": [0, 0], "hi": ["1/3", 1]},
                                                          {"lo": ["1/3", 0], "hi": [1, 1]}],
                                                    "b": {"lo": [0.1, 0.1], "hi": [0.3, 0.3]}},
                        "spec": {"ltl": "GF a & GF b"}}, base_dir=EXAMPLES)
    boxes = sys_.omega.label_map()
    assert str(boxes["a"][0][1][0]) == "1/3" and str(boxes["b"][0][0][0]) == "1/10"
    from satsynth.synthesis.product_run import labels_of
    from satsynth.abstraction import abstract
    lab = labels_of(abstract(sys_), sys_.omega)
    g = sys_.grid
    inside = np.zeros(g.size, bool)        # the cells of [0,1]², the union exactly
    ids = g.unflat(np.arange(g.size))
    inside[(ids[:, 0] < 10) & (ids[:, 1] < 10)] = True
    valid = sys_.valid_mask()
    assert np.array_equal(~lab.may_false["a"] & valid, inside & valid)


def _robot_doc() -> dict:
    import tomllib
    d = tomllib.loads(ROBOT)
    d.pop("target")
    return d


def test_target_spec_digest_and_outputs_unchanged():
    """A [target] spec: no omega, the same digest field set as before, eq. 5's w_over beside
    §11's w_over_tight (robot η = 0.05: 1,501 against 1,500, SPEC §11)."""
    s = load_example("robot", [0.05])
    assert s.omega is None
    r = pipeline.run(s, extras=False)
    sm = r.summary()
    assert (sm["w_under"], sm["w_over"], sm["w_over_tight"]) == (1488, 1501, 1500)
    assert sm["ratio"] == 1488 / 1501 and sm["ratio_tight"] == 1488 / 1500
    assert not (r.sets["w_over_tight"] & ~r.sets["w_over"]).any()
    assert "spec" not in sm and r.automaton is None


# -- GF b with b = the target is eq. 4 (SPEC §11 "Cells") --------------------------------------
@pytest.mark.parametrize("eta,expected", [("0.1", None), ("0.05", 1488)])
def test_gf_target_is_eq4_on_robot_via_cli(tmp_path, capsys, eta, expected):
    p = robot_spec(tmp_path, '[labels]\nb = { lo = [1.6, 1.6], hi = [2, 2] }\n',
                   '[spec]\nltl = "GF b"\n')
    rc, out, err = run_cli(capsys, ["run", str(p), "--eta", eta, "--out", str(tmp_path / "p"),
                                    "-q", "--json"])
    assert rc == 0, err
    prod = json.loads(out)
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot.toml"), "--eta", eta, "--out",
                                    str(tmp_path / "b"), "-q", "--json"])
    assert rc == 0, err
    buchi = json.loads(out)
    assert prod["w_under"] == buchi["w_under"]
    if expected is not None:
        assert prod["w_under"] == expected
    a = manifest.open_run(tmp_path / "p").sets()["w_under"]
    b = manifest.open_run(tmp_path / "b").sets()["w_under"]
    assert np.array_equal(a, b)
    assert prod["w_over"] == buchi["w_over_tight"]       # §11's W̄, both ways


# -- the examples run, and their files ------------------------------------------------------------
@pytest.mark.parametrize("name", ["robot-patrol", "robot-reach-avoid", "robot-persist",
                                  "robot-response"])
def test_robot_examples_run(tmp_path, capsys, name):
    out = tmp_path / name
    rc, o, err = run_cli(capsys, ["run", str(EXAMPLES / f"{name}.toml"), "--eta", "0.2",
                                  "--out", str(out), "-q", "--json"])
    assert rc == 0, err
    s = json.loads(o)
    aut = read_hoa((out / "automaton.hoa").read_text())
    sp = s["spec"]
    assert sp["automaton_states"] == aut.n_states and sp["priorities"] == aut.priority.tolist()
    assert sp["product_states"] == aut.n_states * s["cells"]
    run = manifest.open_run(out)
    assert "automaton.hoa" in run.manifest["files"]
    ps = run.product_sets()
    ip = run.controller().input_product
    assert ip.shape == ps["w_under_product"].shape == (aut.n_states, s["grid_cells"])
    assert np.array_equal(ip != -1, ps["w_under_product"])
    assert sp["product"]["w_under"] == int(ps["w_under_product"].sum())
    assert sp["cells"]["w_under"] == s["w_under"] == int(run.sets()["w_under"].sum())
    r = load_run(out)
    assert r.automaton.same_as(aut) and np.array_equal(r.controller.input_product, ip)


def test_finite_and_dubins_examples_run(tmp_path, capsys):
    rc, o, err = run_cli(capsys, ["run", str(EXAMPLES / "parity-three.toml"), "--out",
                                  str(tmp_path / "f"), "-q", "--json"])
    assert rc == 0, err
    s = json.loads(o)
    assert s["w_under"] == s["w_over"] == 3 and s["spec"]["product"]["w_under"] == 9
    rc, o, err = run_cli(capsys, ["run", str(EXAMPLES / "dubins-patrol.toml"), "--eta", "0.5",
                                  "--out", str(tmp_path / "d"), "-q", "--json"])
    assert rc == 0, err
    assert json.loads(o)["spec"]["automaton_states"] == 3


def test_damaged_automaton_file_is_refused(tmp_path, capsys):
    out = tmp_path / "r"
    rc, _, err = run_cli(capsys, ["run", str(EXAMPLES / "robot-patrol.toml"), "--eta", "0.25",
                                  "--out", str(out), "-q"])
    assert rc == 0, err
    hoa = out / "automaton.hoa"
    hoa.write_text(hoa.read_text().replace("States: 3", "States: 2"))
    with pytest.raises(Exception, match="sha256|automaton.hoa"):
        load_run(out)
    reseal(out)       # a forger's run: the content itself is checked
    from satsynth.errors import SpecError
    with pytest.raises(SpecError, match="automaton.hoa"):
        load_run(out)


def test_automaton_command(tmp_path, capsys):
    rc, out, err = run_cli(capsys, ["automaton", str(EXAMPLES / "robot-patrol.toml")])
    assert rc == 0, err
    aut = read_hoa(out)
    assert aut.n_states == 3 and aut.priority.tolist() == [1, 1, 2]
    assert "State: 2" in out and "parity max even" in out
    rc, out, err = run_cli(capsys, ["automaton", str(EXAMPLES / "robot.toml")])
    one_error(rc, err, "[spec]")


@pytest.mark.parametrize("backend", ["bdd", "sat"])
def test_backends_agree_on_patrol(backend):
    """(sat-qe agrees too but takes minutes on the product even at η = 0.25: not a unit test.)"""
    s = load_example("robot-patrol", [0.25])
    ref = pipeline.run(s, backend="explicit")
    r = pipeline.run(s, backend=backend)
    for k, v in ref.product_sets.items():
        assert np.array_equal(v, r.product_sets[k]), k
    for k, v in ref.sets.items():
        assert np.array_equal(v, r.sets[k]), k
    assert np.array_equal(ref.controller.input_product, r.controller.input_product)


def test_crosscheck_names_the_first_differing_product_state():
    from satsynth.synthesis.crosscheck import compare, crosscheck
    a = pipeline.run(load_example("parity-three")).abstraction
    omega = a.omega
    rep = crosscheck(a, ["explicit", "bdd"], omega=omega)
    assert rep.ok, rep.disagreements
    r0, r1 = rep.results["explicit"], rep.results["bdd"]
    r1.product_sets["w_under_product"][1, 2] = False
    r1.controller.input_product[0, 1] = -1
    got = {d.what: d for d in compare(a, rep.results)}
    text = " ".join(" ".join(d.detail) for d in got.values())
    assert "w_under_product" in got and "input_product" in got, got
    assert "c (id 2), automaton state saw b" in text and "b (id 1), automaton state saw a" in text
