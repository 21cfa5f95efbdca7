"""The functional leftovers of the ω-regular specifications (issue 18; each case failed before
its fix): every reader of a product run refuses a resealed ``automaton.hoa`` that is not the
spec's automaton; ``[spec] automaton`` stays inside the spec's directory and a directory or a
FIFO given as the automaton is said to be one."""
from __future__ import annotations

import os
import re
import shutil

import numpy as np
import pytest

from satsynth.cli import main

from support import EXAMPLES, one_error, reseal, run_cli

PATROL = EXAMPLES / "robot-patrol.toml"


def patrol_spec(d, automaton: str):
    """robot-patrol.toml in ``d`` with ``[spec] automaton = automaton``."""
    d.mkdir(parents=True, exist_ok=True)
    text = PATROL.read_text().replace('automaton = "robot-patrol.hoa"',
                                      f'automaton = "{automaton}"')
    (d / "p.toml").write_text(text)
    return d / "p.toml"


@pytest.fixture(scope="module")
def patrol(tmp_path_factory):
    """robot-patrol (GF a ∧ GF b) at η = 0.2: a small product run."""
    d = tmp_path_factory.mktemp("leftovers") / "r"
    assert main(["run", str(PATROL), "--eta", "0.2", "--out", str(d), "-q"]) == 0
    return d


@pytest.mark.parametrize("cmd", ["simulate", "plot"])
def test_every_reader_refuses_a_resealed_automaton(patrol, tmp_path, capsys, cmd):
    d = tmp_path / "forged"
    shutil.copytree(patrol, d)
    hoa = d / "automaton.hoa"
    hoa.write_text(re.sub(r"\{[12]\}", "{2}", hoa.read_text()))    # every state accepting
    reseal(d)
    out = tmp_path / "fig.png"
    argv = ([cmd, str(PATROL), "--run", str(d), "--x0", "0.3,0.3", "--steps", "5"]
            + (["-o", str(out)] if cmd == "plot" else []))
    rc, _, err = run_cli(capsys, argv)
    one_error(rc, err, str(hoa), "is not the spec's automaton", "priority")
    assert not out.exists()
    rc, _, err = run_cli(capsys, [cmd, str(PATROL), "--run", str(patrol), "--x0", "0.3,0.3",
                                  "--steps", "5"] + (["-o", str(out)] if cmd == "plot" else []))
    assert rc == 0, err                  # the run itself is read


@pytest.mark.parametrize("where", ["parent", "absolute", "dot-dot inside"])
def test_the_automaton_path_stays_in_the_spec_directory(tmp_path, capsys, where):
    shutil.copy(EXAMPLES / "robot-patrol.hoa", tmp_path / "outside.hoa")
    given = {"parent": "../outside.hoa", "absolute": str(tmp_path / "outside.hoa"),
             "dot-dot inside": "sub/../../outside.hoa"}[where]
    spec = patrol_spec(tmp_path / "specs", given)
    rc, _, err = run_cli(capsys, ["automaton", str(spec)])
    why = "is an absolute path" if where == "absolute" else "outside the spec file's directory"
    one_error(rc, err, "spec.automaton", why, "relative to the spec")


def test_the_automaton_path_may_go_down_and_back(tmp_path, capsys):
    (tmp_path / "specs" / "aut").mkdir(parents=True)
    shutil.copy(EXAMPLES / "robot-patrol.hoa", tmp_path / "specs" / "aut" / "p.hoa")
    spec = patrol_spec(tmp_path / "specs", "aut/../aut/p.hoa")
    rc, out, err = run_cli(capsys, ["automaton", str(spec)])
    assert rc == 0 and out.startswith("HOA: v1"), err


@pytest.mark.parametrize("kind", ["directory", "fifo", "missing"])
def test_an_automaton_that_is_no_file_says_what_it_is(tmp_path, capsys, kind):
    spec = patrol_spec(tmp_path, "x.hoa")
    if kind == "directory":
        (tmp_path / "x.hoa").mkdir()
    elif kind == "fifo":
        os.mkfifo(tmp_path / "x.hoa")
    words = {"directory": "is a directory", "fifo": "is not a regular file",
             "missing": "no such file"}[kind]
    rc, _, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "o"), "-q"])
    one_error(rc, err, "spec.automaton", words)
    assert not (tmp_path / "o").exists()


# -- labels on a periodic dimension (x2 ∈ [-3, 5), period 8, 16 cells of 1/2) -----------------
def periodic_system(boxes):
    from satsynth.model.automata import translate
    from satsynth.model.system import make_system
    return make_system(region=([0, -3], [1, 5]), eta=[1, 0.5], periodic=[1],
                       inputs=[[0]], noise=([-0.1, -0.1], [0.1, 0.1]), target=None,
                       dynamics=["x1", "x2 + u1"], labels={"a": boxes},
                       automaton=translate("GF a"))


def circle_masks(grid, a, b):
    """may-true / may-false of x2's 16 cells for the angle set ⋃_k [a + 8k, b + 8k], by brute
    force on the grid lines: a closed cell meets it iff it meets one copy, and lies in it iff
    in one copy (copies of a set shorter than the period are disjoint and apart)."""
    from fractions import Fraction as Fr
    meet, inside = [], []
    for j in range(16):
        c0, c1 = grid.line(1, j), grid.line(1, j + 1)
        copies = [(Fr(a) + 8 * k, Fr(b) + 8 * k) for k in range(-4, 5)]
        meet.append(b - a >= 8 or any(lo <= c1 and c0 <= hi for lo, hi in copies))
        inside.append(b - a >= 8 or any(lo <= c0 and c1 <= hi for lo, hi in copies))
    return np.array(meet), ~np.array(inside)


@pytest.mark.parametrize("a,b", [("1", "2.5"),        # inside the period
                                 ("9", "10.5"),       # the same, one period up
                                 ("-12.5", "-11"),    # two periods down, straddling cells
                                 ("4", "6"),          # across the seam 5 ≡ -3
                                 ("4.25", "5"),       # up to the seam: cell 0 touches it
                                 ("-3", "-2.25"),     # from the seam: cell 15 touches it
                                 ("-1", "8"),         # longer than the period
                                 ("2", "3")])         # on grid lines
def test_labels_on_a_periodic_dimension_wrap_exactly(a, b):
    """A label box on a periodic dimension means the same angles in any period (it was
    refused outside [lo, hi]), across the seam too, and a cell touching the seam from the
    other side may carry it (its closure shares the seam point): Labels as brute force on the
    circle, in x2, for both cells of x1."""
    from fractions import Fraction as Fr
    from satsynth.abstraction.labels import Labels
    s = periodic_system({"lo": [0, a], "hi": [1, b]})
    g = s.grid
    lab = Labels.from_boxes(g, np.ones(g.size, bool), s.omega.label_map())
    meet, not_inside = circle_masks(g, Fr(a), Fr(b))
    idx = g.unflat(np.arange(g.size))
    assert (lab.may_true["a"] == meet[idx[:, 1]]).all()
    assert (lab.may_false["a"] == not_inside[idx[:, 1]]).all()


def test_a_box_in_another_period_is_the_same_spec():
    from satsynth.model import canonical
    from satsynth.synthesis.memory_controller import PointLabels
    one, up = periodic_system({"lo": [0, 4], "hi": [1, 6]}), \
        periodic_system({"lo": [0, -12], "hi": [1, -10]})
    assert one.omega.labels == up.omega.labels and canonical.digest(one) == canonical.digest(up)
    pl = PointLabels(("a",), one.omega.label_map())     # points, as simulate wraps them
    pts = one.grid.wrap(np.array([[0.5, 4.5], [0.5, 5.0], [0.5, -2.5], [0.5, -2.0],
                                  [0.5, 3.9], [0.5, 13.0]]))
    assert pl.valuation(pts).tolist() == [1, 1, 1, 1, 0, 1]


@pytest.mark.parametrize("a,b", [("4.25", "5"),       # up to the seam: cell 0 touches it
                                 ("-3", "-2.25"),     # from the seam: cell 15 touches it
                                 ("1", "2.5"),        # away from the seam
                                 ("-3", "5")])        # the whole period
def test_the_target_meets_cells_across_a_periodic_seam(a, b):
    """B̄ = cells whose closure meets B (SPEC §2) on the circle: a target reaching the seam
    lo ≡ hi meets the cell on its other side too (it did not: an over-approximation W̄ built on a
    B̄ one cell short), while B̲ (closure inside B) stays as it is; brute force as for labels."""
    from fractions import Fraction as Fr
    from satsynth.model.system import make_system
    s = make_system(region=([0, -3], [1, 5]), eta=[1, 0.5], periodic=[1], inputs=[[0]],
                    noise=([-0.1, -0.1], [0.1, 0.1]), target=([0, a], [1, b]),
                    dynamics=["x1", "x2 + u1"])
    b_under, b_over = s.target_masks()
    meet, not_inside = circle_masks(s.grid, Fr(a), Fr(b))
    x2 = s.grid.unflat(np.arange(s.grid.size))[:, 1]
    assert (b_over == meet[x2]).all()
    assert (b_under == ~not_inside[x2]).all()
