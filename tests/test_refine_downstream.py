"""Everything downstream of a refined run (issue 21 item 4): its run directory (version-2 npz
files), check (ranks and z3 per cell, whatever its size), simulate, plot --edges; the readers
that do not take one refuse it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from satsynth.abstraction.finite import load
from satsynth.abstraction.refine import LevelCache, partition_abstraction
from satsynth.formats import manifest, runs
from satsynth.formats.npz import open_npz, npz_meta
from satsynth.model.partition import Partition
from satsynth.verify.check import inline_runner
from satsynth.verify.check_partition import (_fo_claims, _fu_claims, check_refined,
                                             prove_partition_boxes)

from support import EXAMPLES, one_error, reseal, run_cli

ROBOT = str(EXAMPLES / "robot.toml")


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    """Refined robot runs (η 0.2): 2 rounds with a band (levels 0..2), every valid cell split
    once (a band wider than the region), no split at all; and the uniform η 0.1 and 0.2 runs."""
    from satsynth.cli.main import main
    base = tmp_path_factory.mktemp("refined")
    out = {}
    for key, extra in (("mixed", ["--eta", "0.2", "--refine", "2", "--refine-band", "1"]),
                       ("all", ["--eta", "0.2", "--refine", "1", "--refine-band", "1000"]),
                       ("none", ["--eta", "0.2", "--refine", "0"]),
                       ("u01", ["--eta", "0.1"]), ("u02", ["--eta", "0.2"])):
        out[key] = base / key
        assert main(["run", ROBOT, *extra, "--out", str(out[key]), "-q"]) == 0
    return out


def test_refined_run_directory_is_version_two(dirs):
    run = manifest.open_run(dirs["mixed"], refined=True)
    p = run.partition()
    assert p.depth == 2 and set(p.counts()) == {0, 1, 2}
    for name, fmt in (("sets.npz", "satsynth-sets"), ("controller.npz", "satsynth-controller"),
                      ("certificate.npz", "satsynth-certificate")):
        meta = npz_meta(open_npz(run.open(name), name), fmt, name, newest=2)
        assert meta["version"] == 2 and meta["partition"]["cells"] == p.size
    cert = run.certificate()[0]
    assert np.array_equal(cert.w_under, run.sets()["w_under"])
    assert len(run.controller().table) == p.size
    # a reader of version 1 refuses it rather than reading partition cells as grid cells
    with pytest.raises(Exception, match="newer than 1"):
        npz_meta(open_npz(run.open("sets.npz"), "sets.npz"), "satsynth-sets", "sets.npz")


def test_old_version_files_still_load(dirs, tmp_path):
    run = manifest.open_run(dirs["u02"])
    meta = npz_meta(open_npz(run.open("sets.npz"), "s"), "satsynth-sets", "s")
    assert meta["version"] == 1 and "partition" not in meta
    assert run.partition() is None and run.controller().partition is None
    # a version-1 file written with numpy alone (the documented format) loads unchanged
    g = run.grid
    w = np.zeros(g.size, dtype=bool)
    w[[3, 7]] = True
    f = tmp_path / "sets.npz"
    np.savez(f, meta=json.dumps({"format": "satsynth-sets", "version": 1,
                                 "grid": runs.grid_to_json(g), "sets": ["w_under"]}),
             w_under=w)
    sets, grid = runs.load_sets(f)
    assert grid == g and np.flatnonzero(sets["w_under"]).tolist() == [3, 7]
    assert runs.load_partition(f) is None


def test_no_split_is_the_uniform_run_downstream(dirs, capsys):
    ref, uni = manifest.open_run(dirs["none"], refined=True), manifest.open_run(dirs["u02"])
    assert ref.partition().depth == 0
    for k in ("w_under", "w_over", "b_under"):
        assert np.array_equal(ref.sets()[k], uni.sets()[k]), k
    assert np.array_equal(ref.controller().table, uni.controller().table)
    assert _simulate(capsys, dirs["none"]) == _simulate(capsys, dirs["u02"])


def _simulate(capsys, run_dir):
    rc, out, err = run_cli(capsys, ["simulate", ROBOT, "--run", str(run_dir), "--x0",
                                    "0.31,0.27", "--x0", "1.45,0.33", "--x0", "0.05,1.93",
                                    "--steps", "40", "--seed", "3", "--json", "-q"])
    assert rc == 0, err
    return json.loads(out)["trajectories"]


def test_refining_every_cell_once_is_the_uniform_half_run_downstream(dirs, capsys):
    ref, uni = manifest.open_run(dirs["all"], refined=True), manifest.open_run(dirs["u01"])
    p = ref.partition()
    valid = ~load(ROBOT).with_eta(["0.2"]).removed_mask()
    base = p.base.flat(p.fine_range()[0] >> p.depth)
    assert np.array_equal(p.level == 1, valid[base])
    assert p.counts() == {0: int((~valid).sum()), 1: 4 * int(valid.sum())}
    for k in ("w_under", "w_over", "b_under", "b_over"):
        assert np.array_equal(p.to_fine(ref.sets()[k]), uni.sets()[k]), k
    assert np.array_equal(ref.controller().on_fine_grid().table, uni.controller().table)
    assert _simulate(capsys, dirs["all"]) == _simulate(capsys, dirs["u01"])
    # check counts the same claim: one partition cell per fine cell of W̲
    reports = []
    for d in (dirs["all"], dirs["u01"]):
        rc, out, err = run_cli(capsys, ["check", ROBOT, "--run", str(d), "--no-z3", "--json"])
        assert rc == 0, err
        reports.append(json.loads(out))
    assert reports[0]["cells_in_w_under"] == reports[1]["cells_in_w_under"] > 0
    assert reports[0]["used_pairs"] == reports[1]["used_pairs"]


def test_check_certifies_a_refined_run(dirs, capsys):
    rc, out, err = run_cli(capsys, ["check", ROBOT, "--run", str(dirs["mixed"]), "--jobs", "1",
                                    "--json"])
    assert rc == 0, err
    rep = json.loads(out)
    assert rep["verdict"] == "certified"
    w = manifest.open_run(dirs["mixed"], refined=True).sets()["w_under"]
    assert rep["cells_in_w_under"] == int(w.sum())
    boxes = [c for c in rep["conditions"] if c["condition"] == "boxes"][0]
    assert boxes["status"] == "holds" and rep["stats"]["z3"]["phi_queries"] == 4 * int(w.sum())


def test_mutants_of_a_refined_certificate_are_refused(dirs):
    run = manifest.open_run(dirs["mixed"], refined=True)
    s = load(ROBOT).with_eta(["0.2"])
    p, cert = run.partition(), run.certificate()[0]
    U = len(s.inputs)
    A = cert.allowed_inputs(U)
    assert check_refined(s, p, cert.w_under, A, cert.rank, z3=False).certified
    a = partition_abstraction(s, p, LevelCache(s), lists=True)
    # a state outside W̄ claimed: it cannot stay in W̲ (closure) — whatever its rank
    x = int(np.flatnonzero(~run.sets()["w_over"] & a.valid)[0])
    w2, A2, r2 = cert.w_under.copy(), A.copy(), cert.rank.copy()
    w2[x], A2[x, 0], r2[x] = True, True, r2.max() + 1
    rep = check_refined(s, p, w2, A2, r2, z3=False)
    assert rep.refuted and rep.first_failure.condition in ("closure", "progress")
    assert rep.first_failure.failure["cell"] == x
    assert rep.first_failure.failure["level"] == int(p.level[x])
    # a finest cell of W̲ given an input whose Fo leaves W̲: closure fails at that cell
    found = None
    for c in np.flatnonzero(cert.w_under & (p.level == 2)):
        for u in range(U):
            m = a.f_over.members(int(c) * U + u)
            if a.f_over.sink[int(c) * U + u] or not cert.w_under[m].all():
                found = (int(c), u)
                break
        if found:
            break
    c, u = found
    A3 = A.copy()
    A3[c] = False
    A3[c, u] = True
    rep = check_refined(s, p, cert.w_under, A3, cert.rank, z3=False)
    assert rep.refuted and rep.first_failure.condition == "closure"
    assert rep.first_failure.failure["cell"] == c and rep.first_failure.failure["input"] == u
    # a rank of 0 off the target
    r4 = cert.rank.copy()
    y = int(np.flatnonzero(cert.w_under & (cert.rank > 0))[0])
    r4[y] = 0
    rep = check_refined(s, p, cert.w_under, A, r4, z3=False)
    assert rep.first_failure.condition == "rank" and rep.first_failure.failure["cell"] == y


def test_a_certificate_of_other_cells_is_refused(dirs, tmp_path, capsys):
    import shutil
    d = tmp_path / "r"
    shutil.copytree(dirs["mixed"], d)
    arch = dict(np.load(d / "certificate.npz"))
    idx = arch["partition_index"].copy()
    idx[[0, 1]] = idx[[1, 0]]
    arch["partition_index"] = idx
    np.savez(d / "certificate.npz", **arch)
    reseal(d)
    rc, _, err = run_cli(capsys, ["check", ROBOT, "--run", str(d), "--no-z3"])
    one_error(rc, err, "certificate.npz")
    rc, _, err = run_cli(capsys, ["check", ROBOT, "--run", str(dirs["mixed"]), "--method",
                                  "end-components"])
    one_error(rc, err, "--method", "refined")


def test_direct_claims_of_mixed_cells_are_proved():
    """Van der Pol, η 0.2, a quarter of the cells split twice: faces decided exactly leave Fo
    and Fu claims that Φ does not imply; z3 proves them on each cell's own box."""
    s = load(EXAMPLES / "vanderpol.toml").with_eta(["0.2"])
    p = Partition.uniform(s.grid)
    p, _ = p.split(np.arange(p.size) % 4 == 1)
    p, _ = p.split((np.arange(p.size) % 3 == 0) & (p.level == 1))
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    U = a.n_inputs
    owner = p.owner()
    with_claims = []
    for pair in np.flatnonzero(np.repeat(a.valid, U))[::7]:
        c = int(pair) // U
        got = cache.get(p, int(p.level[c]), p.grid(int(p.level[c])).flat(p.index[[c]]))
        lo, hi = got["phi_lo"][0, 0], got["phi_hi"][0, 0]
        fo, _ = _fo_claims(s, p, owner, int(pair), U, a.f_over.members(int(pair)),
                           bool(a.f_over.sink[pair]), lo, hi)
        fu, _ = _fu_claims(s, p, np.asarray(a.f_under.members(int(pair))), lo, hi)
        if fo is None or fo or fu:
            with_claims.append(int(pair))
    assert len(with_claims) >= 5
    pairs = np.array(sorted(with_claims)[:8] + [int(np.flatnonzero(a.valid)[0])])
    stats: dict = {}
    v = prove_partition_boxes(s, p, a, cache, pairs, 10.0, inline_runner, None, stats)
    assert v.status == "holds", v.failure
    assert stats["z3"]["direct_claims"] > 0


def test_plot_edges_of_a_partition_exactly(tmp_path):
    """Base grid 2×2 on [0, 2]², the lower-left cell split: 12 unit edges between cells."""
    from matplotlib.figure import Figure
    from satsynth.model.grid import Grid
    from satsynth.model.geometry import Geometry
    from satsynth.plot import figure, parse_view
    from fractions import Fraction as F
    g = Grid((F(0), F(0)), (F(2), F(2)), (2, 2), (False, False))
    p, _ = Partition.uniform(g).split(np.array([True, False, False, False]))
    fine = p.grid()
    geo = Geometry.of_cells("t", fine, np.ones(fine.size, dtype=bool), [[0.0]])
    ax = Figure().add_subplot()
    figure.cell_edges(ax, geo, parse_view(geo), p.owner())
    segs = ax.collections[-1].get_segments()
    assert len(segs) == 12
    lengths = sorted(round(float(np.hypot(*(s[1] - s[0]))), 9) for s in segs)
    assert lengths == [0.5] * 12
    ax2 = Figure().add_subplot()     # a uniform grid: every line
    figure.cell_edges(ax2, geo, parse_view(geo), np.arange(fine.size))
    assert len(ax2.collections[-1].get_segments()) == 2 * 3 * 4


def test_plot_and_simulate_a_refined_run(dirs, tmp_path, capsys):
    out = tmp_path / "f.png"
    rc, _, err = run_cli(capsys, ["plot", ROBOT, "--run", str(dirs["mixed"]), "--edges",
                                  "-o", str(out)])
    assert rc == 0 and out.stat().st_size > 0, err
    traj = _simulate(capsys, dirs["mixed"])
    # the third start lies in an undecided corner cell: no input there (SPEC §5)
    ctrl = manifest.open_run(dirs["mixed"], refined=True).controller()
    assert ctrl.input_index(np.array([[0.31, 0.27], [1.45, 0.33], [0.05, 1.93]])).tolist()[2] == -1
    assert [t["status"] for t in traj] == ["ok", "ok", "no-input"]


def test_readers_that_take_no_refined_run_refuse_it(dirs, tmp_path, capsys):
    rc, _, err = run_cli(capsys, ["scots-export", str(dirs["mixed"]), "-o",
                                  str(tmp_path / "s")])
    one_error(rc, err, "refined run", "SCOTS")


def test_step_two_on_a_refined_run(tmp_path, capsys):
    """--probability with --refine: every cell split once gives the uniform η/2 run's V and
    step-two controller exactly; a mixed partition's V is 1 on W̲ and its table a valid input
    exactly where 0 < V < 1."""
    out = {}
    for key, extra in (("all", ["--eta", "0.2", "--refine", "1", "--refine-band", "1000"]),
                       ("u01", ["--eta", "0.1"]),
                       ("mixed", ["--eta", "0.2", "--refine", "2", "--refine-band", "1"])):
        out[key] = tmp_path / key
        rc, _, err = run_cli(capsys, ["run", ROBOT, *extra, "--probability", "--out",
                                      str(out[key]), "-q"])
        assert rc == 0, err
    ref, uni = manifest.open_run(out["all"], refined=True), manifest.open_run(out["u01"])
    p = ref.partition()
    pr, pu = ref.probability(), uni.probability()
    assert np.array_equal(p.to_fine(pr.v_lower), pu.v_lower)
    assert np.array_equal(p.to_fine(pr.table), pu.table)
    assert pr.noise["density"] == pu.noise["density"]
    run = manifest.open_run(out["mixed"], refined=True)
    pm, w = run.probability(), run.sets()["w_under"]
    assert len(pm.v_lower) == run.partition().size
    assert (pm.v_lower[w] == 1).all() and ((pm.v_lower > 0) & ~w).any()
    band = (pm.v_lower > 0) & ~w
    assert ((pm.table >= 0) == band).all()
    # simulate uses step two's input outside W̲: the undecided corner start now has one
    corner = run.partition().locate(np.array([[0.05, 1.93]]))[0]
    assert band[corner]
    traj = _simulate(capsys, out["mixed"])     # (V < 1 there: it may still leave the region)
    assert traj[2]["status"] != "no-input" and traj[2]["steps"] > 0
    rc, _, err = run_cli(capsys, ["plot", ROBOT, "--run", str(out["mixed"]), "--probability",
                                  "--edges", "-o", str(tmp_path / "v.png")])
    assert rc == 0 and (tmp_path / "v.png").stat().st_size > 0, err


def test_crosscheck_on_a_refined_run(dirs, tmp_path, capsys):
    """explicit and bdd on the mixed run's partition agree and give the run's own sets; sat
    joins them on a coarser refined run (kept small: sat is the slowest of the three)."""
    rc, out, err = run_cli(capsys, ["crosscheck", ROBOT, "--run", str(dirs["mixed"]),
                                    "--backends", "explicit,bdd", "--no-extras", "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    run = manifest.open_run(dirs["mixed"], refined=True)
    removed = int(load(ROBOT).with_eta(["0.2"]).removed_mask().sum())
    assert doc["verdict"] == "AGREE"
    assert doc["abstraction"]["cells"] == run.partition().size - removed
    for k in ("w_under", "w_over", "l_over"):
        assert doc["sets"]["explicit"][k] == int(run.sets()[k].sum()), k
    small = tmp_path / "r4"
    assert run_cli(capsys, ["run", ROBOT, "--eta", "0.4", "--refine", "1", "--out",
                            str(small), "-q"])[0] == 0
    rc, out, err = run_cli(capsys, ["crosscheck", ROBOT, "--run", str(small), "--no-extras",
                                    "--json"])
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["verdict"] == "AGREE" and doc["backends"] == ["explicit", "bdd", "sat"]
    assert doc["sets"]["sat"]["w_over"] == int(manifest.open_run(
        small, refined=True).sets()["w_over"].sum()) > 0


def test_check_a_refined_certificate_or_controller_file(dirs, tmp_path, capsys):
    d = dirs["mixed"]
    for opt, name in (("--certificate", "certificate.npz"), ("--controller", "controller.npz")):
        rc, out, err = run_cli(capsys, ["check", ROBOT, "--eta", "0.2", opt, str(d / name),
                                        "--no-z3", "--json"])
        assert rc == 0, err
        assert json.loads(out)["cells_in_w_under"] == int(
            manifest.open_run(d, refined=True).sets()["w_under"].sum())
    # a damaged version-2 file: one line naming the field, exit 2
    arch = dict(np.load(d / "certificate.npz"))
    arch["partition_level"] = arch["partition_level"].copy()
    assert arch["partition_level"][0] > 0          # (the corner cell was split)
    arch["partition_level"][0] = 61
    np.savez(tmp_path / "c.npz", **arch)
    rc, _, err = run_cli(capsys, ["check", ROBOT, "--eta", "0.2", "--certificate",
                                  str(tmp_path / "c.npz"), "--no-z3"])
    one_error(rc, err, "partition_level")
    arch["partition_level"][0] = 0       # level 0 where a level-1 cell was: not a tiling
    np.savez(tmp_path / "c.npz", **arch)
    rc, _, err = run_cli(capsys, ["check", ROBOT, "--eta", "0.2", "--certificate",
                                  str(tmp_path / "c.npz"), "--no-z3"])
    one_error(rc, err, "partition")


def test_partition_bounds_hold_at_sampled_points():
    """Step two's bounds on mixed cells (Dubins: a periodic heading, uniform noise) contain the
    exact probability of entering each successor from sampled points of the source: the
    product of the 1-D overlaps of ``f(s) ⊕ D`` with the successor's box, its copies one
    period apart added."""
    from satsynth.abstraction.partition_probability import partition_bounds, partition_phi
    from satsynth.model.expr import FloatOps, evaluate
    s = load(EXAMPLES / "dubins.toml").with_eta(["0.4"])
    assert s.noise_model.density == "uniform"
    p = Partition.uniform(s.grid)
    p, _ = p.split((np.arange(p.size) % 3 == 0) & s.valid_mask())
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True)
    lo, hi = partition_phi(s, p, cache)
    b = partition_bounds(a, p, s.noise_model, lo, hi)
    U, fine = a.n_inputs, p.grid()
    (dl, dh) = [np.array([float(v) for v in side]) for side in s.noise]
    rng = np.random.default_rng(1)
    checked = 0
    for pair in np.flatnonzero(np.repeat(a.valid, U))[::37]:
        c, u = divmod(int(pair), U)
        clo, chi = p.cell_box([c])
        pts = clo + (chi - clo) * rng.random((16, fine.dim))
        env = {n: pts[:, i] for i, n in enumerate(s.state_names)}
        f = np.stack([np.broadcast_to(evaluate(e, env, FloatOps()), (16,))
                      for e in s.dynamics[u]], axis=1)
        start, stop = a.f_over.indptr[pair], a.f_over.indptr[pair + 1]
        for e in range(start, stop):
            J = int(a.f_over.indices[e])
            jlo, jhi = p.cell_box([J])
            prob = np.ones(16)
            for d in range(fine.dim):
                P = float(fine.hi[d] - fine.lo[d])
                ks = range(-2, 3) if fine.periodic[d] else [0]
                ov = sum(np.clip(np.minimum(f[:, d] + dh[d], jhi[0, d] + k * P)
                                 - np.maximum(f[:, d] + dl[d], jlo[0, d] + k * P), 0, None)
                         for k in ks)
                prob *= ov / (dh[d] - dl[d])
            assert (b.p_lo[e] <= prob + 1e-9).all() and (prob <= b.p_hi[e] + 1e-9).all(), e
            checked += 1
    assert checked > 200


def test_partition_bounds_in_batches_are_the_same(monkeypatch):
    """Step two's bounds on a partition computed in batches of a few edges (so that a refined
    Dubins run's 17 M edges never sit in a dozen per-edge temporaries at once) are the
    one-batch bounds, bit for bit; and the loop's own Φ (``keep_phi``) is the one a fresh
    cache computes."""
    import satsynth.abstraction.partition_probability as pp
    s = load(EXAMPLES / "dubins.toml").with_eta(["0.4"])
    p = Partition.uniform(s.grid)
    p, _ = p.split((np.arange(p.size) % 3 == 0) & s.valid_mask())
    cache = LevelCache(s)
    a = partition_abstraction(s, p, cache, lists=True, keep_phi=True)
    lo, hi = pp.partition_phi(s, p, LevelCache(s))
    n = s.grid.dim
    assert np.array_equal(a.phi_lo.reshape(-1, n), lo) and np.array_equal(
        a.phi_hi.reshape(-1, n), hi)
    whole = pp.partition_bounds(a, p, s.noise_model, lo, hi)
    monkeypatch.setattr(pp, "_EDGES", 7)
    parts = pp.partition_bounds(a, p, s.noise_model, lo, hi)
    assert len(whole.p_lo) == int(a.f_over.sizes().sum()) > 7 * 50
    for k in ("p_lo", "p_hi", "out_lo", "out_hi"):
        assert np.array_equal(getattr(whole, k), getattr(parts, k)), k
