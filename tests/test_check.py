"""``satsynth check`` (issue 14; SPEC §10; docs/checking.md): certificates, mutations that must
be refuted with the cell named, SCOTS controllers written by hand, the direct-claim path of the
boxes, and the Dask runner with checkpoints."""
from __future__ import annotations

import json
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

from satsynth.abstraction import load
from satsynth.abstraction.core import abstract
from satsynth.abstraction.relation import BoxRelation
from satsynth.cli import main
from satsynth.formats import certificate as cert_file
from satsynth.synthesis import pipeline
from satsynth.verify.check import FAILS, HOLDS, NOT_CERTIFIED, check
from satsynth.verify.check_ranks import attractor_ranks
from satsynth.verify.checkpoint import Checkpoint
from satsynth.verify.runners import DaskRunner, PoolRunner

from support import EXAMPLES, example_run

LINE = (EXAMPLES / "line.toml").read_text()   # the worked example of docs/checking.md
# cell i = [i/10, (i+1)/10]; input 2 (+0.1) moves right: Fo = {i, i+1, i+2}, Fu = {i+1};
# input 1 (0) stays: Fo = {i-1, i, i+1}, Fu = {i}; input 0 (-0.1) moves left. B̲ = {8, 9}.

SCOTS_HEAD = """#SCOTS:v0.2
#TYPE:STATICCONTROLLER
#SCOTS:STATE_SPACE
#TYPE:UNIFORMGRID
#MEMBER:DIM
1
#VECTOR:ETA
#BEGIN:1
0.1
#END
#VECTOR:LOWER_LEFT
#BEGIN:1
0.05
#END
#VECTOR:UPPER_RIGHT
#BEGIN:1
1.15
#END
#SCOTS:INPUT_SPACE
#TYPE:UNIFORMGRID
#MEMBER:DIM
1
#VECTOR:ETA
#BEGIN:1
0.1
#END
#VECTOR:LOWER_LEFT
#BEGIN:1
-0.1
#END
#VECTOR:UPPER_RIGHT
#BEGIN:1
0.1
#END
#TYPE:WINNINGDOMAIN
#MATRIX:DATA
#BEGIN:12 3
"""
# states 0..7 move right, 8 and 9 (the target) may do anything, 10 and 11 move left
GOOD = ["0 2", "1 2", "2 2", "3 2", "4 2", "5 2", "6 2", "7 2", "8 0 1 2", "9 0 1 2",
        "10 0", "11 0"]


@pytest.fixture(scope="module")
def line(tmp_path_factory):
    d = tmp_path_factory.mktemp("line")
    (d / "line.toml").write_text(LINE)
    return d, load(d / "line.toml")


def scots_file(d, name, rows):
    p = d / name
    p.write_text(SCOTS_HEAD + "\n".join(rows) + "\n#END\n")
    return p


def cli(args, capsys):
    code = main(args)
    return code, capsys.readouterr()


# -- certificates of our own runs --------------------------------------------------------------
def test_run_writes_a_certificate_that_is_certified(tmp_path, capsys):
    out = tmp_path / "robot"
    assert main(["run", str(EXAMPLES / "robot.toml"), "--out", str(out), "-q"]) == 0
    c, grid, inputs = cert_file.load(out / "certificate.npz")
    s, r = example_run("robot")
    assert np.array_equal(c.w_under, r.sets["w_under"])
    assert np.array_equal(c.table, r.controller.table)
    assert (c.rank[c.w_under] >= 0).all() and (c.rank[~c.w_under] == -1).all()
    assert np.array_equal(c.rank[c.w_under] == 0, r.sets["b_under"][c.w_under])
    code, o = cli(["check", str(EXAMPLES / "robot.toml"), "--run", str(out), "--no-dask",
                   "--jobs", "1", "--json"], capsys)
    rep = json.loads(o.out)
    assert code == 0 and rep["verdict"] == "certified", o.out
    assert [v["status"] for v in rep["conditions"]] == ["holds"] * 5
    assert (out / "check-checkpoint.jsonl").exists()


def test_ranks_are_the_levels_of_every_backend():
    s, r = example_run("robot")
    a = r.abstraction
    for backend in ("sat", "bdd"):
        other = pipeline.synthesize(a, backend=backend, extras=False)
        assert np.array_equal(other.certificate.rank, r.certificate.rank), backend


def test_attractor_ranks_certify_our_controller():
    s, r = example_run("robot")
    c = r.certificate
    A = c.allowed_inputs(r.abstraction.n_inputs)
    rk = attractor_ranks(r.abstraction, c.w_under, A)
    assert (rk[c.w_under] >= 0).all()
    rep = check(s, c.w_under, A, None, z3=False)
    assert rep.ranks == "computed" and all(v.status == HOLDS for v in rep.verdicts[:4])


def test_certificate_file_errors(tmp_path, capsys):
    s, r = example_run("robot")
    p = cert_file.save(r.certificate, s.grid, r.controller.inputs, tmp_path / "c.npz")
    np.savez(tmp_path / "bad.npz", meta=json.dumps({"format": "satsynth-sets"}))
    code, o = cli(["check", str(EXAMPLES / "robot.toml"), "--certificate",
                   str(tmp_path / "bad.npz")], capsys)
    assert code == 2 and "satsynth-certificate" in o.err
    code, o = cli(["check", str(EXAMPLES / "robot.toml"), "--eta", "0.05", "--certificate",
                   str(p)], capsys)
    assert code == 2 and "grid" in o.err


# -- mutations: each must be refuted, naming the cell -------------------------------------------
def _mutants(s, r):
    """(name, w, allowed, rank, condition, cell) for the four mutations of issue 14 §4."""
    a, c = r.abstraction, r.certificate
    U = a.n_inputs
    w, rank = c.w_under.copy(), c.rank.astype(np.int64)
    A = c.allowed_inputs(U)
    out = []
    # 1. flip one controller entry to an input whose Fo leaves W̲
    for x in np.flatnonzero(w):
        bad = [u for u in range(U) if u != c.table[x] and
               (a.f_over.sink[x * U + u] or not w[a.f_over.members(x * U + u)].all())]
        if bad:
            A1 = A.copy()
            A1[x] = False
            A1[x, bad[0]] = True
            out.append(("flip", w, A1, rank, "closure", int(x)))
            break
    # 2. lower one rank to 1: the cell's Fu does not meet B̲ (rank 0)
    for x in np.flatnonzero(rank >= 3):
        p = x * U + c.table[x]
        if not (rank[a.f_under.members(p)] == 0).any():
            r2 = rank.copy()
            r2[x] = 1
            out.append(("lower rank", w, A, r2, "progress", int(x)))
            break
    # 3. add a cell outside W̲ whose every input leaves W̲ (or reaches φ)
    for y in np.flatnonzero(a.valid & ~w):
        if all(a.f_over.sink[y * U + u] or not (w | (np.arange(len(w)) == y))[
                a.f_over.members(y * U + u)].all() for u in range(U)):
            w3, A3, r3 = w.copy(), A.copy(), rank.copy()
            w3[y], A3[y, 0], r3[y] = True, True, rank.max() + 1
            out.append(("add cell", w3, A3, r3, "closure", int(y)))
            break
    return out


@pytest.mark.parametrize("name,eta", [("robot", None), ("line", None)])
def test_mutations_are_refuted_with_the_cell_named(name, eta, line):
    if name == "line":
        s = line[1]
        r = pipeline.run(s, extras=False)
    else:
        s, r = example_run(name)
    muts = _mutants(s, r)
    assert len(muts) == 3 if name == "robot" else len(muts) >= 2
    for what, w, A, rank, cond, cell in muts:
        rep = check(s, w, A, rank, z3=False)
        f = rep.first_failure
        assert rep.refuted and f is not None and f.condition == cond, (what, rep.format())
        assert f.failure["cell"] == cell, (what, rep.format())
        assert f.failure["successor"] is not None, what


def test_mutation_shrunk_phi_face_is_refuted_by_z3():
    s, r = example_run("robot")
    a, c = r.abstraction, r.certificate
    x = int(np.flatnonzero(c.w_under)[5])
    u = int(c.table[x])

    def shrunk(k, ids, lo, hi):
        from satsynth.abstraction.phi import phi
        p_lo, p_hi = phi(s, k, lo, hi)
        hit = np.flatnonzero(ids == x)
        if k == u and len(hit):          # just inside f's range: z3 must refute it
            p_hi[hit, 0] -= 1e-9
        return p_lo, p_hi

    rep = check(s, c.w_under, c.allowed_inputs(a.n_inputs), c.rank, phi_override=shrunk,
                z3_cells=[x])
    f = rep.first_failure
    assert rep.refuted and f.condition == "boxes" and f.failure["cell"] == x, rep.format()
    assert f.failure["z3_status"] == "refuted" and "counterexample" in f.failure["reason"]
    # the same sample of the true Φ proves, but a sample alone never certifies
    ok = check(s, c.w_under, c.allowed_inputs(a.n_inputs), c.rank, z3_cells=[x])
    assert ok.verdicts[-1].status == NOT_CERTIFIED and not ok.certified and not ok.refuted


# -- the direct-claim path: boxes tighter than the proved Φ gives ---------------------------------
def _with(a, rel, p, lo=None, hi=None):
    r = a.relation(rel)
    lo_, hi_ = r.lo.copy(), r.hi.copy()
    if lo is not None:
        lo_[p] = lo
    if hi is not None:
        hi_[p] = hi
    new = BoxRelation(r.grid, r.n_inputs, lo_, hi_, r.sink.copy())
    return replace(a, **{"f_over" if rel == "fo" else "f_under": new})


def test_direct_claims_hand_made(line):
    _, s = line
    r = pipeline.run(s, extras=False)
    c = r.certificate
    A = c.allowed_inputs(3)
    a = abstract(s)
    p = 3 * 3 + 2                      # cell 3 = [0.3, 0.4], input +0.1: Fo = [3, 5], Fu = {4}
    assert (a.f_over.lo[p, 0], a.f_over.hi[p, 0]) == (3, 5)
    # (i) Φ inflated past the line 0.6 (still sound): the derived Fo box is [3, 6], wider than
    # the abstraction's — the face f ≤ 0.6 − 0.06 is proved directly, and the check passes
    wide = replace(a, phi_hi=a.phi_hi.copy())
    wide.phi_hi[3, 2, 0] = 0.545
    rep = check(s, c.w_under, A, c.rank, abstraction=wide)
    assert rep.certified, rep.format()
    assert rep.stats["z3"]["direct_claims"] == 1
    # (ii) an Fo layer dropped that the image does reach (f = 0.5 + noise > 0.5): refuted
    rep = check(s, c.w_under, A, c.rank, abstraction=_with(a, "fo", p, hi=[4]))
    f = rep.first_failure
    assert rep.refuted and f.condition == "boxes" and f.failure["cell"] == 3, rep.format()
    assert f.failure["input"] == 2 and "box claim" in f.failure["reason"]
    # (iii) Fu claims cell 5, which the point f = 0.4 (noise box [0.34, 0.46]) misses: refuted
    rep = check(s, c.w_under, A, c.rank, abstraction=_with(a, "fu", p, hi=[5]))
    f = rep.first_failure
    assert rep.refuted and f.condition == "boxes" and f.failure["cell"] == 3, rep.format()


# -- SCOTS controllers written by hand -----------------------------------------------------------
def test_scots_hand_written_correct_and_broken(line, capsys):
    d, s = line
    spec = str(d / "line.toml")
    code, o = cli(["check", spec, "--scots", str(scots_file(d, "good.scs", GOOD)), "--no-dask",
                   "--jobs", "1"], capsys)
    assert code == 0 and "CERTIFIED" in o.out, o.out
    # closure: state 11 also allows +0.1, which leaves the working region
    rows = GOOD[:11] + ["11 0 2"]
    code, o = cli(["check", spec, "--scots", str(scots_file(d, "c.scs", rows)), "--no-z3",
                   "--json"], capsys)
    rep = json.loads(o.out)
    f = rep["first_failure"]
    assert code == 1 and f["condition"] == "closure" and f["cell"] == 11 and f["input"] == 2
    assert "sink" in f["successor"]
    # progress: state 10 also allows 0 (stay), which never moves it towards the target
    rows = GOOD[:10] + ["10 0 1", "11 0"]
    code, o = cli(["check", spec, "--scots", str(scots_file(d, "p.scs", rows)), "--no-z3",
                   "--json"], capsys)
    f = json.loads(o.out)["first_failure"]
    assert code == 1 and f["condition"] == "progress" and f["cell"] == 10 and f["input"] == 1
    # domain: the winning domain lists state 5, for which the controller has no input
    dom = d / "w.scs"
    dom.write_text(SCOTS_HEAD.split("#SCOTS:INPUT_SPACE")[0].replace("STATICCONTROLLER",
                   "SET_OF_GRIDPOINTS").replace("#SCOTS:STATE_SPACE\n", "") +
                   "#TYPE:SET_OF_GRIDPOINTS\n#VECTOR:GRIDPOINTS\n#BEGIN:12\n" +
                   "\n".join(map(str, range(12))) + "\n#END\n")
    rows = [r for r in GOOD if not r.startswith("5 ")]
    code, o = cli(["check", spec, "--scots", str(scots_file(d, "d.scs", rows)),
                   "--scots-domain", str(dom), "--no-z3", "--json"], capsys)
    f = json.loads(o.out)["first_failure"]
    assert code == 1 and f["condition"] == "domain" and f["cell"] == 5
    # bad input: a controller for another grid
    code, o = cli(["check", spec, "--eta", "0.05", "--scots", str(d / "good.scs")], capsys)
    assert code == 2 and "grid" in o.err


def test_scots_import_keeps_every_input(line, tmp_path, capsys):
    d, s = line
    code, o = cli(["scots-import", str(scots_file(d, "good.scs", GOOD)), "-o", str(tmp_path),
                   "--spec", str(d / "line.toml")], capsys)
    assert code == 0 and "all kept" in o.out
    from satsynth.formats import runs
    allowed = runs.load_allowed(tmp_path / "controller.npz")
    assert allowed[8].tolist() == [True, True, True] and allowed[10].tolist() == [True, False, False]
    assert runs.load_controller(tmp_path / "controller.npz").table[8] == 0   # the lowest
    code, o = cli(["check", str(d / "line.toml"), "--controller",
                   str(tmp_path / "controller.npz"), "--no-z3"], capsys)
    assert code == 0, o.out


def test_end_to_end_our_controller_through_scots(tmp_path, capsys):
    """Our controller → scots-export → check --scots: certified (ranks recomputed). The robot
    region is shifted by half a cell so that every cell centre is a multiple of η — the grids
    SCOTS's own reader rebuilds exactly."""
    text = (EXAMPLES / "robot.toml").read_text()
    for a, b in (("lo = [0, 0]", "lo = [-0.05, -0.05]"), ("hi = [2, 2]", "hi = [1.95, 1.95]"),
                 ("lo = [1.6, 1.6]", "lo = [1.55, 1.55]"), ("hi = [2, 2]", "hi = [1.95, 1.95]")):
        text = text.replace(a, b)
    spec = tmp_path / "robot-aligned.toml"
    spec.write_text(text)
    out = tmp_path / "run"
    assert main(["run", str(spec), "--out", str(out), "-q"]) == 0
    assert main(["scots-export", str(out), "-o", str(tmp_path / "scs")]) == 0
    code, o = cli(["check", str(spec), "--scots", str(tmp_path / "scs" / "controller.scs"),
                   "--scots-domain", str(tmp_path / "scs" / "w_under.scs"), "--no-dask",
                   "--jobs", "1"], capsys)
    assert code == 0 and "CERTIFIED" in o.out and "ranks computed" in o.out, o.out
    assert "|W_under| = 0" not in o.out


# -- scaling out: Dask and checkpoints ------------------------------------------------------------
def test_checkpoint_resumes(line, tmp_path):
    _, s = line
    r = pipeline.run(s, extras=False)
    c = r.certificate
    A = c.allowed_inputs(3)
    ck = tmp_path / "ck.jsonl"
    first = PoolRunner(1, str(ck))
    rep = check(s, c.w_under, A, c.rank, runner=first)
    assert rep.certified and first.stats["resumed_tasks"] == 0
    lines = ck.read_text().splitlines()
    ck.write_text("\n".join(lines[:6]) + "\n" + lines[6][:20])    # interrupted, a torn line
    again = PoolRunner(1, str(ck))
    rep2 = check(s, c.w_under, A, c.rank, runner=again)
    assert rep2.certified and again.stats["resumed_tasks"] == 5
    assert Checkpoint(ck, s).done and len(Checkpoint(ck, s).done) == len(lines) - 1
    other = load(EXAMPLES / "robot.toml")
    assert not Checkpoint(ck, other).done and (tmp_path / "ck.jsonl.stale").exists()


def test_dask_local_cluster_of_two_workers(line):
    _, s = line
    r = pipeline.run(s, extras=False)
    c = r.certificate
    A = c.allowed_inputs(3)
    runner = DaskRunner(2, batch=2)
    try:
        seen = []
        rep = check(s, c.w_under, A, c.rank, runner=runner,
                    progress=lambda done, total: seen.append((done, total)))
        assert runner.workers() == 2
    finally:
        runner.close()
    inline = check(s, c.w_under, A, c.rank)
    assert rep.certified and inline.certified
    assert rep.stats["z3"]["queries"] == inline.stats["z3"]["queries"] == 24
    assert seen[-1][0] == seen[-1][1] == 12 and len(seen) > 2   # streamed back


def test_sat_blocks_agree_with_numpy_on_every_mutant(line):
    """Tiny blocks: a block's reach N then misses the block's own rank layers — the case
    VdP's mutation benchmark caught (a lowered rank never queried). Here moves of 3 cells
    on the line and 2-cell blocks, and robot with 2 × 2 blocks."""
    from satsynth.verify.check_conditions import evaluate
    from satsynth.verify.check_sat import SatCheck
    d, _ = line
    (d / "jump.toml").write_text(LINE.replace("[[-0.1], [0], [0.1]]", "[[-0.3], [-0.1], [0], [0.1], [0.3]]")
                                 .replace('hi = [1.2]', 'hi = [2.4]'))
    s = load(d / "jump.toml")
    r = pipeline.run(s, extras=False)
    c = r.certificate
    x = int(np.flatnonzero(c.rank >= 3)[0])
    assert x not in r.abstraction.f_over.members(x * 5 + int(c.table[x]))   # it jumps away
    rank = c.rank.astype(np.int64).copy()
    rank[x] = 1
    A = c.allowed_inputs(5)
    ev = evaluate(r.abstraction, c.w_under, A, rank)
    assert ev.failing["progress"].tolist() == [x]
    got = SatCheck(r.abstraction, c.w_under, A, rank, block_log2=1).run()["progress"]
    assert got.counterexample is not None and got.counterexample[0] == x
    s, r = example_run("robot")
    c = r.certificate
    base = ("none", c.w_under, c.allowed_inputs(5), c.rank.astype(np.int64), None, None)
    for what, w, A, rank, cond, cell in [base] + _mutants(s, r):
        ev = evaluate(r.abstraction, w, A, rank)
        for log2 in (2, 10):
            got = SatCheck(r.abstraction, w, A, rank, block_log2=log2).run()
            for k, ans in got.items():
                fail = ev.failing[k]
                assert (ans.counterexample is None) == (len(fail) == 0), (what, log2, k)
                if len(fail):
                    assert ans.counterexample[0] in set(fail.tolist()), (what, log2, k)
