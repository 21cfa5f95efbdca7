"""bdd and sat on a partition, encoded over its finest grid (issue 21 item 3;
algebra/partition_encoding.py, docs/method.md "Partitions on the finest grid"): the same sets
and canonical controller as the explicit backend on refined runs and random partitions, every
operator on random cell-closed sets, and a partition that splits nothing gives the uniform
encoding — the same relation BDD node, the same sets."""
from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from satsynth.abstraction.core import Abstraction, abstract
from satsynth.algebra.aig import AIG
from satsynth.abstraction.finite import load
from satsynth.abstraction.level_relation import LevelRelation, level_boxes
from satsynth.abstraction.refine import partition_abstraction
from satsynth.algebra import make_backend
from satsynth.algebra.bdd_partition import PartitionBdd
from satsynth.algebra.bdd_relations import relation_bdd
from satsynth.algebra.box_tables import PairCodes
from satsynth.algebra.partition_encoding import PartitionEncoding, on_partition
from satsynth.algebra.sat_partition import PartitionSat
from satsynth.errors import InternalError
from satsynth.formats import manifest
from satsynth.model.partition import Partition
from satsynth.synthesis.pipeline import synthesize
from satsynth.synthesis.refine import refine_run

from support import EXAMPLES, assert_same, operator_masks, run_cli

THREE = ("explicit", "bdd", "sat")


def system(name, eta):
    return load(EXAMPLES / f"{name}.toml").with_eta([eta])


def random_partition(s, seed: int, rounds: int, share: float) -> Partition:
    """Split a random share of the cells, ``rounds`` times (removed cells never: SPEC §2's
    removed cells stay the base grid's)."""
    rng = np.random.default_rng(seed)
    removed = ~s.valid_mask()
    p = Partition.uniform(s.grid)
    for _ in range(rounds):
        base = p.base.flat(p.fine_range()[0] >> (p.depth * np.asarray(p.dims, dtype=np.int64)))
        p, _ = p.split((rng.random(p.size) < share) & ~removed[base])
    return p


@pytest.mark.parametrize("name,eta,rounds", [("robot", "0.2", 1), ("vanderpol", "1", 1)])
def test_refined_runs_agree_with_explicit(name, eta, rounds):
    """The partitions of ``run --refine`` (band 1): the three backends agree on every set and
    the controller, and explicit gives the loop's own last round."""
    s = system(name, eta)
    rr = refine_run(s, rounds, band=1)
    a = partition_abstraction(s, rr.partition)
    assert on_partition(a) and rr.partition.depth == rounds
    ref = assert_same(a, THREE)
    for k in ("w_under", "w_over", "l_over", "b_under", "b_over"):
        assert np.array_equal(ref.sets[k], rr.result.sets[k]), k
    assert np.array_equal(ref.controller.table, rr.result.controller.table)
    if name == "robot":       # a real answer, not an empty one
        assert 0 < ref.sets["w_under"].sum() < ref.sets["w_over"].sum()


def test_mixed_levels_with_a_wrapped_heading_agree():
    """Dubins: three levels and boxes that wrap around the periodic heading, on every level."""
    s = system("dubins", "0.8")
    p = random_partition(s, 4, 2, 0.2)
    a = partition_abstraction(s, p)
    part = PartitionEncoding(a)
    assert set(part.levels) == {0, 1, 2}
    wrapped = {lb.level for lb in part.level_bounds("fo")
               if any(b.wrap[lb.live].any() for b in lb.bounds)}
    assert wrapped == {0, 1, 2}
    assert_same(a, THREE)


def test_the_encoding_reads_the_partitions_own_map():
    """One fine cell → cell map per run: the encoding's is ``Partition.owner()`` itself (the
    abstraction carries its partition), its representatives the cells' lowest corners; an
    abstraction whose partition is not the one of its level boxes is refused."""
    s = system("robot", "0.4")
    p = random_partition(s, 5, 2, 0.3)
    a = partition_abstraction(s, p)
    part = PartitionEncoding(a)
    assert a.partition is p and part.owner is p.owner()
    assert np.array_equal(part.owner[part.rep], np.arange(p.size))
    q = random_partition(s, 6, 2, 0.3)
    assert q.size != p.size or not np.array_equal(q.level, p.level)
    with pytest.raises(InternalError):
        PartitionEncoding(dataclasses.replace(a, partition=q, n_cells=q.size))


def fresh_operators(a, backend: str, t, s, w) -> list[np.ndarray]:
    """:func:`support.operator_masks` on a fresh backend (sat's semi-naive memory is not
    asked to mix calls with and without ``within``: see the report of issue 21 item 3)."""
    alg = make_backend(backend, a)
    return operator_masks(alg, alg.from_mask(t), alg.from_mask(s),
                          None if w is None else alg.from_mask(w))


def test_operators_on_random_cell_closed_sets():
    """Every operator, per input and ∃u, with and without ``within``, on random sets of the
    partition's cells (their lifts are cell-closed) — not only the fixed points' iterates."""
    s = system("robot", "0.4")
    a = partition_abstraction(s, refine_run(s, 2, band=1).partition)
    assert isinstance(make_backend("bdd", a), PartitionBdd)
    assert isinstance(make_backend("sat", a), PartitionSat)
    rng = np.random.default_rng(11)
    t, s_, w = (rng.random(a.n_cells) < q for q in (0.6, 0.4, 0.7))
    for within in (None, w):
        ref = fresh_operators(a, "explicit", t, s_, within)
        assert any(m.any() for m in ref) and not all(m.all() for m in ref)
        for backend in ("bdd", "sat"):
            got = fresh_operators(a, backend, t, s_, within)
            for i, (x, y) in enumerate(zip(ref, got)):
                assert np.array_equal(x, y), (backend, i, np.flatnonzero(x != y))


def _unsplit(u: Abstraction) -> Abstraction:
    """The uniform abstraction as a partition that splits nothing: one level, the identity
    table, the same boxes."""
    U, ids = u.n_inputs, np.arange(u.n_cells)

    def level(rel) -> LevelRelation:
        return LevelRelation(u.n_cells, U, [0], [ids],
                             [level_boxes(u.grid, U, rel.lo.copy(), rel.hi.copy(), rel.sink)],
                             rel.sink)
    return Abstraction(u.n_cells, U, u.valid, u.b_under, u.b_over, level(u.f_over),
                       level(u.f_under), grid=None, inputs=u.inputs,
                       partition=Partition.uniform(u.grid))


@pytest.mark.parametrize("name,eta", [("robot", "0.2"), ("dubins", "0.8")])
def test_a_partition_that_splits_nothing_is_the_uniform_encoding(name, eta):
    u = abstract(system(name, eta))
    a = _unsplit(u)
    b = make_backend("bdd", a)
    assert isinstance(b, PartitionBdd) and b.part.fine.n == u.grid.n
    codes = PairCodes(b.enc)
    for key, rel in (("fo", u.f_over), ("fu", u.f_under)):   # canonical: the same node
        assert b.relation(key) == relation_bdd(b.mgr, codes, rel), key
    want = synthesize(u, backend="explicit")
    for backend in THREE:
        got = synthesize(a, backend=backend)
        for k in want.sets:
            assert np.array_equal(got.sets[k], want.sets[k]), (backend, k)
        assert np.array_equal(got.controller.table, want.controller.table), backend


@settings(max_examples=4, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), rounds=st.integers(1, 2),
       share=st.floats(0.15, 0.85))
def test_random_partitions_agree(seed, rounds, share):
    s = system("robot", "0.4")
    p = random_partition(s, seed, rounds, share)
    a = partition_abstraction(s, p)
    if not on_partition(a):          # nothing was split: the uniform abstraction
        assert p.depth == 0
    assert_same(a, THREE)


def test_crosscheck_run_compares_the_three_on_mixed_levels(tmp_path, capsys):
    """``crosscheck --run DIR`` on a refined run of three levels (robot η = 0.2, two rounds,
    band 1): explicit, bdd and sat agree on every set and the controller, and give the run's
    own sets."""
    robot = str(EXAMPLES / "robot.toml")
    d = tmp_path / "r"
    assert run_cli(capsys, ["run", robot, "--eta", "0.2", "--refine", "2", "--refine-band", "1",
                            "--out", str(d), "-q"])[0] == 0
    run = manifest.open_run(d, refined=True)
    assert set(run.partition().counts()) == {0, 1, 2}
    rc, out, err = run_cli(capsys, ["crosscheck", robot, "--run", str(d), "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["verdict"] == "AGREE" and doc["backends"] == list(THREE)
    assert doc["agree"]["controller"] and all(doc["agree"].values())
    for b in THREE:
        for k in ("w_under", "w_over", "l_over"):
            assert doc["sets"][b][k] == int(run.sets()[k].sum()), (b, k)
    assert 0 < doc["sets"]["sat"]["w_under"] < doc["sets"]["sat"]["w_over"]


@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 16), m=st.integers(0, 8), n_fns=st.integers(1, 3))
def test_aig_from_codes_takes_the_given_values(seed, m, n_fns):
    """The SAT backend's sparse decision diagrams (sat on partitions): at every code given each
    function has its value; elsewhere it is FALSE exactly, or — with don't-cares — anything;
    equal to from_truth_tables when every code is given."""
    rng = np.random.default_rng(seed)
    aig = AIG()
    lits = [aig.var(v + 1) for v in range(m)]
    k = int(rng.integers(0, (1 << m) + 1))
    codes = rng.permutation(1 << m)[:k]
    vals = rng.integers(0, 2, size=(n_fns, k))
    every = np.arange(1 << m)
    sim = {v + 1: ((every >> v) & 1).astype(bool) for v in range(m)}
    exact = aig.from_codes(codes, vals, lits)
    loose = aig.from_codes(codes, vals, lits, dont_care=True)
    for f in range(n_fns):
        want = np.zeros(1 << m, dtype=bool)
        want[codes] = vals[f].astype(bool)
        got_e, got_l = aig.evaluate([exact[f], loose[f]], sim) if m else (
            np.array([exact[f] == 1]), np.array([loose[f] == 1]))
        assert np.array_equal(np.broadcast_to(got_e, want.shape), want)
        assert np.array_equal(np.broadcast_to(got_l, want.shape)[codes], want[codes])
        if k == 1 << m:
            assert exact[f] == loose[f] == aig.from_truth_tables([want], lits)[0]


def test_the_setup_reads_the_cells_not_the_finest_grid(monkeypatch):
    """A deep partition with few cells (robot η = 0.4, one corner split four times: 37 cells on
    an 80 × 80 finest grid): bdd builds no truth table beyond the input bits' and sat none
    over the fine (x, u) codes while they set up — every function comes from the cells'
    codes — and both still agree with explicit, cell for cell."""
    from satsynth.algebra.bdd_manager import BddManager
    s = system("robot", "0.4")
    p = Partition.uniform(s.grid)
    for _ in range(4):
        corner = np.zeros(p.size, dtype=bool)
        corner[0] = True                 # the cell at the lowest corner, of the finest level
        p, _ = p.split(corner)
    assert p.size == 25 + 4 * 3 and p.grid().n == (80, 80)
    a = partition_abstraction(s, p)
    sizes: dict[str, list[int]] = {"bdd": [], "sat": []}
    bdd_table, sat_tables = BddManager.from_table, AIG.from_truth_tables

    def bdd_spy(self, table, bit_vars):
        sizes["bdd"].append(len(table))
        return bdd_table(self, table, bit_vars)

    def sat_spy(self, tables, var_lits):
        sizes["sat"] += [len(t) for t in tables]
        return sat_tables(self, tables, var_lits)
    monkeypatch.setattr(BddManager, "from_table", bdd_spy)
    monkeypatch.setattr(AIG, "from_truth_tables", sat_spy)
    b, t = make_backend("bdd", a), make_backend("sat", a)
    assert isinstance(b, PartitionBdd) and isinstance(t, PartitionSat)
    assert max(sizes["bdd"]) <= 1 << b.enc.n_input_bits
    assert max(sizes["sat"]) <= 1 << t.enc.n_index_bits      # validity over x alone
    monkeypatch.undo()
    assert_same(a, THREE)
