"""The BDD backend on a partition abstraction (issue 21 item 3; docs/bdd-backend.md
"Partitions"): :class:`~.bdd.BddAlgebra` on the finest grid's bits, sets cell-closed, the
relation of :mod:`.partition_encoding` built as a BDD.

Per level m with a live box, the term

    live_m(x, u) ∧ level_m(x′) ∧ ∧_d lo_{m,d}(x, u) ≤ x′_d ≫ s_{m,d} ≤ hi_{m,d}(x, u)

(on a periodic dimension a wrapped box is ``≥ lo ∨ ≤ hi``), where ``x′_d ≫ s`` is simply the
primed bits of dimension d from bit s up — the comparator chains of
:mod:`.bdd_relations` on fewer bits (:func:`~.bdd_relations.box_interval`) — and every
bound bit is a BDD over (x, u) from its truth table, constant on each source cell.
``F = (∨_m term_m) ∧ ¬sp ∨ sink ∧ x′ = φ``. The fixed points are the uniform backend's,
unchanged (docs/method.md "Partitions on the finest grid").
"""
from __future__ import annotations

from .bdd import BddAlgebra
from .bdd_manager import BddManager
from .bdd_relations import box_interval, sink_code_next
from .box_tables import PairCodes
from .partition_encoding import CellClosedSets, PartitionEncoding
from .protocol import register


def partition_relation_bdd(mgr: BddManager, codes: PairCodes, part: PartitionEncoding,
                           key: str):
    """F(x, u, x′) of the partition's Fo (``key = "fo"``) or Fu over the fine grid's bits
    (module docstring); ``codes`` is the fine (x, u) code space of ``mgr``'s encoding."""
    enc = mgr.enc
    xu = enc.state_vars[:enc.n_index_bits] + list(enc.input_vars)
    nxt = enc.next_vars[:enc.n_index_bits]
    rel = part.relation(key)
    sink_f = part.lift_pairs(rel.sink)
    sink = mgr.from_table(codes.sparse(sink_f[codes.valid], codes.valid), xu)
    body = mgr.false
    for lb in part.level_bounds(key):
        live = part.lift_pairs(lb.live) & codes.valid
        if not live.any():
            continue
        term = mgr.from_table(codes.sparse(True, live), xu) \
            & mgr.from_table(part.level_codes(lb.index, enc), nxt)
        for d in range(enc.dim):
            b, s = lb.bounds[d], lb.shift[d]
            ys = [enc.bit_name(d, j, True) for j in range(s, enc.bits[d])]
            term = term & box_interval(mgr, codes, xu, ys, part.lift_pairs(b.lo)[live],
                                       part.lift_pairs(b.hi)[live],
                                       part.lift_pairs(b.wrap)[live], live)
        body = body | term
    return (body & ~mgr.var("sp")) | (sink & sink_code_next(mgr))


class PartitionBdd(CellClosedSets, BddAlgebra):
    """``--backend bdd`` on a partition abstraction (module docstring): a
    :class:`~.bdd.BddAlgebra` of the finest grid whose sets are cell-closed; masks over
    partition cells in and out, counts of partition cells."""

    def __init__(self, abstraction, **options):
        self.part = PartitionEncoding(abstraction)
        super().__init__(self.part.abstraction, **options)
        enc = self.enc
        reps = enc.code_mask(self.part.representatives() & enc.valid)
        self._reps = self.mgr.from_table(reps, self.index_vars) & ~self.mgr.var("s")

    def relation_of(self, key: str, rel, codes: PairCodes):
        """The partition's relation over the fine bits (:func:`partition_relation_bdd`)."""
        return partition_relation_bdd(self.mgr, codes, self.part, key)

    def count(self, a) -> int:
        """Partition cells: the set's representative fine cells."""
        return BddAlgebra.count(self, a & self._reps)



@register("bdd", partition=True)
def _factory(abstraction, **options):
    return PartitionBdd(abstraction, **options)


__all__ = ["PartitionBdd", "partition_relation_bdd"]
