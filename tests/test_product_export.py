"""Product formulas (issue 18 item 4): one formula over the q bits and the cell bits, on every
backend, decoded from the DIMACS / AIGER / SMT-LIB2 files and compared with the product masks."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pysat.solvers import Solver

from satsynth.abstraction import abstract, load
from satsynth.algebra.encoding import Encoding, ProductEncoding
from satsynth.formats import formula_files as FF
from satsynth.formats.product_formulas import compute_product
from satsynth.synthesis.product_run import synthesize_product

EX = Path(__file__).resolve().parents[1] / "examples"
BACKENDS = ("explicit", "bdd", "sat", "sat-qe")


def cnf_models(path, proj):
    """The models of a DIMACS file projected on variables 1..proj (rows of 0/1)."""
    n, clauses = FF.read_dimacs(path)
    s = Solver(name="glucose4", bootstrap_with=clauses)
    out = []
    while s.solve():
        m = s.get_model()
        row = [1 if m[v - 1] > 0 else 0 for v in range(1, proj + 1)]
        out.append(row)
        s.add_clause([-m[v - 1] for v in range(1, proj + 1)])
        assert len(out) < 200_000
    s.delete()
    return np.array(out, dtype=np.int64).reshape(-1, proj)


def decode_set(penc, rows):
    """(|Q|, cells) mask of model rows; every row must name a product state."""
    q, cells = penc.decode(rows)
    assert (q >= 0).all() and (cells >= 0).all(), "a model names no product state"
    m = np.zeros((penc.n_states, penc.enc.n_cells), dtype=bool)
    m[q, cells] = True
    assert m.sum() == len(rows)
    return m


def all_rows(n):
    return ((np.arange(1 << n)[:, None] >> np.arange(n)) & 1).astype(np.int64)


@pytest.fixture(scope="module")
def patrol():
    spec = load(EX / "robot-patrol.toml").with_eta(["0.25"])
    return spec, abstract(spec)


@pytest.fixture(scope="module")
def patrol_small():
    """robot-patrol at η = 0.5 (16 cells): sat-qe is for small cases."""
    spec = load(EX / "robot-patrol.toml").with_eta(["0.5"])
    return spec, abstract(spec)


@pytest.fixture(scope="module")
def three():
    a = load(EX / "parity-three.toml")
    return a, a


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("case", ["patrol", "three"])
def test_product_sets_decode_to_the_product_masks(case, backend, request, tmp_path):
    spec, a = request.getfixturevalue("patrol_small" if (case, backend) == ("patrol", "sat-qe")
                                      else case)
    ref = synthesize_product(a, spec.omega, "explicit")
    fs, masks = compute_product(a, spec.omega, backend)
    penc = ProductEncoding(Encoding(a), spec.omega.automaton.n_states)
    for name in ("w_under_product", "w_over_product"):
        assert np.array_equal(masks[name], ref.product[name]), name
        f = fs[name]
        assert f.n_vars == penc.n_set_vars and f.var_names[-penc.n_q_bits:] == penc.q_vars
        f.write(tmp_path / "f.cnf", "dimacs")
        got = decode_set(penc, cnf_models(tmp_path / "f.cnf", f.n_vars))
        assert np.array_equal(got, ref.product[name]), (name, backend)
        # AIGER: read back and evaluate on every assignment of the declared variables
        f.write(tmp_path / "f.aag", "aiger")
        g, outs, names = FF.read_aiger(tmp_path / "f.aag")
        assert names == f.var_names
        rows = all_rows(f.n_vars)
        val = g.evaluate(outs, {v + 1: rows[:, v].astype(bool) for v in range(f.n_vars)})[0]
        assert np.array_equal(decode_set(penc, rows[val]), ref.product[name])


@pytest.mark.parametrize("backend", ["explicit", "sat"])
def test_product_controller_decodes_to_input_product(patrol, backend, tmp_path):
    spec, a = patrol
    fs, masks = compute_product(a, spec.omega, backend)
    ref = synthesize_product(a, spec.omega, "explicit").controller.input_product
    assert np.array_equal(masks["controller"], ref)
    f = fs["controller"]
    penc = f.penc
    f.write(tmp_path / "c.cnf", "dimacs")
    rows = cnf_models(tmp_path / "c.cnf", f.n_vars)
    q, cells = penc.decode(rows[:, :penc.n_set_vars])
    u = (rows[:, penc.n_set_vars:] << np.arange(penc.enc.n_input_bits)).sum(axis=1)
    got = np.full(ref.shape, -1)
    assert (q >= 0).all() and (cells >= 0).all()
    got[q, cells] = u
    assert np.array_equal(got, ref) and len(rows) == int((ref >= 0).sum())


def test_smt2_product_formula_is_read_by_z3(patrol, tmp_path):
    z3 = pytest.importorskip("z3")
    spec, a = patrol
    fs, masks = compute_product(a, spec.omega, "sat", what=["w_under_product"])
    f = fs["w_under_product"]
    f.write(tmp_path / "w.smt2", "smt2")
    s = z3.Solver()
    s.from_file(str(tmp_path / "w.smt2"))
    penc, m = f.penc, masks["w_under_product"]
    enc = penc.enc
    for q, cell in [(q, c) for q in range(penc.n_states) for c in np.flatnonzero(a.valid)[::5]]:
        bits = list(enc.encode_cells([cell])[0]) + [(q >> k) & 1 for k in range(penc.n_q_bits)]
        assum = [z3.Bool(n) if b else z3.Not(z3.Bool(n)) for n, b in zip(f.var_names, bits)]
        assert (s.check(*assum) == z3.sat) == bool(m[q, cell])


def test_cli_export_product_with_varmap(tmp_path):
    out, vm = tmp_path / "w.cnf", tmp_path / "w.json"
    r = subprocess.run([sys.executable, "-m", "satsynth.cli", "export",
                        str(EX / "parity-three.toml"), "--what", "w_under_product",
                        "--backend", "bdd", "-o", str(out), "--varmap", str(vm)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "9 product states" in r.stdout
    v = json.loads(vm.read_text())
    qs = [e for e in v["variables"] if e["role"] == "automaton"]
    assert [e["name"] for e in qs] == ["q_0", "q_1"] and [e["var"] for e in qs] == [4, 5]
    assert [c["code"] for c in v["automaton"]["codes"]] == [0, 1, 2]
    assert cnf_models(out, 5).shape == (9, 5)   # all 9 product states win (the example's comment)
    for what in ("w_under", "l_over"):           # a cell-level set of a product spec: refused
        bad = subprocess.run([sys.executable, "-m", "satsynth.cli", "export",
                              str(EX / "parity-three.toml"), "--what", what, "-o", str(out)],
                             capture_output=True, text=True)
        assert bad.returncode == 2 and "product" in bad.stderr and "Traceback" not in bad.stderr
    bad = subprocess.run([sys.executable, "-m", "satsynth.cli", "export", str(EX / "two-cell.toml"),
                          "--what", "w_under_product", "-o", str(out)], capture_output=True,
                         text=True)
    assert bad.returncode == 2 and "[spec]" in bad.stderr
