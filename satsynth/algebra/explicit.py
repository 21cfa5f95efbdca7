"""The explicit backend: sets are numpy boolean masks over cell ids (SPEC §4).

All four predecessor operators reduce to two per-pair questions about a set T:
``F(p) ⊆ T`` (Cpre, and the "stay" half of Apre/Upre) and ``F(p) ∩ T ≠ ∅`` (Pre, and the
"progress" half). Both follow from ``count_T(p)``, the number of successor cells of pair p in T.
:class:`_Counts` keeps that vector for a few recently used sets and updates it incrementally:
when T changes by Δ (a μ-loop adds a frontier, a ν-loop removes cells), only the pairs with a
successor in Δ are touched, through the reverse adjacency (a worklist in the style of SCOTS's
per-pair counters). Large changes, relations too large for a reverse adjacency within the
memory budget, and relations whose adjacency has not yet paid for itself (see :class:`_Term`)
are recounted from scratch with a summed-area table in O(|pairs|·2^n).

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

from .protocol import SetAlgebraBase, register
from ..errors import SpecError
from ..abstraction.relation import BoxRelation

#: the largest reverse adjacency (successor cells, int32 each) built by default
REVERSE_BUDGET = int(os.environ.get("SATSYNTH_REVERSE_BUDGET", 700_000_000))
#: np.int32(1), not 1: a Python int sends ``ufunc.at`` down a casting path 35× slower
_ONE = np.int32(1)
#: Apre(T,S): Fo ⊆ T ∧ Fu ∩ S ≠ ∅; Upre(T,S): Fu ⊆ T ∧ Fo ∩ S ≠ ∅ (SPEC §4) — (stay, progress)
_STAY_PROGRESS = {"apre": ("fo", "fu"), "upre": ("fu", "fo")}


def _escapes(a: np.ndarray, b: np.ndarray) -> bool:
    """a ⊄ b."""
    return a is not b and bool((a & ~b).any())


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


#: rough costs (ns) behind the push/pull choices (:class:`_Term`, :meth:`_Counts.get`);
#: only speed depends on them
_NS_PUSH_EDGE, _NS_BUILD_EDGE, _NS_PULL_CORNER, _NS_TABLE_CELL = 15, 100, 9, 5
#: an adjacency cheaper than this (ns) to build is built without waiting for pulls to pay
_BUILD_AT_ONCE_NS = 250_000_000


def _count_ns(rel, n_pairs: int, n_edges: int) -> int:
    """Estimated cost of ``rel.count_in(mask, pairs)`` for n_pairs pairs (n_edges in rel)."""
    if isinstance(rel, BoxRelation):     # a summed-area table, 2^n corners per pair
        table = rel.n_cells * 2 ** sum(rel.grid.periodic)
        return n_pairs * _NS_PULL_CORNER * 2 ** rel.grid.dim + table * _NS_TABLE_CELL
    return n_edges * _NS_TABLE_CELL   # a pass over every successor list


class _Counts:
    """count_T(F(p)) for every pair p, and the two predicates derived from it, for recent T.

    A slot is ``[mask, counts, subset, meets]``: ``subset[p]`` is F(p) ⊆ T (no sink, every
    successor in T), ``meets[p]`` is F(p) ∩ T ≠ ∅. A new T is derived from the slot whose mask
    it is closest to — found through the provenance the algebra records for unions and
    differences (``hint``), else by comparing with every slot — by applying the cells added
    and removed; only the pairs with a successor among them are touched.
    """

    def __init__(self, relation, sizes, subset_ok, n_slots=4, budget=REVERSE_BUDGET):
        self.rel = relation
        if relation.n_pairs >= 2 ** 31 or relation.n_cells >= 2 ** 31:
            raise SpecError("--eta", f"{relation.n_pairs} cell-input pairs: the explicit backend "
                            "holds pair and cell ids in 32 bits", "use a coarser grid")
        self.sizes = sizes.astype(np.int32)
        self.ok = subset_ok
        self.slots: list[list] = []
        self.n_slots = n_slots
        self.budget = budget
        self._rev = None
        self._rev_ok = None
        self._restricted = None      # (pair mask R, edges of R, reverse adjacency of F|R)
        self._degree = None
        #: estimated cost of the work done for want of a reverse adjacency (pulls, recounts):
        #: it is built once that reaches what building costs (ski rental, see _Term)
        self.unreversed_ns = 0
        self.n_edges = int(sizes.sum())
        self.stats = {"full": 0, "incremental": 0, "touched": 0, "seconds": 0.0}

    def reverse(self):
        """The reverse adjacency of the whole relation, or None if over the memory budget."""
        if self._rev_ok is None:
            self._rev_ok = self.n_edges <= self.budget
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
        return bool(self._rev_ok) or edges <= self.budget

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
            if cost * self.n_edges / max(len(t), 1) < self.rel.n_pairs and (
                    self._rev is not None or self.unreversed_ns >= self.n_edges * _NS_BUILD_EDGE):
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
            self.unreversed_ns += _count_ns(self.rel, self.rel.n_pairs, self.n_edges)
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


class _Term:
    """One term of a μ-step inside :meth:`ExplicitAlgebra.lfp`: the pairs that may still fire.

    ``ok[p]``: p may fire and has not (its cell in the term's within, the static half holds).
    A Pre-type term fires p when F(p) meets the newest level; a Cpre term (``subset``) when
    F(p) ⊆ Z. *Push*: the reverse edges of the newest level hit their pairs (a Cpre pair
    counts its successors outside Z down, ``remaining``). *Pull*: the waiting pairs count
    their successors in the newest level / in Z in a summed-area table — no reverse
    adjacency needed, so a relation too large for one, or whose adjacency would cost more to
    build than the pulls, is never expanded. A pull recounts the waiting Cpre pairs' counters
    exactly, so push and pull levels mix freely (pairs whose cell is already in Z may keep
    stale counters: whatever they fire is dropped, the cell being in Z).
    """

    def __init__(self, counts: "_Counts", ok: np.ndarray, subset: bool, n_u: int,
                 mode: str = "auto"):
        self.c, self.ok, self.subset, self.n_u, self.mode = counts, ok, subset, n_u, mode
        self.can_push = None if mode != "pull" else False
        self.remaining = counts.sizes.copy() if subset else None
        self.ok_initial = ok.copy()
        self.rev = None
        self.waiting = np.flatnonzero(ok)
        self.edges = int(counts.sizes[self.waiting].sum())    # of the pairs that may fire
        self.build_ns = self.edges * _NS_BUILD_EDGE
        self.pull_ns = lambda k: _count_ns(counts.rel, k, counts.n_edges)
        self.stats = {"touched": 0, "push": 0, "pull": 0}

    def _cells(self, pairs):
        return pairs // self.n_u if self.n_u > 1 else pairs

    def first_level(self) -> np.ndarray:
        """Cells of Cpre pairs with F(p) = ∅ (they fire at Z = ∅)."""
        if not self.subset:
            return self.waiting[:0]
        fired = self.waiting[self.remaining[self.waiting] == 0]
        self.ok[fired] = False
        return self._cells(fired)

    def fire(self, frontier: np.ndarray, in_z: np.ndarray) -> np.ndarray:
        """The cells of the pairs that fire now that ``frontier`` has entered Z (in ``in_z``)."""
        if self.can_push is None:
            self.can_push = self.c.can_reverse(self.edges)
            if self.can_push:
                self.rev = self.c.reverse_within(self.ok, self.mode == "push", self.edges)
        if self.mode == "auto" and self.can_push and self.prefer_pull(frontier):
            if self.rev is None:
                self.c.unreversed_ns += self.pull_ns(len(self.waiting))
            return self._pull(frontier, in_z)
        if not self.can_push:
            return self._pull(frontier, in_z)
        if self.rev is None:   # for the term's pairs as they were, so the next call reuses it
            self.rev = self.c.reverse_within(self.ok_initial, edges=self.edges)
        hit = _gather(self.rev, frontier)
        self.stats["touched"] += len(hit)
        self.stats["push"] += 1
        hit = hit[self.ok[hit]]
        if self.subset:
            np.subtract.at(self.remaining, hit, _ONE)
            hit = _unique(hit[self.remaining[hit] == 0])
        self.ok[hit] = False
        return self._cells(hit)

    def prefer_pull(self, frontier) -> bool:
        """The cost model: pull the waiting pairs, or push the frontier's reverse edges?

        Without an adjacency yet, pull until the pulls of this relation have cost about what
        building it would (ski rental: never more than twice the better of the two choices
        made in hindsight), then build it if pushing is the cheaper way for this level. An
        adjacency that costs less than :data:`_BUILD_AT_ONCE_NS` is built at once."""
        pull_ns = self.pull_ns(len(self.waiting))
        push_ns = int(self.c.degree()[frontier].sum()) * _NS_PUSH_EDGE
        if self.rev is None and self.build_ns > _BUILD_AT_ONCE_NS \
                and self.c.unreversed_ns < self.build_ns:
            return True
        return pull_ns < push_ns

    def guided(self, cells, in_z) -> np.ndarray:
        """Of ``cells`` (not in Z), those with a pair of this term that fires against Z."""
        pairs = (cells[:, None] * self.n_u + np.arange(self.n_u)).reshape(-1) \
            if self.n_u > 1 else cells
        pairs = pairs[self.ok[pairs]]
        if not len(pairs):
            return pairs
        return self._cells(self._fire_against(in_z, pairs))

    def _fire_against(self, mask, pairs):
        """Of ``pairs``, those with F(p) ⊆ mask (Cpre; their counters are made exact again,
        for a later push) or F(p) ∩ mask ≠ ∅ (Pre-type), by summed-area counts."""
        inside = self.c.rel.count_in(mask, pairs)
        if self.subset:
            self.remaining[pairs] = self.c.sizes[pairs] - inside
            return pairs[self.remaining[pairs] == 0]
        return pairs[inside > 0]

    def _pull(self, frontier, in_z):
        w = self.waiting
        w = w[self.ok[w] & ~in_z[self._cells(w)]]
        self.waiting = w
        self.stats["pull"] += 1
        self.stats["touched"] += len(w)
        if len(w) == 0:
            return w
        if self.subset:
            fired = self._fire_against(in_z, w)
        else:     # a waiting pair met no earlier level, so meeting Z is meeting the newest
            new = np.zeros(len(in_z), dtype=bool)
            new[frontier] = True
            fired = self._fire_against(new, w)
        self.ok[fired] = False
        return self._cells(fired)


class ExplicitAlgebra(SetAlgebraBase):
    """numpy masks; exact, incremental predecessor operators."""

    name = "explicit"

    def __init__(self, abstraction, reverse_budget: int = REVERSE_BUDGET, worklist: bool = True,
                 lfp_mode: str = "auto"):
        a = abstraction
        self.worklist = worklist   # False: μ-loops iterate through the generic Kleene loop
        assert lfp_mode in ("auto", "push", "pull", "guided"), lfp_mode
        self.lfp_mode = lfp_mode   # push/pull/guided: force one way wherever it applies (tests)
        self.abstraction = a
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.valid = a.valid.copy()
        self._empty = np.zeros(a.n_cells, dtype=bool)
        pair_valid = np.repeat(self.valid, self.n_inputs)
        self._counts = {}
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            self._counts[r] = _Counts(rel, rel.sizes(), pair_valid & ~rel.sink,
                                      budget=reverse_budget)
        self._calls: dict[str, list] = {}
        self._lfp_stats = {"levels": 0, "touched": 0, "push": 0, "pull": 0, "guided": 0}
        self._last_lfp = None      # (step, entry levels, evaluations) of the last lfp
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
        stay, progress = _STAY_PROGRESS["apre"]
        return self._reduce("apre", self._subset(stay, t) & self._meets(progress, s), u, within)

    def upre(self, t, s, u=None, within=None):
        stay, progress = _STAY_PROGRESS["upre"]
        return self._reduce("upre", self._subset(stay, t) & self._meets(progress, s), u, within)

    # -- least fixed points in one pass ---------------------------------------------------
    def lfp(self, step):
        """μZ.F(Z) for a :class:`~satsynth.fixpoints.Step`, and the number of F-evaluations.

        A level-synchronous worklist whose level j is exactly Kleene's ``Z_j ∖ Z_{j-1}``
        (so the result and the count equal :func:`satsynth.fixpoints.mu`'s). Per term, the
        pairs that may fire are fixed first (the cell in the term's ``within``; for Apre/Upre
        the "stay" half ``Fo ⊆ T`` / ``Fu ⊆ T``; for Cpre no sink and ``F(p) ⊆ bound``, with
        bound ⊇ every iterate). A Pre-type term (Pre_F, the progress half of Apre/Upre) fires
        a pair when a successor enters Z, a Cpre term when its last successor does (pairs with
        F(p) = ∅ at level 1). Each level finds its pairs the cheaper of two exact ways
        (:class:`_Term`): *push* along the reverse edges of the cells that just entered, or
        *pull* — count, for the pairs still waiting, their successors in the new cells (Pre) or
        in Z (Cpre) with a summed-area table. Returns None (the caller iterates) for
        ``Pre_{Fo∖Fu}`` terms.
        """
        if not self.worklist:
            return None
        t0 = time.perf_counter()
        n_u = self.n_inputs
        bound = step.seed
        for term in step.terms:
            bound = bound | term.within
        parts = []
        for term in step.terms:
            if not term.within.any():
                continue
            wp = np.repeat(term.within, n_u) if n_u > 1 else term.within
            if term.op == "cpre":
                rel, c = term.rel, self._counts[term.rel]
                ok = wp & c.ok
                idx = np.flatnonzero(ok)     # F(p) ⊆ bound, counted for these pairs only
                ok[idx[c.rel.count_in(bound, idx) != c.sizes[idx]]] = False
            elif term.op == "pre":
                if term.rel not in self._counts:
                    return None
                rel, ok = term.rel, wp.copy()
            else:
                stay, rel = _STAY_PROGRESS[term.op]
                ok = wp & self._subset(stay, term.t)
            if ok.any():
                parts.append(_Term(self._counts[rel], ok, term.op == "cpre", n_u, self.lfp_mode))
        previous = self._bounding_levels(step)
        if previous is not None and self._prefer_guided(parts, previous):
            in_z, levels, n = self._guided(step, parts, previous)
        else:
            in_z, levels, n = self._levels(step, parts)
        self._last_lfp = (step, levels, n)
        rec = self._calls.setdefault("lfp", [0, 0.0])
        rec[0] += 1
        rec[1] += time.perf_counter() - t0
        self._lfp_stats["levels"] += n
        for part in parts:
            for k in ("touched", "push", "pull"):
                self._lfp_stats[k] += part.stats[k]
        return in_z, n

    def _levels(self, step, parts):
        """The worklist proper: (Z, entry level per cell, number of F-evaluations)."""
        in_z = np.zeros(self.n_cells, dtype=bool)
        levels = np.zeros(self.n_cells, dtype=np.int32)
        level = [np.flatnonzero(step.seed)] + [part.first_level() for part in parts]
        frontier = _unique(np.concatenate(level))
        n = 1
        while len(frontier):
            in_z[frontier] = True
            levels[frontier] = n
            n += 1
            level = [part.fire(frontier, in_z) for part in parts]
            if not level:
                break
            cand = np.concatenate(level) if len(level) > 1 else level[0]
            frontier = _unique(cand[~in_z[cand]])
        return in_z, levels, n

    # -- a ν-loop's next μ-loop, guided by the previous one's levels ---------------------------
    def _bounding_levels(self, step):
        """The entry levels of the previous lfp if its step F bounds this one, F'(Z) ⊆ F(Z)
        for every Z — same terms, each seed, within and fixed argument T a subset of the
        previous one's (every operator is monotone in them) — else None.

        Then the Kleene iterates satisfy Z'_j ⊆ Z_j (induction: Z'_j = F'(Z'_{j-1}) ⊆
        F(Z_{j-1})), so a cell can enter Z' at level j only if it had entered Z by level j.
        That is the situation of every ν-loop: Y shrinks, and so does everything built from it.
        """
        if self._last_lfp is None:
            return None
        old, levels, n = self._last_lfp
        if len(old.terms) != len(step.terms) or _escapes(step.seed, old.seed):
            return None
        for a, b in zip(step.terms, old.terms):
            if a.op != b.op or a.rel != b.rel or _escapes(a.within, b.within) or (
                    a.t is not None and _escapes(a.t, b.t)):
                return None
        return levels, n

    def _prefer_guided(self, parts, previous) -> bool:
        if self.lfp_mode in ("push", "pull"):
            return False
        if self.lfp_mode == "guided":
            return True
        levels, n = previous
        pairs = int(np.count_nonzero(levels)) * self.n_inputs   # each tested about once
        guided_ns = push_ns = 0
        for p in parts:
            table = _count_ns(p.c.rel, 0, p.c.n_edges)     # one summed-area table per level
            guided_ns += n * table + _count_ns(p.c.rel, pairs, p.c.n_edges) - table
            push_ns += p.edges * _NS_PUSH_EDGE
        return guided_ns < push_ns

    def _guided(self, step, parts, previous):
        """Kleene's levels again, testing at level j only the cells the previous μ-loop had
        by level j (and that are not in Z yet), by pull (summed-area counts against Z)."""
        old_levels, _ = previous
        order = np.argsort(old_levels, kind="stable")
        sorted_levels = old_levels[order]
        in_z = np.zeros(self.n_cells, dtype=bool)
        levels = np.zeros(self.n_cells, dtype=np.int32)
        pending = order[:0]
        n = j = 1
        while True:
            bucket = order[np.searchsorted(sorted_levels, j, "left"):
                           np.searchsorted(sorted_levels, j, "right")]
            pending = np.concatenate((pending, bucket))
            pending = pending[~in_z[pending]]
            if not len(pending):
                break
            fired = [pending[step.seed[pending]]] + [p.guided(pending, in_z) for p in parts]
            new = _unique(np.concatenate(fired))
            if not len(new):
                break
            in_z[new] = True
            levels[new] = j
            n += 1
            j += 1
        self._lfp_stats["guided"] += j
        return in_z, levels, n

    def stats(self):
        return {"counts": {r: dict(c.stats, reverse_edges=c.n_edges)
                           for r, c in self._counts.items()},
                "lfp": dict(self._lfp_stats, calls=self._calls.get("lfp", [0, 0.0])[0],
                            seconds=round(self._calls.get("lfp", [0, 0.0])[1], 4)),
                "operator_calls": {k: v[0] for k, v in self._calls.items() if k != "lfp"}}


@register("explicit")
def _factory(abstraction, **options):
    return ExplicitAlgebra(abstraction, **options)
