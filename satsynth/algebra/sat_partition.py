"""The SAT backend on a partition abstraction (issue 21 item 3; docs/sat-backend.md
"Partitions"): :class:`~.sat.SatAlgebra` on the finest grid's bits, sets cell-closed, the
relation of :mod:`.partition_encoding` as a circuit.

:class:`PartitionCircuits` builds, for Fo and Fu, the box membership over (x, u, x′) as
``∨_m live_m(x, u) ∧ level_m(x′) ∧ ∧_d lo_{m,d}(x, u) ≤ x′_d ≫ s_{m,d} ≤ hi_{m,d}(x, u)``
(the wrapped union on a periodic dimension): every bound bit a reduced decision diagram over
the (x, u) bits from its truth table (constant on each source cell, so the diagram does not
look below a cell's own bits), ``x′_d ≫ s`` the primed bits of dimension d from bit s up, and
``level_m(x′)`` a diagram over the primed bits. The non-empty and sink flags are per pair, as
for any relation. The predecessors run on the generic (x, u, x′) engine
(:mod:`.sat_pairs`): a successor set of mixed levels is no box of the fine grid, so the
structural ∃x′ of :mod:`.sat_circuits` does not apply. The lifted cubes fall on whole cells
(nothing below a cell's bits matters to its pairs).
"""
from __future__ import annotations

from typing import cast

import numpy as np

from .aig import FALSE
from .box_tables import PairCodes
from .partition_encoding import CellClosedSets, FineAbstraction, PartitionEncoding
from .protocol import register
from .sat import SatAlgebra
from .sat_circuits import Circuits


class PartitionCircuits(Circuits):
    """The relation circuits of a :class:`~.partition_encoding.FineAbstraction` (module
    docstring): its relations are the partition's level boxes, read through its encoding."""

    def _list_relation(self, r, rel, codes: PairCodes):
        e, aig = self.enc, self.aig
        part = cast(FineAbstraction, e.abstraction).partition
        rel = part.relation(r)
        nonempty = part.lift_pairs(rel.sizes() > 0).astype(np.int64)
        self.nonempty[r] = self._table_fn(nonempty, 1, codes, None)[0]
        self.sink[r] = self._table_fn(part.lift_pairs(rel.sink).astype(np.int64), 1, codes,
                                      None)[0]
        terms = []
        for lb in part.level_bounds(r):
            live = part.lift_pairs(lb.live) & codes.valid
            if not live.any():
                continue
            pcare = codes.sparse(True, live)
            members = [self._table_fn(live.astype(np.int64), 1, codes, None)[0],
                       aig.from_truth_table(part.level_codes(lb.index, e), self.xp_bits)]
            for d in range(e.dim):
                b, s = lb.bounds[d], lb.shift[d]
                width = e.bits[d] - s
                if width <= 0:        # one cell of this level across the dimension
                    continue
                xp = [self.xp_bits[e.offsets[d] + k] for k in range(s, e.bits[d])]
                lo_bits = self._table_fn(part.lift_pairs(b.lo), width, codes, pcare)
                hi_bits = self._table_fn(part.lift_pairs(b.hi), width, codes, pcare)
                ge_lo, le_hi = aig.leq(lo_bits, xp), aig.leq(xp, hi_bits)
                inside = aig.AND(ge_lo, le_hi)
                wrap = part.lift_pairs(b.wrap)
                if e.periodic[d] and wrap[live].any():
                    w = self._table_fn(wrap.astype(np.int64), 1, codes, pcare)[0]
                    inside = aig.MUX(w, aig.OR(ge_lo, le_hi), inside)
                members.append(inside)
            terms.append(aig.and_all(members))
        self.box[r] = aig.or_all(terms) if terms else FALSE


class PartitionSat(CellClosedSets, SatAlgebra):
    """``--backend sat`` on a partition abstraction (module docstring): a
    :class:`~.sat.SatAlgebra` of the finest grid whose sets are cell-closed; masks over
    partition cells in and out (its ``count`` reads them)."""

    circuits_class = PartitionCircuits

    def __init__(self, abstraction, **options):
        self.part = PartitionEncoding(abstraction)
        super().__init__(self.part.abstraction, **options)



@register("sat", partition=True)
def _factory(abstraction, **options):
    return PartitionSat(abstraction, **options)


__all__ = ["PartitionCircuits", "PartitionSat"]
