"""Whole μ-loops of the explicit backend in one pass (SPEC §4, ``SetAlgebra.lfp``): a
level-synchronous worklist whose levels are the Kleene iterates, so it returns the same set
and iteration count as the generic loop of :func:`satsynth.synthesis.fixpoints.mu`, at the
cost of the reverse edges of the cells that enter Z instead of a few passes over all cells per
iteration.

:class:`LfpTerm` is one term of the step (the pairs that may still fire, by push or pull);
:class:`Worklist` runs the levels, or — for a ν-loop's next μ-loop — tests at level j only the
cells the previous μ-loop had by level j.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .explicit_counts import (BUILD_AT_ONCE_NS, NS_BUILD_EDGE, NS_PUSH_EDGE, ONE, STAY_PROGRESS,
                              PairCounts, count_ns, gather, unique_sorted)


def escapes(a: np.ndarray, b: np.ndarray) -> bool:
    """a ⊄ b."""
    return a is not b and bool((a & ~b).any())


class LfpTerm:
    """One term of a μ-step inside :meth:`Worklist.run`: the pairs that may still fire.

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

    def __init__(self, counts: PairCounts, ok: np.ndarray, subset: bool, n_u: int,
                 mode: str = "auto"):
        self.c, self.ok, self.subset, self.n_u, self.mode = counts, ok, subset, n_u, mode
        self.can_push = None if mode != "pull" else False
        self.remaining: Any = counts.sizes.copy() if subset else None
        self.ok_initial = ok.copy()
        self.rev = None
        self.waiting = np.flatnonzero(ok)
        self.edges = int(counts.sizes[self.waiting].sum())    # of the pairs that may fire
        self.build_ns = self.edges * NS_BUILD_EDGE
        self.pull_ns = lambda k: count_ns(counts.rel, k, counts.n_edges)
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

    def fire(self, frontier: np.ndarray, in_z: np.ndarray, done: np.ndarray | None = None
             ) -> np.ndarray:
        """The cells of the pairs that fire now that ``frontier`` has entered Z (in ``in_z``).
        ``done``: the cells whose pairs need not fire any more (default ``in_z``; the product
        worklist's Z is a translation, not the set the fired cells enter)."""
        if self.can_push is None:
            self.can_push = self.c.can_reverse(self.edges)
            if self.can_push:
                self.rev = self.c.reverse_within(self.ok, self.mode == "push", self.edges)
        if self.mode == "auto" and self.can_push and self.prefer_pull(frontier):
            if self.rev is None:
                self.c.unreversed_ns += self.pull_ns(len(self.waiting))
            return self._pull(frontier, in_z, done)
        if not self.can_push:
            return self._pull(frontier, in_z, done)
        if self.rev is None:   # for the term's pairs as they were, so the next call reuses it
            self.rev = self.c.reverse_within(self.ok_initial, edges=self.edges)
            if self.rev is None:   # the ledger is spent (explicit_counts.ReverseLedger)
                self.can_push = False
                return self._pull(frontier, in_z, done)
        hit = gather(self.rev, frontier)
        self.stats["touched"] += len(hit)
        self.stats["push"] += 1
        hit = hit[self.ok[hit]]
        if self.subset:
            np.subtract.at(self.remaining, hit, ONE)
            hit = unique_sorted(hit[self.remaining[hit] == 0])
        self.ok[hit] = False
        return self._cells(hit)

    def prefer_pull(self, frontier) -> bool:
        """The cost model: pull the waiting pairs, or push the frontier's reverse edges?

        Without an adjacency yet, pull until the pulls of this relation have cost about what
        building it would (ski rental: never more than twice the better of the two choices
        made in hindsight), then build it if pushing is the cheaper way for this level. An
        adjacency that costs less than :data:`BUILD_AT_ONCE_NS` is built at once."""
        if self.rev is None and self.build_ns > BUILD_AT_ONCE_NS \
                and self.c.unreversed_ns < self.build_ns:
            return True      # (decided before the degrees are asked for: they cost a cover count)
        push_ns = int(self.c.degree()[frontier].sum()) * NS_PUSH_EDGE
        return self.pull_ns(len(self.waiting)) < push_ns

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

    def _pull(self, frontier, in_z, done=None):
        w = self.waiting
        w = w[self.ok[w] & ~(in_z if done is None else done)[self._cells(w)]]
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


class Worklist:
    """The one-pass μ-loops of one :class:`~satsynth.algebra.explicit.ExplicitAlgebra`: its
    per-pair counters by relation, ``subset(rel, t)`` (the pairs with F_rel(p) ⊆ t), and
    ``mode`` — "auto", or "push"/"pull"/"guided" to force one way wherever it applies (tests).
    Remembers the last loop's entry levels (:meth:`_bounding_levels`)."""

    def __init__(self, n_cells: int, n_inputs: int, counts: dict[str, PairCounts],
                 subset: Callable[[str, np.ndarray], np.ndarray], mode: str = "auto"):
        self.n_cells, self.n_inputs = n_cells, n_inputs
        self.counts, self.subset, self.mode = counts, subset, mode
        self.stats = {"levels": 0, "touched": 0, "push": 0, "pull": 0, "guided": 0}
        self.last: Any = None      # (step, entry levels, evaluations) of the last loop

    def run(self, step) -> tuple[np.ndarray, int] | None:
        """μZ.F(Z) for a :class:`~satsynth.synthesis.fixpoints.Step`, and the number of
        F-evaluations.

        A level-synchronous worklist whose level j is exactly Kleene's ``Z_j ∖ Z_{j-1}``
        (so the result and the count equal :func:`satsynth.synthesis.fixpoints.mu`'s). Per term, the
        pairs that may fire are fixed first (the cell in the term's ``within``; for Apre/Upre
        the "stay" half ``Fo ⊆ T`` / ``Fu ⊆ T``; for Cpre no sink and ``F(p) ⊆ bound``, with
        bound ⊇ every iterate). A Pre-type term (Pre_F, the progress half of Apre/Upre) fires
        a pair when a successor enters Z, a Cpre term when its last successor does (pairs with
        F(p) = ∅ at level 1). Each level finds its pairs the cheaper of two exact ways
        (:class:`LfpTerm`): *push* along the reverse edges of the cells that just entered, or
        *pull* — count, for the pairs still waiting, their successors in the new cells (Pre) or
        in Z (Cpre) with a summed-area table. Returns None (the caller iterates) for
        ``Pre_{Fo∖Fu}`` terms.
        """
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
                rel, c = term.rel, self.counts[term.rel]
                ok = wp & c.ok
                idx = np.flatnonzero(ok)     # F(p) ⊆ bound, counted for these pairs only
                ok[idx[c.rel.count_in(bound, idx) != c.sizes[idx]]] = False
            elif term.op == "pre":
                if term.rel not in self.counts:
                    return None
                rel, ok = term.rel, wp.copy()
            else:
                stay, rel = STAY_PROGRESS[term.op]
                ok = wp & self.subset(stay, term.t)
            if ok.any():
                parts.append(LfpTerm(self.counts[rel], ok, term.op == "cpre", n_u, self.mode))
        previous = self._bounding_levels(step)
        if previous is not None and self._prefer_guided(parts, previous):
            in_z, levels, n = self._guided(step, parts, previous)
        else:
            in_z, levels, n = self._levels(step, parts)
        self.last = (step, levels, n)
        self.stats["levels"] += n
        for part in parts:
            for k in ("touched", "push", "pull"):
                self.stats[k] += part.stats[k]
        return in_z, n

    def _levels(self, step, parts):
        """The worklist proper: (Z, entry level per cell, number of F-evaluations)."""
        in_z = np.zeros(self.n_cells, dtype=bool)
        levels = np.zeros(self.n_cells, dtype=np.int32)
        level = [np.flatnonzero(step.seed)] + [part.first_level() for part in parts]
        frontier = unique_sorted(np.concatenate(level))
        n = 1
        while len(frontier):
            in_z[frontier] = True
            levels[frontier] = n
            n += 1
            level = [part.fire(frontier, in_z) for part in parts]
            if not level:
                break
            cand = np.concatenate(level) if len(level) > 1 else level[0]
            frontier = unique_sorted(cand[~in_z[cand]])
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
        if self.last is None:
            return None
        old, levels, n = self.last
        if len(old.terms) != len(step.terms) or escapes(step.seed, old.seed):
            return None
        for a, b in zip(step.terms, old.terms):
            if a.op != b.op or a.rel != b.rel or escapes(a.within, b.within) or (
                    a.t is not None and escapes(a.t, b.t)):
                return None
        return levels, n

    def _prefer_guided(self, parts, previous) -> bool:
        if self.mode in ("push", "pull"):
            return False
        if self.mode == "guided":
            return True
        levels, n = previous
        pairs = int(np.count_nonzero(levels)) * self.n_inputs   # each tested about once
        guided_ns = push_ns = 0
        for p in parts:
            table = count_ns(p.c.rel, 0, p.c.n_edges)     # one summed-area table per level
            guided_ns += n * table + count_ns(p.c.rel, pairs, p.c.n_edges) - table
            push_ns += p.edges * NS_PUSH_EDGE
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
            new = unique_sorted(np.concatenate(fired))
            if not len(new):
                break
            in_z[new] = True
            levels[new] = j
            n += 1
            j += 1
        self.stats["guided"] += j
        return in_z, levels, n
