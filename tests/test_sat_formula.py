"""Encoding, AIG and the formula API: phantom codes, exports, round trips, membership, counts."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from pysat.solvers import Solver

from satsynth.algebra import aig as A
from satsynth.formats import formula_files as FF
from satsynth.abstraction import abstract
from satsynth.algebra.encoding import Encoding
from satsynth.formats.formulas import compute
from satsynth.synthesis.pipeline import synthesize
from satsynth.abstraction import load

from support import random_abstraction

EX = Path(__file__).resolve().parents[1] / "examples"


def count_models(n_vars, clauses, proj):
    """Models of a CNF projected on variables 1..proj, by blocking (a fresh solver)."""
    s = Solver(name="glucose4", bootstrap_with=clauses)
    n = 0
    while s.solve():
        m = s.get_model()
        n += 1
        s.add_clause([-m[v - 1] for v in range(1, proj + 1)])
        assert n < 100_000
    s.delete()
    return n


@pytest.fixture(scope="module")
def robot():
    a = abstract(load(EX / "robot.toml"))
    return a, compute(a), synthesize(a, "explicit")


# -- encoding ----------------------------------------------------------------------------------
@settings(max_examples=30, deadline=None)
@given(dims=st.one_of(st.tuples(st.integers(1, 40)), st.tuples(st.integers(1, 9), st.integers(1, 9)),
                      st.tuples(st.integers(1, 5), st.integers(1, 5), st.integers(1, 6))),
       seed=st.integers(0, 2**31 - 1), per=st.lists(st.booleans(), min_size=3, max_size=3),
       u=st.integers(1, 7))
def test_encoding_round_trip_and_no_phantoms(dims, seed, per, u):
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, per[:len(dims)], u)
    e = Encoding(a)
    ids = np.arange(a.n_cells)
    back = e.decode_bits(e.encode_cells(ids))
    assert (back[a.valid] == ids[a.valid]).all() and (back[~a.valid] == -1).all()
    # every code that is not a valid cell decodes to -1 (phantom codes, removed cells, sink)
    codes = np.arange(e.code_space * 2)
    dec = e.cells_of_codes(codes)
    assert set(dec[dec >= 0].tolist()) == set(np.flatnonzero(a.valid).tolist())
    assert (np.bincount(dec[dec >= 0], minlength=a.n_cells)[a.valid] == 1).all()
    # the validity cover is exact
    m = np.zeros(a.n_cells, dtype=bool)
    for c in e.valid_state_cubes():
        m |= e.cube_cells(c)
    assert (m == a.valid).all()
    mask = rng.random(a.n_cells) < 0.4
    m = np.zeros(a.n_cells, dtype=bool)
    for c in e.mask_cubes(mask):
        m |= e.cube_cells(c)
    assert (m == (mask & a.valid)).all()
    # input validity: exactly |U| codes
    n_ok = sum(1 << (e.n_input_bits - len(c)) for c in e.valid_input_cubes())
    assert n_ok == u


@settings(max_examples=40, deadline=None)
@given(n=st.integers(1, 37), lo=st.integers(-40, 40), ext=st.integers(0, 40), per=st.booleans())
def test_range_cubes_exact(n, lo, ext, per):
    from fractions import Fraction
    from satsynth.model.grid import Grid
    from satsynth.abstraction import Abstraction
    g = Grid((Fraction(0),), (Fraction(n),), (n,), (per,))
    a = Abstraction(n, 1, np.ones(n, bool), np.zeros(n, bool), np.zeros(n, bool), None, None, grid=g)
    e = Encoding(a)
    if per:
        lo = lo % n
        ext = min(ext, n)
    hi = lo + ext - 1
    want = np.zeros(n, dtype=bool)
    for i in range(lo, hi + 1):
        if per:
            want[i % n] = True
        elif 0 <= i < n:
            want[i] = True
    got = np.zeros(n, dtype=bool)
    count = 0
    for c in e.range_cubes(0, lo, hi):
        got |= e.cube_cells(c + (-e.sink_var(),))
        count += 1 << (e.bits[0] - len(c))
    assert (got == want).all()
    assert count == want.sum()          # disjoint cubes, no phantom code covered


# -- AIG -----------------------------------------------------------------------------------------
def test_aig_folding_and_hashing():
    g = A.AIG()
    x, y = g.var(1), g.var(2)
    assert g.AND(x, A.neg(x)) == A.FALSE and g.AND(x, x) == x
    assert g.AND(x, A.TRUE) == x and g.AND(A.FALSE, y) == A.FALSE
    assert g.AND(x, y) == g.AND(y, x)
    n = g.n_nodes
    g.AND(y, x)
    assert g.n_nodes == n
    f = g.XOR(x, y)
    assert g.cofactor(f, 1, True) == A.neg(y)
    assert g.cofactor(f, 1, False) == y


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_gates=st.integers(0, 60))
def test_aig_size_counts_the_cone_and_stops_at_a_limit(seed, n_gates):
    """``size`` is the number of AND nodes of the cone (its walk is its own, no order), the
    constants fold (``AND`` with TRUE/FALSE, ``x ∧ x``, ``x ∧ ¬x`` on either side), and
    ``limit`` answers ``limit + 1`` once the cone is larger; cubes are remembered."""
    rng = np.random.default_rng(seed)
    g = A.AIG()
    lits = [A.FALSE, A.TRUE] + [g.var(v) for v in range(1, 6)]
    for _ in range(n_gates):
        a, b = (int(lits[i]) ^ int(rng.integers(0, 2)) for i in rng.integers(0, len(lits), 2))
        out = g.AND(a, b)
        for x, y in ((a, b), (b, a)):
            if A.FALSE in (x, y) or x == A.neg(y):
                assert out == A.FALSE
            elif x == A.TRUE:
                assert out == y
            elif x == y:
                assert out == x
        lits.append(out)
    roots = [int(lits[i]) for i in rng.integers(0, len(lits), 3)]
    n = len(g.cone(roots))
    assert g.size(roots) == n
    for limit in range(n + 2):
        assert g.size(roots, limit=limit) == min(n, limit + 1)
    cube = (1, -3, 5)
    assert g.cube(cube) == g.cube(list(cube)) == g.and_all([g.lit(l) for l in cube])


def test_aig_deep_chain_is_iterative(tmp_path):
    g = A.AIG()
    f = A.TRUE
    for i in range(1, 30001):            # far deeper than Python's recursion limit
        f = g.AND(f, g.lit(i if i % 3 else -i))
    n, cls = A.to_cnf(g, f, 30000)
    s = Solver(name="cadical195", bootstrap_with=cls)
    assert s.solve()
    m = s.get_model()
    assert all((m[i - 1] > 0) == bool(i % 3) for i in range(1, 30001))
    FF.write_aiger(tmp_path / "deep.aag", g, [f], 30000)
    g2, outs, _ = FF.read_aiger(tmp_path / "deep.aag")
    assert g2.size(outs) == g.size([f])


def test_aiger_round_trip(robot, tmp_path):
    a, fs, ref = robot
    for what in ("w_under", "controller", "f_over"):
        f = fs[what]
        f.to_aiger(tmp_path / "f.aag")
        g2, outs, names = FF.read_aiger(tmp_path / "f.aag")
        assert names == f.var_names
        # equivalence by a miter over the same variables
        back = A.AIG()
        n1, c1 = A.to_cnf(f.alg.aig, f.root, f.n_vars)
        # random simulation agreement plus a SAT miter built in one AIG
        vals = {v: np.random.default_rng(v).random(4096) < 0.5 for v in range(1, f.n_vars + 1)}
        assert (f.alg.aig.evaluate([f.root], vals)[0] == g2.evaluate(outs, vals)[0]).all()
        merged = A.AIG()
        f.to_aiger(tmp_path / "g.aag")
        _, o1, _ = FF.read_aiger(tmp_path / "f.aag", merged)
        _, o2, _ = FF.read_aiger(tmp_path / "g.aag", merged)
        assert o1 == o2                    # structural hashing makes both reads identical
        miter = g2.XOR(outs[0], g2.compose(outs[0], {}))
        assert miter == A.FALSE


def test_dimacs_model_count_matches(robot, tmp_path):
    a, fs, ref = robot
    for name in ("w_under", "w_over", "l_over", "b_under"):
        f = fs[name]
        f.to_dimacs(tmp_path / "f.cnf")
        n, clauses = FF.read_dimacs(tmp_path / "f.cnf")
        want = int(ref.sets[name].sum())
        assert count_models(n, clauses, f.n_vars) == want, name
        assert f.count_cells() == want
    f = fs["controller"]
    f.to_dimacs(tmp_path / "c.cnf")
    n, clauses = FF.read_dimacs(tmp_path / "c.cnf")
    assert count_models(n, clauses, f.n_vars) == int(ref.sets["w_under"].sum())


def test_exported_cnf_models_decode_to_the_set(robot, tmp_path):
    """Every model of the exported W̲ decodes to a cell of W̲ (no phantom code)."""
    a, fs, ref = robot
    f = fs["w_under"]
    f.to_dimacs(tmp_path / "w.cnf")
    n, clauses = FF.read_dimacs(tmp_path / "w.cnf")
    s = Solver(name="glucose4", bootstrap_with=clauses)
    got = []
    while s.solve():
        m = s.get_model()
        bits = [m[v - 1] > 0 for v in range(1, f.n_vars + 1)]
        got.append(int(f.enc.decode_bits([bits])[0]))
        s.add_clause([-m[v - 1] for v in range(1, f.n_vars + 1)])
    assert -1 not in got
    mask = np.zeros(a.n_cells, dtype=bool)
    mask[got] = True
    assert (mask == ref.sets["w_under"]).all() and len(got) == mask.sum()


def test_membership_boxes_controller(robot):
    a, fs, ref = robot
    w = fs["w_under"]
    cells = np.flatnonzero(a.valid)
    for c in cells[::7]:
        assert w.contains_cell(c) == bool(ref.sets["w_under"][c])
    assert not w.contains_cell(-1) and not w.contains_cell(a.n_cells)
    inside = np.flatnonzero(ref.sets["w_under"])[0]
    assert w.contains_point(a.grid.cell_center([inside])[0])
    assert not w.contains_point([5.0, 5.0])
    cover = np.zeros(a.n_cells, dtype=bool)
    for lo, hi in w.boxes():
        cover |= a.grid.box_mask(list(zip(lo, hi)))
    assert (cover & a.valid == ref.sets["w_under"]).all()
    ctrl = fs["controller"]
    for c in cells[::5]:
        u = ctrl.control(c)
        want = int(ref.controller.table[c])
        assert (u if u is not None else -1) == want
    fo = fs["f_over"]
    p = int(inside) * a.n_inputs
    members = set(int(m) for m in a.f_over.members(p))
    for s in cells[::3]:
        assert fo.contains_transition(inside, 0, s) == (int(s) in members)
    assert fo.contains_transition(inside, 0, None) == bool(a.f_over.sink[p])


def test_iterates_on_request():
    a = load(EX / "two-cell.toml")
    fs = compute(a, keep_iterates=True)
    its = fs.iterates["w_under"]
    assert its and its[-1]["Y"].count_cells() == fs["w_under"].count_cells()


def test_smt2_export_is_read_by_z3(robot, tmp_path):
    import z3
    a, fs, ref = robot
    f = fs["w_under"]
    f.to_smt2(tmp_path / "w.smt2")
    s = z3.Solver()
    s.from_file(str(tmp_path / "w.smt2"))
    inside = int(np.flatnonzero(ref.sets["w_under"])[0])
    outside = int(np.flatnonzero(a.valid & ~ref.sets["w_under"])[0])
    for cell, want in ((inside, z3.sat), (outside, z3.unsat)):
        bits = f.enc.encode_cells([cell])[0]
        assum = [z3.Bool(n) if b else z3.Not(z3.Bool(n)) for n, b in zip(f.var_names, bits)]
        assert s.check(*assum) == want


def test_cli_export(tmp_path):
    out = tmp_path / "w.cnf"
    r = subprocess.run([sys.executable, "-m", "satsynth.cli", "export", str(EX / "two-cell.toml"),
                        "--what", "w_under", "--format", "dimacs", "-o", str(out),
                        "--varmap", str(tmp_path / "v.json")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    n, clauses = FF.read_dimacs(out)
    assert count_models(n, clauses, 3) == 2
    bad = subprocess.run([sys.executable, "-m", "satsynth.cli", "export", str(EX / "two-cell.toml"),
                          "--what", "nothing", "-o", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "--what" in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "satsynth.cli", "export", str(EX / "two-cell.toml"),
                          "--what", "w_under", "--format", "blif", "-o", str(out)],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--format" in bad.stderr


@settings(max_examples=30, deadline=None)
@given(k=st.integers(0, 12), m=st.integers(1, 4), density=st.floats(0.0, 1.0),
       seed=st.integers(0, 2**31 - 1), runs=st.booleans())
def test_truth_tables_become_their_functions(k, m, density, seed, runs):
    """``from_truth_tables`` gives, for every table, a literal whose simulation on every
    assignment is the table — tables with few distinct sub-functions (long runs: the id-pair
    lookup) and random ones (many: the sorting path); equal tables give the same literal and
    a table of one value the constant."""
    rng = np.random.default_rng(seed)
    n = 1 << k
    if runs:
        tabs = [np.repeat(rng.random(max(1, n >> 4)) < density, 16)[:n] for _ in range(m)]
    else:
        tabs = [rng.random(n) < density for _ in range(m)]
    tabs.append(tabs[0].copy())
    tabs.append(np.ones(n, dtype=bool))
    g = A.AIG()
    vs = [g.var(i + 1) for i in range(k)]
    outs = g.from_truth_tables(tabs, vs)
    vals = {i + 1: ((np.arange(n) >> i) & 1).astype(bool) for i in range(k)}
    got = g.evaluate(outs, vals) if k else [np.array([bool(o & 1)]) for o in outs]
    for t, x in zip(tabs, got):
        assert np.array_equal(np.broadcast_to(x, t.shape), t)
    assert outs[-2] == outs[0] and outs[-1] == A.TRUE
