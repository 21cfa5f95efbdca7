"""Whole μ-loops of the BDD backend by frontiers (SPEC §4, ``SetAlgebra.lfp``;
docs/bdd-backend.md "Whole μ-loops").

A μ-step ``F(Z) = seed ∪ ⋃_i (w_i ∩ op_i(Z))`` (a :class:`~satsynth.synthesis.fixpoints.Step`)
is monotone, so the Kleene iterates satisfy ``F(Z_{n-1}) ⊆ Z_n`` and the next level is

    Z_{n+1} ∖ Z_n = ⋃_i (w_i ∩ (op_i(Z_n) ∖ op_i(Z_{n-1}))) ∖ Z_n,

which only the pairs whose successors meet the newest level ``D_n = Z_n ∖ Z_{n-1}`` can
change. Each term's relation is restricted once, per μ-loop, to the pairs that can fire — the
cell in ``w_i``, and for Apre/Upre the static half (``Fo ⊆ T`` / ``Fu ⊆ T``) — and each level
costs one relational product with ``D_n`` per term (a Cpre term, whose pairs fire when their
*last* successor enters, one more: the pairs meeting ``D_n`` are checked for ``F ⊆ Z_n``).
Levels, set and count are exactly the Kleene iteration's (tests/test_bdd.py).
"""
from __future__ import annotations

from typing import Any


class _Part:
    """One term of the step: ``subset`` (Cpre) or not (a Pre-type progress term), its relation
    restricted to the pairs that may fire, and its within (for the Cpre pairs without
    successors, which fire at Z = ∅)."""

    def __init__(self, subset: bool, rel: Any, within: Any):
        self.subset, self.rel, self.within = subset, rel, within


def _parts(alg, step) -> list[_Part]:
    """The step's terms with their relations restricted (module docstring)."""
    false = alg.mgr.false
    parts = []
    for term in step.terms:
        w = term.within
        if w == false:
            continue
        op = str(term.op)
        if op == "cpre":
            parts.append(_Part(True, alg.relation(term.rel) & w & alg.valid_u, w))
            continue
        if op == "pre":
            rel = alg.relation(term.rel) & w
        else:     # Apre: Fo ⊆ T, Fu meets Z;  Upre: Fu ⊆ T, Fo meets Z
            stay, progress = ("fo", "fu") if op == "apre" else ("fu", "fo")
            rel = alg.relation(progress) & alg.subset_part(stay, term.t) & w
        if rel != false:
            parts.append(_Part(False, rel, w))
    return parts


def frontier_lfp(alg, step) -> tuple[Any, int]:
    """μZ.F(Z) of ``step`` on the :class:`~satsynth.algebra.bdd.BddAlgebra` ``alg`` and the
    number of F-evaluations the Kleene iteration takes (the last one adds nothing)."""
    mgr = alg.mgr
    false = mgr.false
    parts = _parts(alg, step)
    new = step.seed & alg.full()
    for p in parts:
        if p.subset:       # F(x,u) = ∅ (no box, no sink): a subset of Z = ∅
            none = p.within & alg.valid_u & ~alg.bdd.exist(alg.next_vars, p.rel)
            new = new | alg.exists_u(none)
    z, n = false, 1
    while new != false:
        n += 1
        prev, z = z, z | new
        # any D* with D ⊆ D* ⊆ Z will do (every term is monotone): the smallest BDD agreeing
        # with D outside the previous iterate
        d = alg.primed(alg.simplify(new, ~prev))
        grow = false
        for p in parts:
            if not p.subset:
                grow = grow | mgr.and_exists(p.rel, d, alg.input_next_vars)
                continue
            cand = mgr.and_exists(p.rel, d, alg.next_vars) & ~z
            if cand != false:
                bad = mgr.and_exists(p.rel & cand, ~alg.primed(z), alg.next_vars)
                grow = grow | alg.exists_u(cand & ~bad)
        new = grow & ~z
    return z, n
