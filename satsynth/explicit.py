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


class _Counts:
    """count_T(F(p)) for every pair p, cached for the last few sets T."""

    def __init__(self, relation, n_slots=4, budget=REVERSE_BUDGET):
        self.rel = relation
        self.slots: list[list] = []   # [mask, counts], most recent last
        self.n_slots = n_slots
        self.budget = budget
        self._rev = None
        self._rev_ok = None
        self.n_edges = None
        self.stats = {"full": 0, "incremental": 0, "touched": 0, "seconds": 0.0}

    def _reverse(self):
        if self._rev_ok is None:
            self._rev_ok = self.n_edges <= self.budget
            if self._rev_ok:
                self._rev = self.rel.reverse()
        return self._rev if self._rev_ok else None

    def get(self, t: np.ndarray) -> np.ndarray:
        for i, slot in enumerate(self.slots):
            if slot[0] is t:
                self.slots.append(self.slots.pop(i))
                return slot[1]
        t0 = time.perf_counter()
        best, best_d = None, None
        for slot in self.slots:
            d = int(np.count_nonzero(slot[0] != t))
            if best_d is None or d < best_d:
                best, best_d = slot, d
        if self.n_edges is None:
            self.n_edges = self.rel.n_edges()
        avg_in = self.n_edges / max(len(t), 1)
        cheap = best is not None and best_d * avg_in < self.rel.n_pairs
        rev = self._reverse() if cheap else None
        if rev is not None:
            old, counts = best[0], best[1].copy()
            self._apply(counts, np.flatnonzero(t & ~old), rev, +1)
            self._apply(counts, np.flatnonzero(old & ~t), rev, -1)
            self.stats["incremental"] += 1
        else:
            counts = self.rel.count_in(t).astype(np.int32)
            self.stats["full"] += 1
        if len(self.slots) >= self.n_slots:
            self.slots.pop(0)
        self.slots.append([t, counts])
        self.stats["seconds"] += time.perf_counter() - t0
        return self.slots[-1][1]

    def _apply(self, counts, cells, rev, sign):
        if len(cells) == 0:
            return
        indptr, pairs = rev
        starts, stops = indptr[cells], indptr[cells + 1]
        lens = stops - starts
        total = int(lens.sum())
        if total == 0:
            return
        idx = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens) + np.arange(total)
        hit = pairs[idx]
        self.stats["touched"] += total
        if sign > 0:
            np.add.at(counts, hit, 1)
        else:
            np.subtract.at(counts, hit, 1)


class ExplicitAlgebra(SetAlgebraBase):
    """numpy masks; exact, incremental predecessor operators."""

    name = "explicit"

    def __init__(self, abstraction, reverse_budget: int = REVERSE_BUDGET):
        a = abstraction
        self.abstraction = a
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.valid = a.valid.copy()
        self._empty = np.zeros(a.n_cells, dtype=bool)
        self._counts = {"fo": _Counts(a.f_over, budget=reverse_budget),
                        "fu": _Counts(a.f_under, budget=reverse_budget)}
        self._sizes = {"fo": a.f_over.sizes(), "fu": a.f_under.sizes()}
        self._sink = {"fo": a.f_over.sink, "fu": a.f_under.sink}
        pair_valid = np.repeat(self.valid, self.n_inputs)
        self._sub_ok = {r: pair_valid & ~self._sink[r] for r in ("fo", "fu")}
        self._calls: dict[str, list] = {}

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

    def union(self, a, b):
        return a | b

    def intersection(self, a, b):
        return a & b

    def difference(self, a, b):
        return a & ~b

    def equal(self, a, b):
        return a is b or bool(np.array_equal(a, b))

    def count(self, a):
        return int(np.count_nonzero(a))

    # -- per-pair predicates ---------------------------------------------------------------
    def _subset(self, rel, t):
        """F(p) ⊆ T for every pair (no sink, every successor cell in T)."""
        return (self._counts[rel].get(t) == self._sizes[rel]) & self._sub_ok[rel]

    def _meets(self, rel, t):
        if rel == "fo-fu":
            return self._counts["fo"].get(t) > self._counts["fu"].get(t)
        return self._counts[rel].get(t) > 0

    def _reduce(self, op, pairs, u, within):
        t0 = time.perf_counter()
        grid = pairs.reshape(self.n_cells, self.n_inputs)
        out = grid[:, u] if u is not None else grid.any(axis=1)
        out = out & self.valid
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
