"""The explicit backend: sets are numpy boolean masks over cell ids (SPEC §4).

All four predecessor operators reduce to two per-pair questions about a set T:
``F(p) ⊆ T`` (Cpre, and the "stay" half of Apre/Upre) and ``F(p) ∩ T ≠ ∅`` (Pre, and the
"progress" half). Both follow from ``count_T(p)``, the number of successor cells of pair p in T.
:class:`_Counts` keeps that vector for a few recently used sets and updates it incrementally:
when T changes by Δ (a μ-loop adds a frontier, a ν-loop removes cells), only the pairs with a
successor in Δ are touched, through the reverse adjacency (a worklist in the style of SCOTS's
per-pair counters). Large changes, or relations too large for a reverse adjacency within the
memory budget, are recounted from scratch with a summed-area table in O(|pairs|·2^n).
"""
from __future__ import annotations

import os
import time

import numpy as np

from .algebra import SetAlgebraBase, register

#: the largest reverse adjacency (successor cells, int32 each) built by default
REVERSE_BUDGET = int(os.environ.get("SATSYNTH_REVERSE_BUDGET", 700_000_000))
#: bytes for the slots of the last two μ-loops' iterates (see :meth:`_Counts.get`)
CHAIN_BUDGET = int(os.environ.get("SATSYNTH_CHAIN_BUDGET", 1_500_000_000))


class _Counts:
    """count_T(F(p)) for every pair p, and the two predicates derived from it, for recent T.

    A slot is ``[mask, counts, subset, meets]``: ``subset[p]`` is F(p) ⊆ T (no sink, every
    successor in T), ``meets[p]`` is F(p) ∩ T ≠ ∅. A new T is derived from the slot whose mask
    it is closest to — found through the provenance the algebra records for unions and
    differences (``hint``), else by comparing with every slot — by applying the cells added
    and removed; only the pairs with a successor among them are touched.
    """

    def __init__(self, relation, sizes, subset_ok, empty_ref, n_slots=4, budget=REVERSE_BUDGET,
                 chain_budget=CHAIN_BUDGET):
        self.rel = relation
        self.empty_ref = empty_ref
        self.chain: list[list] = []
        self.prev_chain: list[list] = []
        self.max_chain = max(0, int(chain_budget // (2 * 6 * max(relation.n_pairs, 1))))
        self.sizes = sizes.astype(np.int32)
        self.ok = subset_ok
        self.slots: list[list] = []
        self.n_slots = n_slots
        self.budget = budget
        self._rev = None
        self._rev_ok = None
        self.n_edges = int(sizes.sum())
        self.stats = {"full": 0, "incremental": 0, "touched": 0, "seconds": 0.0}

    def _reverse(self):
        if self._rev_ok is None:
            self._rev_ok = self.n_edges <= self.budget
            if self._rev_ok:
                self._rev = self.rel.reverse()
        return self._rev if self._rev_ok else None

    def get(self, t: np.ndarray, hint=None) -> list:
        """The slot ``[mask, counts, subset, meets]`` of T, derived as cheaply as possible.

        Besides recent sets, the slots of the growing iterates of the last two μ-loops are kept
        as *chains* (a set ``∅ ∪ Δ₁ ∪ Δ₂ …`` queried step by step). The j-th iterate of a μ-loop
        is usually almost equal to the j-th iterate of the previous outer iteration's μ-loop
        (Y changed by a few cells), so it is derived from that slot instead of from its
        predecessor: the work per outer iteration becomes what changed, not all of Z. Every
        derivation applies the exact difference, so the choice only affects the cost.
        """
        for i, slot in enumerate(self.slots):
            if slot[0] is t:
                self.slots.append(self.slots.pop(i))
                return slot
        for slot in reversed(self.chain):
            if slot[0] is t:
                return slot
        t0 = time.perf_counter()
        cands = []      # (cost, slot, plus, minus, may_update_in_place)
        pos = None
        if hint is not None:   # t = base ∪ cells (added) or t = base ∖ cells
            base, cells, added = hint
            base_slot = next((sl for sl in self.slots if sl[0] is base), None)
            in_chain = base_slot is None and self.chain and self.chain[-1][0] is base
            if in_chain:
                base_slot = self.chain[-1]
            if added and base is self.empty_ref:
                pos = 0
            elif added and in_chain:
                pos = len(self.chain)
            if base_slot is not None:
                plus, minus = (cells & ~base, None) if added else (None, cells & base)
                n = int(np.count_nonzero(plus if added else minus))
                cands.append((n, base_slot, plus, minus, not in_chain))
        if pos is not None and pos < len(self.prev_chain):
            old = self.prev_chain[pos]
            plus, minus = t & ~old[0], old[0] & ~t
            cands.append((int(np.count_nonzero(plus)) + int(np.count_nonzero(minus)),
                          old, plus, minus, False))
        if not cands and self.slots:
            for slot in self.slots:
                plus, minus = t & ~slot[0], slot[0] & ~t
                cands.append((int(np.count_nonzero(plus)) + int(np.count_nonzero(minus)),
                              slot, plus, minus, False))
        rev = None
        if cands:
            cost, best, plus, minus, in_place = min(cands, key=lambda c: c[0])
            if cost * self.n_edges / max(len(t), 1) < self.rel.n_pairs:
                rev = self._reverse()
        if rev is not None:
            if in_place:
                self.slots.pop(next(i for i, sl in enumerate(self.slots) if sl is best))
                counts, subset, meets = best[1], best[2], best[3]
            else:
                counts, subset, meets = best[1].copy(), best[2].copy(), best[3].copy()
            for cells, sign in ((plus, 1), (minus, -1)):
                if cells is not None:
                    self._apply(counts, subset, meets, np.flatnonzero(cells), rev, sign)
            self.stats["incremental"] += 1
        else:
            counts = self.rel.count_in(t).astype(np.int32)
            subset = (counts == self.sizes) & self.ok
            meets = counts > 0
            self.stats["full"] += 1
        slot = [t, counts, subset, meets]
        if pos is not None:
            if pos == 0:
                self.prev_chain, self.chain = self.chain, []
            if len(self.chain) < self.max_chain:
                self.chain.append(slot)
                self.stats["seconds"] += time.perf_counter() - t0
                return slot
        if len(self.slots) >= self.n_slots:
            self.slots.pop(0)
        self.slots.append(slot)
        self.stats["seconds"] += time.perf_counter() - t0
        return slot

    def _apply(self, counts, subset, meets, cells, rev, sign):
        if len(cells) == 0:
            return
        indptr, pairs = rev
        starts, stops = indptr[cells], indptr[cells + 1]
        lens = stops - starts
        total = int(lens.sum())
        if total == 0:
            return
        offs = np.repeat(starts - (np.cumsum(lens) - lens), lens) + np.arange(total)
        hit = pairs[offs]
        self.stats["touched"] += total
        if total * 80 < len(counts):   # ~150 ns per scattered update vs ~6 dense passes
            (np.add if sign > 0 else np.subtract).at(counts, hit, 1)
            subset[hit] = (counts[hit] == self.sizes[hit]) & self.ok[hit]
            meets[hit] = counts[hit] > 0
        else:   # a large delta: one pass over the pairs beats scattered updates
            delta = np.bincount(hit, minlength=len(counts)).astype(np.int32)
            (np.add if sign > 0 else np.subtract)(counts, delta, out=counts)
            np.equal(counts, self.sizes, out=subset)
            subset &= self.ok
            np.greater(counts, 0, out=meets)


class ExplicitAlgebra(SetAlgebraBase):
    """numpy masks; exact, incremental predecessor operators."""

    name = "explicit"

    def __init__(self, abstraction, reverse_budget: int = REVERSE_BUDGET):
        a = abstraction
        self.abstraction = a
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.valid = a.valid.copy()
        self._empty = np.zeros(a.n_cells, dtype=bool)
        pair_valid = np.repeat(self.valid, self.n_inputs)
        self._counts = {}
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            self._counts[r] = _Counts(rel, rel.sizes(), pair_valid & ~rel.sink, self._empty,
                                      budget=reverse_budget)
        self._calls: dict[str, list] = {}
        self._provenance: dict[int, tuple] = {}   # id(result) -> (result, base, cells, added)

    # -- Boolean operations --------------------------------------------------------------
    def empty(self):
        return self._empty

    def full(self):
        return self.valid

    def from_mask(self, mask):
        m = np.asarray(mask, dtype=bool)
        assert m.shape == (self.n_cells,), f"mask of shape {m.shape}, expected ({self.n_cells},)"
        return m & self.valid

    def to_mask(self, s):
        return np.asarray(s, dtype=bool)

    def _record(self, out, base, cells, added):
        """Remember that out = base ∪ cells (added) or base ∖ cells, to update counts cheaply."""
        if len(self._provenance) > 64:
            self._provenance.clear()
        self._provenance[id(out)] = (out, base, cells, added)
        return out

    def _hint(self, t):
        rec = self._provenance.get(id(t))
        if rec is not None and rec[0] is t:
            return rec[1:]
        return None

    def union(self, a, b):
        return self._record(a | b, a, b, True)

    def intersection(self, a, b):
        return a & b

    def difference(self, a, b):
        return self._record(a & ~b, a, b, False)

    def equal(self, a, b):
        return a is b or bool(np.array_equal(a, b))

    def count(self, a):
        return int(np.count_nonzero(a))

    # -- per-pair predicates ---------------------------------------------------------------
    def _subset(self, rel, t):
        """F(p) ⊆ T for every pair (no sink, every successor cell in T)."""
        return self._counts[rel].get(t, self._hint(t))[2]

    def _meets(self, rel, t):
        if rel == "fo-fu":   # Fu(p) ⊆ Fo(p), so (Fo∖Fu) ∩ T ≠ ∅ iff Fo has more cells in T
            h = self._hint(t)
            return self._counts["fo"].get(t, h)[1] > self._counts["fu"].get(t, h)[1]
        return self._counts[rel].get(t, self._hint(t))[3]

    def _reduce(self, op, pairs, u, within):
        t0 = time.perf_counter()
        if self.n_inputs == 1:
            out = pairs & self.valid
        else:
            grid = pairs.reshape(self.n_cells, self.n_inputs)
            out = (grid[:, u] if u is not None else grid.any(axis=1)) & self.valid
        if within is not None:
            out &= within
        rec = self._calls.setdefault(op, [0, 0.0])
        rec[0] += 1
        rec[1] += time.perf_counter() - t0
        return out

    def cpre(self, rel, t, u=None, within=None):
        return self._reduce(f"cpre_{rel}", self._subset(rel, t), u, within)

    def pre(self, rel, t, u=None, within=None):
        return self._reduce(f"pre_{rel}", self._meets(rel, t), u, within)

    def apre(self, t, s, u=None, within=None):
        return self._reduce("apre", self._subset("fo", t) & self._meets("fu", s), u, within)

    def upre(self, t, s, u=None, within=None):
        return self._reduce("upre", self._subset("fu", t) & self._meets("fo", s), u, within)

    def stats(self):
        return {"counts": {r: dict(c.stats, reverse_edges=c.n_edges)
                           for r, c in self._counts.items()},
                "operator_calls": {k: v[0] for k, v in self._calls.items()}}


@register("explicit")
def _factory(abstraction, **options):
    return ExplicitAlgebra(abstraction, **options)
