"""The BDD backend on a partition abstraction (issue 21 item 3; docs/bdd-backend.md
"Partitions"): :class:`~.bdd.BddAlgebra` on the finest grid's bits, sets cell-closed, the
relation of :mod:`.partition_encoding` built as a BDD.

Per level m with a live box, the term

    live_m(x, u) ∧ level_m(x′) ∧ ∧_d lo_{m,d}(x, u) ≤ x′_d ≫ s_{m,d} ≤ hi_{m,d}(x, u)

(on a periodic dimension a wrapped box is ``≥ lo ∨ ≤ hi``), where ``x′_d ≫ s`` is simply the
primed bits of dimension d from bit s up — the comparator chains of
:mod:`.bdd_relations` on fewer bits (:func:`~.bdd_relations.box_interval`) — and every
bound bit is a BDD over (x, u), constant on each source cell.
``F = (∨_m term_m) ∧ ¬sp ∨ sink ∧ x′ = φ``. The fixed points are the uniform backend's,
unchanged (docs/method.md "Partitions on the finest grid").

Every function of cells or pairs (a set, a flag, a bound bit, ``level_m``) is built from the
codes of the partition's cells, one per cell (and input) on its own level's index bits
(:meth:`~.partition_encoding.PartitionEncoding.pair_sets`,
:meth:`~.bdd_manager.BddManager.from_codes`), never from a truth table of the finest grid: the
setup follows the partition's cells, however fine its finest level.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpecError
from .bdd import BddAlgebra
from .bdd_manager import BddManager
from .bdd_relations import box_interval, sink_code_next
from .partition_encoding import CellClosedSets, PartitionEncoding
from .protocol import register


def union_bdds(mgr: BddManager, names: list[str], sets) -> list:
    """Per set the union over the levels of its codes: ``sets`` is per level ``(codes per
    set, positions into names)`` (:meth:`~.partition_encoding.PartitionEncoding.pair_sets`),
    each level's sets built in one pass (:meth:`~.bdd_manager.BddManager.from_code_sets`)."""
    out: list = []
    for codes, pos in sets:
        got = mgr.from_code_sets(codes, [names[j] for j in pos])
        out = got if not out else [a | b for a, b in zip(out, got)]
    return out


def partition_relation_bdd(mgr: BddManager, part: PartitionEncoding, key: str):
    """F(x, u, x′) of the partition's Fo (``key = "fo"``) or Fu over the fine grid's bits
    (module docstring)."""
    enc = mgr.enc
    xu = enc.state_vars[:enc.n_index_bits] + list(enc.input_vars)
    nxt = enc.next_vars[:enc.n_index_bits]
    rel = part.relation(key)
    valid = np.repeat(np.asarray(part.source.valid, dtype=bool), part.n_inputs)
    sink = union_bdds(mgr, xu, part.pair_sets([rel.sink & valid], enc))[0]
    body = mgr.false
    for lb in part.level_bounds(key):
        live = lb.live
        if not live.any():
            continue

        def bit_bdds(values, live=live):   # bound bits: their values on the live pairs
            masks = []
            for v in values:
                where = np.zeros(len(live), dtype=bool)
                where[live] = v
                masks.append(where)
            return union_bdds(mgr, xu, part.pair_sets(masks, enc))
        ids, codes, pos = part.level_cells(lb.index, enc)
        term = bit_bdds([True])[0] & mgr.from_codes(codes, [nxt[j] for j in pos])
        for d in range(enc.dim):
            b, s = lb.bounds[d], lb.shift[d]
            ys = [enc.bit_name(d, j, True) for j in range(s, enc.bits[d])]
            term = term & box_interval(mgr, ys, b.lo[live], b.hi[live], b.wrap[live],
                                       bit_bdds)
        body = body | term
    return (body & ~mgr.var("sp")) | (sink & sink_code_next(mgr))


class PartitionBdd(CellClosedSets, BddAlgebra):
    """``--backend bdd`` on a partition abstraction (module docstring): a
    :class:`~.bdd.BddAlgebra` of the finest grid whose sets are cell-closed; masks over
    partition cells in and out, counts of partition cells."""

    def __init__(self, abstraction, **options):
        self.part = PartitionEncoding(abstraction)
        super().__init__(self.part.abstraction, **options)
        enc, p = self.enc, self.part
        valid = np.asarray(p.source.valid, dtype=bool)
        reps = enc.code_of_cells(p.rep[valid])
        self._reps = self.mgr.from_codes(reps, self.index_vars) & ~self.mgr.var("s")

    def relation_codes(self):
        """None: the partition's relations are built from its cells' codes, not from the
        fine (x, u) code space."""
        return None

    def valid_set(self):
        """The valid fine cells, from the valid partition cells' codes."""
        return self.from_mask(np.ones(self.part.n_cells, dtype=bool))

    def relation_of(self, key: str, rel, codes):
        """The partition's relation over the fine bits (:func:`partition_relation_bdd`)."""
        return partition_relation_bdd(self.mgr, self.part, key)

    def from_mask(self, mask):
        """The lift of a mask over partition cells, from their codes (no fine table)."""
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.part.n_cells,):
            raise SpecError("mask", f"of shape {m.shape}",
                            f"give one of shape ({self.part.n_cells},)")
        m = m & np.asarray(self.part.source.valid, dtype=bool)
        return union_bdds(self.mgr, self.index_vars, self.part.cell_sets(m, self.enc))[0] \
            & ~self.mgr.var("s")

    def count(self, a) -> int:
        """Partition cells: the set's representative fine cells."""
        return BddAlgebra.count(self, a & self._reps)



@register("bdd", partition=True)
def _factory(abstraction, **options):
    return PartitionBdd(abstraction, **options)


__all__ = ["PartitionBdd", "partition_relation_bdd"]
