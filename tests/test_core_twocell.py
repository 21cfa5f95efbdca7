"""SPEC §6.1: the two-cell example (paper Ex. 1-2), every variant, exact answers.

Cells q0 = 0, q1 = 1, one input, target B̲ = B̄ = {q1}.

Variant A (with uniform ε): Fo(q0) = Fu(q0) = {q0, q1}, Fo(q1) = Fu(q1) = {q1}.
  almost-sure reach  νY.μZ.(¬B ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ B, Y = {q0,q1}:
     Z1 = B = {q1};  Z2: q0 has Fo = {q0,q1} ⊆ Y and Fu ∩ Z1 = {q1} ≠ ∅  →  Z2 = {q0,q1}
     → Y stays {q0,q1}: the a.s. reach set is {q0, q1}.
  worst-case reach   μZ. Cpre_Fo(Z) ∪ B:  Z1 = {q1}; q0: Fo = {q0,q1} ⊄ {q1}  →  {q1}.
  W̲ (eq. 4): Y0 = {q0,q1}: Z1 = B ∩ Cpre_Fo(Y0) = {q1}; Z2 adds q0 by Apre (as above) → {q0,q1}.
  W̄ (eq. 5): Z1 = B̄ ∩ (Cpre_Fu(Y) ∪ ...) ∋ q1 (Fu(q1) = {q1} ⊆ Y);
     q0 ∈ Upre(Y, Z1): Fu(q0) ⊆ Y and Fo(q0) ∩ Z1 ≠ ∅  →  W̄ = {q0,q1}.
  L̄ = ¬ μX.(Pre_Fu(X) ∪ W̲) = ¬{q0,q1} = ∅.
  worst-case Büchi: Y0 = all: Z = {q1} (q0 ⊄); Y1 = {q1}: Z = {q1}  →  {q1}.
  controller: both cells get the only input 0.

Variant B (no uniform ε, the kernel S1): Fu(q0) = ∅.
  a.s. reach: Z1 = {q1}; q0: Apre needs Fu(q0) ∩ Z1 ≠ ∅ — Fu(q0) = ∅; Cpre_Fo(Z1): {q0,q1} ⊄ {q1}
     → Z = {q1}, Y1 = {q1}, again {q1}: the a.s. reach set is {q1}.
  W̲ = {q1} likewise.  W̄: q1 as before; q0 ∈ Upre(Y, Z1) since Fu(q0) = ∅ ⊆ Y and
     Fo(q0) ∩ {q1} ≠ ∅ → W̄ = {q0,q1} (W̲ ⊊ W̄).
  L̄: μX.(Pre_Fu(X) ∪ {q1}) = {q1} (Fu(q0) = ∅ meets nothing) → L̄ = {q0}.
  controller: q1 → input 0, q0 → none.
"""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.synthesis import fixpoints as fp
from satsynth.synthesis import pipeline
from satsynth.abstraction import finite
from satsynth.algebra import make_backend
from satsynth.synthesis.controller import NO_INPUT

from support import EXAMPLES, mask_set

EXPECTED = {
    "two-cell": dict(almost_sure_reach={0, 1}, worst_case_reach={1}, w_under={0, 1},
                     w_over={0, 1}, l_over=set(), worst_case={1}, b_under={1}, b_over={1},
                     controller=[0, 0]),
    "two-cell-no-epsilon": dict(almost_sure_reach={1}, worst_case_reach={1}, w_under={1},
                                w_over={0, 1}, l_over={0}, worst_case={1}, b_under={1},
                                b_over={1}, controller=[NO_INPUT, 0]),
}


def _abstraction(fu_q0):
    return finite(["q0", "q1"], ["a"],
                  {("q0", "a"): ["q0", "q1"], ("q1", "a"): ["q1"]},
                  {("q0", "a"): fu_q0, ("q1", "a"): ["q1"]}, ["q1"])


@pytest.mark.parametrize("name", sorted(EXPECTED))
@pytest.mark.parametrize("warm", [True, False])
def test_two_cell_from_toml(name, warm):
    from satsynth.abstraction import load
    r = pipeline.run(load(EXAMPLES / f"{name}.toml"), warm_start=warm)
    exp = EXPECTED[name]
    for key, cells in exp.items():
        if key == "controller":
            assert r.controller.table.tolist() == cells
        else:
            assert mask_set(r.sets[key]) == cells, key
    assert r.abstraction.cell_names == ["q0", "q1"]


@pytest.mark.parametrize("name,fu_q0", [("two-cell", ["q0", "q1"]), ("two-cell-no-epsilon", [])])
def test_two_cell_python_api(name, fu_q0):
    a = _abstraction(fu_q0)
    alg = make_backend("explicit", a)
    bu, bo = alg.from_mask(a.b_under), alg.from_mask(a.b_over)
    exp = EXPECTED[name]
    m = lambda s: mask_set(alg.to_mask(s))
    assert m(fp.almost_sure_reach(alg, bu).set) == exp["almost_sure_reach"]
    assert m(fp.worst_case_reach(alg, bu).set) == exp["worst_case_reach"]
    assert m(fp.worst_case_buchi(alg, bu).set) == exp["worst_case"]
    wo = fp.w_over(alg, bo).set
    assert m(wo) == exp["w_over"]
    for start in (None, wo):
        wu = fp.w_under(alg, bu, start=start).set
        assert m(wu) == exp["w_under"]
    assert m(fp.l_over(alg, wu).set) == exp["l_over"]
    per_input = fp.controller(alg, bu, wu)
    assert len(per_input) == 1
    assert m(per_input[0]) == exp["w_under"]


def test_two_cell_variant_q0_to_sink():
    """A third variant: Fo(q0) = {q0, q1, φ}, Fu(q0) = {q0, q1}. Then q0 may leave to φ, so no
    controller keeps it safe: Cpre_Fo fails (φ ∉ Y) and Apre fails (Fo ⊄ Y) → W̲ = {q1};
    W̄ keeps q0 (Fu(q0) = {q0,q1} ⊆ Y and Fo(q0) ∩ {q1} ≠ ∅); L̄ = ∅ (Fu(q0) meets W̲ = {q1})."""
    a = finite(["q0", "q1"], ["a"], {("q0", "a"): ["q0", "q1", "sink"], ("q1", "a"): ["q1"]},
               {("q0", "a"): ["q0", "q1"], ("q1", "a"): ["q1"]}, ["q1"])
    r = pipeline.synthesize(a)
    assert mask_set(r.sets["w_under"]) == {1}
    assert mask_set(r.sets["w_over"]) == {0, 1}
    assert mask_set(r.sets["l_over"]) == set()
    assert mask_set(r.sets["almost_sure_reach"]) == {1}
    assert r.controller.table.tolist() == [NO_INPUT, 0]


def test_two_cell_run_cli(tmp_path):
    """The CLI on the finite file writes the same sets and controller."""
    from satsynth.cli import main
    from satsynth.formats.runs import load_controller, load_sets
    out = tmp_path / "run"
    assert main(["run", str(EXAMPLES / "two-cell-no-epsilon.toml"), "--out", str(out), "-q"]) == 0
    sets, grid = load_sets(out / "sets.npz")
    assert grid is None
    assert mask_set(sets["w_under"]) == {1}
    assert mask_set(sets["w_over"]) == {0, 1}
    assert load_controller(out / "controller.npz").table.tolist() == [NO_INPUT, 0]
