"""Multi-resolution abstraction (issue 21): the partition, the abstraction on it, the loop."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.abstraction.core import abstract
from satsynth.abstraction.finite import load
from satsynth.abstraction.refine import LevelCache, level_system, partition_abstraction
from satsynth.model.partition import Partition
from satsynth.synthesis import pipeline
from satsynth.synthesis.refine import PER_FINE_CELL, refine_run, round_estimate, split_stop
from satsynth.synthesis.resources import estimate

from support import EXAMPLES, one_error, run_cli


def system(name, eta):
    return load(EXAMPLES / f"{name}.toml").with_eta([eta])


def same_relation(a, b, valid):
    """Fo or Fu of two abstractions with the same cell ids: equal sets and sinks on states."""
    U = a.n_inputs
    pv = np.repeat(valid, U)
    assert np.array_equal(a.sink[pv], b.sink[pv])
    for p in np.flatnonzero(pv):
        assert set(a.members(p).tolist()) == set(b.members(p).tolist()), p


# -- the partition -----------------------------------------------------------------------
def test_partition_ids_owner_locate():
    s = system("robot", "0.2")
    p = Partition.uniform(s.grid)
    assert p.size == s.grid.size and np.array_equal(p.owner(), np.arange(p.size))
    split = np.zeros(p.size, dtype=bool)
    split[[0, 5]] = True
    q, parent = q_parent = p.split(split)
    del q_parent
    assert q.size == p.size + 6 and q.counts() == {0: p.size - 2, 1: 8}
    assert set(parent[q.level == 1].tolist()) == {0, 5}
    # every fine cell has one owner, volumes add up to the region
    assert np.bincount(q.owner()).min() >= 1
    assert q.volumes().sum() == pytest.approx(p.size)
    # exact boxes and the locator agree
    for i in range(q.size):
        lo, hi = q.box(i)
        mid = np.array([[float((a + b) / 2) for a, b in zip(lo, hi)]])
        assert q.locate(mid)[0] == i
    assert q.locate(np.array([[5.0, 5.0]]))[0] == -1
    # all cells split once: the uniform level-1 grid's ids
    r, _ = p.split(np.ones(p.size, dtype=bool))
    g1 = r.grid(1)
    assert np.array_equal(g1.flat(r.index), np.arange(g1.size))


def test_partition_refine_dims_and_neighbours():
    s = system("robot", "0.2")
    p = Partition.uniform(s.grid, (True, False))
    q, _ = p.split(np.ones(p.size, dtype=bool))
    assert q.grid().n == (20, 10)
    m = np.zeros(p.size, dtype=bool)
    m[s.grid.flat(np.array([4, 4]))] = True
    assert p.neighbours(m, 1).sum() == 9 and p.neighbours(m, 2).sum() == 25


# -- the abstraction on a partition ----------------------------------------------------------
@pytest.mark.parametrize("name,eta", [("robot", "0.2"), ("vanderpol", "0.25"),
                                      ("dubins", "0.5")])
def test_unsplit_partition_is_the_uniform_abstraction(name, eta):
    s = system(name, eta)
    u = abstract(s)
    a = partition_abstraction(s, Partition.uniform(s.grid), lists=True)
    assert np.array_equal(a.valid, u.valid)
    assert np.array_equal(a.b_under, u.b_under) and np.array_equal(a.b_over, u.b_over)
    same_relation(a.f_over, u.f_over, u.valid)
    same_relation(a.f_under, u.f_under, u.valid)


@pytest.mark.parametrize("name,eta", [("robot", "0.2"), ("vanderpol", "0.25"),
                                      ("dubins", "0.2")])
def test_partition_of_level_one_is_the_uniform_half_abstraction(name, eta):
    """(Dubins at η = 0.2: the obstacle lies on grid lines, so splitting the removed cells
    too would remove all their children; removed cells are never split.)"""
    s = system(name, eta)
    p, _ = Partition.uniform(s.grid).split(s.valid_mask())
    a = partition_abstraction(s, p)
    u = abstract(level_system(s, p, 1))
    # on the fine grid: same states, targets; successor sets the same fine cells
    own = p.owner()
    assert np.array_equal(p.to_fine(a.valid), u.valid)
    assert np.array_equal(p.to_fine(a.b_under), u.b_under)
    fine = np.flatnonzero(u.valid)
    U = u.n_inputs
    for rel_a, rel_u in ((a.f_over, u.f_over), (a.f_under, u.f_under)):
        for c in fine[:: max(1, len(fine) // 400)]:
            for k in range(U):
                pa, pu = own[c] * U + k, c * U + k
                got = set(np.flatnonzero(np.isin(own, rel_a.members(pa))).tolist())
                want = set(rel_u.members(pu).tolist())
                # removed cells stay at level 0: compare the states only
                assert got & set(fine) == want & set(fine), (c, k)
                assert rel_a.sink[pa] == rel_u.sink[pu], (c, k)


def test_mixed_partition_is_sound_by_sampling():
    """Fo holds every sampled successor; Fu's cells are met by every sampled point's noise box
    with positive volume (SPEC §3, the per-point rule), sources and targets of mixed sizes."""
    s = system("vanderpol", "0.25")
    rng = np.random.default_rng(1)
    p = Partition.uniform(s.grid)
    for _ in range(2):
        p, _ = p.split(rng.random(p.size) < 0.3)
    a = partition_abstraction(s, p)
    lo_n = np.array([float(v) for v in s.noise[0]])
    hi_n = np.array([float(v) for v in s.noise[1]])
    for i in rng.choice(p.size, 60, replace=False):
        lo, hi = (np.array([float(v) for v in b]) for b in p.box(int(i)))
        pts = lo + (hi - lo) * rng.random((200, 2))
        img = s.f_float(0, pts)
        nxt = img + lo_n + (hi_n - lo_n) * rng.random(img.shape)
        cells = p.locate(nxt)
        fo = set(a.f_over.members(int(i)).tolist())
        assert all(c in fo for c in cells if c >= 0), i
        if (cells < 0).any():
            assert a.f_over.sink[i]
        for j in a.f_under.members(int(i)):
            jl, jh = (np.array([float(v) for v in b]) for b in p.box(int(j)))
            assert ((img + hi_n > jl) & (img + lo_n < jh)).all(), (i, j)


# -- the loop ------------------------------------------------------------------------------
def test_no_split_is_the_uniform_run():
    s = system("robot", "0.2")
    rr = refine_run(s, 0)
    u = pipeline.run(s, extras=False)
    for k in ("w_under", "w_over", "l_over", "b_under"):
        assert np.array_equal(rr.result.sets[k], u.sets[k]), k
    assert np.array_equal(rr.result.controller.table, u.controller.table)
    assert len(rr.rounds) == 1


@pytest.mark.parametrize("name,eta", [("robot", "0.2"), ("vanderpol", "0.25")])
def test_refining_every_cell_once_is_the_uniform_half_run(name, eta):
    s = system(name, eta)
    p, _ = Partition.uniform(s.grid).split(s.valid_mask())
    a = partition_abstraction(s, p)
    r = pipeline.synthesize(a, extras=False, tight=False)
    u = pipeline.run(level_system(s, p, 1), extras=False)
    for k in ("w_under", "w_over", "l_over"):
        assert np.array_equal(p.to_fine(r.sets[k]) & u.abstraction.valid, u.sets[k]), k
    tab = p.to_fine(r.controller.table)
    assert np.array_equal(np.where(u.abstraction.valid, tab, -1),
                          np.where(u.abstraction.valid, u.controller.table, -1))


@pytest.mark.parametrize("backend", ["bdd", "sat"])
def test_backends_agree_on_a_refined_run(backend):
    s = system("robot", "0.2")
    ref = refine_run(s, 2, band=1)
    other = refine_run(s, 2, band=1, backend=backend)
    assert np.array_equal(ref.partition.level, other.partition.level)
    for k in ("w_under", "w_over", "l_over"):
        assert np.array_equal(ref.result.sets[k], other.result.sets[k]), k
    assert np.array_equal(ref.result.controller.table, other.result.controller.table)


def test_refined_run_against_uniform_runs():
    """Both runs are sound: W̲ of either lies in W̄ of the other, as fine cells (point sets up
    to measure zero). Refinement here (linear dynamics, Φ exact) only adds to W̲."""
    s = system("robot", "0.2")
    rr = refine_run(s, 2, band=1)
    p = rr.partition
    fine = rr.fine_sets()
    u = pipeline.run(s.with_eta(["0.05"]), extras=False)
    assert p.grid().n == u.abstraction.grid.n
    assert not (fine["w_under"] & ~u.sets["w_over"]).any()
    assert not (u.sets["w_under"] & ~fine["w_over"]).any()
    base = pipeline.run(s, extras=False)
    base_fine = Partition.uniform(s.grid)
    up = np.repeat(np.repeat(s.grid.to_grid(base.sets["w_under"]), 4, axis=0), 4, axis=1)
    assert not (p.grid().from_grid(up) & ~fine["w_under"]).any()
    del base_fine
    ratios = [r.ratio for r in rr.rounds]
    assert ratios == sorted(ratios)
    # the controller C(s) = Ĉ(Q(s)) keeps W̲: Fo(x, C(x)) ⊆ W̲ (checked by synthesize), and
    # a point inside W̲ gets an input
    ids = np.flatnonzero(rr.result.sets["w_under"])
    lo, hi = p.cell_box(ids)
    assert (rr.controller_at((lo + hi) / 2) >= 0).all()


def test_until_stops_the_loop():
    s = system("robot", "0.2")
    rr = refine_run(s, 6, until=100.0)
    assert len(rr.rounds) == 2


# -- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize("extra,words", [
    (["--refine", "-1"], ["--refine", "negative"]),
    (["--refine", "1", "--refine-dims", "x9"], ["--refine-dims", "x9"]),
    (["--refine", "1", "--refine-band", "-2"], ["--refine-band"]),
    (["--refine", "30", "--memory-limit", "100M"], ["grid.eta", "memory", "100.0 MiB allowed"]),
    (["--refine", "1", "--refine-dims", ""], ["--refine-dims", "no dimension"]),
    (["--refine", "1", "--refine-dims", "x1,"], ["--refine-dims", "empty name"]),
    (["--refine", "1", "--refine-dims", "x1,x1"], ["--refine-dims", "twice"]),
    (["--refine", "1", "--refine-dims", "x2,2"], ["--refine-dims", "twice"]),
    (["--refine", "61"], ["--refine", "60"]),
    (["--refine", "1", "--refine-max-cells", "10"], ["--refine-max-cells", "base grid"]),
    (["--refine-max-cells", "1000"], ["--refine-max-cells", "without --refine"]),
])
def test_bad_refine_options(capsys, tmp_path, extra, words):
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot.toml"), "--out",
                                    str(tmp_path / "r")] + extra)
    one_error(rc, err, *words)
    assert not (tmp_path / "r").exists()


def test_memory_limit_refuses_round_0_only_and_stops_the_loop(capsys, tmp_path):
    """``--memory-limit`` refuses up front (exit 2, one line, nothing written) a refinement
    whose round 0 — the base grid's run and its finest-grid arrays, which every refinement
    builds — does not fit, to the byte; a limit round 0 fits runs the loop, which stops
    before the first round that would not fit, and ``refine.stopped`` says so."""
    s = system("robot", "0.2")
    g = s.grid
    need = estimate(g.size, len(s.inputs), 2, ("explicit",), max(g.n)) + PER_FINE_CELL * g.size
    robot = str(EXAMPLES / "robot.toml")
    args = ["run", robot, "--eta", "0.2", "--refine", "30"]
    rc, out, err = run_cli(capsys, args + ["--memory-limit", str(need - 1), "--out",
                                           str(tmp_path / "no")])
    one_error(rc, err, "--refine", "round 0", "100 cells", "--memory-limit")
    assert not (tmp_path / "no").exists()
    limit = need + 8_000_000     # room for two rounds (each cell-input pair also books
    # the reverse-adjacency ledger and its sort temporaries: resources.reverse_bytes)
    rc, out, err = run_cli(capsys, args + ["--memory-limit", str(limit), "--out",
                                           str(tmp_path / "r"), "--json"])
    assert rc == 0, err
    import json
    ref = json.loads((tmp_path / "r" / "summary.json").read_text())["refine"]
    assert "--memory-limit" in ref["stopped"] and len(ref["rounds"]) < 31
    depth, cells = ref["depth"], sum(ref["cells_by_level"].values())
    assert depth >= 2             # the loop ran, and its last round fits the limit
    assert round_estimate(cells, len(s.inputs), 2, ("explicit",), max(g.n) << depth,
                          g.size << (2 * depth)) <= limit


def test_cli_refined_run(capsys, tmp_path):
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot.toml"), "--eta", "0.2",
                                    "--refine", "2", "--refine-band", "1", "--out",
                                    str(tmp_path / "r")])
    assert rc == 0, err
    text = out + err
    assert "round 0:" in text and "round 2:" in text
    assert (tmp_path / "r" / "summary.json").exists()
    assert (tmp_path / "r" / "sets.npz").exists() and (tmp_path / "r" / "manifest.json").exists()


def test_level_cache_computes_each_cell_once():
    s = system("robot", "0.2")
    cache = LevelCache(s)
    p = Partition.uniform(s.grid)
    partition_abstraction(s, p, cache)
    q, _ = p.split(np.isin(np.arange(p.size), [40, 41]))
    partition_abstraction(s, q, cache)
    n = cache.computed
    partition_abstraction(s, q, cache)
    assert cache.computed == n


def test_readers_of_run_directories_refuse_a_refined_run(capsys, tmp_path):
    out = tmp_path / "r"
    rc, _, err = run_cli(capsys, ["run", str(EXAMPLES / "robot.toml"), "--eta", "0.2",
                                  "--refine", "1", "--out", str(out), "-q"])
    assert rc == 0, err
    from satsynth.formats.manifest import open_run
    run = open_run(out, refined=True)
    p, sets, table = run.partition(), run.sets(), run.controller().table
    assert p.size == len(table) and sets["w_under"].sum() == (table >= 0).sum()
    rc, _, err = run_cli(capsys, ["scots-export", str(out), "-o", str(tmp_path / "s")])
    one_error(rc, err, "refined run", "SCOTS")


def test_grid_refine_in_the_spec(capsys, tmp_path):
    text = (EXAMPLES / "robot.toml").read_text().replace("eta = 0.1", "eta = 0.2\nrefine = 1")
    spec = tmp_path / "robot.toml"
    spec.write_text(text)
    rc, out, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "r")])
    assert rc == 0, err
    assert "round 1:" in out + err
    spec.write_text(text.replace("refine = 1", "refine = -3"))
    rc, out, err = run_cli(capsys, ["run", str(spec), "--out", str(tmp_path / "q")])
    one_error(rc, err, "grid.refine")


def test_the_loop_stops_before_a_cap():
    """A cell cap or a memory budget the next split would exceed ends the loop there: the last
    round is solved whole, and why it stopped is said (naming the option)."""
    s = system("robot", "0.2")
    rr = refine_run(s, 6, max_cells=s.grid.size + 200)
    assert rr.stopped is not None and "--refine-max-cells" in rr.stopped
    assert rr.partition.size <= s.grid.size + 200 and len(rr.rounds) < 7
    assert rr.result.controller is not None and rr.summary()["refine"]["stopped"] == rr.stopped
    p = Partition.uniform(s.grid)
    every = np.ones(p.size, dtype=bool)
    need = estimate(4 * p.size, len(s.inputs), 2, ("explicit",), 2 * max(s.grid.n)) \
        + PER_FINE_CELL * 4 * p.size
    assert split_stop(p, every, len(s.inputs), ("explicit",), None, need) is None
    why = split_stop(p, every, len(s.inputs), ("explicit",), None, need - 1)
    assert why is not None and "--memory-limit" in why and f"{4 * p.size:,} cells" in why


def test_cli_says_why_the_loop_stopped(capsys, tmp_path):
    s = system("robot", "0.2")
    rc, out, err = run_cli(capsys, ["run", str(EXAMPLES / "robot.toml"), "--eta", "0.2",
                                    "--refine", "6", "--refine-max-cells",
                                    str(s.grid.size + 200), "--out", str(tmp_path / "r")])
    assert rc == 0, err
    line = [x for x in (out + err).splitlines() if x.startswith("refinement stopped")]
    assert len(line) == 1 and "--refine-max-cells" in line[0]
    import json
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert "--refine-max-cells" in summary["refine"]["stopped"]
