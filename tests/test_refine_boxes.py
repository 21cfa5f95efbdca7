"""Issue 21, the refined abstraction kept as boxes per level (no successor lists), and the face
decider asked about the grid of each level."""
from __future__ import annotations

import numpy as np
import pytest

from satsynth.abstraction.finite import load
from satsynth.abstraction.level_relation import LevelRelation
from satsynth.abstraction.refine import LevelCache, level_system, partition_abstraction
from satsynth.model.partition import Partition
from satsynth.verify.faces import z3_face_decider

from support import EXAMPLES


def system(name, eta):
    return load(EXAMPLES / f"{name}.toml").with_eta([eta])


def mixed(s, rounds=2, seed=1):
    rng = np.random.default_rng(seed)
    p = Partition.uniform(s.grid)
    valid = s.valid_mask()
    for _ in range(rounds):
        keep = np.zeros(p.size, dtype=bool)
        keep[p.level == 0] = ~valid[p.base.flat(p.index[p.level == 0])]
        p, _ = p.split((rng.random(p.size) < 0.3) & ~keep)
    return p


@pytest.mark.parametrize("name,eta", [("vanderpol", "0.25"), ("dubins", "0.5")])
def test_level_boxes_are_their_lists(name, eta):
    """Every question the backends ask of a relation gets the answer its explicit lists give."""
    s = system(name, eta)
    a = partition_abstraction(s, mixed(s))
    rng = np.random.default_rng(2)
    mask = rng.random(a.n_cells) < 0.5
    for rel in (a.f_over, a.f_under):
        assert isinstance(rel, LevelRelation)
        lst = rel.as_list()
        assert np.array_equal(rel.sizes(), lst.sizes())
        assert np.array_equal(rel.count_in(mask), lst.count_in(mask))
        pairs = rng.choice(rel.n_pairs, 50, replace=False)
        assert np.array_equal(rel.count_in(mask, pairs), lst.count_in(mask, pairs))
        again = np.concatenate([pairs, pairs[:7]])        # repeated pairs, any order
        assert np.array_equal(rel.count_in(mask, again), lst.count_in(mask, again))
        assert np.array_equal(rel.cover_counts(), lst.cover_counts())
        assert np.array_equal(rel.cover_counts(pairs), lst.cover_counts(pairs))
        for p in pairs[:20]:
            assert np.array_equal(rel.members(int(p)), lst.members(int(p)))
        ip, got = rel.reverse()
        jp, want = lst.reverse()
        assert np.array_equal(ip, jp)
        for c in rng.choice(a.n_cells, 30, replace=False):
            assert sorted(got[ip[c]:ip[c + 1]]) == sorted(want[jp[c]:jp[c + 1]])
        some = np.sort(rng.choice(rel.n_pairs, rel.n_pairs // 3, replace=False))
        ip, got = rel.reverse(some)          # restricted: the explicit backend's ν-loop terms
        jp, want = lst.reverse(some)
        assert np.array_equal(ip, jp)
        for c in range(a.n_cells):
            assert sorted(got[ip[c]:ip[c + 1]]) == sorted(want[jp[c]:jp[c + 1]])
        # the boxes skipped on a level (no cell of the level in them) are really there
        assert any(((n == 0) & ~b.empty()).any() for n, b in zip(rel.level_sizes(), rel.boxes))


@pytest.mark.parametrize("name,eta", [("robot", "0.2"), ("vanderpol", "0.25"),
                                      ("dubins", "0.5")])
def test_fu_rules_are_nested_and_nothing_is_stored_per_edge(name, eta):
    """Fu's two rules give nested boxes on every level (so one box per level is their union,
    nothing dropped), and the relation's arrays are per pair and level, not per edge."""
    s = system(name, eta)
    p = mixed(s, 3)
    a = partition_abstraction(s, p)
    assert a.info["fu_union_not_nested"] == 0
    per_pair = 0
    for rel in (a.f_over, a.f_under):
        for b in rel.boxes:
            per_pair += b.lo.nbytes + b.hi.nbytes
        assert len(rel.boxes) == len(np.unique(p.level))
    levels = len(np.unique(p.level))
    assert per_pair == 2 * 2 * 4 * a.n_cells * a.n_inputs * s.dim * levels


class Recorder:
    """A decider that answers nothing and remembers the grids it was asked about."""

    def __init__(self, grid_n, log):
        self.grid_n, self.log = grid_n, log

    def __call__(self, claims):
        self.log.extend((self.grid_n, c.cell) for c in claims)
        return [None] * len(claims)


class LevelAware(Recorder):
    def for_system(self, system):
        return Recorder(system.grid.n, self.log)


def test_the_decider_is_asked_about_its_own_grid():
    """A claim names a cell of the grid of its source's level: the decider of that level's
    system answers it; a decider that cannot change grids is asked about level 0 only."""
    s = system("vanderpol", "0.1")     # its level-1 cells ask two claims of the decider
    p1 = level_system(s, Partition.uniform(s.grid), 1)
    cache = LevelCache(s, face_decider=Recorder(s.grid.n, []))
    assert cache.decider(0, s) is cache.face_decider
    assert cache.decider(1, p1) is None
    log: list = []
    aware = LevelCache(s, face_decider=LevelAware(s.grid.n, log))
    assert aware.decider(1, p1).grid_n == p1.grid.n
    z3 = z3_face_decider(s)
    at = z3.for_system(p1)
    assert at.system.grid.n == p1.grid.n and at.stats is z3.stats
    # and in a whole abstraction: every claim of a level-1 source names a level-1 cell
    q, _ = Partition.uniform(s.grid).split(np.ones(s.grid.size, dtype=bool))
    partition_abstraction(s, q, aware)
    fine = [c for n, c in log if n == p1.grid.n]
    assert len(fine) == 2 and all(0 <= c < p1.grid.size for c in fine)
    assert all(n in (s.grid.n, p1.grid.n) for n, _ in log)
    assert aware.level_record(1) is not aware.level_record(0)


@pytest.mark.parametrize("block", [1, 3, 7, 64])
def test_edges_in_small_blocks_list_every_edge_once(monkeypatch, block):
    """The edges come in blocks of pairs cut by their boxes' sizes: every edge exactly once,
    whatever the block (a pair on a block boundary included)."""
    import satsynth.abstraction.level_relation as lr
    s = system("vanderpol", "0.25")
    a = partition_abstraction(s, mixed(s))
    lists = [rel.as_list() for rel in (a.f_over, a.f_under)]    # in the default blocks
    monkeypatch.setattr(lr, "EDGE_BLOCK", block)
    for rel, lst in zip((a.f_over, a.f_under), lists):
        got = np.sort(np.concatenate([p.astype(np.int64) * rel.n_cells + c
                                      for p, c in rel.edges()]))
        want = np.repeat(np.arange(rel.n_pairs), lst.sizes()) * rel.n_cells + lst.indices
        assert np.array_equal(got, np.sort(want))


@pytest.mark.parametrize("name,eta,dims", [("vanderpol", "0.25", (True, False)),
                                           ("dubins", "0.2", (True, True, False)),
                                           ("dubins", "0.2", (False, True, True))])
def test_splitting_some_dimensions_is_the_uniform_grid_halved_there(name, eta, dims):
    """--refine-dims: every valid cell split once along the named dimensions gives the uniform
    abstraction with η halved in those only (the heading periodic in Dubins), edge for edge
    on the sampled states."""
    from satsynth.abstraction.core import abstract
    s = system(name, eta)
    q, _ = Partition.uniform(s.grid, dims).split(s.valid_mask())
    a = partition_abstraction(s, q)
    u = abstract(level_system(s, q, 1))
    assert u.grid.n == tuple(k * (2 if r else 1) for k, r in zip(s.grid.n, dims))
    own, U = q.owner(), u.n_inputs
    assert np.array_equal(q.to_fine(a.valid), u.valid)
    fine = np.flatnonzero(u.valid)
    states = set(fine.tolist())
    for rel_a, rel_u in ((a.f_over, u.f_over), (a.f_under, u.f_under)):
        for c in fine[:: max(1, len(fine) // 150)]:
            for k in range(U):
                pa, pu = own[c] * U + k, c * U + k
                got = set(np.flatnonzero(np.isin(own, rel_a.members(pa))).tolist())
                assert got & states == set(rel_u.members(pu).tolist()) & states, (c, k)
                assert rel_a.sink[pa] == rel_u.sink[pu], (c, k)
