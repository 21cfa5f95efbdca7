"""The structural pieces of the SAT backend checked against brute force on random abstractions:
box-meets-box formulas (∃x′ eliminated on the bound circuits), cell-exact covers and their
complements (removed cells excluded / included), and the semi-naive μ-steps being used."""
from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings, strategies as st

from satsynth.abstraction import abstract
from satsynth.algebra import make_backend
from satsynth.algebra.sat import SatAlgebra
from satsynth.abstraction import load

from support import random_abstraction

EX = Path(__file__).resolve().parents[1] / "examples"

dims_st = st.one_of(st.tuples(st.integers(2, 30)),
                    st.tuples(st.integers(2, 9), st.integers(2, 9)),
                    st.tuples(st.integers(2, 4), st.integers(2, 4), st.integers(2, 5)))


def blocked_case(dims, seed, n_inputs, per, bits, **options):
    """A random box abstraction with removed cells, its SAT backend and its blocks of
    ``bits`` top bits (None where the grid is too small for them)."""
    from satsynth.algebra.sat_circuits import code_blocks
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, per[:len(dims)], n_inputs, p_removed=0.2)
    alg = SatAlgebra(a, **options)
    return rng, a, alg, code_blocks(alg.enc, bits)


def block_mask(a, alg, lits):
    """The valid cells whose code lies in the block of ``lits`` (brute force)."""
    idx, inb = a.grid.unflat(np.arange(a.n_cells)), a.valid.copy()
    for d, rs in enumerate(alg.enc.cube_ranges(lits)):
        inb &= np.isin(idx[:, d], [i for lo, hi in rs for i in range(lo, hi + 1)])
    return inb


def box_members(rel, p, n_cells):
    out = np.zeros(n_cells, dtype=bool)
    out[rel.members(p)] = True
    return out


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 4),
       per=st.lists(st.booleans(), min_size=3, max_size=3))
def test_meets_is_exists_successor(dims, seed, n_inputs, per):
    """``meets(r, u, R)(x)`` ⟺ F_r(x,u) has a cell in the index box R (wrapping boxes too)."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, per[:len(dims)], n_inputs)
    alg = SatAlgebra(a)
    e, grid = alg.enc, a.grid
    cells = np.arange(a.n_cells)
    idx = grid.unflat(cells)
    for _ in range(4):
        ranges, inside = [], np.ones(a.n_cells, dtype=bool)
        for d, n in enumerate(grid.n):
            k = int(rng.integers(1, 3))
            cuts = sorted(set(rng.integers(0, n, size=2 * k).tolist()))
            rs = tuple((cuts[i], cuts[i + 1]) for i in range(0, len(cuts) - 1, 2)) or ((0, n - 1),)
            ranges.append(rs)
            inside &= np.any([(idx[:, d] >= lo) & (idx[:, d] <= hi) for lo, hi in rs], axis=0)
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            for u in range(a.n_inputs):
                lit = alg.c.meets(r, u, tuple(ranges))
                got = alg.to_mask(lit)
                want = np.array([a.valid[x] and (box_members(rel, x * a.n_inputs + u, a.n_cells)
                                                 & inside).any() for x in cells])
                assert np.array_equal(got, want), (r, u, ranges)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1))
def test_covers_are_cell_exact(dims, seed):
    """A cover's cubes hold exactly the set's cells (no removed cell), the complement cover
    exactly the other grid cells (removed ones included) — also when built incrementally."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 2, p_removed=0.25)
    alg = SatAlgebra(a)
    e = alg.enc

    def cells_of(cubes):
        out = np.zeros(a.n_cells, dtype=bool)
        for c in cubes:
            for lo, hi in e.cube_boxes(c):
                out |= a.grid.box_mask(list(zip(lo, hi)))
        return out

    m1 = (rng.random(a.n_cells) < 0.4) & a.valid
    m2 = (rng.random(a.n_cells) < 0.3) & a.valid
    s1, s2 = alg.from_mask(m1), alg.from_mask(m2)
    s = alg.intersection(alg.full(), alg.union(alg.difference(s1, s2), s2))   # m1 ∪ m2
    assert np.array_equal(cells_of(alg.covers.cover(s)), m1 | m2)
    bad1 = alg.covers.bad(s1)
    assert np.array_equal(cells_of(bad1), ~m1)
    grown = alg.union(s1, s2)
    if grown not in (s1, s2):              # a union of two distinct sets is remembered
        assert alg.covers.grown.get(grown) is not None
    assert np.array_equal(cells_of(alg.covers.bad(grown)), ~(m1 | m2))
    # and the set literals themselves
    assert np.array_equal(alg.to_mask(grown), m1 | m2)
    assert alg.equal(grown, alg.union(s2, s1))


def test_seminaive_steps_are_used_and_exact():
    """On the robot the semi-naive shortcut fires (the agreement tests check its results)."""
    from satsynth.synthesis.pipeline import synthesize
    a = abstract(load(EX / "robot.toml"))
    r = synthesize(a, "sat", extras=False)
    ref = synthesize(a, "explicit", extras=False)
    assert r.stats["seminaive"] > 0 and r.stats["kept_cubes"] > 0
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=st.one_of(st.tuples(st.integers(5, 30)), st.tuples(st.integers(5, 9), st.integers(5, 9)),
                      st.tuples(st.integers(3, 5), st.integers(3, 5), st.integers(5, 7))),
       seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), bits=st.integers(1, 2),
       compact=st.sampled_from([600, 8]))
def test_blocked_queries_agree(dims, seed, n_inputs, per, bits, compact):
    """The per-block solvers (forced here; used for large relations such as Van der Pol's)
    give the explicit backend's sets and controller — also where every join is compacted
    and no meet is (``compact_gates`` tiny: with blocks a meet stays as it is)."""
    from satsynth.synthesis.pipeline import synthesize
    a = random_abstraction(np.random.default_rng(seed), "box", dims, per[:len(dims)], n_inputs)
    ref = synthesize(a, "explicit")
    r = synthesize(a, "sat", backend_options={"block_gates": 0, "block_bits": bits,
                                              "compact_gates": compact})
    assert r.stats["blocks"] > 0
    for k in ref.sets:
        assert np.array_equal(ref.sets[k], r.sets[k]), k
    assert np.array_equal(ref.controller.table, r.controller.table)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 4),
       per=st.lists(st.booleans(), min_size=3, max_size=3))
def test_meets_fo_minus_fu_is_exists_successor(dims, seed, n_inputs, per):
    """``meets("fo-fu", u, R)(x)`` ⟺ Fo(x,u) ∖ Fu(x,u) has a cell in the index box R (brute
    force over the members); it applies exactly when no box wraps (non-periodic grids always)."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, per[:len(dims)], n_inputs)
    alg = SatAlgebra(a)
    wraps = any(bool(((rel.hi[:, d] >= n) & ~(rel.hi < rel.lo).any(axis=1)
                      & (rel.hi[:, d] - rel.lo[:, d] + 1 < n)).any())
                for rel in (a.f_over, a.f_under) for d, n in enumerate(a.grid.n))
    assert alg.c.diff_structural == (not wraps)
    if wraps:
        return
    grid, cells = a.grid, np.arange(a.n_cells)
    idx = grid.unflat(cells)
    for _ in range(4):
        ranges, inside = [], np.ones(a.n_cells, dtype=bool)
        for d, n in enumerate(grid.n):
            cuts = sorted(set(rng.integers(0, n, size=2 * int(rng.integers(1, 3))).tolist()))
            rs = tuple((cuts[i], cuts[i + 1]) for i in range(0, len(cuts) - 1, 2)) or ((0, n - 1),)
            ranges.append(rs)
            inside &= np.any([(idx[:, d] >= lo) & (idx[:, d] <= hi) for lo, hi in rs], axis=0)
        for u in range(a.n_inputs):
            got = alg.to_mask(alg.c.meets("fo-fu", u, tuple(ranges)))
            want = np.array([a.valid[x] and (box_members(a.f_over, x * a.n_inputs + u, a.n_cells)
                                             & ~box_members(a.f_under, x * a.n_inputs + u,
                                                            a.n_cells) & inside).any()
                             for x in cells])
            assert np.array_equal(got, want), (u, ranges)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), bits=st.integers(1, 2))
def test_focused_hits_equal_the_full_formula_on_the_block(dims, seed, n_inputs, per, bits):
    """``hits`` under ``focus(block)`` (target cubes outside the block's hull left out) is the
    full ``hits`` on every valid cell of the block (periodic, wrapping boxes included), and
    the hull holds every non-empty successor box of the block's valid cells (brute force)."""
    rng, a, alg, blocks = blocked_case(dims, seed, n_inputs, per, bits)
    if blocks is None:
        return
    idx = a.grid.unflat(np.arange(a.n_cells))
    target = alg.from_mask((rng.random(a.n_cells) < 0.3) & a.valid)
    cubes = alg.covers.cover(target)
    rels = ["fo", "fu"] + (["fo-fu"] if alg.c.diff_structural else [])
    for lits, _sub in blocks:
        inb = block_mask(a, alg, lits)
        for r in rels:
            for u in range(a.n_inputs):
                full = alg.to_mask(alg.c.hits(r, u, cubes))
                with alg.c.focus(lits):
                    part = alg.to_mask(alg.c.hits(r, u, cubes))
                assert np.array_equal(full & inb, part & inb), (lits, r, u)
                hull = alg.c.block_hull(r, u, lits)
                rel = a.f_under if r == "fu" else a.f_over
                for x in np.flatnonzero(inb):
                    members = rel.members(x * a.n_inputs + u)
                    if len(members):
                        assert hull is not None
                        for d, (lo, hi) in enumerate(hull):
                            assert lo <= idx[members, d].min() and idx[members, d].max() <= hi


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), bits=st.integers(1, 2))
def test_block_flags_are_the_flags_on_the_blocks_valid_cells(dims, seed, n_inputs, per, bits):
    """The non-empty and sink flags seeded into a block's composition memo (diagrams over the
    free bits) are, on every valid cell of the block, the relation's own (brute force), and
    the validity circuits composed through that memo are their exact cofactors on every code
    (the memo is keyed by shared nodes: a flag node inside them must not take a don't-care)."""
    _rng, a, alg, blocks = blocked_case(dims, seed, n_inputs, per, bits, block_gates=0,
                                        block_bits=bits)
    if blocks is None:
        return
    assert alg.contexts.blocks is not None
    nu = a.n_inputs
    for b, (lits, sub) in enumerate(alg.contexts.blocks):
        inb = block_mask(a, alg, lits)
        memo = alg.contexts.block_memo[b]
        codes = np.arange(1 << alg.enc.n_index_bits)
        bitvals = {v: ((codes >> (v - 1)) & 1).astype(bool)
                   for v in range(1, alg.enc.n_index_bits + 1)}
        for root in (alg.c.valid_x, alg.c.cell_x):
            seeded, fresh = (alg.aig.compose(root, sub, m) for m in (memo, {}))
            assert np.array_equal(*alg.aig.evaluate([seeded, fresh], bitvals)), (b, root)
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            nonempty = ~(rel.hi < rel.lo).any(axis=1)
            local = alg.c.preds.flags_in_block(r, 0, tuple(lits))
            for u in range(nu):
                want = (nonempty[u::nu], rel.sink[u::nu])
                whole = (alg.c.fix_u(alg.c.nonempty[r], u), alg.c.fix_u(alg.c.sink[r], u))
                for k, (flag, w) in enumerate(zip(whole, want)):
                    got = alg.to_mask(alg.aig.compose(flag, sub, memo))
                    assert np.array_equal(got[inb], w[inb]), (b, r, u, k)
                    if u == 0:
                        assert np.array_equal(alg.to_mask(local[k])[inb], w[inb]), (b, r, k)


def test_block_flags_leave_a_removed_cell_out_of_the_validity():
    """A found case (review of ee903dd): 9 cells, cell 0 removed, two inputs; Fo's non-empty
    flag under u0 is a node of ``valid_x``'s circuit, and seeding it as a block diagram made
    the block's validity hold on the removed cell — ``Cpre_Fo({3})`` got the cover [cell 0],
    so it was not empty and ``Pre_Fo`` of it held cell 1. Both must be the explicit answers."""
    from satsynth.algebra.protocol import make_backend
    rng = np.random.default_rng(23)
    nd = rng.integers(1, 3)
    dims = tuple(int(rng.integers(3, 12)) for _ in range(nd))
    per = [bool(rng.integers(0, 2)) for _ in dims]
    nu = int(rng.integers(1, 4))
    pr = float(rng.choice([0.2, 0.5]))
    a = random_abstraction(rng, "box", dims, per, nu, p_removed=pr)
    guide = bool(rng.integers(0, 2))
    ex = make_backend("explicit", a)
    for _ in range(6):
        t = (rng.random(a.n_cells) < 0.4) & a.valid
        alg = SatAlgebra(a, block_gates=0, block_bits=1, guide=guide)
        r = alg.cpre("fo", alg.from_mask(t))
        want = ex.cpre("fo", t)
        assert np.array_equal(alg.to_mask(r), want)
        assert alg.is_empty(r) == (not want.any())
        assert np.array_equal(alg.to_mask(alg.pre("fo", r)), ex.pre("fo", want))
    alg = SatAlgebra(a, block_gates=0, block_bits=1, guide=guide)
    r = alg.cpre("fo", alg.from_mask(np.eye(1, a.n_cells, 3, dtype=bool)[0]))
    assert alg.is_empty(r) == (not alg.to_mask(r).any())


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), bits=st.integers(1, 2))
def test_blocks_left_out_of_a_hit_query_have_no_hit(dims, seed, n_inputs, per, bits):
    """``BlockHulls.near`` keeps every block whose focused ``hits`` formula is not FALSE for
    some input, and a block it leaves out has no valid cell with a successor (any input of the
    set) in the target (brute force): leaving it out of a query drops no cell."""
    from satsynth.algebra.sat_blocks import BlockHulls
    from satsynth.algebra.aig import FALSE
    rng, a, alg, blocks = blocked_case(dims, seed, n_inputs, per, bits)
    if blocks is None:
        return
    tmask = (rng.random(a.n_cells) < float(rng.choice([0.02, 0.1, 0.3]))) & a.valid
    cubes = alg.covers.cover(alg.from_mask(tmask))
    hulls = BlockHulls(alg.c, blocks)
    for r in ["fo", "fu"]:
        rel = a.f_under if r == "fu" else a.f_over
        for us in [[u] for u in range(a.n_inputs)] + [list(range(a.n_inputs))]:
            near = hulls.near(r, us, cubes)
            for b, (lits, _sub) in enumerate(blocks):
                with alg.c.focus(lits):
                    some = any(alg.c.hits(r, u, cubes) != FALSE for u in us)
                assert near[b] or not some, (b, r, us)
                if near[b]:
                    continue
                inb = block_mask(a, alg, lits)
                for x in np.flatnonzero(inb):
                    for u in us:
                        assert not tmask[rel.members(x * a.n_inputs + u)].any(), (b, x, u)


@settings(max_examples=40, deadline=None)
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), primed=st.booleans())
def test_cube_ranges_are_the_cube_cells(dims, seed, primed):
    """``Encoding.cube_ranges`` of a random cube (top bits only — the aligned fast path — or
    any bits, current or next, clashing ones included) gives per dimension exactly the
    indices below n_d whose bits the cube fixes (brute force)."""
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 1)
    e = SatAlgebra(a).enc
    for _ in range(6):
        top = bool(rng.integers(0, 2))
        cube, want = [], []
        for d, n in enumerate(a.grid.n):
            ks = [k for k in range(e.bits[d]) if rng.random() < 0.5]
            if top and ks:
                ks = list(range(min(ks), e.bits[d]))
            vals = np.arange(n)
            keep = np.ones(n, dtype=bool)
            for k in ks:
                for p in ((False, True) if rng.random() < 0.2 else (bool(primed),)):
                    bit = bool(rng.integers(0, 2))
                    cube.append(e.state_var(d, k, p) * (1 if bit else -1))
                    keep &= ((vals >> k) & 1).astype(bool) == bit
            want.append(set(np.flatnonzero(keep).tolist()))
        got = e.cube_ranges(cube)
        assert got is not None
        assert [set(i for lo, hi in rs for i in range(lo, hi + 1)) for rs in got] == want
        assert all(hi < lo2 - 1 for rs in got for (_, hi), (lo2, _) in zip(rs, rs[1:]))


def test_block_solvers_keep_past_queries_up_to_their_bound():
    """A block's solver keeps its past queries' gates until ``BLOCK_REFRESH_VARS`` (VdP
    η = 0.2, blocks forced): far fewer rebuilds than block queries (one a query or two with the
    backend's ``refresh_vars``), no block solver left beyond its bound by more than a query,
    and W̄ is the BDD backend's."""
    from satsynth.algebra.bdd import BddAlgebra
    from satsynth.algebra.sat_contexts import BLOCK_REFRESH_VARS
    from satsynth.synthesis import fixpoints as fp
    from support import load_example
    a = abstract(load_example("vanderpol", [0.2]))
    alg = SatAlgebra(a, block_gates=0)
    w = fp.w_over(alg, alg.from_mask(a.b_over)).set
    st = alg.stats()
    assert st["blocks"] == 16 and st["guided"] > 400
    assert st["solver_rebuilds"] < st["guided"] / 4
    for key, ctx in alg.contexts.by_key.items():
        if key.startswith("x/"):
            assert ctx.next_var - ctx.base_vars < 2 * BLOCK_REFRESH_VARS, key
    bdd = BddAlgebra(a)
    assert np.array_equal(alg.to_mask(w), bdd.to_mask(fp.w_over(bdd, bdd.from_mask(a.b_over)).set))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), bits=st.integers(1, 2))
def test_block_covers_are_the_cofactors_of_their_covers(dims, seed, bits):
    """A noted cube cover seeded into a block's composition memo (``BlockCovers``) is the
    block's cofactor of the cover — the same function of the free bits on every code as
    composing every cube — for random cubes, those fixing every block bit (a structural
    result's) and those fixing a few or none (a compaction's); negated, and nested under
    another formula, too."""
    from satsynth.algebra.aig import neg
    from satsynth.algebra.sat_blocks import BlockCovers
    from satsynth.algebra.sat_circuits import code_blocks
    rng = np.random.default_rng(seed)
    a = random_abstraction(rng, "box", dims, [False] * len(dims), 1)
    alg = SatAlgebra(a)
    enc, aig = alg.enc, alg.aig
    blocks = code_blocks(enc, bits)
    if blocks is None:
        return
    nv = enc.n_index_bits
    cubes = []
    for _ in range(int(rng.integers(0, 12))):
        vs = rng.permutation(np.arange(1, nv + 1))[:int(rng.integers(0, nv + 1))]
        cubes.append(tuple(int(v) if rng.random() < 0.5 else -int(v) for v in vs))
    cover = aig.cover(cubes)
    other = aig.var(int(rng.integers(1, nv + 1)))
    codes = np.arange(1 << nv)
    values = {v: ((codes >> (v - 1)) & 1).astype(bool) for v in range(1, nv + 1)}
    bc = BlockCovers(aig)
    bc.note(cover, cubes)
    for lits, sub in blocks:
        seeded: dict = {}
        bc.seed(tuple(lits), seeded)
        for f in (cover, neg(cover), aig.AND(other, neg(cover))):
            got = aig.compose(f, sub, dict(seeded))
            want = aig.compose(f, sub, {})
            g, w = aig.evaluate([got, want], values)
            assert np.array_equal(g, w), (lits, cubes)


def test_blocks_by_default_exactly_where_a_bound_couples_dimensions():
    """``block_gates="coupled"`` (the default) splits Van der Pol (coupled bounds) at a size
    the old rule (relation circuits > 20,000 gates) left whole, builds no (x, u, x′) circuit
    to decide it, and leaves the robot (a bound per dimension) whole; an int is the old rule,
    None never splits, anything else is refused naming the option."""
    import pytest
    from satsynth.errors import SpecError
    from support import load_example
    vdp = abstract(load_example("vanderpol", [0.25]))
    alg = SatAlgebra(vdp)
    assert alg.stats()["blocks"] > 0 and not alg.c.relations_built
    assert SatAlgebra(vdp, block_gates=20_000).stats()["blocks"] == 0
    assert SatAlgebra(vdp, block_gates=None).stats()["blocks"] == 0
    assert SatAlgebra(abstract(load_example("robot", [0.2]))).stats()["blocks"] == 0
    for bad in ("always", True, 2e4):
        with pytest.raises(SpecError, match="block_gates"):
            SatAlgebra(vdp, block_gates=bad)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(dims=dims_st, seed=st.integers(0, 2**31 - 1), n_inputs=st.integers(1, 3),
       per=st.lists(st.booleans(), min_size=3, max_size=3), bits=st.integers(1, 2))
def test_each_block_simulates_its_own_cells_and_a_blocks_without_the_within_build_nothing(
        dims, seed, n_inputs, per, bits):
    """The simulator a block's queries get (``Covers.sim_of``) holds exactly the block's grid
    cells, removed ones included (a cover's cube may hold a removed cell only if the query is
    true there); and a query whose within lies in one block builds its hits formula in that
    block only (the frame is composed first; every other block answers FALSE before it)."""
    rng, a, alg, blocks = blocked_case(dims, seed, n_inputs, per, bits, block_gates=0,
                                       block_bits=bits)
    if blocks is None:
        return
    whole = alg.covers.sim
    assert whole is not None and alg.contexts.blocks is not None
    for lits, _sub in alg.contexts.blocks:
        own = alg.covers.sim_of(lits)
        assert own is not None and own is not whole
        assert whole.spread([(own, own.all)]) == whole.cube_mask(lits)
    cell = int(rng.integers(a.n_cells))
    within = alg.from_mask(np.arange(a.n_cells) == cell)
    focused: list = []
    real = alg.c.hits
    def hits(rel, u, cubes):
        focused.append(alg.c._focus)
        return real(rel, u, cubes)
    alg.c.hits = hits
    alg.pre("fo", alg.from_mask(a.valid), within=within)
    assert len(set(focused)) <= 1
    ex = make_backend("explicit", a)
    got = alg.to_mask(alg.pre("fo", alg.from_mask(a.valid), within=within))
    assert np.array_equal(got, ex.pre("fo", a.valid, within=np.arange(a.n_cells) == cell))
