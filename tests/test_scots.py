"""SCOTS v0.2 ``.scs`` files (write, read back, hand-written files) and the abstraction JSON."""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from satsynth.formats import abstraction_json
from satsynth import cli
from satsynth.formats import runs
from satsynth.synthesis import pipeline
from satsynth.formats import scots
from satsynth.abstraction import load
from satsynth.errors import SpecError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def example_runs():
    out = {}
    for name, eta in (("robot", [0.1]), ("dubins", [0.2]), ("vanderpol", [0.25])):
        s = load(EXAMPLES / f"{name}.toml").with_eta(eta)
        out[name] = (s, pipeline.run(s, extras=False))
    return out


# -- writing and reading back ----------------------------------------------------------------
@pytest.mark.parametrize("name", ["robot", "dubins", "vanderpol"])
def test_round_trip(example_runs, name, tmp_path):
    s, r = example_runs[name]
    scots.write_grid(s.grid, tmp_path / "grid.scs", warn=False)
    scots.write_set(s.grid, r.sets["w_under"], tmp_path / "w.scs", warn=False)
    scots.write_controller(r.controller, tmp_path / "c.scs", warn=False)
    g = scots.read(tmp_path / "grid.scs")
    assert g.type == "UNIFORMGRID" and g.version == "v0.2"
    assert scots.same_grid(g.satsynth_grid(), s.grid)
    assert g.satsynth_grid().periodic == s.grid.periodic
    w = scots.read(tmp_path / "w.scs")
    assert w.type == "SET_OF_GRIDPOINTS"
    assert np.array_equal(w.mask(), r.sets["w_under"])
    c = scots.read(tmp_path / "c.scs")
    assert c.type == "STATICCONTROLLER"
    assert np.array_equal(c.mask(), r.sets["w_under"])
    ctrl = c.controller(inputs=r.controller.inputs)
    assert np.array_equal(ctrl.table, r.controller.table)
    assert ctrl.inputs == r.controller.inputs


def test_written_layout_is_scots(example_runs, tmp_path):
    """Line by line SCOTS's write_to_file(StaticController): keywords, order, 17 digits."""
    s, r = example_runs["robot"]
    p = scots.write_controller(r.controller, tmp_path / "c.scs", warn=False)
    lines = p.read_text().splitlines()
    assert lines[:8] == ["#SCOTS:v0.2", "#TYPE:STATICCONTROLLER", "#SCOTS:STATE_SPACE",
                         "#TYPE:UNIFORMGRID", "#MEMBER:DIM", "2", "#VECTOR:ETA", "#BEGIN:2"]
    assert lines[8] == "0.10000000000000001"              # max_digits10, like SCOTS
    i = lines.index("#VECTOR:LOWER_LEFT")
    assert lines[i + 2:i + 4] == ["0.050000000000000003"] * 2   # grid points = cell centres
    i = lines.index("#VECTOR:UPPER_RIGHT")
    assert lines[i + 2:i + 4] == ["1.95"] * 2
    i = lines.index("#SCOTS:INPUT_SPACE")
    assert lines[i + 1] == "#TYPE:UNIFORMGRID"
    assert "#TYPE:WINNINGDOMAIN" in lines and "#MATRIX:DATA" in lines
    i = lines.index("#MATRIX:DATA")
    assert lines[i + 1] == "#BEGIN:400 9"           # 400 states, a 3 × 3 input grid
    first = lines[i + 2].split()
    cell = int(first[0])
    assert r.controller.table[cell] >= 0 and len(first) == 2
    assert lines[-1] == "#END"


def test_input_grid():
    g, ids = scots.input_grid([[0, 0], [0.2, 0], [-0.2, 0], [0, 0.2], [0, -0.2]])
    assert g.n == (3, 3)
    pts = g.points(ids)
    assert np.allclose(pts, [[0, 0], [0.2, 0], [-0.2, 0], [0, 0.2], [0, -0.2]])
    g, ids = scots.input_grid([[-1], [-0.5], [0], [0.5], [1]])
    assert g.n == (5,) and ids.tolist() == [0, 1, 2, 3, 4]
    g, ids = scots.input_grid([[]])          # autonomous: the one-point grid {0}
    assert g.n == (1,) and ids.tolist() == [0]
    with pytest.raises(SpecError):
        scots.input_grid([[0], [1], [np.pi]])


def test_alignment():
    from satsynth.model.grid import Grid
    aligned = Grid((Fraction(-1, 20),), (Fraction(21, 20),), (11,), (False,))   # centres k/10
    assert scots.scots_aligned(aligned)
    shifted = Grid((Fraction(0),), (Fraction(1),), (10,), (False,))             # centres .05+k/10
    assert not scots.scots_aligned(shifted)


# -- hand-written files in SCOTS's documented format -----------------------------------------------
def test_hand_written_controller_matrix_form():
    f = scots.read(DATA / "scots_controller.scs")
    assert f.type == "STATICCONTROLLER" and f.version == "v0.2"
    g = f.satsynth_grid()
    assert g.n == (4, 3)
    assert g.lo == (Fraction(0), Fraction(0)) and g.hi == (Fraction(2), Fraction(3, 4))
    assert f.input_grid.n == (3,)
    assert np.allclose(f.input_points()[:, 0], [-0.5, 0.0, 0.5])
    assert f.domain_rows == 12 and f.domain_cols == 3
    assert f.valid_inputs()[0] == [1] and f.valid_inputs()[5] == [0, 2]
    assert f.valid_inputs()[11] == [2] and f.valid_inputs()[1] == []
    assert np.flatnonzero(f.mask()).tolist() == [0, 5, 11]
    c = f.controller()                         # inputs = the grid points that occur
    assert c.inputs == [[-0.5], [0.0], [0.5]]
    assert c.table[[0, 5, 11]].tolist() == [1, 0, 2] and (np.delete(c.table, [0, 5, 11]) == -1).all()
    c = f.controller(inputs=[[0.5], [0.0], [-0.5]])   # the lowest valid input index wins
    assert c.table[[0, 5, 11]].tolist() == [1, 0, 0]
    # cell 5 = index (1, 1): centre (0.75, 0.375); the locator finds it
    assert g.cell_of(np.array([[0.75, 0.375]]))[0] == 5
    assert np.allclose(g.cell_center(np.array([5])), [[0.75, 0.375]])


def test_hand_written_controller_vector_form():
    f = scots.read(DATA / "scots_controller_vector.scs")
    assert f.domain_cols == 1
    g = f.satsynth_grid()
    assert g.n == (11,)
    assert abs(float(g.lo[0]) + 1.1) < 1e-12 and abs(float(g.hi[0]) - 1.1) < 1e-12
    assert f.valid_inputs()[3] == [1] and f.valid_inputs()[4] == [0] and f.valid_inputs()[10] == [1]
    c = f.controller(inputs=[[2.0], [1.0]])
    assert c.table[[3, 4, 10]].tolist() == [0, 1, 0]
    assert scots.scots_aligned(g)


def test_hand_written_set_of_gridpoints():
    f = scots.read(DATA / "scots_target.scs")
    assert f.type == "SET_OF_GRIDPOINTS"
    g = f.satsynth_grid()
    assert g.n == (51, 51, 35) and g.size == 91035
    m = f.mask()
    assert np.flatnonzero(m).tolist() == [97, 98, 148, 88583]
    assert np.allclose(f.grid.points([97, 88583]), [[9.2, 0.2, -3.4], [9.4, 0.4, 3.4]])
    assert np.allclose(g.cell_center(np.array([97, 88583])), [[9.2, 0.2, -3.4], [9.4, 0.4, 3.4]])


@pytest.mark.parametrize("text,what", [
    ("#SCOTS:v0.2\n", "#TYPE"),
    ("#SCOTS:v0.2\n#TYPE:UNIFORMGRID\n#MEMBER:DIM\n1\n#VECTOR:ETA\n#BEGIN:1\n0.5\n#END\n", "LOWER_LEFT"),
    ("#SCOTS:v0.2\n#TYPE:UNIFORMGRID\n#MEMBER:DIM\n1\n#VECTOR:ETA\n#BEGIN:1\n0.5\n#END\n"
     "#VECTOR:LOWER_LEFT\n#BEGIN:1\n0\n#END\n#VECTOR:UPPER_RIGHT\n#BEGIN:1\n0.7\n#END\n", "grid point"),
    ("#SCOTS:v0.2\n#TYPE:UNIFORMGRID\n#MEMBER:DIM\n1\n#VECTOR:ETA\n#BEGIN:2\n0.5\n#END\n", "values"),
])
def test_bad_files(tmp_path, text, what):
    p = tmp_path / "bad.scs"
    p.write_text(text)
    with pytest.raises(SpecError, match=what):
        scots.read(p)


def test_domain_size_must_match_grid(tmp_path):
    text = (DATA / "scots_controller.scs").read_text().replace("#BEGIN:12 3", "#BEGIN:13 3")
    p = tmp_path / "c.scs"
    p.write_text(text)
    with pytest.raises(SpecError, match="13 states"):
        scots.read(p)


# -- CLI ------------------------------------------------------------------------------------------
def test_cli_export_import(tmp_path, capsys):
    """robot-scots (a grid SCOTS reads back exactly; tests/test_scots_reader.py): export every
    set and the controller, import the controller back."""
    run = tmp_path / "run"
    spec = str(EXAMPLES / "robot-scots.toml")
    assert cli.main(["run", spec, "--out", str(run), "-q"]) == 0
    assert cli.main(["scots-export", str(run), "-o", str(tmp_path / "scs"), "--sets", "all"]) == 0
    for f in ("grid.scs", "w_under.scs", "w_over.scs", "controller.scs"):
        assert (tmp_path / "scs" / f).exists()
    assert cli.main(["scots-import", str(tmp_path / "scs" / "controller.scs"), "-o",
                     str(tmp_path / "imp"), "--spec", spec]) == 0
    c0 = runs.load_controller(run / "controller.npz")
    c1 = runs.load_controller(tmp_path / "imp" / "controller.npz")
    assert np.array_equal(c0.table, c1.table) and c1.grid == c0.grid
    # a grid mismatch is bad input
    assert cli.main(["scots-import", str(tmp_path / "scs" / "controller.scs"), "-o",
                     str(tmp_path / "imp2"), "--spec", spec, "--eta", "0.05"]) == 2
    assert "differs" in capsys.readouterr().err


# -- the abstraction as JSON ---------------------------------------------------------------------
@pytest.mark.parametrize("name,eta,suffix", [("robot", [0.1], ".json"), ("dubins", [0.2], ".json.gz"),
                                             ("two-cell", None, ".json"),
                                             ("two-cell-no-epsilon", None, ".json")])
def test_abstraction_json_round_trip(tmp_path, name, eta, suffix):
    s = load(EXAMPLES / f"{name}.toml")
    if eta:
        s = s.with_eta(eta)
    a, _ = pipeline.build_abstraction(s)
    p = abstraction_json.save(a, tmp_path / f"a{suffix}")
    b = abstraction_json.load(p)
    assert b.n_cells == a.n_cells and b.n_inputs == a.n_inputs and b.grid == a.grid
    assert np.array_equal(b.valid, a.valid) and np.array_equal(b.b_under, a.b_under)
    r0, r1 = pipeline.synthesize(a), pipeline.synthesize(b)
    for k in r0.sets:
        assert np.array_equal(r0.sets[k], r1.sets[k]), k
    assert np.array_equal(r0.controller.table, r1.controller.table)
    for key in ("f_over", "f_under"):
        assert np.array_equal(getattr(a, key).sizes(), getattr(b, key).sizes())
        assert np.array_equal(getattr(a, key).sink, getattr(b, key).sink)


def test_abstraction_json_documented_fields(tmp_path):
    s = load(EXAMPLES / "robot.toml")
    a, _ = pipeline.build_abstraction(s)
    d = abstraction_json.to_json(a)
    assert d["format"] == "satsynth-abstraction-json" and d["version"] == 1
    assert d["f_over"]["kind"] == "box"
    assert len(d["f_over"]["lo"]) == a.n_cells * a.n_inputs
    assert sorted(d["removed"]) == np.flatnonzero(~a.valid).tolist()
    bad = dict(d, format="something")
    with pytest.raises(SpecError):
        abstraction_json.from_json(bad)
    lo = [list(r) for r in d["f_over"]["lo"]]
    hi = [list(r) for r in d["f_over"]["hi"]]
    hi[0] = [99, 0]                       # beyond the grid on a non-periodic dimension
    with pytest.raises(SpecError, match="outside the grid"):
        abstraction_json.from_json(dict(d, f_over=dict(d["f_over"], lo=lo, hi=hi)))


def test_cli_abstraction_export_run(tmp_path, capfd):
    p = tmp_path / "a.json"
    assert cli.main(["abstraction-export", str(EXAMPLES / "robot.toml"), "-o", str(p)]) == 0
    assert cli.main(["abstraction-run", str(p), "--backend", "bdd", "--out", str(tmp_path / "r")]) == 0
    out = capfd.readouterr().out
    assert "backend bdd" in out
    sets, _ = runs.load_sets(tmp_path / "r" / "sets.npz")
    assert int(sets["w_under"].sum()) == 372


@pytest.mark.parametrize("fu_succ,fu_sink", [([[], [2], [2]], [0]),      # φ in Fu, not in Fo
                                             ([[0], [2], [2]], [])])     # a cell of Fu not in Fo
def test_abstraction_json_fu_outside_fo_refused(fu_succ, fu_sink):
    """Fu ⊆ Fo (SPEC §3) is what the fixed points rely on: an imported abstraction that breaks
    it stops with the field and the pair named, instead of giving a silently wrong W̲."""
    from satsynth.errors import SpecError
    d = {"format": abstraction_json.FORMAT, "version": 1, "n_cells": 3, "n_inputs": 1,
         "grid": None, "b_under": [2], "b_over": [2],
         "f_over": {"kind": "list", "successors": [[1], [2], [2]], "sink": []},
         "f_under": {"kind": "list", "successors": fu_succ, "sink": fu_sink}}
    with pytest.raises(SpecError, match=r"f_under.*cell 0, input 0"):
        abstraction_json.from_json(d)
    d["f_under"] = {"kind": "list", "successors": [[1], [2], [2]], "sink": []}
    assert abstraction_json.from_json(d).n_cells == 3          # a consistent one still loads


def test_abstraction_npz_fu_outside_fo_refused(tmp_path):
    from satsynth.errors import SpecError
    a, _ = pipeline.build_abstraction(load(EXAMPLES / "robot.toml"))
    p = next(p for p in range(a.f_under.n_pairs) if not a.f_under.empty()[p])
    a.f_under.lo[p] = a.f_over.hi[p] + 1          # Fu box moved outside Fo
    a.f_under.hi[p] = a.f_over.hi[p] + 1
    runs.save_abstraction(a, tmp_path / "bad.npz")
    with pytest.raises(SpecError, match="not a subset"):
        runs.load_abstraction(tmp_path / "bad.npz")
