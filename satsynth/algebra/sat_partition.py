"""The SAT backend on a partition abstraction (issue 21 item 3; docs/sat-backend.md
"Partitions"): :class:`~.sat.SatAlgebra` on the finest grid's bits, sets cell-closed, the
relation of :mod:`.partition_encoding` as circuits.

:class:`PartitionCircuits` builds, for Fo and Fu, the box membership over (x, u, x′) as
``∨_m live_m(x, u) ∧ level_m(x′) ∧ ∧_d lo_{m,d}(x, u) ≤ x′_d ≫ s_{m,d} ≤ hi_{m,d}(x, u)``
(the wrapped union on a periodic dimension): every bound bit a reduced decision diagram over
the (x, u) bits from its truth table (constant on each source cell, so the diagram does not
look below a cell's own bits), ``x′_d ≫ s`` the primed bits of dimension d from bit s up, and
``level_m(x′)`` a diagram over the primed bits. The non-empty and sink flags are per pair.

The predecessors run on the uniform backend's structural engine with ∃x′ eliminated level by
level (:meth:`PartitionCircuits.hits`): a target is a cell-closed set, so its partition cells
of level m are a set of cells of level m's grid, covered by cubes of that grid's code space —
products of ranges — and a level-m box meets the target iff it is live and meets one of them
(each projection meets). ``Pre_{Fo∖Fu}`` keeps the generic (x, u, x′) engine
(:mod:`.sat_pairs`) on the membership circuits.
"""
from __future__ import annotations

from typing import cast

import numpy as np

from ..model.grid import Grid
from .aig import AIG, FALSE, TRUE
from .encoding import Encoding
from .partition_encoding import CellClosedSets, FineAbstraction, PartitionEncoding
from .protocol import register
from .sat import SatAlgebra
from .sat_circuits import Circuits


class _GridCells:
    """A grid's cells as :class:`~.encoding.Encoding` reads an abstraction (every cell a
    state): the code layout of one level's grid, for covers of its cells."""

    def __init__(self, grid: Grid, n_inputs: int):
        self.grid, self.n_cells, self.n_inputs = grid, grid.size, n_inputs
        self.valid = np.ones(grid.size, dtype=bool)


class PartitionCircuits(Circuits):
    """The relation circuits of a :class:`~.partition_encoding.FineAbstraction` (module
    docstring): its relations are the partition's level boxes, read through its encoding;
    :meth:`hits` is the structural ∃x′ level by level."""

    def __init__(self, enc: Encoding, aig: AIG):
        part = self.part = cast(FineAbstraction, enc.abstraction).part
        self.level_terms: dict[str, list] = {}       # relation -> per live level its circuits
        self._level_covers: dict[tuple, list] = {}
        self._rep_codes = enc.code_of_cells(part.rep)
        fo = part.relation("fo")
        self._level_enc = [Encoding(_GridCells(g, enc.n_inputs)) for g in part.grids]
        self._level_where = [np.flatnonzero(t >= 0) for t in fo.tables]
        self._tables = fo.tables
        self._members: dict[tuple, int] = {}
        super().__init__(enc, aig)

    def _pair_codes(self):
        """None: no (x, u) code space of the finest grid — the partition's functions are built
        from its cells' codes (:meth:`pair_fn`), so they are not bounded by its size."""
        return None

    def _in_level(self, k: int, primed: bool = False) -> int:
        """x (or x′) lies in a partition cell of level ``levels[k]``: exactly, from those
        cells' codes over the level's index bits (FALSE at every other code)."""
        key = (k, primed)
        got = self._members.get(key)
        if got is None:
            ids, codes, pos = self.part.level_cells(k, self.enc)
            bits = self.xp_bits if primed else self.x_bits
            got = self._members[key] = self.aig.from_codes(
                codes, np.ones((1, len(codes)), dtype=np.int64), [bits[j] for j in pos])[0]
        return got

    def pair_fn(self, values: np.ndarray, width: int, care: np.ndarray | None = None
                ) -> list[int]:
        """Bit vector (LSB first) over (x, u) of an integer function of partition pairs,
        exact on the pairs of ``care`` (default: the valid ones) and free elsewhere: per source
        level l, ``in_l(x) ∧ g_l`` with ``g_l`` a decision diagram over the level's index bits
        and u from the codes of its cared-for pairs, don't-care elsewhere
        (:meth:`~.aig.AIG.from_codes`) — the levels' cells are disjoint, so exactly one term
        speaks at a fine pair, and it speaks for the pair's cell."""
        part, aig, e = self.part, self.aig, self.enc
        if care is None:
            care = np.repeat(np.asarray(part.source.valid, dtype=bool), part.n_inputs)
        v = np.asarray(values, dtype=np.int64)
        rows = (v[None, :] >> np.arange(width, dtype=np.int64)[:, None]) & 1
        out = [FALSE] * width
        sets = part.pair_sets([care], e)
        one = len(sets) == 1
        for k, ((codes,), pos) in enumerate(sets):
            if not len(codes):
                continue
            ids = part.level_cells(k, e)[0]
            pairs = (ids[:, None] * part.n_inputs + np.arange(part.n_inputs)).reshape(-1)
            pairs = pairs[care[pairs]]
            lits = [self.x_bits[j] for j in pos[:len(pos) - e.n_input_bits]] + self.u_bits
            g = aig.from_codes(codes, rows[:, pairs], lits, dont_care=True)
            inside = TRUE if one else self._in_level(k)
            out = [aig.OR(o, aig.AND(inside, b)) for o, b in zip(out, g)]
        return out

    def _list_relation(self, r, rel, codes):
        e, aig, part = self.enc, self.aig, self.part
        rel = part.relation(r)
        self.nonempty[r] = self.pair_fn((rel.sizes() > 0).astype(np.int64), 1)[0]
        self.sink[r] = self.pair_fn(rel.sink.astype(np.int64), 1)[0]
        terms, levels = [], []
        for lb in part.level_bounds(r):
            live = lb.live
            if not live.any():
                continue
            live_lit = self.pair_fn(live.astype(np.int64), 1)[0]
            members = [live_lit, self._in_level(lb.index, primed=True)]
            dims: list = []
            for d in range(e.dim):
                b, s = lb.bounds[d], lb.shift[d]
                width = e.bits[d] - s
                if width <= 0:        # one cell of this level across the dimension
                    dims.append(None)
                    continue
                xp = [self.xp_bits[e.offsets[d] + k] for k in range(s, e.bits[d])]
                lo_bits = self.pair_fn(b.lo, width, live)
                hi_bits = self.pair_fn(b.hi, width, live)
                w = FALSE
                if e.periodic[d] and b.wrap[live].any():
                    w = self.pair_fn(b.wrap.astype(np.int64), 1, live)[0]
                members.append(self.inside(lo_bits, hi_bits, w, xp))
                dims.append((lo_bits, hi_bits, w))
            terms.append(aig.and_all(members))
            levels.append((lb.index, live_lit, dims))
        self._box[r] = aig.or_all(terms) if terms else FALSE
        self.level_terms[r] = levels

    # -- the structural ∃x′, level by level ------------------------------------------------
    def level_ranges(self, cubes) -> list[list[tuple]]:
        """A cell-closed set given by cell-exact cubes over the fine bits, per level k as
        products of ranges of level k's grid (each a tuple per dimension of inclusive
        ranges) covering exactly its partition cells of that level: the cubes read at each
        partition cell's representative code, then each level's cells covered by cubes of
        that level's code space."""
        key = tuple(cubes)
        got = self._level_covers.get(key)
        if got is not None:
            return got
        codes = self._rep_codes
        member = np.zeros(len(codes), dtype=bool)
        nx = self.enc.n_index_bits
        for cube in cubes:
            pos = sum(1 << (v - 1) for v in cube if 0 < v <= nx)
            negs = sum(1 << (-v - 1) for v in cube if 0 < -v <= nx)
            member |= ((codes & pos) == pos) & ((codes & negs) == 0)
        got = []
        for enc_k, where, t in zip(self._level_enc, self._level_where, self._tables):
            cm = np.zeros(enc_k.n_cells, dtype=bool)
            cm[where] = member[t[where]]
            out = []
            for c in enc_k.code_mask_cubes(enc_k.code_mask(cm)):
                rr = enc_k.cube_ranges(c)
                if rr is not None and all(rr):
                    out.append(tuple(tuple(x) for x in rr))
            got.append(out)
        self._level_covers[key] = got
        return got

    def hits(self, rel: str, u: int, cubes) -> int:
        """``F_rel(x, u) ∩ ∪cubes ≠ ∅`` over x, for a cell-closed set's cell-exact cubes:
        some level m's box is live and meets a product of ranges of the set's level-m cells
        (:meth:`level_ranges`) — a box meets a product iff each projection does, and every
        level-m grid cell of such a product is a partition cell of the set."""
        aig = self.aig
        per_level = self.level_ranges(cubes)
        parts = []
        for k, live, dims in self.level_terms[rel]:
            for rg in per_level[k]:
                mk = (rel, u, k, rg)
                m = self._meet.get(mk)
                if m is None:
                    conj = [self.fix_u(live, u)]
                    for d, rs in enumerate(rg):
                        if dims[d] is not None and rs != ((0, self._level_enc[k].n[d] - 1),):
                            dk = (rel, u, k, d, rs)     # one dimension's meet, shared
                            md = self._meet.get(dk)
                            if md is None:
                                md = self._meet[dk] = self.ranges_meet(dims[d], u, rs)
                            conj.append(md)
                    m = self._meet[mk] = aig.and_all(conj)
                parts.append(m)
        return aig.or_all(parts)

    def coupled(self) -> bool:
        """A partition's queries compare its level bounds' circuits (blocks may pay)."""
        return True

    def bound_roots(self) -> list[int]:
        """The circuits of the structural solvers: validity and, per relation, input and
        level, the flags and the bound circuits."""
        out = [self.valid_x, self.cell_x]
        for r, levels in self.level_terms.items():
            for u in range(self.enc.n_inputs):
                out += [self.fix_u(self.nonempty[r], u), self.fix_u(self.sink[r], u)]
                for _k, live, dims in levels:
                    out.append(self.fix_u(live, u))
                    for bits in dims:
                        if bits is not None:
                            out += [self.fix_u(b, u) for b in bits[0] + bits[1] + [bits[2]]]
        return out


class PartitionSat(CellClosedSets, SatAlgebra):
    """``--backend sat`` on a partition abstraction (module docstring): a
    :class:`~.sat.SatAlgebra` of the finest grid whose sets are cell-closed; masks over
    partition cells in and out (its ``count`` reads them)."""

    circuits_class = PartitionCircuits

    def __init__(self, abstraction, **options):
        self.part = PartitionEncoding(abstraction)
        super().__init__(self.part.abstraction, **options)
        # the structural engine with the level-by-level ∃x′ (PartitionCircuits.hits)
        self.structural = True



@register("sat", partition=True)
def _factory(abstraction, **options):
    return PartitionSat(abstraction, **options)


__all__ = ["PartitionCircuits", "PartitionSat"]
