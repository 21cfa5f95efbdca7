"""The explicit backend's per-pair counters (SPEC §4): for a set T and every cell–input pair p,
``count_T(p)``, the number of successor cells of p in T, and the two predicates every
predecessor operator reduces to — ``F(p) ⊆ T`` and ``F(p) ∩ T ≠ ∅``.

:class:`PairCounts` keeps them for a few recently used sets and updates them incrementally
through the reverse adjacency of the relation (a worklist in the style of SCOTS's per-pair
counters), or recounts from scratch with a summed-area table. The helpers and cost constants
here are shared with the one-pass μ-loops of :mod:`satsynth.algebra.explicit_lfp`.
"""
from __future__ import annotations

import os
import time

import numpy as np

from ..abstraction.level_relation import LevelRelation
from ..abstraction.relation import BoxRelation
from ..errors import SpecError


#: the largest reverse adjacency (successor cells, int32 each) built by default
REVERSE_BUDGET = int(os.environ.get("SATSYNTH_REVERSE_BUDGET", 700_000_000))
#: what all the reverse adjacencies one algebra holds at once may sum to (successor cells, of
#: both relations, full and restricted): this many per (cell, input) pair, at least
#: :data:`REVERSE_FLOOR` — the bound the memory guard counts (``resources.estimate``), so that a
#: relation with more successors per pair (the noise spreads over (w/η)^n cells) is counted
#: without its reverse rather than over the estimate (README, "Resource guards")
REVERSE_PER_PAIR = 64
REVERSE_FLOOR = 1 << 16


class ReverseLedger:
    """The successor cells of every reverse adjacency one algebra has built, against ``total``
    (:data:`REVERSE_PER_PAIR` per pair): a build that would pass it is not made. Nothing is
    given back (a dropped restricted adjacency may still be held by a worklist), so what is
    alive at once is at most ``total``."""

    def __init__(self, total: int):
        self.total, self.held = total, 0

    def fits(self, edges: int) -> bool:
        """Whether a build of ``edges`` more would be made."""
        return self.held + edges <= self.total

    def take(self, edges: int) -> bool:
        """Book ``edges`` for a build; False (nothing booked) when they do not fit."""
        if not self.fits(edges):
            return False
        self.held += edges
        return True


def ledger_for(n_pairs: int) -> ReverseLedger:
    """The ledger of an algebra over ``n_pairs`` pairs (what the memory guard counts)."""
    return ReverseLedger(max(REVERSE_FLOOR, REVERSE_PER_PAIR * n_pairs))
#: np.int32(1), not 1: a Python int sends ``ufunc.at`` down a casting path 35× slower
ONE = np.int32(1)
#: Apre(T,S): Fo ⊆ T ∧ Fu ∩ S ≠ ∅; Upre(T,S): Fu ⊆ T ∧ Fo ∩ S ≠ ∅ (SPEC §4) — (stay, progress)
STAY_PROGRESS = {"apre": ("fo", "fu"), "upre": ("fu", "fo")}


def unique_sorted(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values (by sorting: on these small int arrays 10× faster than the
    hash table ``np.unique`` uses in numpy ≥ 2.3)."""
    if len(a) < 2:
        return a
    a = np.sort(a)
    return a[np.concatenate(([True], a[1:] != a[:-1]))]


def gather(rev, cells: np.ndarray) -> np.ndarray:
    """The pairs (int32) with a successor among ``cells``, one entry per (cell, pair) edge."""
    indptr, pairs = rev
    starts = indptr[cells]
    lens = indptr[cells + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return pairs[:0]
    offs = np.repeat(starts - (np.cumsum(lens) - lens), lens) + np.arange(total)
    return pairs[offs]


#: rough costs (ns) behind the push/pull choices (:class:`~satsynth.algebra.explicit_lfp.LfpTerm`, :meth:`PairCounts.get`);
#: only speed depends on them
NS_PUSH_EDGE, NS_BUILD_EDGE, NS_PULL_CORNER, NS_TABLE_CELL = 15, 100, 9, 5
#: an adjacency cheaper than this (ns) to build is built without waiting for pulls to pay
BUILD_AT_ONCE_NS = 250_000_000


def count_ns(rel, n_pairs: int, n_edges: int) -> int:
    """Estimated cost of ``rel.count_in(mask, pairs)`` for n_pairs pairs (n_edges in rel)."""
    if isinstance(rel, BoxRelation):     # a summed-area table, 2^n corners per pair
        table = rel.n_cells * 2 ** sum(rel.grid.periodic)
        return n_pairs * NS_PULL_CORNER * 2 ** rel.grid.dim + table * NS_TABLE_CELL
    if isinstance(rel, LevelRelation):   # one such table per level (level_relation.py)
        return sum(count_ns(b, n_pairs, n_edges) for b in rel.boxes)
    return n_edges * NS_TABLE_CELL   # a pass over every successor list


class PairCounts:
    """count_T(F(p)) for every pair p, and the two predicates derived from it, for recent T.

    A slot is ``[mask, counts, subset, meets]``: ``subset[p]`` is F(p) ⊆ T (no sink, every
    successor in T), ``meets[p]`` is F(p) ∩ T ≠ ∅. A new T is derived from the slot whose mask
    it is closest to — found through the provenance the algebra records for unions and
    differences (``hint``), else by comparing with every slot — by applying the cells added
    and removed; only the pairs with a successor among them are touched.
    """

    def __init__(self, relation, sizes, subset_ok, n_slots=4, budget=REVERSE_BUDGET,
                 ledger: ReverseLedger | None = None):
        self.rel = relation
        if relation.n_pairs >= 2 ** 31 or relation.n_cells >= 2 ** 31:
            raise SpecError("--eta", f"{relation.n_pairs} cell-input pairs: the explicit backend "
                            "holds pair and cell ids in 32 bits", "use a coarser grid")
        self.sizes = sizes.astype(np.int32)
        self.ok = subset_ok
        self.slots: list[list] = []
        self.n_slots = n_slots
        self.budget = budget
        #: shared with the other relation's counts: what both may hold together
        self.ledger = ledger if ledger is not None else ledger_for(relation.n_pairs)
        self._rev = None
        self._rev_ok = None
        self._restricted: tuple | None = None   # (pair mask R, edges of R, reverse of F|R)
        self._degree: np.ndarray | None = None
        #: estimated cost of the work done for want of a reverse adjacency (pulls, recounts):
        #: it is built once that reaches what building costs (ski rental, see LfpTerm)
        self.unreversed_ns = 0
        self.n_edges = int(sizes.sum())
        self.stats = {"full": 0, "incremental": 0, "touched": 0, "seconds": 0.0}

    def reverse(self):
        """The reverse adjacency of the whole relation, or None if over the memory budget."""
        if self._rev_ok is None:
            self._rev_ok = self.n_edges <= self.budget and self.ledger.take(self.n_edges)
            if self._rev_ok:
                self._rev = self.rel.reverse()
        return self._rev if self._rev_ok else None

    def degree(self) -> np.ndarray:
        """Per cell, the number of pairs with it as a successor (cached)."""
        if self._degree is None:
            self._degree = self.rel.cover_counts()
        return self._degree

    def can_reverse(self, edges: int) -> bool:
        """Whether :meth:`reverse_within` would give an adjacency for pairs with ``edges``."""
        if self._rev_ok:
            return True
        need = self.n_edges if edges * 2 >= self.n_edges else edges   # what would be built
        return need <= self.budget and self.ledger.fits(need)

    def reverse_within(self, ok: np.ndarray, build: bool = True, edges: int | None = None):
        """A reverse adjacency that holds at least the edges of the pairs in ``ok``.

        The whole relation's when ``ok`` has half of its edges or more; else one restricted to
        a superset of ``ok``, kept while later calls ask for subsets of it (a ν-loop's pairs
        shrink) that still use half its edges. ``build=False``: only one already built.
        ``edges``: the number of edges of ``ok``'s pairs, if the caller has it.
        """
        if edges is None:
            edges = int(self.sizes[ok].sum())
        if edges * 2 >= self.n_edges and self.n_edges <= self.budget:
            return self.reverse() if build or self._rev is not None else None
        r = self._restricted
        if r is not None and edges * 2 >= r[1] and not (ok & ~r[0]).any():
            return r[2]
        if edges > self.budget or not build:
            return None
        self._restricted = None   # dropped before the new one is built (still booked: a
        if not self.ledger.take(edges):   # caller may hold it — the ledger never gives back)
            return None
        rev = self.rel.reverse(np.flatnonzero(ok))
        self._restricted = (ok.copy(), edges, rev)
        return rev

    def get(self, t: np.ndarray, hint=None) -> list:
        """The slot ``[mask, counts, subset, meets]`` of T, derived as cheaply as possible."""
        for i, slot in enumerate(self.slots):
            if slot[0] is t:
                self.slots.append(self.slots.pop(i))
                return slot
        t0 = time.perf_counter()
        cands: list[tuple] = []      # (cost, slot, plus, minus, may_update_in_place)
        if hint is not None:   # t = base ∪ cells (added) or t = base ∖ cells
            base, cells, added = hint
            base_slot = next((sl for sl in self.slots if sl[0] is base), None)
            if base_slot is not None:
                plus: np.ndarray | None = None
                minus: np.ndarray | None = None
                if added:
                    plus = cells & ~base
                    n = int(np.count_nonzero(plus))
                else:
                    minus = cells & base
                    n = int(np.count_nonzero(minus))
                cands.append((n, base_slot, plus, minus, True))
        if not cands and self.slots:
            for slot in self.slots:
                plus, minus = t & ~slot[0], slot[0] & ~t
                cands.append((int(np.count_nonzero(plus)) + int(np.count_nonzero(minus)),
                              slot, plus, minus, False))
        rev = None
        if cands:
            cost, best, plus, minus, in_place = min(cands, key=lambda c: c[0])
            if cost * self.n_edges / max(len(t), 1) < self.rel.n_pairs and (
                    self._rev is not None or self.unreversed_ns >= self.n_edges * NS_BUILD_EDGE):
                rev = self.reverse()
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
            self.unreversed_ns += count_ns(self.rel, self.rel.n_pairs, self.n_edges)
        slot = [t, counts, subset, meets]
        if len(self.slots) >= self.n_slots:
            self.slots.pop(0)
        self.slots.append(slot)
        self.stats["seconds"] += time.perf_counter() - t0
        return slot

    def at(self, t: np.ndarray, pairs: np.ndarray, hint=None) -> tuple:
        """``(counts, subset, meets)`` of T at the given pairs alone, the cheapest exact way:
        from T's slot, or — with the relation's reverse adjacency — a slot derived through it
        from a near one (:meth:`get`: a Kleene replay's Z grows by a level at a time); else,
        when counting only these pairs' successors costs under a quarter of recounting every
        pair, by that count (no slot kept: an operator asked about a few cells — the
        controller's replay asks ``Cpre_Fo(Z)`` within the few cells whose Fu is empty,
        SPEC §5 — needs no slot of all; the count is booked as work done for want of a
        reverse adjacency)."""
        slot = next((sl for sl in self.slots if sl[0] is t), None)
        if slot is None and self._rev is None:    # (with one, slots follow T incrementally)
            cost = count_ns(self.rel, len(pairs), self.n_edges)
            if 4 * cost < count_ns(self.rel, self.rel.n_pairs, self.n_edges):
                self.unreversed_ns += cost
                counts = self.rel.count_in(t, pairs)
                return counts, (counts == self.sizes[pairs]) & self.ok[pairs], counts > 0
        if slot is None:
            slot = self.get(t, hint)
        return slot[1][pairs], slot[2][pairs], slot[3][pairs]

    def _apply(self, counts, subset, meets, cells, rev, sign):
        hit = gather(rev, cells)
        total = len(hit)
        if total == 0:
            return
        self.stats["touched"] += total
        if total * 16 < len(counts):   # ~10 ns per scattered update vs ~6 dense passes
            (np.add if sign > 0 else np.subtract).at(counts, hit, ONE)
            subset[hit] = (counts[hit] == self.sizes[hit]) & self.ok[hit]
            meets[hit] = counts[hit] > 0
        else:   # a large delta: one pass over the pairs beats scattered updates
            delta = np.bincount(hit, minlength=len(counts)).astype(np.int32)
            (np.add if sign > 0 else np.subtract)(counts, delta, out=counts)
            np.equal(counts, self.sizes, out=subset)
            subset &= self.ok
            np.greater(counts, 0, out=meets)

