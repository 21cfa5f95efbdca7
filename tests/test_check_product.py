"""``satsynth check`` on product runs (issue 18 item 7; SPEC §11 "Independent check";
docs/checking.md "Product runs: the end-component check"): correct runs of every robot example
and parity-three certified, the mutants of a run refused with the state named (a flipped input,
an input on a losing state, a swapped priority in automaton.hoa, W̲_product grown by one state),
``--controller`` with a product controller, and ``--method end-components`` beside the ranks on
Büchi runs (robot η = 0.1 and 0.05, two-cell, a mutant)."""
from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from satsynth.abstraction import load
from satsynth.abstraction.core import abstract
from satsynth.formats import manifest
from satsynth.model import spec as S
from satsynth.verify.check_conditions import evaluate
from satsynth.verify.check_ranks import attractor_ranks
from satsynth.verify.end_components import check_buchi_by_end_components, check_product_controller
from support import EXAMPLES, one_error, reseal, run_cli

PATROL = EXAMPLES / "robot-patrol.toml"
NO_Z3 = ["--no-z3", "-q", "--json"]


def make_run(capsys, tmp_path_factory, spec, eta=None):
    d = tmp_path_factory.mktemp(spec.stem) / "run"
    argv = ["run", str(spec), "--out", str(d), "-q"] + (["--eta", eta] if eta else [])
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0, err
    return d


@pytest.fixture(scope="module")
def patrol(tmp_path_factory):
    from satsynth.cli import main
    d = tmp_path_factory.mktemp("patrol") / "run"
    assert main(["run", str(PATROL), "--out", str(d), "-q"]) == 0
    return d


def check_json(capsys, spec, *args):
    rc, out, err = run_cli(capsys, ["check", str(spec), *args])
    assert "Traceback" not in err, err
    return rc, (json.loads(out) if out.strip().startswith("{") else None), out, err


def edit_npz(path, **changes):
    with np.load(path) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez(path, **arrays)


def mutant(src, tmp_path, name):
    d = tmp_path / name
    shutil.copytree(src, d)
    return d


# -- correct runs ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["robot-patrol", "robot-reach-avoid", "robot-persist",
                                  "robot-response", "parity-three"])
def test_correct_product_runs_are_certified(name, tmp_path_factory, capsys):
    spec = EXAMPLES / f"{name}.toml"
    d = make_run(capsys, tmp_path_factory, spec)
    rc, rep, out, err = check_json(capsys, spec, "--run", str(d), *NO_Z3)
    assert rc == 0 and rep["verdict"] == "certified", out
    assert rep["method"] == "end-components" and rep["ranks"] == "none"
    conds = {c["condition"]: c["status"] for c in rep["conditions"]}
    assert conds == {"automaton": "holds", "cells": "holds", "domain": "holds",
                     "closure": "holds", "end component": "holds", "boxes": "skipped"}
    st = rep["stats"]
    assert st["product"]["w_under_product"] == rep["product_states_in_w_under"] > 0
    assert st["end_components"]["states"] == rep["product_states_in_w_under"]
    assert st["end_components"]["losing"] == 0 and "seconds" in st["end_components"]


def test_patrol_with_z3_is_certified_as_text(patrol, capsys):
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--run", str(patrol), "--no-dask",
                                    "--jobs", "1", "-q"])
    assert rc == 0, out + err
    assert "by end components" in out and out.rstrip().endswith("CERTIFIED")
    assert "boxes         HOLDS" in out and "z3 queries: Φ of" in out
    assert (patrol / "check-checkpoint.jsonl").exists()


# -- mutants of a run --------------------------------------------------------------------------
def _rebuilt(spec_path, run_dir):
    spec = S.read(spec_path)
    run = manifest.open_run(run_dir, spec=spec)
    return run.system, abstract(run.system), run


def _masks(system, a):
    from satsynth.abstraction.labels import labels_of_spec
    return labels_of_spec(a, system.omega.label_map()).valuation_masks(system.omega.automaton.aps)


def test_a_flipped_input_is_refused_with_an_end_component(patrol, tmp_path, capsys):
    system, a, run = _rebuilt(PATROL, patrol)
    aut, masks = system.omega.automaton, _masks(system, a)
    inp = np.asarray(run.controller().input_product)
    w = run.product_sets()["w_under_product"]
    # the input "stay" (u = 0) on a claimed state of priority 1: Fu = the cell itself, so nature
    # may stay there forever (an end component of largest priority 1); find one by the checker
    found = None
    for q, x in zip(*np.nonzero(w & (inp != 0))):
        if aut.priority[q] != 1:
            continue
        m = inp.copy()
        m[q, x] = 0
        v = check_product_controller(a, aut, masks, m, w)
        if not v.ok and v.condition == "end component":
            found = (int(q), int(x), m)
            break
    assert found is not None
    q, x, m = found
    d = mutant(patrol, tmp_path, "flip")
    # the cell-level table follows (else check's "cells" condition names the difference first)
    from satsynth.synthesis.product_run import first_states
    table = np.asarray(run.controller().table).copy()
    q0 = first_states(aut, masks)
    table[x] = m[q0[x], x] if table[x] >= 0 else -1
    edit_npz(d / "controller.npz", input_product=m.astype(np.int32),
             table=table.astype(np.int32))
    reseal(d)
    rc, rep, out, err = check_json(capsys, PATROL, "--run", str(d), *NO_Z3)
    assert rc == 1 and rep["verdict"] == "refuted", out
    f = rep["first_failure"]
    assert f["condition"] == "end component" and f["ec_priority"] == 1
    assert f["end_component"] and f["path"][0]["cell"] == f["cell"]
    assert {"cell", "automaton_state", "centre", "box"} <= set(f)
    assert any(s["cell"] == x and s["automaton_state"] == q for s in f["end_component"])
    # the text names the state and the end component
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--run", str(d), "--no-z3", "-q"])
    assert rc == 1 and "REFUTED: end component" in out and "automaton state" in out
    # the same controller as a bare --controller: refused alike
    rc, rep, out, err = check_json(capsys, PATROL, "--controller", str(d / "controller.npz"),
                                   *NO_Z3)
    assert rc == 1 and rep["first_failure"]["condition"] == "end component", out


def test_an_input_on_a_losing_state_is_refused(patrol, tmp_path, capsys):
    run = manifest.open_run(patrol)
    inp = np.asarray(run.controller().input_product).copy()
    w = run.product_sets()["w_under_product"]
    valid = run.sets()["w_over"] | run.sets()["w_under"]
    qs, xs = np.nonzero(~w & valid[None, :])
    q, x = int(qs[0]), int(xs[0])
    inp[q, x] = 0
    d = mutant(patrol, tmp_path, "losing")
    edit_npz(d / "controller.npz", input_product=inp.astype(np.int32))
    reseal(d)
    for src in (["--run", str(d)], ["--controller", str(d / "controller.npz")]):
        rc, rep, out, err = check_json(capsys, PATROL, *src, *NO_Z3)
        assert rc == 1 and rep["verdict"] == "refuted", out
        f = rep["first_failure"]
        assert f["condition"] in ("closure", "end component"), f
        assert (f["cell"], f["automaton_state"]) == (x, q)
        assert rep["stats"]["product"]["inputs_outside_w_under"] == (1 if src[0] == "--run"
                                                                     else 0)


def test_a_swapped_priority_in_automaton_hoa_is_refused(patrol, tmp_path, capsys):
    d = mutant(patrol, tmp_path, "prio")
    text = (d / "automaton.hoa").read_text()
    assert 'State: 0 "wait a" {1}' in text and 'State: 2 "patrolled" {2}' in text
    text = text.replace('State: 0 "wait a" {1}', 'State: 0 "wait a" {2}').replace(
        'State: 2 "patrolled" {2}', 'State: 2 "patrolled" {1}')
    (d / "automaton.hoa").write_text(text)
    reseal(d)
    rc, rep, out, err = check_json(capsys, PATROL, "--run", str(d), *NO_Z3)
    assert rc == 1 and rep["verdict"] == "refuted", out
    f = rep["first_failure"]
    assert f["condition"] == "automaton" and "state 0 has priority 2" in f["reason"]


def test_w_under_product_grown_by_one_state_is_refused(patrol, tmp_path, capsys):
    run = manifest.open_run(patrol)
    w = run.product_sets()["w_under_product"].copy()
    valid = run.sets()["w_over"]
    qs, xs = np.nonzero(~w & valid[None, :])
    q, x = int(qs[0]), int(xs[0])
    w[q, x] = True
    d = mutant(patrol, tmp_path, "grown")
    edit_npz(d / "sets.npz", w_under_product=w)
    reseal(d)
    rc, rep, out, err = check_json(capsys, PATROL, "--run", str(d), *NO_Z3)
    assert rc == 1 and rep["verdict"] == "refuted", out
    f = rep["first_failure"]
    assert f["condition"] == "domain" and (f["cell"], f["automaton_state"]) == (x, q)
    assert "no input" in f["reason"]


def test_a_product_controller_is_checked_on_its_domain(patrol, capsys):
    rc, rep, out, err = check_json(capsys, PATROL, "--controller", str(patrol / "controller.npz"),
                                   *NO_Z3)
    assert rc == 0 and rep["verdict"] == "certified", out
    assert [c["condition"] for c in rep["conditions"]] == ["domain", "closure", "end component",
                                                          "boxes"]


# -- bad input: exit 2, one line --------------------------------------------------------------
def test_bad_product_inputs_exit_2(patrol, tmp_path, capsys):
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--run", str(patrol), "--method",
                                    "ranks"])
    one_error(rc, err, "--method", "end components")
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--certificate", str(patrol / "x.npz")])
    one_error(rc, err, "--run DIR or --controller")
    # a Büchi controller given for a product spec, and a product controller for a Büchi spec
    robot = make_run(capsys, _Factory(tmp_path), EXAMPLES / "robot.toml")
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--controller",
                                    str(robot / "controller.npz")])
    one_error(rc, err, "input_product", "product run")
    rc, out, err = run_cli(capsys, ["check", str(EXAMPLES / "robot.toml"), "--controller",
                                    str(patrol / "controller.npz")])
    one_error(rc, err, "input_product", "[spec]")
    # an edited file without a resealed manifest
    d = mutant(patrol, tmp_path, "unsealed")
    (d / "automaton.hoa").write_text((d / "automaton.hoa").read_text().replace("{1}", "{3}"))
    rc, out, err = run_cli(capsys, ["check", str(PATROL), "--run", str(d)])
    one_error(rc, err, "automaton.hoa", "sha256")
    # a finite Büchi spec by ranks
    rc, out, err = run_cli(capsys, ["check", str(EXAMPLES / "two-cell.toml"), "--certificate",
                                    str(robot / "certificate.npz")])
    one_error(rc, err, "--method end-components")


class _Factory:
    def __init__(self, base):
        self.base = base

    def mktemp(self, name):
        p = self.base / name
        p.mkdir()
        return p


# -- --method end-components beside the ranks on Büchi runs -----------------------------------
@pytest.mark.parametrize("eta", ["0.1", "0.05"])
def test_both_methods_certify_the_robot(eta, tmp_path_factory, capsys):
    spec = EXAMPLES / "robot.toml"
    d = make_run(capsys, tmp_path_factory, spec, eta)
    verdicts = {}
    for method in ("ranks", "end-components"):
        rc, rep, out, err = check_json(capsys, spec, "--run", str(d), "--method", method, *NO_Z3)
        verdicts[method] = (rc, rep["verdict"], rep["used_pairs"])
        assert rep["method"] == method
    assert verdicts["ranks"] == verdicts["end-components"] and verdicts["ranks"][0] == 0
    rc, rep, out, err = check_json(capsys, spec, "--run", str(d), *NO_Z3)   # the default
    assert rep["method"] == "ranks" and rep["ranks"] == "given"


def test_both_methods_refuse_a_buchi_mutant(tmp_path_factory, tmp_path, capsys):
    from satsynth.formats.run_arrays import save_controller
    spec = EXAMPLES / "robot.toml"
    d = make_run(capsys, tmp_path_factory, spec)
    system, a, run = _rebuilt(spec, d)
    table = np.asarray(run.controller().table).copy()
    w = run.sets()["w_under"]
    # "stay" on a cell of W̲ outside the target: Fu = {x}, nature stays forever
    found = None
    for x in np.flatnonzero(w & ~a.b_under & (table != 0)):
        t = table.copy()
        t[x] = 0
        if not check_buchi_by_end_components(a, None, t, w).ok:
            found = (int(x), t)
            break
    assert found is not None
    x, t = found
    m = mutant(d, tmp_path, "buchi")
    ctl = run.controller()
    from dataclasses import replace
    save_controller(replace(ctl, table=t.astype(ctl.table.dtype)), m / "controller.npz")
    cfile = m / "controller.npz"
    got = {}
    for method in ("ranks", "end-components"):
        rc, rep, out, err = check_json(capsys, spec, "--controller", str(cfile), "--method",
                                       method, *NO_Z3)
        got[method] = (rc, rep["verdict"])
        assert rep["first_failure"]["cell"] == x or method == "ranks", out
    assert got["ranks"] == got["end-components"] == (1, "refuted")


def test_both_methods_agree_on_two_cell(tmp_path_factory, capsys):
    spec = EXAMPLES / "two-cell.toml"
    d = make_run(capsys, tmp_path_factory, spec)
    rc, rep, out, err = check_json(capsys, spec, "--run", str(d), "--method", "end-components",
                                   "-q", "--json")
    assert rc == 0 and rep["verdict"] == "certified", out
    # the rank conditions of SPEC §10 on the same claim (the CLI's rank check needs dynamics)
    a = load(spec)
    c = manifest.open_run(d, spec=a).certificate()[0]
    A = c.allowed_inputs(a.n_inputs)
    ev = evaluate(a, c.w_under, A, attractor_ranks(a, c.w_under, A))
    assert not any(len(f) for f in ev.failing.values())
    # a mutant: W̲ = {q0} without q1 (its successor), refused by both at q0
    w2 = np.array([True, False])
    A2 = A & w2[:, None]
    ev2 = evaluate(a, w2, A2, attractor_ranks(a, w2, A2))
    assert ev2.failing["closure"].tolist() == [0]
    v = check_buchi_by_end_components(a, None, np.where(w2, 0, -1), w2)
    assert not v.ok and v.condition == "closure" and v.state[0] == 0


def test_end_components_refuse_several_inputs_per_cell(tmp_path, capsys):
    from test_check import GOOD, LINE, SCOTS_HEAD
    (tmp_path / "line.toml").write_text(LINE)
    scs = tmp_path / "good.scs"
    scs.write_text(SCOTS_HEAD + "\n".join(GOOD) + "\n#END\n")
    argv = ["check", str(tmp_path / "line.toml"), "--scots", str(scs), "--no-z3", "-q"]
    rc, out, err = run_cli(capsys, argv)
    assert rc == 0, out + err                               # the ranks: every input checked
    rc, out, err = run_cli(capsys, argv + ["--method", "end-components"])
    one_error(rc, err, "--method", "allowed inputs", "--method ranks")
