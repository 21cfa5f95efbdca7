"""What SCOTS v0.2's own reader makes of satsynth's grids (issue 13 §6).

SCOTS's ``read_from_file(UniformGrid&)`` (src/InputOutput.hh) reads DIM, ETA, LOWER_LEFT and
UPPER_RIGHT as doubles, moves them out by η/4 ("make sure that rounding in the UniformGrid
constructor works correctly") and calls ``UniformGrid(dim, lb, ub, eta)`` (src/UniformGrid.hh):

    delta = eta/1E10
    no_l  = llround(|lb|/eta + sign_l*(0.5 - delta))      first = sign_l*no_l*eta
    no_u  = llround(|ub|/eta - sign_u*(0.5 - delta))      n     = sign_u*no_u - sign_l*no_l + 1

and ``itox`` puts grid point k at ``first + k*eta``. :func:`scots_read` below is that rule,
written here on its own (independently of :mod:`satsynth.formats.scots_grid`), applied to the
text of the files satsynth writes.
"""
from __future__ import annotations

import math
import random
from fractions import Fraction

import numpy as np
import pytest

from satsynth import cli
from satsynth.formats import runs, scots
from satsynth.model.grid import Grid
from satsynth.synthesis import pipeline

from support import EXAMPLES, load_example


def llround(x: float) -> int:
    """C's llround: the nearest integer, halves away from zero (a - floor(a) is exact)."""
    a = abs(x)
    r = math.floor(a) + (a - math.floor(a) >= 0.5)
    return int(math.copysign(r, x))


def scots_read(text: str, section: str | None = None) -> list[tuple[float, float, int]]:
    """Per dimension (eta, first grid point, number of points) as SCOTS's reader rebuilds the
    UNIFORMGRID of a file (the one after ``#SCOTS:<section>`` when given)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    i = lines.index(f"#SCOTS:{section}") if section else 0

    def vector(key):
        j = lines.index(f"#VECTOR:{key}", i)
        k = int(lines[j + 1].split(":")[1])
        return [float(v) for v in lines[j + 2:j + 2 + k]]     # std::stringstream >> double
    out = []
    for eta, lb, ub in zip(vector("ETA"), vector("LOWER_LEFT"), vector("UPPER_RIGHT")):
        lb, ub = lb - eta / 4.0, ub + eta / 4.0                  # InputOutput.hh
        delta = eta / 1e10                                       # UniformGrid.hh
        sl, su = (lb > 0) - (lb < 0), (ub > 0) - (ub < 0)
        no_l = llround(abs(lb) / eta + sl * (0.5 - delta))
        no_u = llround(abs(ub) / eta - su * (0.5 - delta))
        out.append((eta, float(sl) * float(no_l) * eta, su * no_u - sl * no_l + 1))
    return out


def reads_back_exactly(g: Grid, text: str) -> bool:
    """SCOTS gets our n cells, and its grid point k of every dimension is our centre k."""
    rd = scots_read(text)
    if tuple(n for _, _, n in rd) != g.n:
        return False
    for d, (eta, first, n) in enumerate(rd):
        pts = first + np.arange(n) * eta                          # itox
        centres = [float(g.lo[d] + (Fraction(k) + Fraction(1, 2)) * g.eta[d]) for k in range(n)]
        if np.max(np.abs(pts - np.array(centres))) > 1e-9 * float(g.eta[d]):
            return False
    return True


def grid_text(g: Grid) -> str:
    return "\n".join(["#SCOTS:v0.2", *scots.ScotsGrid.from_grid(g).lines()])


# what SCOTS reconstructs from every example's grid (at the example's own η): (first, n) per
# dimension; ours are n cells with the first centre lo + η/2
EXPECTED = {
    "robot": [(0.1, 19), (0.1, 19)],                  # ours: 20 from 0.05 — the case
    "robot-scots": [(0.0, 21), (0.0, 21)],            # ours: 21 from 0: exact
    "vanderpol": [(-4.98, 499), (-4.98, 499)],        # ours: 500 from -4.99
    "dubins": [(0.1, 19), (0.1, 29), (-31 * 2 * math.pi / 63, 63)],   # x3 (odd n on [-π, π]) fits
    "dubins-paper": [(0.1, 19), (0.1, 29), (-31 * 2 * math.pi / 63, 63)],
}


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_what_scots_reconstructs_for_every_example(name):
    g = load_example(name).grid
    rd = scots_read(grid_text(g))
    got = [(first, n) for _, first, n in rd]
    for (f, n), (ef, en) in zip(got, EXPECTED[name]):
        assert n == en and f == pytest.approx(ef, abs=1e-12)
    exact = reads_back_exactly(g, grid_text(g))
    assert exact == (name == "robot-scots")
    assert scots.scots_aligned(g) == exact


def test_alignment_rule_agrees_with_scots_reader_on_random_grids():
    """The exact rule (lo/η + ½ an integer) says yes exactly when SCOTS reads the grid back."""
    rng = random.Random(13)
    seen = {True: 0, False: 0}
    for _ in range(400):
        eta = Fraction(rng.choice([1, 2, 5, 25, 125]), rng.choice([10, 100, 1000]))
        n = rng.randint(1, 60)
        k = rng.randint(-80, 80)
        lo = (Fraction(k) + rng.choice([Fraction(1, 2), Fraction(0), Fraction(1, 4),
                                        Fraction(1, 10)])) * eta * rng.choice([1, -1])
        g = Grid((lo,), (lo + n * eta,), (n,), (False,))
        ok = reads_back_exactly(g, grid_text(g))
        assert scots.scots_aligned(g) == ok, (lo, eta, n)
        seen[ok] += 1
    assert seen[True] > 50 and seen[False] > 50


def test_export_refuses_what_scots_would_misread(tmp_path, capsys):
    """robot: exit 2, nothing written, the reason and the nearest representable region —
    each bound moved by at most half a cell, and that region SCOTS reads back exactly."""
    run = tmp_path / "run"
    assert cli.main(["run", str(EXAMPLES / "robot.toml"), "--out", str(run), "-q"]) == 0
    capsys.readouterr()
    assert cli.main(["scots-export", str(run), "-o", str(tmp_path / "scs")]) == 2
    err = capsys.readouterr().err
    assert not (tmp_path / "scs").exists()
    assert "SCOTS would read 19 points from 0.1" in err and "our 20 cells" in err
    assert "region.lo = [-0.05, -0.05], region.hi = [2.05, 2.05]" in err
    from satsynth.formats.scots_grid import nearest_region
    g = load_example("robot").grid
    lo, hi, n = nearest_region(g)
    assert all(abs(a - b) <= g.eta[0] / 2 for a, b in zip(lo + hi, g.lo + g.hi))
    g2 = Grid(lo, hi, n, g.periodic)
    assert g2.eta == g.eta and reads_back_exactly(g2, grid_text(g2))
    with pytest.raises(Exception, match="cannot read this grid back"):
        scots.write_grid(g, tmp_path / "g.scs")
    scots.write_grid(g, tmp_path / "g.scs", strict=False)      # on request: satsynth reads it


@pytest.mark.parametrize("name,eta", [("vanderpol", [0.02]), ("vanderpol", [0.05]),
                                      ("dubins", [0.1])])
def test_nearest_region_is_representable(name, eta):
    from satsynth.formats.scots_grid import nearest_region
    g = load_example(name, eta).grid
    lo, hi, n = nearest_region(g)
    g2 = Grid(lo, hi, n, g.periodic)
    for d in range(g.dim):
        assert abs(lo[d] - g.lo[d]) <= g.eta[d] / 2 and abs(hi[d] - g.hi[d]) <= g.eta[d] / 2
    assert g2.eta == g.eta and reads_back_exactly(g2, grid_text(g2))


def test_exact_round_trip_through_scots_reader(tmp_path):
    """robot-scots: run → scots-export → what SCOTS reads: every winning state's grid point
    (itox) lies at the centre of our cell with that id, its one input is our input; and
    scots-import gives our controller back."""
    run, out = tmp_path / "run", tmp_path / "scs"
    assert cli.main(["run", str(EXAMPLES / "robot-scots.toml"), "--out", str(run), "-q"]) == 0
    assert cli.main(["scots-export", str(run), "-o", str(out)]) == 0
    text = (out / "controller.scs").read_text()
    ctrl = runs.load_controller(run / "controller.npz")
    g = ctrl.grid
    (ex, fx, nx), (ey, fy, ny) = scots_read(text, "STATE_SPACE")
    assert (nx, ny) == g.n
    ins = scots_read(text, "INPUT_SPACE")
    lines = text.splitlines()
    j = lines.index("#MATRIX:DATA")
    rows = [ln.split() for ln in lines[j + 2:lines.index("#END", j)]]
    assert len(rows) == int(ctrl.domain.sum())
    for row in rows:
        i, u = int(row[0]), int(row[1])
        x = np.array([[fx + (i % nx) * ex, fy + (i // nx) * ey]])     # itox
        assert int(g.cell_of(x)[0]) == i
        assert np.allclose(x[0], g.cell_center(np.array([i]))[0], rtol=0, atol=1e-12)
        (e0, f0, n0), (e1, f1, n1) = ins
        point = [f0 + (u % n0) * e0, f1 + (u // n0) * e1]
        assert np.allclose(point, ctrl.inputs[int(ctrl.table[i])], rtol=0, atol=1e-12)
    assert cli.main(["scots-import", str(out / "controller.scs"), "-o", str(tmp_path / "imp"),
                     "--spec", str(EXAMPLES / "robot-scots.toml")]) == 0
    back = runs.load_controller(tmp_path / "imp" / "controller.npz")
    assert np.array_equal(back.table, ctrl.table) and back.grid == g


def test_import_makes_scots_points_our_cell_centres(tmp_path):
    """A grid as SCOTS builds and writes it (any lb, ub, η): read back, SCOTS's grid point k
    is located in our cell k, at its centre — import never shifts anything."""
    rng = random.Random(7)
    for t in range(60):
        eta = rng.choice([0.1, 0.05, 0.2, 0.3, 0.025, 1 / 3])
        lb = rng.uniform(-5, 5)
        ub = lb + rng.uniform(0, 4)
        delta = eta / 1e10
        sl, su = (lb > 0) - (lb < 0), (ub > 0) - (ub < 0)
        no_l = llround(abs(lb) / eta + sl * (0.5 - delta))
        no_u = llround(abs(ub) / eta - su * (0.5 - delta))
        n = su * no_u - sl * no_l + 1
        if n < 1:
            continue
        first = float(sl) * float(no_l) * eta
        p = tmp_path / f"g{t}.scs"
        p.write_text("\n".join(["#SCOTS:v0.2", "#TYPE:UNIFORMGRID", "#MEMBER:DIM", "1",
                                "#VECTOR:ETA", "#BEGIN:1", f"{eta:.17g}", "#END",
                                "#VECTOR:LOWER_LEFT", "#BEGIN:1", f"{first:.17g}", "#END",
                                "#VECTOR:UPPER_RIGHT", "#BEGIN:1",
                                f"{first + eta * (n - 1):.17g}", "#END"]) + "\n")
        g = scots.read(p).satsynth_grid()
        assert g.n == (n,)
        pts = first + np.arange(n) * eta                         # SCOTS's itox
        assert np.array_equal(g.cell_of(pts[:, None]), np.arange(n))
        assert np.allclose(g.cell_center(np.arange(n))[:, 0], pts, rtol=0, atol=1e-9 * eta)


def test_input_grids_are_read_back_by_scots():
    """The input grid's step divides every input value, so SCOTS reads the same points."""
    for inputs in ([[0, 0], [0.2, 0], [-0.2, 0], [0, 0.2], [0, -0.2]],
                   [[-1], [-0.5], [0], [0.5], [1]], [[]], [[0.3], [0.5]], [[0.3]]):
        g, ids = scots.input_grid(inputs)
        text = "\n".join(["#SCOTS:v0.2", *g.lines()])
        rd = scots_read(text)
        assert tuple(n for _, _, n in rd) == g.n
        pts = [[f + ((i // int(np.prod([r[2] for r in rd[:d]]))) % n) * e
                for d, (e, f, n) in enumerate(rd)] for i in ids]
        want = [[float(v) for v in u] or [0.0] for u in inputs]
        assert np.allclose(pts, want, rtol=0, atol=1e-12)


def test_an_empty_controller_imports_as_no_input_anywhere(tmp_path, capsys):
    """A STATICCONTROLLER with an empty winning domain (a run whose W̲ is empty) imports without
    --spec: every cell without an input, the inputs those of the input grid (found by the fuzz
    test: argmax over zero inputs was an internal error)."""
    from satsynth.synthesis.controller import NO_INPUT, Controller
    g = Grid((Fraction(-1, 8),), (Fraction(9, 8),), (5,), (False,))
    ctrl = Controller(g, [[0.0], [0.25]], np.full(5, NO_INPUT, dtype=np.int32))
    path = scots.write_controller(ctrl, tmp_path / "empty.scs")
    f = scots.read(path)
    c = f.controller()
    assert (c.table == NO_INPUT).all() and not c.domain.any() and len(c.inputs) == 2
    assert cli.main(["scots-import", str(path), "-o", str(tmp_path / "imp")]) == 0
    back = runs.load_controller(tmp_path / "imp" / "controller.npz")
    assert (back.table == NO_INPUT).all()
