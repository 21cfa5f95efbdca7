"""Machine-readable output and the notebook API (issue 13 §3–§5): --json documents, the varmap,
the formula API's covers, RunResult's views, load_run, and simulation outside W̲."""
from __future__ import annotations

import json

import numpy as np
import pytest

import satsynth
from satsynth import cli
from satsynth.errors import SpecError
from satsynth.formats import runs
from satsynth.synthesis import pipeline
from satsynth.synthesis.controller import NO_INPUT, simulate

from support import EXAMPLES, example_run, load_example

ROBOT = str(EXAMPLES / "robot.toml")


@pytest.fixture(scope="module")
def robot_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("robot-run")
    assert cli.main(["run", ROBOT, "--out", str(out), "-q"]) == 0
    return out


# -- --json ---------------------------------------------------------------------------------
def test_run_json_is_the_summary_and_the_table_moves_to_stderr(tmp_path, capsys):
    assert cli.main(["run", ROBOT, "--out", str(tmp_path), "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    saved = json.loads((tmp_path / "summary.json").read_text())
    assert doc == {**saved, "run_dir": str(tmp_path)}
    assert (doc["w_under"], doc["w_over"], doc["cells"]) == (372, 376, 376)
    assert "W_under (eq. 4)" in cap.err and "L_over over-approximates" in cap.err


def test_crosscheck_json_and_crosscheck_file(tmp_path, capsys):
    assert cli.main(["crosscheck", ROBOT, "--backends", "explicit,bdd", "--no-extras", "--json",
                     "--out", str(tmp_path)]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc == json.loads((tmp_path / "crosscheck.json").read_text())
    assert doc["verdict"] == "AGREE" and doc["backends"] == ["explicit", "bdd"]
    assert doc["sets"]["explicit"] == doc["sets"]["bdd"]
    assert doc["sets"]["bdd"]["w_under"] == 372 and doc["controller_cells"]["bdd"] == 372
    assert all(doc["agree"].values()) and set(doc["agree"]) >= {"w_under", "controller"}
    assert "crosscheck: AGREE" in cap.err


def test_verify_reach_json(capsys):
    assert cli.main(["verify-reach", ROBOT, "--sample", "4", "--jobs", "1", "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    assert doc["boxes"] == 4 and doc["queries"] == 16 and doc["proved"] == 16
    assert doc["ok"] and doc["failures"] == [] and doc["verdict"] == "all boxes proved"
    assert "all boxes proved" in cap.err


def test_simulate_json(robot_dir, capsys):
    assert cli.main(["simulate", ROBOT, "--run", str(robot_dir), "--x0", "0.3,0.3",
                     "--x0", "1.95,0.05", "--steps", "20", "--json"]) == 0
    cap = capsys.readouterr()
    doc = json.loads(cap.out)
    a, b = doc["trajectories"]
    assert a["status"] == "ok" and a["steps"] == 20 and a["share_in_w_under"] == 1.0
    assert b["status"] == "no-input" and b["steps"] == 0
    assert b["message"] == "stopped after 0 steps: no input at (1.95, 0.05), in W_over \\ W_under"
    assert "no-input" in cap.err and not doc["autonomous"]


# -- varmap and the formula API ---------------------------------------------------------------
def test_varmap_maps_real_points_to_bits(tmp_path, capsys):
    vm = tmp_path / "vm.json"
    assert cli.main(["export", str(EXAMPLES / "dubins.toml"), "--eta", "0.25", "--what",
                     "w_over", "-o", str(tmp_path / "w.cnf"), "--varmap", str(vm)]) == 0
    m = json.loads(vm.read_text())
    g = m["grid"]
    assert g["state_names"] == ["x1", "x2", "x3"] and g["periodic"] == [False, False, True]
    assert g["n"] == [8, 12, 26] and g["lo"][:2] == ["0", "0"] and g["hi"][:2] == ["2", "3"]
    assert g["eta"][:2] == ["1/4", "1/4"] and g["eta_float"][:2] == [0.25, 0.25]
    assert m["inputs"] == [[-1.0], [-0.5], [0.0], [0.5], [1.0]]
    names = [v["name"] for v in m["variables"] if v["role"] == "state"]
    assert names[:3] == ["x1_0", "x1_1", "x1_2"] and "x3_4" in names and "x0_0" not in names
    # a point to its bits with the varmap alone, and the file's cell is the formula's cell
    point = [1.1, 2.3, -0.7]
    idx = [int((p - lo) / e) for p, lo, e in zip(point, g["lo_float"], g["eta_float"])]
    bits = {v["name"]: (idx[v["dim"]] >> v["bit"]) & 1 for v in m["variables"]
            if v["role"] == "state"}
    s = load_example("dubins", [0.25])
    cell = int(s.grid.cell_of(np.array([point]))[0])
    assert s.grid.unflat(cell).tolist() == idx and bits["x1_0"] == idx[0] & 1


def test_boxes_are_one_cover_and_pair_up():
    """boxes() enumerated afresh on every call gave different covers (100 then 96 cubes on the
    robot); now one enumeration, and boxes()[i] / boxes(real=True)[i] are the same box."""
    from satsynth.abstraction import abstract, load
    from satsynth.formats.formulas import compute
    a = abstract(load(EXAMPLES / "robot.toml"))
    w = compute(a, what=["w_under"])["w_under"]
    first, second = w.boxes(), w.boxes()
    assert first == second and w.cubes() == w.cubes()
    real = w.boxes(real=True)
    assert len(real) == len(first)
    mask = np.zeros(a.n_cells, bool)
    for (lo, hi), (rlo, rhi) in zip(first, real):
        assert rlo == tuple(a.grid.line(d, lo[d]) for d in range(2))
        assert rhi == tuple(a.grid.line(d, hi[d] + 1) for d in range(2))
        mask |= a.grid.box_mask(list(zip(lo, hi)))
    assert mask.sum() == 372 and np.array_equal(mask, w.cell_mask())


# -- the notebook API -------------------------------------------------------------------------
def test_grid_sets_to_json_html():
    s, r = example_run("robot")
    g = r.grid_sets()
    assert g.names == ("x1", "x2") and g["w_under"].shape == (20, 20)
    assert np.allclose(g.coords[0], np.arange(20) * 0.1 + 0.05)
    k = int(s.grid.cell_of(np.array([[0.35, 1.25]]))[0])        # cell (3, 12)
    assert g["w_under"][3, 12] == r.sets["w_under"][k] and g.controller[3, 12] == \
        r.controller.table[k]
    assert int((~g.valid).sum()) == 24
    assert json.loads(r.to_json()) == json.loads(json.dumps(r.summary()))
    html = r._repr_html_()
    assert "<table>" in html and "w_under" in html and "98.9%" in html
    assert "reached with positive probability" in html          # the meaning of L̄


def test_load_run_returns_the_same_object(robot_dir):
    s, r = example_run("robot")
    back = satsynth.load_run(robot_dir)
    assert isinstance(back, pipeline.RunResult)
    b = back.summary()
    assert b == {**json.loads((robot_dir / "summary.json").read_text()),
                 "peak_memory_mb": b["peak_memory_mb"]}
    assert set(back.sets) == {"b_under", "b_over", "w_under", "w_over", "l_over", "worst_case",
                               "w_over_tight"}
    for k in back.sets:
        assert np.array_equal(back.sets[k], r.sets[k]), k
    assert np.array_equal(back.controller.table, r.controller.table)
    assert back.controller([0.3, 0.3]) == r.controller([0.3, 0.3])
    geo = back.geometry
    assert geo.target == s.target and geo.obstacles == s.obstacles
    assert np.array_equal(geo.valid, s.valid_mask())
    assert back.grid_sets()["w_under"].shape == (20, 20)
    with pytest.raises(SpecError, match="--save-abstraction"):
        back.abstraction.f_over.members(0)


def test_load_run_with_abstraction_and_finite(tmp_path):
    assert cli.main(["run", ROBOT, "--out", str(tmp_path / "a"), "-q",
                     "--save-abstraction"]) == 0
    back = satsynth.load_run(tmp_path / "a")
    assert back.abstraction.f_over.n_edges() == back.summary()["abstraction"]["fo_successor_cells"]
    assert len(back.abstraction.f_over.members(5)) > 0
    assert cli.main(["run", str(EXAMPLES / "two-cell.toml"), "--out", str(tmp_path / "f"),
                     "-q"]) == 0
    fin = satsynth.load_run(tmp_path / "f")
    assert fin.sets["w_under"].tolist() == [True, True] and fin.geometry.grid is None
    with pytest.raises(SpecError, match="no manifest.json"):      # read through open_run
        satsynth.load_run(tmp_path)
    with pytest.raises(SpecError, match="no such run directory"):
        satsynth.load_run(tmp_path / "missing")
    with pytest.raises(SpecError, match="a run of another system"):
        satsynth.load_run(tmp_path / "a", spec=EXAMPLES / "vanderpol.toml")
    assert satsynth.load_run(tmp_path / "a", spec=ROBOT).system.name == "robot"


# -- simulation outside W̲ (SPEC §5) ----------------------------------------------------------
def test_several_inputs_stop_with_no_input_outside_w_under():
    s, r = example_run("robot")
    corner = [1.95, 0.05]                                  # in W̄ ∖ W̲
    assert r.controller(corner) is None
    states, used, status = simulate(s, r.controller, [corner, [0.3, 0.3]], 10, seed=1)
    assert list(status) == ["no-input", "ok"]
    assert np.isnan(states[1:, 0]).all() and (used[:, 0] == NO_INPUT).all()


def test_autonomous_system_simulates_everywhere():
    """Van der Pol at η = 0.25: W̲ is empty, yet with one input the loop runs everywhere."""
    s, r = example_run("vanderpol")
    assert not r.sets["w_under"].any()
    states, used, status = simulate(s, r.controller, [[-1.0, -2.5], [0.5, 0.5]], 15, seed=0)
    assert list(status) == ["ok", "ok"] and (used == 0).all()
    assert not np.isnan(states).any()


def test_simulate_uses_the_step_two_table_when_present():
    """#12's reach_table: Controller.input_index gives its input outside W̲; simulate only
    calls input_index, so such a controller drives the state on (no 'no-input' stop)."""
    s, r = example_run("robot")
    from satsynth.synthesis.controller import Controller

    class WithReach(Controller):
        def input_index(self, states):
            k = super().input_index(states)
            ids = self.grid.cell_of(states)
            return np.where((k == NO_INPUT) & (ids >= 0), 3, k).astype(np.int32)
    c = WithReach(r.controller.grid, r.controller.inputs, r.controller.table)
    states, used, status = simulate(s, c, [[1.95, 0.05]], 3, seed=1)
    assert status[0] in ("ok", "left-region") and used[0, 0] == 3
