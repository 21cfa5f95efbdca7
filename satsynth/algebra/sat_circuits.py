"""The relation circuits of the SAT backends (docs/sat-backend.md "Relations").

For each of Fo, Fu the abstraction's per-pair index boxes (the tables of
:mod:`satsynth.algebra.box_tables`, shared with the BDD backend) become bound functions
``lo_d(x,u)``, ``hi_d(x,u) mod n_d``, a wrap flag (periodic dimensions), a non-empty flag and
the sink flag, each bit built as a reduced decision diagram over the (x,u) bits turned into
multiplexers (identical sub-functions shared through the AIG's hash table); membership of x′ is
``lo_d ≤ x′_d ≤ hi_d`` (or the wrapped union) by comparator circuits. A
:class:`~satsynth.abstraction.relation.ListRelation` (finite abstraction), or any other relation
(a refined run's level boxes), is a decision diagram over (x,u,x′) from its edges directly.

:meth:`Circuits.meets` and :meth:`Circuits.hits` eliminate ∃x′ structurally (a box meets a
product of ranges iff each projection does): the predecessors of the structural engine are
formulas over x only.
"""
from __future__ import annotations

from contextlib import contextmanager
from typing import Callable, Iterable, Iterator

import numpy as np

from ..abstraction.relation import BoxRelation, Relation
from ..errors import InternalError, SolverError
from .aig import AIG, FALSE, TRUE, neg
from .box_tables import BoxTables, PairCodes, union_tree
from .encoding import Encoding
from .sat_blocks import BlockCovers, spans_meet
from .sat_predicates import BoundPredicates

#: truth tables larger than this (entries) are refused (the relation would not fit anyway)
MAX_TABLE = 1 << 27


#: index bits of each dimension left free inside a block when the block bits are chosen
#: automatically: blocks of 16 cells a side (docs/performance.md "Session 4")
BLOCK_FREE_BITS = 4


def code_blocks(enc: Encoding, block_bits: int | None) -> list[tuple[tuple, dict]] | None:
    """Blocks of the code space by the top ``block_bits`` index bits of every dimension with
    more bits than that (None: the widest dimension's bits less :data:`BLOCK_FREE_BITS`, at
    least one): per block its literals (a cube) and the substitution fixing them; None when
    no dimension has that many bits."""
    e = enc
    if block_bits is None:
        block_bits = max(1, max(e.bits, default=0) - BLOCK_FREE_BITS)
    top = [(d, k) for d in range(e.dim)
           for k in range(max(0, e.bits[d] - block_bits), e.bits[d]) if e.bits[d] > block_bits]
    if not top:
        return None
    vs = [e.state_var(d, k) for d, k in top]
    blocks = []
    for code in range(1 << len(vs)):
        lits = tuple(v if (code >> i) & 1 else -v for i, v in enumerate(vs))
        blocks.append((lits, {v: TRUE if l > 0 else FALSE for v, l in zip(vs, lits)}))
    return blocks


class Circuits:
    """Validity and relation circuits of one abstraction in an AIG (module docstring).

    Public literals: ``x_bits``/``u_bits``/``xp_bits`` (the index, input and successor index
    bits), ``valid_x``/``valid_xp``/``valid_u`` (validity), ``cell_x``/``cell_xp`` (a code
    naming a grid cell, removed or not), and per relation r ∈ {"fo", "fu"} ``box[r]``
    (x′ in F_r(x, u), over (x, u, x′); also ``box["fo-fu"]``), ``sink[r]`` and
    ``nonempty[r]`` (over (x, u)); ``bounds[r]`` per dimension ``(lo_bits, hi_bits, wrap)``
    for box relations."""

    def __init__(self, enc: Encoding, aig: AIG):
        self.enc, self.aig = enc, aig
        e = enc
        self.x_bits = [aig.var(v) for v in range(1, e.n_index_bits + 1)]
        self.u_bits = [aig.var(e.input_var(k)) for k in range(e.n_input_bits)]
        self.xp_bits = [aig.var(e.state_var(*e.bit_owner(j), primed=True))
                        for j in range(e.n_index_bits)]
        s, sp = aig.var(e.sink_var()), aig.var(e.sink_var(True))
        vc = e.valid_code_mask()
        self.valid_x = aig.AND(neg(s), aig.from_truth_table(vc, self.x_bits))
        self.valid_xp = aig.AND(neg(sp), aig.from_truth_table(vc, self.xp_bits))
        # a successor code naming a grid cell, removed or not (a box may contain removed cells:
        # such a pair never has F ⊆ T, exactly as in the explicit backend)
        cells = e.code_mask(np.ones(e.n_cells, dtype=bool))
        self.cell_xp = aig.AND(neg(sp), aig.from_truth_table(cells, self.xp_bits))
        ucodes = np.arange(1 << e.n_input_bits) < e.n_inputs
        self.valid_u = aig.from_truth_table(ucodes, self.u_bits) if e.n_input_bits else TRUE
        self._box: dict[str, int] = {}
        self.sink: dict[str, int] = {}
        self.nonempty: dict[str, int] = {}
        # a code naming a grid cell (removed or not): the don't-care frame of cell-exact covers
        self.cell_x = aig.AND(neg(s), aig.from_truth_table(cells, self.x_bits))
        # per box relation and dimension: the bound bit vectors over (x, u) and the wrap flag,
        # built on first use (:attr:`bounds`); the structural engine reads predicates instead
        self._bounds: dict = {}
        self._pending: dict[str, tuple] = {}
        #: the bound predicates over x of the box relations (the structural engine's atoms)
        self.preds = BoundPredicates(enc, aig, self.x_bits)
        #: per box relation, its tables and each dimension's canonical bounds (block hulls)
        self._canon: dict[str, tuple[BoxTables, list]] = {}
        #: the block of the code space that :meth:`hits` restricts to (see :meth:`focus`)
        self._focus: tuple | None = None
        self._local: list[int] = []     # formulas over the focused block's free bits
        #: iterates' covers, cofactored per block from their cubes (:meth:`block_part`)
        self.block_covers = BlockCovers(aig)
        self._span_cache: dict[int, tuple] = {}
        self._meet: dict = {}
        self._trees: dict[tuple, tuple] = {}   # a target's ranges -> their union_tree
        self._cmp: dict[tuple, int] = {}       # (bits, "≤"/"≥", constant) -> literal
        self._ranges: dict[tuple, tuple | None] = {}
        a = enc.abstraction
        codes = None
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            if not isinstance(rel, Relation):
                raise InternalError(f"unsupported relation {type(rel).__name__}")
            codes = codes or self._pair_codes()
            if isinstance(rel, BoxRelation):
                self._box_relation(r, rel, codes)
            else:
                self._list_relation(r, rel, codes)
        self._cof: dict = {}

    # -- tables over (x code, u code) ------------------------------------------------------
    def _pair_codes(self) -> PairCodes:
        e = self.enc
        codes = PairCodes(e)
        if codes.size > MAX_TABLE:
            raise SolverError(f"relation tables of 2^{e.n_index_bits + e.n_input_bits} entries "
                              "are too large for the SAT backend")
        return codes

    def _table_fn(self, values: np.ndarray, width: int, codes: PairCodes, care) -> list[int]:
        """Bit vector (LSB first) of an integer function of pairs as shared diagrams."""
        full = codes.filled(values, care)
        tables = [((full >> k) & 1).astype(bool) for k in range(width)]
        return self.aig.from_truth_tables(tables, self.x_bits + self.u_bits)

    def _bound_fn(self, values: np.ndarray, d: int, codes: PairCodes, care) -> list[int]:
        """A bound (an index of dimension d per pair) as a bit vector over (x, u): either one
        diagram per bit, or — whichever circuit is smaller — the cell's own index plus a
        diagram of the offset ``value − x_d`` (two's complement, one extra bit) through a
        ripple-carry adder. Offsets of a smooth map vary slowly, so their diagrams are small
        where the direct ones (an adder's worth of carries per bit) are not."""
        e, aig = self.enc, self.aig
        nb = e.bits[d]
        direct = self._table_fn(values, nb, codes, care)
        xd = np.repeat(e.unflat(np.arange(e.n_cells))[..., d], e.n_inputs)
        W = nb + 1
        delta = np.mod(values - xd, 1 << W)
        dbits = self._table_fn(delta, W, codes, care)
        xb = [self.x_bits[e.offsets[d] + k] for k in range(nb)] + [FALSE]
        total, carry = [], FALSE
        for a, b in zip(xb, dbits):     # x_d + offset mod 2^W; the true sum is in [0, n_d)
            t = aig.XOR(a, b)
            total.append(aig.XOR(t, carry))
            carry = aig.OR(aig.AND(a, b), aig.AND(t, carry))
        offset = total[:nb]
        return offset if aig.size(offset) < aig.size(direct) else direct

    def _box_relation(self, r, rel: BoxRelation, codes: PairCodes):
        """A box relation's flags now, its bound circuits and membership on first use
        (:attr:`box`, :attr:`bounds`: the generic engine, sat-qe and the exports read them;
        the structural engine reads :attr:`preds`)."""
        e = self.enc
        tables = BoxTables(codes, rel)
        self.nonempty[r] = self._table_fn((~tables.empty).astype(np.int64), 1, codes, None)[0]
        self.sink[r] = self._table_fn(rel.sink.astype(np.int64), 1, codes, None)[0]
        self._canon[r] = (tables, [tables.canonical_bounds(d) for d in range(e.dim)])
        self.preds.add(r, tables, self._canon[r][1])
        self._pending[r] = (codes, tables)

    @property
    def box(self) -> dict[str, int]:
        """Per relation r ∈ {"fo", "fu", "fo-fu"}: x′ ∈ F_r(x, u), over (x, u, x′)."""
        self._build_pending()
        return self._box

    @property
    def bounds(self) -> dict:
        """Per box relation, per dimension ``(lo_bits, hi_bits, wrap)`` over (x, u)."""
        self._build_pending()
        return self._bounds

    @property
    def relations_built(self) -> bool:
        """Whether the relation circuits over (x, u, x′) exist (built on first use)."""
        return not self._pending

    def coupled(self) -> bool:
        """Whether the structural queries' atoms depend on more than one dimension (then
        blocks of the code space pay, :func:`code_blocks`): a box relation's bound that
        couples dimensions (:meth:`BoundPredicates.coupled
        <satsynth.algebra.sat_predicates.BoundPredicates.coupled>`)."""
        return self.preds.coupled()

    def _build_pending(self) -> None:
        if not self._pending and "fo-fu" in self._box:
            return
        e, aig = self.enc, self.aig
        for r, (codes, tables) in list(self._pending.items()):
            # bounds of empty boxes are don't-cares too
            pcare = codes.sparse(True, tables.live)
            members = [self.nonempty[r]]
            bounds = []
            for d in range(e.dim):
                b = self._canon[r][1][d]
                lo_bits = self._bound_fn(b.lo, d, codes, pcare)
                hi_bits = self._bound_fn(b.hi, d, codes, pcare)
                xp = [self.xp_bits[e.offsets[d] + k] for k in range(e.bits[d])]
                w = FALSE
                if e.periodic[d] and b.wrap.any():
                    w = self._table_fn(b.wrap.astype(np.int64), 1, codes, pcare)[0]
                members.append(self.inside(lo_bits, hi_bits, w, xp))
                bounds.append((lo_bits, hi_bits, w))
            self._box[r] = aig.and_all(members)
            self._bounds[r] = bounds
            del self._pending[r]
        self._box["fo-fu"] = aig.AND(self._box["fo"], neg(self._box["fu"]))

    def inside(self, lo_bits, hi_bits, w, xp) -> int:
        """``x′_d ∈ [lo, hi]`` (``lo ≤ x′_d ∨ x′_d ≤ hi`` where the wrap flag w holds) by
        comparator circuits: one dimension of a box relation (also used by sat-qe's
        per-dimension eliminations, :mod:`satsynth.algebra.sat_qe_dims`)."""
        ge_lo, le_hi = self.aig.leq(lo_bits, xp), self.aig.leq(xp, hi_bits)
        return self.aig.MUX(w, self.aig.OR(ge_lo, le_hi), self.aig.AND(ge_lo, le_hi))

    def _list_relation(self, r, rel: Relation, codes: PairCodes):
        e, aig = self.enc, self.aig
        total = codes.size << e.n_index_bits
        if total > MAX_TABLE:
            raise SolverError("the finite relation is too large for a truth table")
        sizes = rel.sizes()
        self.nonempty[r] = self._table_fn((sizes > 0).astype(np.int64), 1, codes, None)[0]
        self.sink[r] = self._table_fn(rel.sink.astype(np.int64), 1, codes, None)[0]
        tab = np.zeros(total, dtype=bool)
        for pairs, cells in rel.edges():      # lists, or a partition's level boxes
            succ = e.code_of_cells(cells)
            tab[codes.pos[pairs] | (succ << (e.n_index_bits + e.n_input_bits))] = True
        self._box[r] = aig.from_truth_table(tab, self.x_bits + self.u_bits + self.xp_bits)

    # -- box meets box, structurally -----------------------------------------------------------
    def meets(self, r: str, u: int, ranges) -> int:
        """``F_r(x, u) ∩ R ≠ ∅`` as a formula over x, for a fixed input u and a target
        ``R = Π_d ∪ ranges[d]`` (per dimension a tuple of inclusive index ranges inside
        [0, n_d)): the successor box is non-empty and, in every dimension, meets one of the
        ranges — ``lo_d ≤ b ∧ a ≤ hi_d`` for a plain box, ``lo_d ≤ b ∨ a ≤ hi_d`` for a box
        wrapping around a periodic dimension ([lo_d, n_d) ∪ [0, hi_d]). This is ∃x′ eliminated
        exactly: a box meets a product of ranges iff each of its projections does."""
        key = (r, u, ranges, self._focus)
        out = self._meet.get(key)
        if out is not None:
            return out
        if r == "fo-fu":
            out = self._meet[key] = self._meets_diff(u, ranges)
            return out
        out = self._meet[key] = self.aig.and_all(
            [self.fix_u(self.nonempty[r], u)] + [self.dim_meet(r, u, d, rs)
                                                 for d, rs in enumerate(ranges)])
        return out

    def dim_meet(self, r: str, u: int, d: int, rs: tuple) -> int:
        """A non-empty box ``F_r(x, u)`` meets one of the ranges ``rs`` in dimension d
        (:meth:`ranges_meet`, remembered; TRUE for the whole dimension)."""
        if rs == ((0, self.enc.n[d] - 1),):
            return TRUE             # a non-empty box always meets the whole dimension
        dk = (r, u, d, rs, self._focus)
        m = self._meet.get(dk)
        if m is None:
            m = self._meet[dk] = self.box_ranges_meet(r, u, d, rs)
        return m

    def box_ranges_meet(self, r: str, u: int, d: int, rs: tuple) -> int:
        """:meth:`ranges_meet` of a box relation from its bound predicates over x
        (:mod:`.sat_predicates`): the same function of x on every live pair, without the
        bound circuits in its cone (inside :meth:`focus`: on the live pairs of the block, over
        its free bits)."""
        p, blk = self.preds, self._focus
        return self._meet_one(p.wrap(r, u, d, blk), rs,
                              lambda b: p.compare(r, u, d, "lo", "≤", b, blk),
                              lambda a: p.compare(r, u, d, "hi", "≥", a, blk))

    def _meet_one(self, w: int, rs: tuple, lo_le: Callable[[int], int],
                  hi_ge: Callable[[int], int]) -> int:
        """A box ``[lo, hi]`` (wrapped where w: ``[lo, n) ∪ [0, hi]``) meets one of the ranges
        ``rs``: ``lo ≤ b ∧ a ≤ hi`` (wrapped: ∨) for some ``[a, b]``, from the atoms
        ``lo_le(b)`` (lo ≤ b) and ``hi_ge(a)`` (hi ≥ a)."""
        aig = self.aig
        alts = []
        for a, b in rs:
            A, B = lo_le(b), hi_ge(a)
            alts.append(aig.MUX(w, aig.OR(A, B), aig.AND(A, B)))
        return aig.or_all(alts)

    def ranges_meet(self, bounds: tuple, u: int, rs: tuple) -> int:
        """One dimension's box ``[lo, hi]`` (or wrapped: ``[lo, n) ∪ [0, hi]``) under input u
        meets one of the ranges ``rs``: ``lo ≤ b ∧ a ≤ hi`` (wrapped: ∨) for some ``[a, b]``,
        by comparators on the bit vectors ``bounds`` (a partition's level bounds; a box
        relation uses its bound predicates, :meth:`box_ranges_meet`)."""
        lo_bits, hi_bits, w = bounds
        lo_u = tuple(self.fix_u(b, u) for b in lo_bits)
        hi_u = tuple(self.fix_u(b, u) for b in hi_bits)
        # comparators with a constant, shared across ranges and targets
        return self._meet_one(self.fix_u(w, u), rs, lambda b: self.compare(lo_u, "≤", b),
                              lambda a: self.compare(hi_u, "≥", a))

    def compare(self, bits: tuple, op: str, c: int) -> int:
        """``bits ≤ c`` (op "≤") or ``bits ≥ c`` (op "≥") for a bit vector (LSB first) and an
        integer constant, remembered: the comparators of every target cube's ranges are
        shared (the same AIG literals :meth:`AIG.leq_const` would hash-cons to)."""
        key = (bits, op, c)
        got = self._cmp.get(key)
        if got is None:
            got = self._cmp[key] = (self.aig.leq_const(bits, c) if op == "≤"
                                    else self.aig.geq_const(bits, c))
        return got

    @property
    def diff_structural(self) -> bool:
        """Whether ``meets("fo-fu", …)`` applies: both relations are box relations and no box
        of either wraps around a periodic dimension (a box then is one interval per dimension;
        wrapped boxes keep the generic engine)."""
        return (set(self._canon) == {"fo", "fu"}
                and not any(self.enc.periodic[d] and b.wrap.any()
                            for r in ("fo", "fu") for d, b in enumerate(self._canon[r][1])))

    def _meets_diff(self, u: int, ranges) -> int:
        """``(Fo ∖ Fu)(x, u) ∩ R ≠ ∅`` over x (SPEC §3 ``Fu ⊆ Fo``; paper eq. 5's
        Pre_{Fo∖Fu}), for boxes without wrap (:attr:`diff_structural`) and a product of ranges
        R = Π_d ∪ranges[d]. If Fu is empty this is ``meets("fo")``. Else Fo ∩ R is a non-empty
        product Π_d S_d (``meets("fo")``) and lies inside the box Fu iff every S_d ⊆ Fu_d; so it
        does not iff in some dimension a range [a, b] meets ``Fo_d ∖ Fu_d = [olo, ulo − 1] ∪
        [uhi + 1, ohi]`` (Fu_d ⊆ Fo_d): ``olo < ulo ∧ olo ≤ b ∧ a < ulo`` or ``uhi < ohi ∧
        uhi < b ∧ a ≤ ohi`` — the gap predicates and comparisons with constants over x
        (:mod:`.sat_predicates`)."""
        aig = self.aig
        alts = [neg(self.fix_u(self.nonempty["fu"], u))]
        for d, rs in enumerate(ranges):
            dk = ("fo-fu", u, d, rs, self._focus)
            m = self._meet.get(dk)
            if m is None:
                p, blk = self.preds, self._focus
                left_gap, right_gap = p.gap(u, d, "lo", blk), p.gap(u, d, "hi", blk)
                parts = []
                for a, b in rs:
                    parts.append(aig.and_all([left_gap, p.compare("fo", u, d, "lo", "≤", b, blk),
                                              p.compare("fu", u, d, "lo", "≥", a + 1, blk)]))
                    parts.append(aig.and_all([right_gap,
                                              p.compare("fu", u, d, "hi", "≤", b - 1, blk),
                                              p.compare("fo", u, d, "hi", "≥", a, blk)]))
                m = self._meet[dk] = aig.or_all(parts)
                self._note_local(m)
            alts.append(m)
        return aig.AND(self.meets("fo", u, ranges), aig.or_all(alts))

    # -- per-input cofactors -----------------------------------------------------------------
    def fix_u(self, lit: int, u: int) -> int:
        """``lit`` with the input bits set to the code of u (a formula over x, x′)."""
        if not self.u_bits:
            return lit
        key = (lit, u)
        if key not in self._cof:
            sub = {self.enc.input_var(k): (TRUE if (u >> k) & 1 else FALSE)
                   for k in range(self.enc.n_input_bits)}
            memo = self._cof.setdefault(("memo", u), {})
            self._cof[key] = self.aig.compose(lit, sub, memo)
        return self._cof[key]

    def bound_roots(self) -> list[int]:
        """The circuits of the structural solvers: validity and, per box relation and input,
        the non-empty and sink flags over x (encoded once per solver; the queries' bound
        predicates are encoded with them, :mod:`.sat_predicates`)."""
        out = [self.valid_x, self.cell_x]
        for group in self.bound_groups():
            out += group
        return out

    def bound_groups(self) -> list[list[int]]:
        """Per box relation and input: its non-empty and sink flags over x."""
        return [[self.fix_u(self.nonempty[r], u), self.fix_u(self.sink[r], u)]
                for r in self._canon for u in range(self.enc.n_inputs)]

    # -- the structural ∃x′ over cube covers ---------------------------------------------------
    def cube_ranges(self, cube: tuple) -> tuple | None:
        """The index ranges of a cell-exact cube per dimension (cached), or None when the cube
        names no cell."""
        if cube in self._ranges:
            return self._ranges[cube]
        rr = self.enc.cube_ranges(cube)
        r = None if rr is None or any(len(x) == 0 for x in rr) else tuple(tuple(x) for x in rr)
        self._ranges[cube] = r
        return r

    def hits(self, rel: str, u: int, cubes) -> int:
        """``F_rel(x, u) ∩ ∪cubes ≠ ∅`` over x (cubes cell-exact, so no removed cell counts).

        Inside :meth:`focus` only the cubes that some box of the block's cells can meet are
        kept (:meth:`block_hull`): the formula then equals the full one on every valid cell of
        the block, and is smaller (a μ-level's frontier cubes lie near a few blocks only)."""
        if self._focus is not None:
            hull = self.block_hull(rel, u, self._focus)
            if hull is None:
                return FALSE
            span, cubes = self.spans(cubes)
            keep = spans_meet(span, np.asarray(hull))
            cubes = [cubes[i] for i in np.flatnonzero(keep)]
        ranges = [rg for rg in map(self.cube_ranges, cubes) if rg is not None]
        if rel not in self._canon:
            return self.aig.or_all(self.meets(rel, u, rg) for rg in ranges)
        key = tuple(ranges)
        tree = self._trees.get(key)
        if tree is None:
            if len(self._trees) > 4096:
                self._trees.clear()
            tree = self._trees[key] = union_tree(ranges, tuple(range(self.enc.dim)))
        body = self._tree_meets(rel, u, tree)
        if body == FALSE:
            return FALSE
        self._note_local(body)
        return self.aig.AND(self.fix_u(self.nonempty[rel], u), body)

    def _tree_meets(self, rel: str, u: int, tree: tuple) -> int:
        """A box meets the union of :func:`union_tree`'s products (a formula over x)."""
        if tree[0] == "dim":
            return self.dim_meet(rel, u, tree[1], tree[2])
        aig = self.aig
        return aig.or_all(aig.AND(self.dim_meet(rel, u, f, fs), self._tree_meets(rel, u, sub))
                          for f, fs, sub in tree[1])

    def _note_local(self, lit: int) -> None:
        """Inside :meth:`focus`: ``lit`` is built from the block's own predicates (a formula
        over its free bits only), so :meth:`block_part`'s cofactor maps it to itself."""
        if self._focus is not None:
            self._local.append(lit)

    def spans(self, cubes) -> tuple[np.ndarray, list]:
        """The cubes that name a cell and, per cube and dimension, the span ``(first, last)``
        of its index ranges (an array of shape (cubes, dim, 2)), cached for the last few
        cube lists (every block of a query filters the same lists) by the list's identity and
        checked against a snapshot of its cubes (compared by identity first, not hashed)."""
        key = tuple(cubes)
        got = self._span_cache.get(id(cubes))
        if got is not None and got[0] == key:
            return got[1], got[2]
        named, rows = [], []
        for c in key:
            rg = self.cube_ranges(c)
            if rg is not None:
                named.append(c)
                rows.append([(rs[0][0], rs[-1][1]) for rs in rg])
        span = np.array(rows, dtype=np.int64).reshape(len(named), self.enc.dim, 2)
        if len(self._span_cache) >= 8:
            self._span_cache.pop(next(iter(self._span_cache)))
        self._span_cache[id(cubes)] = (key, span, named, cubes)
        return span, named

    def block_part(self, block: tuple, sub: dict, memo: dict, frame: list[int],
                   per_u: Callable[[int], int], us: Iterable[int]) -> int:
        """A structural query's part in one block of the code space (:func:`code_blocks`):
        ``frame ∧ ∨_u per_u(u)`` with ``per_u`` built under :meth:`focus` (from the target
        cubes the block's boxes can meet), cofactored to the block by ``sub`` (``memo``: the
        block's composition memo); FALSE, with no body built, where the frame has no cell in
        the block, and without a composition when no target cube is near."""
        self.block_covers.seed(tuple(block), memo)
        fr = self.aig.compose(self.aig.and_all(list(frame)), sub, memo)
        if fr == FALSE:
            return FALSE
        with self.focus(block):
            body = self.aig.or_all(per_u(u) for u in us)
        local, self._local = self._local, []
        for lit in local:             # over the free bits: the cofactor is the formula itself
            memo.setdefault(lit >> 1, lit & ~1)
        return FALSE if body == FALSE else self.aig.AND(fr, self.aig.compose(body, sub, memo))

    @contextmanager
    def focus(self, block: tuple) -> Iterator[None]:
        """While active, :meth:`hits` builds its formula for the cells of ``block`` only (a
        cube of index-bit literals, one block of :func:`code_blocks`): equal to the full
        formula on the block's valid cells — every query conjoins ``valid_x`` and is
        cofactored to the block, so the query is the same function (docs/sat-backend.md
        "Blocks"). Relations without per-pair bounds (a partition's levels) ignore it."""
        prev, self._focus = self._focus, tuple(block)
        try:
            yield
        finally:
            self._focus = prev

    def block_hull(self, rel: str, u: int, block: tuple) -> tuple | None:
        """Per dimension ``(lo, hi)``: an index range holding every non-empty successor box
        ``F_rel(x, u)`` of the valid cells x whose code lies in the cube ``block``
        (:meth:`BoundPredicates.block_hull
        <satsynth.algebra.sat_predicates.BoundPredicates.block_hull>`), or None when no such
        box exists. A target cube outside the hull in some dimension meets no box of the
        block (a box meets a product of ranges iff each projection does), so :meth:`hits` may
        leave it out. ``fo-fu`` uses Fo's boxes (Fo ∖ Fu ⊆ Fo); a relation without bounds
        gives the whole grid."""
        r = "fo" if rel == "fo-fu" else rel
        if r not in self._canon:
            return tuple((0, n - 1) for n in self.enc.n)
        return self.preds.block_hull(r, u, block)
