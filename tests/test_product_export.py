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
from satsynth.synthesis.product_run import labels_of, synthesize_product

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


@pytest.mark.parametrize("backend", BACKENDS)
def test_product_iterates_decode_on_every_backend(patrol_small, backend, tmp_path):
    """The fixed points' iterates of a product run as formulas with the q bits (issue 18 item
    4; they were not exported): per fixed point a ν sequence from its start (all product
    states for W̄, W̄ for W̲) down to the set, the same on every backend, each DIMACS file
    decoding to the explicit backend's iterate and its varmap naming the q bits."""
    from satsynth.algebra.product import ProductAlgebra
    from satsynth.algebra.protocol import make_backend
    from satsynth.synthesis.parity import priority_classes
    from satsynth.synthesis.parity_iterates import w_over_iterates, w_under_iterates
    spec, a = patrol_small
    aut = spec.omega.automaton
    ref = synthesize_product(a, spec.omega, "explicit")
    alg = ProductAlgebra(make_backend("explicit", a), aut,
                         labels_of(a, spec.omega).valuation_masks(aut.aps))
    C = priority_classes(alg)
    wo = w_over_iterates(alg, C)
    wu = w_under_iterates(alg, C, start=wo.set)
    want = {"w_over_product": [alg.to_mask(y) for y in wo.iterates],
            "w_under_product": [alg.to_mask(y) for y in wu.iterates]}
    assert len(want["w_under_product"]) >= 3        # a real descent, not one step
    fs, masks = compute_product(a, spec.omega, backend, what=["w_under_product"],
                                keep_iterates=True)
    penc = ProductEncoding(Encoding(a), aut.n_states)
    valid = np.broadcast_to(a.valid, (aut.n_states, a.n_cells))
    for name, seq in want.items():
        assert np.array_equal(seq[0], valid if name == "w_over_product"
                              else ref.product["w_over_product"])
        assert np.array_equal(seq[-1], ref.product[name]) and np.array_equal(seq[-1], masks[name])
        assert all((b <= a_).all() and (b != a_).any() for a_, b in zip(seq, seq[1:]))
        its = fs.iterates[name]
        assert [f.name for f in its] == [f"{name}_Y{k}" for k in range(len(seq))]
        for f, m in zip(its, seq):
            f.write(tmp_path / "y.cnf", "dimacs")
            assert np.array_equal(decode_set(penc, cnf_models(tmp_path / "y.cnf", f.n_vars)), m)
        vm = its[-1].varmap("dimacs")
        assert [e["name"] for e in vm["variables"] if e["role"] == "automaton"] == penc.q_vars
    assert not compute_product(a, spec.omega, backend, what=["w_under_product"])[0].iterates


def test_cli_export_iterates(patrol_small, tmp_path, capsys):
    """``export --iterates DIR`` writes the fixed point's iterates beside the set: a product
    set's outer Y_k over the q bits (decoding to the API's iterates), a Büchi set's Y_k and
    Z_j; a formula without iterates is refused before any work, nothing written."""
    from satsynth.cli import main
    spec, a = patrol_small
    fs, _ = compute_product(a, spec.omega, "explicit", what=["w_under_product"],
                            keep_iterates=True)
    its = fs.iterates["w_under_product"]
    d = tmp_path / "its"
    assert main(["export", str(EX / "robot-patrol.toml"), "--eta", "0.5", "--what",
                 "w_under_product", "--backend", "sat", "-o", str(tmp_path / "w.cnf"),
                 "--iterates", str(d)]) == 0
    assert sorted(p.name for p in d.iterdir()) == sorted(f"{f.name}.cnf" for f in its)
    penc = ProductEncoding(Encoding(a), spec.omega.automaton.n_states)
    for f in its:
        want = decode_set(penc, cnf_models(_write(f, tmp_path / "ref.cnf"), f.n_vars))
        assert np.array_equal(decode_set(penc, cnf_models(d / f"{f.name}.cnf", f.n_vars)), want)
    b = tmp_path / "buchi"
    assert main(["export", str(EX / "robot.toml"), "--eta", "0.25", "--what", "w_over",
                 "--format", "smt2", "-o", str(tmp_path / "w.smt2"), "--iterates", str(b)]) == 0
    names = sorted(p.name for p in b.iterdir())
    assert names and all(n.startswith("w_over_Y") and n.endswith(".smt2") for n in names)
    capsys.readouterr()
    rc = main(["export", str(EX / "robot.toml"), "--eta", "0.25", "--what", "controller",
               "-o", str(tmp_path / "c.cnf"), "--iterates", str(tmp_path / "none")])
    err = capsys.readouterr().err
    assert rc == 2 and "--iterates" in err and "Traceback" not in err
    assert not (tmp_path / "none").exists() and not (tmp_path / "c.cnf").exists()


def _write(f, path):
    f.write(path, "dimacs")
    return path
