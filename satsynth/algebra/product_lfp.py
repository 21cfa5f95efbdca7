"""Whole μ-loops over product states on the explicit backend (SPEC §11 "Operators", the
``lfp`` of :class:`~.product.ProductAlgebra` over :class:`~.explicit.ExplicitAlgebra`): the
level-synchronous worklist of :mod:`.explicit_lfp` with the automaton's translation in between.

A product μ-step ``F(Z) = seed ∪ ⋃ W ∩ op(Z)`` (:class:`~satsynth.synthesis.fixpoints.Step` over
product sets) applies each base operator, per group g of automaton states, to a translation of
Z: ``A_g(Z) = {x' | (x', q') ∈ Z for every q' ∈ R(g, x')}`` for Cpre and Apre,
``E_g(Z) = {x' | (x', q') ∈ Z for some q' ∈ R(g, x')}`` for Upre. Both grow with Z, and a cell
enters ``A_g(Z)`` when the last of its resolution states enters Z (a counter per cell: the
number of distinct states in ``R(g, x')``), ``E_g(Z)`` when the first does. So level k of the
worklist is, exactly as in :class:`~.explicit_lfp.Worklist`, Kleene's ``Z_k ∖ Z_{k−1}``:

1. the product states that entered at level k update the translation counters; the cells that
   enter ``A_g`` / ``E_g`` now are the translated frontier;
2. each base term (one :class:`~.explicit_lfp.LfpTerm` per product term and group, its pairs
   those of the cells of the group's within that pass the static half) fires against it;
3. a fired cell x enters as ``(x, q)`` for each state q of the group whose within holds x.

The result and the number of F-evaluations are those of :func:`~satsynth.synthesis.fixpoints.mu`
(so are the sets, and the controller replayed from them). Pre-type product terms (``Pre_F``,
L̄'s ``pre_all``) are left to the Kleene loop (``None``).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .explicit_counts import STAY_PROGRESS, unique_sorted
from .explicit_lfp import LfpTerm

#: the translation each operator applies to Z (SPEC §11: A for W̲'s Cpre/Apre, E for Upre)
KIND = {"cpre": "all", "apre": "all", "upre": "some"}


class ProductWorklist:
    """The one-pass μ-loops of one product algebra over one explicit base (module doc)."""

    def __init__(self, product, base):
        self.product, self.base = product, base
        self.n_q, self.n = product.n_states, base.n_cells
        valid = np.asarray(base.full(), dtype=bool)
        # resolves[g][q'] = the cells x' with q' ∈ R(g, x'); distinct[g] = |R(g, x')|
        self.resolves: list[dict[int, np.ndarray]] = []
        self.distinct: list[np.ndarray] = []
        for succ, _ in product.groups:
            by_state: dict[int, np.ndarray] = {}
            for v, q2 in zip(product.occurring, succ):
                m = np.asarray(product.label_sets[v], dtype=bool) & valid
                by_state[int(q2)] = by_state[int(q2)] | m if int(q2) in by_state else m
            self.resolves.append(by_state)
            self.distinct.append(sum((m.astype(np.int16) for m in by_state.values()),
                                     np.zeros(self.n, dtype=np.int16)))
        self.stats = {"calls": 0, "levels": 0}

    def run(self, step) -> tuple[Any, int] | None:
        """μZ.F(Z) for a product step and the number of F-evaluations, or None (module doc)."""
        if any(t.op.value not in KIND for t in step.terms):
            return None
        prod, base, n_u = self.product, self.base, self.base.n_inputs
        groups = prod.groups
        bound = step.seed
        for term in step.terms:
            bound = prod.union(bound, term.within)
        parts = []   # (LfpTerm, group, kind, per state of the group: its within mask)
        for term in step.terms:
            op, kind = term.op.value, KIND[term.op.value]
            for g, (_, qs) in enumerate(groups):
                wq = [np.asarray(term.within[q], dtype=bool) for q in qs]
                w = np.logical_or.reduce(wq)
                if not w.any():
                    continue
                wp = np.repeat(w, n_u) if n_u > 1 else w
                if op == "cpre":
                    rel, c = "fo", base.pair_counts("fo")
                    ok = wp & c.ok
                    idx = np.flatnonzero(ok)   # F(p) ⊆ A_g(bound) ⊇ every A_g(Z_k)
                    inside = c.rel.count_in(prod.translate(bound, "all")[g], idx)
                    ok[idx[inside != c.sizes[idx]]] = False
                else:
                    stay, rel = STAY_PROGRESS[op]
                    ok = wp & base.subset_pairs(stay, prod.translate(term.t, kind)[g])
                if ok.any():
                    part = LfpTerm(base.pair_counts(rel), ok, op == "cpre", n_u, base.lfp_mode)
                    parts.append((part, g, kind, list(zip(qs, wq))))
        z, n = self._levels(step, parts)
        self.stats["calls"] += 1
        self.stats["levels"] += n
        return tuple(base.from_mask(z[q]) for q in range(self.n_q)), n

    def _levels(self, step, parts):
        """The worklist proper: (Z as a (|Q|, cells) mask, number of F-evaluations)."""
        n_q = self.n_q
        in_z = np.zeros((n_q, self.n), dtype=bool)
        kinds = {(g, kind) for _, g, kind, _ in parts}
        tin = {key: np.zeros(self.n, dtype=bool) for key in kinds}       # A_g(Z) / E_g(Z)
        need = {key: self.distinct[key[0]].copy() for key in kinds if key[1] == "all"}
        done = {}          # per group: the cells with every state of the group in Z
        entered = {}       # per group of several states: how many of them are in Z, per cell
        for g in {g for g, _ in kinds}:
            qs = self.product.groups[g][1]
            if len(qs) == 1:
                done[g] = in_z[qs[0]]   # a view, up to date as Z grows
            else:
                done[g] = np.zeros(self.n, dtype=bool)
                entered[g] = np.zeros(self.n, dtype=np.int16)
        cand: list[list[np.ndarray]] = [[np.flatnonzero(step.seed[q])] for q in range(n_q)]
        for part, _, _, states in parts:
            self._spread(part.first_level(), states, cand)
        frontier = [unique_sorted(np.concatenate(c)) for c in cand]
        n = 1
        while any(len(f) for f in frontier):
            for q in range(n_q):
                in_z[q, frontier[q]] = True
            for g, count in entered.items():
                qs = self.product.groups[g][1]
                for q in qs:
                    xs = frontier[q]
                    count[xs] += 1
                    done[g][xs[count[xs] == len(qs)]] = True
            n += 1
            moved = {key: self._translated(key, frontier, tin, need) for key in kinds}
            cand = [[] for _ in range(n_q)]
            for part, g, kind, states in parts:
                tf = moved[(g, kind)]
                if len(tf):
                    self._spread(part.fire(tf, tin[(g, kind)], done[g]), states, cand)
            frontier = []
            for q in range(n_q):
                c = np.concatenate(cand[q]) if cand[q] else np.zeros(0, dtype=np.int64)
                frontier.append(unique_sorted(c[~in_z[q, c]]))
        return in_z, n

    def _translated(self, key, frontier, tin, need) -> np.ndarray:
        """The cells entering ``A_g(Z)`` (kind "all") or ``E_g(Z)`` ("some") now that the
        product states ``frontier`` (per q) entered Z; marks them in ``tin[key]``."""
        g, kind = key
        got = []
        for q2, cells in self.resolves[g].items():
            xs = frontier[q2]
            xs = xs[cells[xs]]
            if not len(xs):
                continue
            if kind == "all":
                need[key][xs] -= 1
                got.append(xs[need[key][xs] == 0])
            else:
                got.append(xs[~tin[key][xs]])
        if not got:
            return np.zeros(0, dtype=np.int64)
        # one piece is a part of a frontier, sorted and without repeats already
        out = got[0] if len(got) == 1 else unique_sorted(np.concatenate(got))
        tin[key][out] = True
        return out

    @staticmethod
    def _spread(cells: np.ndarray, states, cand) -> None:
        """A fired cell x enters as (x, q) for each state q of the group whose within holds x."""
        if not len(cells):
            return
        for q, wq in states:
            cand[q].append(cells[wq[cells]])


__all__ = ["KIND", "ProductWorklist"]
