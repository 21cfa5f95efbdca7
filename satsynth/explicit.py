"""The explicit backend: sets are numpy boolean masks over cell ids (SPEC §4).

All four predecessor operators reduce to two per-pair questions about a set T:
``F(p) ⊆ T`` (Cpre, and the "stay" half of Apre/Upre) and ``F(p) ∩ T ≠ ∅`` (Pre, and the
"progress" half). Both follow from ``count_T(p)``, the number of successor cells of pair p in T.
:class:`_Counts` keeps that vector for a few recently used sets and updates it incrementally:
when T changes by Δ (a μ-loop adds a frontier, a ν-loop removes cells), only the pairs with a
successor in Δ are touched, through the reverse adjacency (a worklist in the style of SCOTS's
per-pair counters). Large changes, or relations too large for a reverse adjacency within the
memory budget, are recounted from scratch with a summed-area table in O(|pairs|·2^n).

Whole μ-loops are solved in one pass by :meth:`ExplicitAlgebra.lfp` (a level-synchronous
worklist, module :mod:`satsynth.fixpoints` hands it the step as data): its levels are the
Kleene iterates, so it returns the same set and iteration count as the generic loop, at the
cost of the reverse edges of the cells that enter Z instead of a few passes over all cells per
iteration.
"""
from __future__ import annotations

import os
import time

import numpy as np

from .algebra import SetAlgebraBase, register

#: the largest reverse adjacency (successor cells, int32 each) built by default
REVERSE_BUDGET = int(os.environ.get("SATSYNTH_REVERSE_BUDGET", 700_000_000))
#: np.int32(1), not 1: a Python int sends ``ufunc.at`` down a casting path 35× slower
_ONE = np.int32(1)


def _unique(a: np.ndarray) -> np.ndarray:
    """Sorted distinct values (by sorting: on these small int arrays 10× faster than the
    hash table ``np.unique`` uses in numpy ≥ 2.3)."""
    if len(a) < 2:
        return a
    a = np.sort(a)
    return a[np.concatenate(([True], a[1:] != a[:-1]))]


def _gather(rev, cells: np.ndarray) -> np.ndarray:
    """The pairs (int32) with a successor among ``cells``, one entry per (cell, pair) edge."""
    indptr, pairs = rev
    starts = indptr[cells]
    lens = indptr[cells + 1] - starts
    total = int(lens.sum())
    if total == 0:
        return pairs[:0]
    offs = np.repeat(starts - (np.cumsum(lens) - lens), lens) + np.arange(total)
    return pairs[offs]


class _Counts:
    """count_T(F(p)) for every pair p, and the two predicates derived from it, for recent T.

    A slot is ``[mask, counts, subset, meets]``: ``subset[p]`` is F(p) ⊆ T (no sink, every
    successor in T), ``meets[p]`` is F(p) ∩ T ≠ ∅. A new T is derived from the slot whose mask
    it is closest to — found through the provenance the algebra records for unions and
    differences (``hint``), else by comparing with every slot — by applying the cells added
    and removed; only the pairs with a successor among them are touched.
    """

    def __init__(self, relation, sizes, subset_ok, empty_ref, n_slots=4, budget=REVERSE_BUDGET):
        self.rel = relation
        self.empty_ref = empty_ref
        self.sizes = sizes.astype(np.int32)
        self.ok = subset_ok
        self.slots: list[list] = []
        self.n_slots = n_slots
        self.budget = budget
        self._rev = None
        self._rev_ok = None
        self._restricted = None      # (pair mask R, edges of R, reverse adjacency of F|R)
        self.n_edges = int(sizes.sum())
        self.stats = {"full": 0, "incremental": 0, "touched": 0, "seconds": 0.0}

    def reverse(self):
        """The reverse adjacency of the whole relation, or None if over the memory budget."""
        if self._rev_ok is None:
            self._rev_ok = self.n_edges <= self.budget
            if self._rev_ok:
                self._rev = self.rel.reverse()
        return self._rev if self._rev_ok else None

    def reverse_within(self, ok: np.ndarray):
        """A reverse adjacency that holds at least the edges of the pairs in ``ok``.

        The whole relation's when ``ok`` has ⅔ of its edges or more; else one restricted to a
        superset of ``ok``, kept while later calls ask for subsets of it (a ν-loop's pairs
        shrink) that still use half its edges.
        """
        edges = int(self.sizes[ok].sum())
        if edges * 3 >= self.n_edges * 2:
            return self.reverse()
        r = self._restricted
        if r is not None and edges * 2 >= r[1] and not (ok & ~r[0]).any():
            return r[2]
        if edges > self.budget:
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
        cands = []      # (cost, slot, plus, minus, may_update_in_place)
        if hint is not None:   # t = base ∪ cells (added) or t = base ∖ cells
            base, cells, added = hint
            base_slot = next((sl for sl in self.slots if sl[0] is base), None)
            if base_slot is not None:
                plus, minus = (cells & ~base, None) if added else (None, cells & base)
                n = int(np.count_nonzero(plus if added else minus))
                cands.append((n, base_slot, plus, minus, True))
        if not cands and self.slots:
            for slot in self.slots:
                plus, minus = t & ~slot[0], slot[0] & ~t
                cands.append((int(np.count_nonzero(plus)) + int(np.count_nonzero(minus)),
                              slot, plus, minus, False))
        rev = None
        if cands:
            cost, best, plus, minus, in_place = min(cands, key=lambda c: c[0])
            if cost * self.n_edges / max(len(t), 1) < self.rel.n_pairs:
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
        slot = [t, counts, subset, meets]
        if len(self.slots) >= self.n_slots:
            self.slots.pop(0)
        self.slots.append(slot)
        self.stats["seconds"] += time.perf_counter() - t0
        return slot

    def _apply(self, counts, subset, meets, cells, rev, sign):
        hit = _gather(rev, cells)
        total = len(hit)
        if total == 0:
            return
        self.stats["touched"] += total
        if total * 16 < len(counts):   # ~10 ns per scattered update vs ~6 dense passes
            (np.add if sign > 0 else np.subtract).at(counts, hit, _ONE)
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

    def __init__(self, abstraction, reverse_budget: int = REVERSE_BUDGET, worklist: bool = True):
        a = abstraction
        self.worklist = worklist   # False: μ-loops iterate through the generic Kleene loop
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
        self._lfp_stats = {"levels": 0, "touched": 0}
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

    # -- least fixed points in one pass ---------------------------------------------------
    def lfp(self, step):
        """μZ.F(Z) for a :class:`~satsynth.fixpoints.Step`, and the number of F-evaluations.

        A level-synchronous worklist whose level j is exactly Kleene's ``Z_j ∖ Z_{j-1}``
        (so the result and the count equal :func:`satsynth.fixpoints.mu`'s). Per term, the
        pairs that may fire are fixed first (the cell in the term's ``within``; for Apre/Upre
        the "stay" half ``Fo ⊆ T`` / ``Fu ⊆ T``; for Cpre no sink and ``F(p) ⊆ bound``, with
        bound ⊇ every iterate). When the cells of a level enter Z, the reverse edges of F hit
        their pairs: a Pre-type term (Pre_F, the progress half of Apre/Upre) fires at its first
        hit, a Cpre term counts its successors outside Z down and fires at zero (pairs with
        F(p) = ∅ fire at level 1). Each reverse edge is looked at once per call. Returns None
        (the caller iterates) for ``Pre_{Fo∖Fu}`` terms or relations over the memory budget.
        """
        if not self.worklist:
            return None
        t0 = time.perf_counter()
        n_u = self.n_inputs
        bound = step.seed
        for term in step.terms:
            bound = bound | term.within
        parts = []   # (reverse adjacency, ok pairs, remaining counts or None)
        for term in step.terms:
            if not term.within.any():
                continue
            wp = np.repeat(term.within, n_u) if n_u > 1 else term.within
            if term.op == "cpre":
                rel = term.rel
                ok = wp & self._subset(rel, bound)
            elif term.op == "pre":
                if term.rel not in self._counts:
                    return None
                rel, ok = term.rel, wp.copy()
            else:
                rel = "fu" if term.op == "apre" else "fo"
                ok = wp & self._subset("fo" if term.op == "apre" else "fu", term.t)
            if not ok.any():
                continue
            rev = self._counts[rel].reverse_within(ok)
            if rev is None:
                return None
            remaining = self._counts[rel].sizes.copy() if term.op == "cpre" else None
            parts.append((rev, ok, remaining))
        in_z = np.zeros(self.n_cells, dtype=bool)
        level = [np.flatnonzero(step.seed)]
        for _, ok, remaining in parts:
            if remaining is not None:
                level.append(np.flatnonzero(ok & (remaining == 0)) // n_u)
        frontier = _unique(np.concatenate(level)) if len(level) > 1 else level[0]
        n, touched = 1, 0
        while len(frontier):
            in_z[frontier] = True
            n += 1
            level = []
            for rev, ok, remaining in parts:
                hit = _gather(rev, frontier)
                touched += len(hit)
                hit = hit[ok[hit]]
                if remaining is None:
                    ok[hit] = False          # a Pre-type pair fires once
                else:
                    np.subtract.at(remaining, hit, _ONE)
                    hit = hit[remaining[hit] == 0]
                level.append(hit // n_u if n_u > 1 else hit)
            if not level:
                break
            cand = np.concatenate(level) if len(level) > 1 else level[0]
            frontier = _unique(cand[~in_z[cand]])
        rec = self._calls.setdefault("lfp", [0, 0.0])
        rec[0] += 1
        rec[1] += time.perf_counter() - t0
        self._lfp_stats["levels"] += n
        self._lfp_stats["touched"] += touched
        return in_z, n

    def stats(self):
        return {"counts": {r: dict(c.stats, reverse_edges=c.n_edges)
                           for r, c in self._counts.items()},
                "lfp": dict(self._lfp_stats, calls=self._calls.get("lfp", [0, 0.0])[0],
                            seconds=round(self._calls.get("lfp", [0, 0.0])[1], 4)),
                "operator_calls": {k: v[0] for k, v in self._calls.items() if k != "lfp"}}


@register("explicit")
def _factory(abstraction, **options):
    return ExplicitAlgebra(abstraction, **options)
