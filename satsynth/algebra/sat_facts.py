"""Exact facts about the SAT backend's sets, recorded as the sets are built (docs/sat-backend.md
"Semi-naive μ-steps").

A set literal ``a`` denotes ``valid(x) ∧ a`` (:mod:`satsynth.algebra.sat`), so ``¬a`` is the
complement of ``a`` and ``¬a ⊆ ¬b`` iff ``b ⊆ a``. :class:`SetFacts` keeps ``sup[r]``
(literals known to contain r; :meth:`SetFacts.contains` is the shortcut of every intersection
and union) and ``meet_of[r] = (a, b)`` (r = a ∩ b, a difference a ∖ b recorded as a ∩ ¬b; the
other way round ``meet``, which the cut of a μ-loop's within looks up:
``SatAlgebra._compact_meet``), reads ``grown[r] = (a, b)`` (r = a ∪ b) too, and answers some
subset and disjointness questions from them alone. Every answer True is a consequence of
those equations (each rule below is one line of set algebra); False means "not shown", and the
caller then asks the SAT solver. The μ-loop's semi-naive preconditions (``W ⊆ W₀`` and
``W ∩ R₀ = ∅``, :meth:`SatAlgebra._increment <satsynth.algebra.sat.SatAlgebra._increment>`)
follow from the loop's own construction (Z grows, W = T ∩ ¬Z, R₀ ⊆ Z), and are shown here
without a SAT call.
"""
from __future__ import annotations

from .aig import FALSE, TRUE, neg

#: how deep the rules below recurse (a question not settled by then is "not shown")
DEPTH = 6


class SetFacts:
    """Subset and disjointness of set literals from the records of their construction (module
    docstring). ``sup`` and ``grown`` are the backend's own dicts, shared, not copied."""

    def __init__(self, sup: dict[int, frozenset], grown: dict[int, tuple[int, int]]):
        self.sup, self.grown = sup, grown
        self.meet_of: dict[int, tuple[int, int]] = {}
        #: the other way round: ``meet[(a, b)] = r`` (a ≤ b) for the recorded ``r = a ∩ b``
        self.meet: dict[tuple[int, int], int] = {}
        self._shown: set[tuple[int, int]] = set()      # pairs (s, t) with s ⊆ t shown

    def note_meet(self, r: int, a: int, b: int) -> None:
        """Record ``r = a ∩ b`` (the first record of a literal is kept: all are true)."""
        if r not in (TRUE, FALSE, a, b):
            self.meet_of.setdefault(r, (a, b))
            self.meet.setdefault((min(a, b), max(a, b)), r)

    def meet_result(self, a: int, b: int) -> int | None:
        """The recorded ``r = a ∩ b`` (either order), or None."""
        return self.meet.get((min(a, b), max(a, b)))

    def contains(self, big: int, small: int) -> bool:
        """Is ``small ⊆ big`` by ``sup`` alone (the shortcut of every intersection and union)?"""
        return big == TRUE or big == small or big in self.sup.get(small, ())

    def note_sup(self, r: int, *sups: int) -> None:
        """Record ``r ⊆ a`` for each of ``sups`` (and what contains them); at most 64 literals
        are kept per set (it is only a shortcut)."""
        if r in (TRUE, FALSE):
            return
        acc = set(self.sup.get(r, ()))
        for a in sups:
            if a not in (TRUE, r):
                acc.add(a)
                acc |= self.sup.get(a, frozenset())
        acc.discard(r)
        if len(acc) > 64:
            acc = set(list(acc)[-64:])
        self.sup[r] = frozenset(acc)

    def _recorded(self, a: int) -> bool:
        return a in self.grown or a in self.meet_of

    def subset(self, s: int, t: int, depth: int = DEPTH) -> bool:
        """Is ``s ⊆ t`` shown by the records? Rules: ``s ⊆ s``, ``∅ ⊆ t ⊆ full``; ``t ∈
        sup[s]``; ``s ⊆ a ∩ b`` if ``s ⊆ a`` and ``s ⊆ b``; ``a ∩ b ⊆ t`` if ``a ⊆ t`` or
        ``b ⊆ t``; ``s ⊆ a ∪ b`` if ``s ⊆ a`` or ``s ⊆ b``; ``s ⊆ t`` if ``¬t ⊆ ¬s`` (tried
        when ``¬s`` or ``¬t`` is recorded). Answers True are remembered (records only grow)."""
        if s == t or s == FALSE or t == TRUE or t in self.sup.get(s, ()) or (s, t) in self._shown:
            return True
        if depth == 0:
            return False
        d = depth - 1
        mt, ms, gt = self.meet_of.get(t), self.meet_of.get(s), self.grown.get(t)
        ok = ((mt is not None and self.subset(s, mt[0], d) and self.subset(s, mt[1], d))
              or (ms is not None and (self.subset(ms[0], t, d) or self.subset(ms[1], t, d)))
              or (gt is not None and (self.subset(s, gt[0], d) or self.subset(s, gt[1], d)))
              or ((self._recorded(neg(s)) or self._recorded(neg(t)))
                  and self.subset(neg(t), neg(s), d)))
        if ok:
            self._shown.add((s, t))
        return ok

    def disjoint(self, s: int, t: int, depth: int = DEPTH) -> bool:
        """Is ``s ∩ t = ∅`` shown by the records? Rules (either way round): ``∅`` meets
        nothing, nor its complement; ``x`` and ``y`` are disjoint if ``y ⊆ ¬x`` (tried when ``¬x`` is recorded);
        ``a ∩ b`` and ``y`` are disjoint if ``a`` or ``b`` is disjoint from ``y``."""
        if s == FALSE or t == FALSE or s == neg(t):
            return True
        if depth == 0:
            return False
        d = depth - 1
        for x, y in ((s, t), (t, s)):
            if self._recorded(neg(x)) and self.subset(y, neg(x), d):
                return True
            mx = self.meet_of.get(x)
            if mx is not None and (self.disjoint(mx[0], y, d) or self.disjoint(mx[1], y, d)):
                return True
        return False
