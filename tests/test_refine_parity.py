"""Parity specs with ``--refine`` (issue 21 item 4; SPEC §11 per partition cell): labels of
partition cells, the product loop, the refined product run's directory, and ``check`` of it."""
from __future__ import annotations

import json
from fractions import Fraction

import numpy as np
import pytest

from satsynth.abstraction.finite import load
from satsynth.abstraction.labels import Labels, partition_labels
from satsynth.abstraction.refine import LevelCache, level_system, partition_abstraction
from satsynth.formats import manifest
from satsynth.model.partition import Partition
from satsynth.synthesis import pipeline
from satsynth.synthesis.refine import refine_run
from satsynth.synthesis.refine_product import ProductSolver, refine_product_run, undecided_cells
from satsynth.verify.check_product import ProductClaim, check_product

from support import EXAMPLES, reseal, run_cli

SPEC = str(EXAMPLES / "robot-reach-avoid.toml")


def robot(eta):
    return load(SPEC).with_eta([eta])


def mixed_partition(s, seed=0):
    """A partition of levels 0..2: a random half of the valid cells split, then a random half
    of the new cells split again."""
    rng = np.random.default_rng(seed)
    p = Partition.uniform(s.grid)
    p, _ = p.split(s.valid_mask() & (rng.random(p.size) < 0.5))
    return p.split((p.level == 1) & (rng.random(p.size) < 0.5))[0]


def same_product_run(r, u, to_u, valid):
    """Every cell and product set, the controller with memory and its cell-level table of the
    run ``r`` (cells mapped onto ``u``'s by ``to_u``) equal ``u``'s on ``u``'s state cells."""
    for k in ("w_under", "w_over", "l_over", "worst_case"):
        assert np.array_equal(r.sets[k][to_u] & valid, u.sets[k]), k
    assert set(r.product_sets) == set(u.product_sets)
    for k, m in u.product_sets.items():
        assert np.array_equal(r.product_sets[k][:, to_u] & valid, m), k
    ip = r.controller.input_product[:, to_u]
    assert np.array_equal(np.where(valid, ip, -1), np.where(valid, u.controller.input_product, -1))
    tab = r.controller.table[to_u]
    assert np.array_equal(np.where(valid, tab, -1), np.where(valid, u.controller.table, -1))


# -- labels per partition cell --------------------------------------------------------------
@pytest.mark.parametrize("name,eta,extra", [
    ("robot-reach-avoid", "0.2", {}),
    # a label across the heading's seam (pieces inside the period, as the spec gives them)
    ("dubins-patrol", "0.5", {"s": [((0, 0, Fraction(3)), (2, 3, Fraction(314159, 100000))),
                                    ((1, 1, Fraction(-314159, 100000)), (2, 2, Fraction(-3)))]}),
])
def test_partition_labels_are_each_cells_own(name, eta, extra):
    """SPEC §11's rules on each partition cell's own box: the labels of a level-l cell are
    those of that cell on the uniform level-l grid (computed there, independently)."""
    s = load(EXAMPLES / f"{name}.toml").with_eta([eta])
    p = mixed_partition(s)
    assert set(p.counts()) == {0, 1, 2}
    props = {**s.omega.label_map(), **extra}
    valid = np.ones(p.size, dtype=bool)
    got = partition_labels(p, valid, props)
    for lv in (0, 1, 2):
        g = p.grid(lv)
        own = Labels.from_boxes(g, np.ones(g.size, dtype=bool), props)
        sel = np.flatnonzero(p.level == lv)
        ids = g.flat(p.index[sel])
        for k in props:
            assert np.array_equal(got.may_true[k][sel], own.may_true[k][ids]), (k, lv)
            assert np.array_equal(got.may_false[k][sel], own.may_false[k][ids]), (k, lv)
    # both options somewhere: the label boundaries cut cells of every level
    assert any((got.may_true[k] & got.may_false[k]).any() for k in props)


def test_a_refined_abstractions_labels_are_its_partition_cells():
    """``labels_of`` reads the partition a refined abstraction carries: every product run
    and step two get each partition cell's own labels without being handed them (a level-l
    cell's are the uniform level-l grid's, computed there; removed cells carry none)."""
    from satsynth.synthesis.product_run import labels_of
    s = robot("0.2")
    p = mixed_partition(s, 1)
    a = partition_abstraction(s, p)
    got = labels_of(a, s.omega)
    assert (~a.valid).any()     # removed cells: no label there
    for lv in (0, 1, 2):
        g = p.grid(lv)
        own = Labels.from_boxes(g, np.ones(g.size, dtype=bool), s.omega.label_map())
        sel = np.flatnonzero(p.level == lv)
        ids = g.flat(p.index[sel])
        for k in s.omega.label_map():
            assert np.array_equal(got.may_true[k][sel], own.may_true[k][ids] & a.valid[sel])
            assert np.array_equal(got.may_false[k][sel], own.may_false[k][ids] & a.valid[sel])


# -- the loop --------------------------------------------------------------------------------
def test_no_split_is_the_uniform_product_run():
    s = robot("0.1")
    u = pipeline.run(s, extras=False)
    assert u.sets["w_under"].sum() == 290      # the uniform product run (η = 0.1)
    rr = refine_product_run(s, 0)
    assert len(rr.rounds) == 1 and rr.partition.depth == 0
    same_product_run(rr.result, u, np.arange(s.grid.size), u.abstraction.valid)


def test_refining_every_cell_once_is_the_uniform_half_product_run():
    """Round 1 with a band wider than the region splits every valid cell: the uniform η/2 run,
    cell for cell (sets, product sets, the controller with memory)."""
    s = robot("0.2")
    rr = refine_product_run(s, 1, band=1000)
    p = rr.partition
    assert p.counts() == {0: int((~s.valid_mask()).sum()), 1: 4 * int(s.valid_mask().sum())}
    u = pipeline.run(level_system(s, p, 1), extras=False)
    same_product_run(rr.result, u, p.owner(), u.abstraction.valid)


def test_the_product_solver_on_a_split_partition_is_the_uniform_half_run():
    s = robot("0.2")
    p, _ = Partition.uniform(s.grid).split(s.valid_mask())
    r = ProductSolver(s).whole(partition_abstraction(s, p), p)
    u = pipeline.run(level_system(s, p, 1), extras=False)
    same_product_run(r, u, p.owner(), u.abstraction.valid)


def test_refined_product_run_against_uniform_runs():
    """Every run is sound: W̲ of the refined run lies in W̄ of the uniform runs at its finest
    η and W̲ of those in its W̄ (as fine cells: point sets up to measure zero)."""
    s = robot("0.2")
    rr = refine_product_run(s, 2)
    p = rr.partition
    assert p.depth == 2
    fine = rr.fine_sets()
    u = pipeline.run(s.with_eta(["0.05"]), extras=False)
    assert not (fine["w_under"] & ~u.sets["w_over"]).any()
    assert not (u.sets["w_under"] & ~fine["w_over"]).any()
    assert [r.ratio for r in rr.rounds] == sorted(r.ratio for r in rr.rounds)
    assert rr.rounds[1].ratio == pytest.approx(2.9 / 3.48)    # uniform η = 0.1's volumes


def test_undecided_cells_cover_both_readings():
    """The split set holds the cell-level W̄ ∖ W̲ and every cell with an occurring undecided
    product state (x, q'), q' ∈ R(q, x) for some q."""
    from satsynth.algebra.product import ProductAlgebra
    from satsynth.algebra.protocol import make_backend
    from satsynth.synthesis.parity import priority_classes, w_over_parity, w_under_parity
    s = robot("0.2")
    p = mixed_partition(s, 1)
    a = partition_abstraction(s, p)
    aut = s.omega.automaton
    masks = partition_labels(p, a.valid, s.omega.label_map()).valuation_masks(aut.aps)
    alg = ProductAlgebra(make_backend("explicit", a), aut, masks)
    C = priority_classes(alg)
    wo = w_over_parity(alg, C)
    wu = w_under_parity(alg, C, start=wo.set)
    got = undecided_cells(alg, wu.set, wo.set)
    cu, co, und = ProductSolver(s).bounds(a, p)
    assert np.array_equal(und, got & a.valid)
    assert not (co & ~cu & ~und).any()
    band = alg.to_mask(wo.set) & ~alg.to_mask(wu.set)
    occurs = np.zeros_like(band)
    for q in range(aut.n_states):
        for v in range(aut.n_valuations):
            occurs[aut.delta[q, v]] |= masks[v]
    assert not (band & occurs).any(axis=0)[~und].any()
    assert und.any()


# sat is left out: its cube covers of the partition's product sets take minutes (sat.compact)
@pytest.mark.parametrize("backend", ["bdd"])
def test_backends_agree_on_a_refined_product_run(backend):
    s = robot("0.2")
    ref = refine_product_run(s, 2)
    other = refine_product_run(s, 2, backend=backend)
    assert np.array_equal(ref.partition.level, other.partition.level)
    assert np.array_equal(ref.partition.index, other.partition.index)
    for k in ("w_under", "w_over", "l_over"):
        assert np.array_equal(ref.result.sets[k], other.result.sets[k]), k
    for k, m in ref.result.product_sets.items():
        assert np.array_equal(m, other.result.product_sets[k]), k
    assert np.array_equal(ref.result.controller.input_product,
                          other.result.controller.input_product)


def test_the_buchi_loop_refuses_an_automaton():
    with pytest.raises(Exception, match="refine_product_run"):
        refine_run(robot("0.2"), 1)


# -- the run directory and check ------------------------------------------------------------
@pytest.fixture(scope="module")
def refined_dir(tmp_path_factory):
    from satsynth.cli.main import main
    d = tmp_path_factory.mktemp("refpar") / "r"
    assert main(["run", SPEC, "--eta", "0.2", "--refine", "2", "--out", str(d), "-q"]) == 0
    return d


def test_refined_product_run_directory(refined_dir):
    run = manifest.open_run(refined_dir, refined=True)
    p = run.partition()
    assert p.depth == 2
    assert run.has("automaton.hoa") and not run.has("certificate.npz")
    ps = run.product_sets()
    assert ps["w_under_product"].shape == (3, p.size)
    c = run.controller()
    assert c.input_product.shape == (3, p.size)
    assert np.array_equal(c.input_product >= 0, ps["w_under_product"])
    s = json.loads((refined_dir / "summary.json").read_text())
    assert s["refine"]["cells_by_level"] == {str(k): v for k, v in p.counts().items()}
    assert s["spec"]["automaton_states"] == 3


def test_check_certifies_a_refined_product_run(refined_dir, capsys):
    rc, out, err = run_cli(capsys, ["check", SPEC, "--run", str(refined_dir), "--jobs", "1",
                                    "--no-dask", "--json"])
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["verdict"] == "certified"
    status = {c["condition"]: c["status"] for c in rep["conditions"]}
    assert status == {"automaton": "holds", "cells": "holds", "domain": "holds",
                      "closure": "holds", "end component": "holds", "boxes": "holds"}
    assert rep["stats"]["partition"] == {str(k): v for k, v in manifest.open_run(
        refined_dir, refined=True).partition().counts().items()}


def _claim(run):
    c, ps = run.controller(), run.product_sets()
    return ProductClaim(np.asarray(c.input_product).copy(), ps["w_under_product"].copy(),
                        run.sets()["w_under"], np.asarray(c.table), None, run.partition())


def test_mutants_of_a_refined_product_run_are_refuted(refined_dir, tmp_path, capsys):
    run = manifest.open_run(refined_dir, refined=True)
    s = robot("0.2")
    aut, labels = s.omega.automaton, s.omega.label_map()
    claim = _claim(run)
    assert check_product(s, aut, labels, claim, z3=False).certified
    p = claim.partition
    a = partition_abstraction(s, p, LevelCache(s))
    U = a.n_inputs
    w = claim.claimed
    # a finest state of W̲ given an input whose Fo leaves W̲ (or reaches φ): closure fails there
    found = None
    for q, x in zip(*np.nonzero(w & (p.level == 2)[None, :])):
        for u in range(U):
            pr = int(x) * U + u
            m = a.f_over.members(pr)
            if a.f_over.sink[pr] or not w[:, m].any(axis=0).all():
                found = (int(q), int(x), u)
                break
        if found:
            break
    q, x, u = found
    bad = _claim(run)
    bad.input_product[q, x] = u
    bad.table = None     # (else the cell-level table's input differs first, at a start state)
    rep = check_product(s, aut, labels, bad, z3=False)
    assert rep.refuted and rep.first_failure.condition == "closure"
    f = rep.first_failure.failure
    assert (f["cell"], f["level"], f["automaton_state"]) == (x, 2, q)
    # a product state outside W̄ claimed with some input: it cannot stay in the claim
    wo = run.product_sets()["w_over_product"]
    q2, x2 = (int(v[0]) for v in np.nonzero(~wo & a.valid[None, :]))
    bad = _claim(run)
    bad.claimed[q2, x2], bad.input_product[q2, x2] = True, 0
    rep = check_product(s, aut, labels, bad, z3=False)
    assert rep.refuted and rep.first_failure.condition in ("closure", "end component")
    # the same first mutant through the files and the command line: exit 1
    import shutil
    d = tmp_path / "m"
    shutil.copytree(refined_dir, d)
    arch = dict(np.load(d / "controller.npz"))
    arch["input_product"][q, x] = u
    np.savez(d / "controller.npz", **arch)
    reseal(d)
    rc, out, err = run_cli(capsys, ["check", SPEC, "--run", str(d), "--no-z3", "--json"])
    assert rc == 1, err
    rep = json.loads(out)
    assert rep["verdict"] == "refuted"


def test_simulate_a_refined_product_run(refined_dir, capsys):
    """The controller with memory C(J, q) on the finest grid (each fine cell its partition
    cell's row): every trajectory from W̲ reaches b and stays clear of c (priority 2)."""
    rc, out, err = run_cli(capsys, ["simulate", SPEC, "--run", str(refined_dir), "--samples",
                                    "12", "--steps", "80", "--seed", "3", "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["product"] and doc["priorities"] == [1, 2, 1]
    assert len(doc["trajectories"]) == 12
    for t in doc["trajectories"]:
        assert t["status"] == "ok" and t["max_priority_last_half"] == 2
        assert t["max_priority_even"] and t["share_in_w_under"] == 1.0


def test_plot_and_check_controller_of_a_refined_product_run(refined_dir, tmp_path, capsys):
    for extra in (["--edges"], ["--q", "1"]):
        png = tmp_path / f"p{len(extra)}.png"
        rc, _, err = run_cli(capsys, ["plot", SPEC, "--run", str(refined_dir), "--out",
                                      str(png), *extra])
        assert rc == 0 and png.stat().st_size > 0, err
    # the bare controller file: its input_product claimed per partition cell
    rc, out, err = run_cli(capsys, ["check", SPEC, "--eta", "0.2", "--controller",
                                    str(refined_dir / "controller.npz"), "--no-z3", "--json"])
    assert rc == 0, err
    rep = json.loads(out)
    run = manifest.open_run(refined_dir, refined=True)
    w = run.product_sets()["w_under_product"]
    assert rep["verdict"] == "certified" and rep["product_states_in_w_under"] == int(w.sum())
    assert rep["stats"]["partition"] == {str(k): v for k, v in run.partition().counts().items()}


def test_crosscheck_on_a_refined_product_run(refined_dir, capsys):
    """explicit and bdd on the run's partition, labels per partition cell: every cell and
    product set and the controller with memory agree."""
    rc, out, err = run_cli(capsys, ["crosscheck", SPEC, "--backends", "explicit,bdd", "--run",
                                    str(refined_dir), "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["verdict"] == "AGREE" and not doc["disagreements"]
    w = manifest.open_run(refined_dir, refined=True).sets()["w_under"]
    assert doc["sets"]["explicit"]["w_under"] == doc["sets"]["bdd"]["w_under"] == int(w.sum())


def test_sat_agrees_on_a_small_refined_product_run(tmp_path, capsys):
    """sat joins explicit and bdd on a coarse refined product run (η 0.4, one round: W̲ is
    empty there, W̄ and L̄ and the product sets are not); on larger partitions its cube covers
    of the product sets take minutes."""
    d = tmp_path / "r4"
    assert run_cli(capsys, ["run", SPEC, "--eta", "0.4", "--refine", "1", "--out", str(d),
                            "-q"])[0] == 0
    rc, out, err = run_cli(capsys, ["crosscheck", SPEC, "--run", str(d), "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["verdict"] == "AGREE" and doc["backends"] == ["explicit", "bdd", "sat"]
    sets = manifest.open_run(d, refined=True).sets()
    assert doc["sets"]["sat"]["w_over"] == int(sets["w_over"].sum()) > 0
    assert doc["sets"]["sat"]["l_over"] == int(sets["l_over"].sum()) > 0
