"""Bound predicates over x: the atoms of the structural engine's queries (docs/sat-backend.md
"Bound predicates"; issue 20).

The structural ∃x′ (:meth:`Circuits.meets <satsynth.algebra.sat_circuits.Circuits.meets>`)
asks, per input u and dimension d, comparisons of a successor box's bound with a constant:
``lo_d(x, u) ≤ b``, ``hi_d(x, u) ≥ a``, the wrap flag, and for ``Pre_{Fo∖Fu}`` the gaps
``lo^Fo_d < lo^Fu_d`` and ``hi^Fu_d < hi^Fo_d``. Each is a set of cells — a function of x
alone — and is built here directly from the relation's per-pair tables
(:class:`~satsynth.algebra.box_tables.BoxTables`), as a reduced decision diagram over the x
bits turned into multiplexers, instead of a comparator circuit over the bound's bit vector
(whose cone is the whole bound circuit). The predicate is the same function of x on every
cell where it matters (a live pair: valid cell, non-empty box); elsewhere it is a don't-care,
as the bound circuits' values are (every query conjoins validity and the non-empty flag).

*In a block* of the code space (:func:`~satsynth.algebra.sat_circuits.code_blocks`, a cube
fixing the top index bits) a predicate is built from the block's own cells only
(:meth:`BoundPredicates.compare`'s ``block``): a diagram over the block's free bits, in the
interleaved bit order (least significant bits of every dimension at the bottom: a bound
that couples dimensions, like ``x1 + τ·x2``, compares with a constant in a few nodes a
level), with the block's own don't-cares — and a constant where every live pair of the
block answers alike (a cube far from the block's boxes). It equals the whole-space predicate
on every live pair of the block, which is all a block's query reads (every query conjoins
validity and the non-empty flag and is assumed with the block's literals).

A bound that depends on one dimension's index only (a map whose d-th image coordinate is a
function of ``x_d``, like the robot's ``x + u``) gives predicates over that dimension's bits
only; where it is also monotone in ``x_d`` the predicate ``lo_d ≤ b`` is ``x_d ≤ t`` for one
threshold t, a comparator of a few gates (:meth:`AIG.leq_const`). A query then has no
relation circuit in its cone at all: its SAT checks see only the predicates it uses.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .aig import AIG, FALSE, TRUE
from .box_tables import BoxTables, Bounds, forward_fill
from .encoding import Encoding


class _Values:
    """One bound (or flag) of one relation and input, per cell: ``vals`` and ``care`` (the
    live pairs) and, when it depends on one dimension ``dim`` only, its values ``along``
    that dimension's index (``has``: the indices with a live pair)."""

    def __init__(self, enc: Encoding, idx: np.ndarray, vals: np.ndarray, care: np.ndarray):
        self.vals, self.care = vals, care
        self.dim: int | None = None
        self.along = self.has = np.zeros(0, dtype=np.int64)
        v = vals[care]
        for d in range(enc.dim):
            col = idx[care, d]
            along = np.zeros(enc.n[d], dtype=vals.dtype)
            along[col] = v
            if (along[col] == v).all():
                has = np.zeros(enc.n[d], dtype=bool)
                has[col] = True
                self.dim, self.along, self.has = d, along, has
                break


class _Flag:
    """A per-cell Boolean flag as :meth:`BoundPredicates._in_block` reads its parts."""

    def __init__(self, vals: np.ndarray):
        self.vals = np.asarray(vals, dtype=bool)


class BlockCells:
    """The cells of one block of the code space (``block``: a cube of index-bit literals):
    ``cells`` (cell ids), ``local`` (each cell's code over the free bits, bit j the value of
    ``lits[j]``) and ``lits`` (the free bits' AIG literals, least significant bits of every
    dimension first: :attr:`Encoding.bit_rank <satsynth.algebra.encoding.Encoding.bit_rank>`
    order)."""

    def __init__(self, enc: Encoding, x_bits: list[int], codes: np.ndarray, block: tuple):
        fixed = {abs(l): l > 0 for l in block}
        want = sum(1 << (v - 1) for v, pos in fixed.items() if pos)
        mask = sum(1 << (v - 1) for v in fixed)
        free = sorted((v for v in range(1, enc.n_index_bits + 1) if v not in fixed),
                      key=enc.bit_rank.__getitem__)
        self.cells = np.flatnonzero((codes & mask) == want)
        own = codes[self.cells]
        self.local = np.zeros(len(own), dtype=np.int64)
        for j, v in enumerate(free):
            self.local |= ((own >> (v - 1)) & 1) << j
        self.lits = [x_bits[v - 1] for v in free]
        self.size = 1 << len(free)


class BoundPredicates:
    """The bound predicates of the box relations of one encoding (module docstring), each
    remembered by its key; ``tables[r]`` and ``canon[r]`` are relation r's
    :class:`BoxTables` and per-dimension canonical :class:`Bounds`."""

    def __init__(self, enc: Encoding, aig: AIG, x_bits: list[int]):
        self.enc, self.aig, self.x_bits = enc, aig, x_bits
        self.tables: dict[str, BoxTables] = {}
        self.canon: dict[str, list[Bounds]] = {}
        self._idx = enc.unflat(np.arange(enc.n_cells))
        self._codes = enc.code_of_cells(np.arange(enc.n_cells))
        self._values: dict[tuple, _Values] = {}
        self._preds: dict[tuple, int] = {}
        self._blocks: dict[tuple, BlockCells] = {}
        self._patterns: dict[tuple, int] = {}      # (block, values, care) -> diagram
        self._diagrams: dict[tuple, int] = {}      # (free bits, filled table) -> diagram
        self._hulls: dict[tuple, tuple | None] = {}

    def add(self, r: str, tables: BoxTables, canon: list[Bounds]) -> None:
        self.tables[r], self.canon[r] = tables, canon

    def coupled(self) -> bool:
        """Whether some live bound depends on more than one dimension's index (its
        predicates are then diagrams over all x bits)."""
        e = self.enc
        return any(self.values(r, u, d, side).dim is None
                   for r in self.canon for u in range(e.n_inputs)
                   for d in range(e.dim) for side in ("lo", "hi"))

    def values(self, r: str, u: int, d: int, side: str) -> _Values:
        """Relation r's ``side`` ("lo", "hi", "wrap") of dimension d under input u, per cell
        (canonical bounds, :meth:`BoxTables.canonical_bounds`)."""
        key = (r, u, d, side)
        got = self._values.get(key)
        if got is None:
            nu = self.enc.n_inputs
            b = self.canon[r][d]
            vals = {"lo": b.lo, "hi": b.hi, "wrap": b.wrap}[side][u::nu].astype(np.int64)
            got = self._values[key] = _Values(self.enc, self._idx, vals,
                                              self.tables[r].live[u::nu])
        return got

    def compare(self, r: str, u: int, d: int, side: str, op: str, c: int,
                block: tuple | None = None) -> int:
        """``side_d(x, u) ≤ c`` (op "≤") or ``≥ c`` (op "≥") over x, remembered; in ``block``
        over the block's free bits (module docstring)."""
        key = (r, u, d, side, op, c, block)
        got = self._preds.get(key)
        if got is None:
            v = self.values(r, u, d, side)
            fn: Callable = (lambda a: a <= c) if op == "≤" else (lambda a: a >= c)
            if block is not None:
                got = self._in_block(block, [v], fn, v.care)
            elif v.dim is not None:
                got = self._threshold(v, op, c)
            else:
                got = self._diagram([v], fn)
            self._preds[key] = got
        return got

    def wrap(self, r: str, u: int, d: int, block: tuple | None = None) -> int:
        """The wrap flag of dimension d's boxes under input u, over x (in ``block``: over its
        free bits)."""
        if not self.canon[r][d].wrap.any():
            return FALSE
        return self.compare(r, u, d, "wrap", "≥", 1, block)

    def gap(self, u: int, d: int, side: str, block: tuple | None = None) -> int:
        """``lo^Fo_d < lo^Fu_d`` (side "lo") or ``hi^Fu_d < hi^Fo_d`` (side "hi") over x: Fo's
        box reaches past Fu's on that side (care: Fu's live pairs, which are Fo's too; in
        ``block``: over its free bits)."""
        key = ("gap", u, d, side, block)
        got = self._preds.get(key)
        if got is None:
            o, f = self.values("fo", u, d, side), self.values("fu", u, d, side)
            fn: Callable = (lambda a, b: a < b) if side == "lo" else (lambda a, b: b < a)
            got = self._preds[key] = (self._diagram([o, f], fn, f.care) if block is None
                                      else self._in_block(block, [o, f], fn, f.care))
        return got

    def flags_in_block(self, r: str, u: int, block: tuple) -> tuple[int, int]:
        """Relation r's non-empty and sink flags under input u over the block's free bits,
        each the whole-space flag's function on the block's valid cells (elsewhere a
        don't-care, as the whole-space flags' diagrams have: every query conjoins validity)."""
        t, nu, valid = self.tables[r], self.enc.n_inputs, self.enc.valid
        return tuple(self._in_block(block, [_Flag(a[u::nu])], lambda v: v, valid)
                     for a in (~t.empty, t.sink))   # type: ignore[return-value]

    def block_cells(self, block: tuple) -> BlockCells:
        """The cells and free bits of a block of the code space (remembered)."""
        got = self._blocks.get(block)
        if got is None:
            got = self._blocks[block] = BlockCells(self.enc, self.x_bits, self._codes, block)
        return got

    def block_hull(self, r: str, u: int, block: tuple) -> tuple | None:
        """Per dimension ``(lo, hi)``, the least lower and the greatest upper bound of relation
        r's non-empty successor boxes under input u of the valid cells of ``block`` —
        ``(0, n_d − 1)`` where one of those boxes wraps around a periodic dimension — or None
        when the block has no such box (remembered)."""
        key = (r, u, block)
        if key not in self._hulls:
            cells = self.block_cells(block).cells
            pairs = cells * self.enc.n_inputs + u
            pairs = pairs[self.tables[r].live[pairs]]
            self._hulls[key] = None if not len(pairs) else tuple(
                (0, n - 1) if b.wrap[pairs].any() else (int(b.lo[pairs].min()),
                                                         int(b.hi[pairs].max()))
                for n, b in zip(self.enc.n, self.canon[r]))
        return self._hulls[key]

    def _in_block(self, block: tuple, parts: list[_Values | _Flag], fn: Callable, care: np.ndarray
                  ) -> int:
        """``fn(*values)`` on the cells of ``block`` as a diagram over its free bits (don't-
        cares outside ``care`` and at codes naming no cell, forward-filled in the interleaved
        order): a constant where every cared-for cell of the block answers alike; predicates
        with the same answers on the block share one diagram."""
        blk = self.block_cells(block)
        c = care[blk.cells]
        val = np.asarray(fn(*(p.vals[blk.cells] for p in parts)), dtype=bool) & c
        n_true = int(np.count_nonzero(val))
        if n_true == 0:
            return FALSE
        if n_true == int(np.count_nonzero(c)):
            return TRUE
        key = (block, np.packbits(val).tobytes(), np.packbits(c).tobytes())
        got = self._patterns.get(key)
        if got is None:
            table = np.zeros(blk.size, dtype=bool)
            mask = np.zeros(blk.size, dtype=bool)
            table[blk.local] = val
            mask[blk.local] = c
            got = self._patterns[key] = self._small_diagram(forward_fill(table, mask), blk.lits)
        return got

    def _small_diagram(self, table: np.ndarray, lits: list[int]) -> int:
        """The reduced decision diagram of a block's truth table (bit j of the index is
        ``lits[j]``, the lowest the bottom variable) as multiplexers: the function of
        :meth:`AIG.from_truth_table <satsynth.algebra.aig.AIG.from_truth_table>`, built by
        a plain loop over the entries (a block's table has a few hundred, too few for numpy's
        per-level calls to pay). Remembered by the filled table and the literals: blocks share
        their free bits, and half of VdP η = 0.05's tables recur in another block (the AIG is
        hash-consed, so the answer is the literal a rebuild would give)."""
        key = (tuple(lits), np.packbits(table).tobytes())
        got = self._diagrams.get(key)
        if got is None:
            got = self._diagrams[key] = self._build_diagram(table, lits)
        return got

    def _build_diagram(self, table: np.ndarray, lits: list[int]) -> int:
        aig = self.aig
        cur = [TRUE if b else FALSE for b in table.tolist()]
        for v in lits:
            made: dict[tuple[int, int], int] = {}
            nxt = []
            for lo, hi in zip(cur[0::2], cur[1::2]):
                if lo == hi:
                    nxt.append(lo)
                    continue
                m = made.get((lo, hi))
                if m is None:
                    m = made[(lo, hi)] = aig.MUX(v, hi, lo)
                nxt.append(m)
            cur = nxt
        return cur[0]

    def _threshold(self, v: _Values, op: str, c: int) -> int:
        """A predicate of a bound that depends on dimension ``v.dim`` only: a comparator of
        that dimension's bits with one threshold where the bound is monotone in it, else a
        diagram over that dimension's bits."""
        e, d = self.enc, int(v.dim or 0)
        lits = [self.x_bits[e.offsets[d] + k] for k in range(e.bits[d])]
        pos = np.flatnonzero(v.has)
        seq = v.along[pos]
        if len(seq) == 0:
            return FALSE
        if (np.diff(seq) >= 0).all():       # non-decreasing: {v ≤ c} = {i ≤ t}, {v ≥ c} = {i ≥ t}
            ok = pos[seq <= c] if op == "≤" else pos[seq >= c]
            if len(ok) == 0:
                return FALSE
            if len(ok) == len(pos):
                return TRUE
            return (self.aig.leq_const(lits, int(ok[-1])) if op == "≤"
                    else self.aig.geq_const(lits, int(ok[0])))
        size = 1 << e.bits[d]
        table = np.zeros(size, dtype=bool)
        care = np.zeros(size, dtype=bool)
        table[:e.n[d]] = (v.along <= c) if op == "≤" else (v.along >= c)
        care[:e.n[d]] = v.has
        return self.aig.from_truth_table(forward_fill(table, care), lits)

    def _diagram(self, parts: list[_Values], fn: Callable, care: np.ndarray | None = None
                 ) -> int:
        """``fn(*values)`` per cell as a diagram over x: over one dimension's bits when every
        part depends on that dimension only, else over all x bits (don't-cares outside
        ``care``, default the first part's, forward-filled)."""
        e = self.enc
        care = parts[0].care if care is None else care
        dims = {p.dim for p in parts}
        if len(dims) == 1 and None not in dims:
            d = int(parts[0].dim or 0)
            lits = [self.x_bits[e.offsets[d] + k] for k in range(e.bits[d])]
            size = 1 << e.bits[d]
            table = np.zeros(size, dtype=bool)
            mask = np.zeros(size, dtype=bool)
            table[:e.n[d]] = fn(*(p.along for p in parts))
            col = self._idx[care, d]
            mask[col] = True
            return self.aig.from_truth_table(forward_fill(table, mask), lits)
        size = 1 << e.n_index_bits
        table = np.zeros(size, dtype=bool)
        mask = np.zeros(size, dtype=bool)
        table[self._codes] = fn(*(p.vals for p in parts))
        mask[self._codes] = care
        return self.aig.from_truth_table(forward_fill(table, mask), self.x_bits)
