"""The explicit backend (``--backend explicit``): sets are numpy boolean masks over cell ids
(SPEC §4).

All four predecessor operators reduce to two per-pair questions about a set T:
``F(p) ⊆ T`` (Cpre, and the "stay" half of Apre/Upre) and ``F(p) ∩ T ≠ ∅`` (Pre, and the
"progress" half). Both follow from ``count_T(p)``, the number of successor cells of pair p in T,
which :class:`~satsynth.algebra.explicit_counts.PairCounts` keeps for a few recently used sets
and updates incrementally: when T changes by Δ (a μ-loop adds a frontier, a ν-loop removes
cells), only the pairs with a successor in Δ are touched, through the reverse adjacency. Large
changes, relations too large for a reverse adjacency within the memory budget, and relations
whose adjacency has not yet paid for itself are recounted from scratch with a summed-area table
in O(|pairs|·2^n) — or, for an operator asked about a few cells (its ``within``) while no slot
holds T and no reverse adjacency exists, for just those cells' pairs
(:meth:`~satsynth.algebra.explicit_counts.PairCounts.at`, no slot kept).

Whole μ-loops are solved in one pass by :meth:`ExplicitAlgebra.lfp`
(:class:`~satsynth.algebra.explicit_lfp.Worklist`; :mod:`satsynth.synthesis.fixpoints` hands it
the step as data).
"""
from __future__ import annotations

import weakref

import numpy as np

from ..errors import SpecError
from .explicit_counts import REVERSE_BUDGET, STAY_PROGRESS, PairCounts, ledger_for
from .explicit_lfp import Worklist
from .product_lfp import ProductWorklist
from .protocol import OperatorTimes, SetAlgebraBase, register

#: the one-pass μ-loop modes (``lfp_mode``): "auto" chooses per level by a cost model
LFP_MODES = ("auto", "push", "pull", "guided")


class ExplicitAlgebra(SetAlgebraBase):
    """The set algebra of SPEC §4 on numpy masks; exact, incremental predecessor operators.

    ``reverse_budget``: the largest reverse adjacency built (successor cells); ``worklist``:
    solve μ-loops in one pass (:meth:`lfp`), else by the generic Kleene loop; ``lfp_mode``:
    one of :data:`LFP_MODES`."""

    name = "explicit"

    def __init__(self, abstraction, reverse_budget: int = REVERSE_BUDGET, worklist: bool = True,
                 lfp_mode: str = "auto"):
        a = abstraction
        self.worklist = worklist   # False: μ-loops iterate through the generic Kleene loop
        if lfp_mode not in LFP_MODES:
            raise SpecError("lfp_mode", f"unknown mode {lfp_mode!r}", f"choose one of {LFP_MODES}")
        self.lfp_mode = lfp_mode   # push/pull/guided: force one way wherever it applies (tests)
        self.abstraction = a
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.valid = a.valid.copy()
        self._empty = np.zeros(a.n_cells, dtype=bool)
        pair_valid = np.repeat(self.valid, self.n_inputs)
        self._counts = {}
        ledger = ledger_for(self.n_cells * self.n_inputs)   # both relations' reverses together
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            self._counts[r] = PairCounts(rel, rel.sizes(), pair_valid & ~rel.sink,
                                         budget=reverse_budget, ledger=ledger)
        self._times = OperatorTimes()
        self._worklist = Worklist(self.n_cells, self.n_inputs, self._counts, self._subset,
                                  lfp_mode)
        self._product_worklist: ProductWorklist | None = None
        self._provenance: dict[int, tuple] = {}   # id(result) -> (ref result, ref base, cells, added)

    # -- Boolean operations --------------------------------------------------------------
    def empty(self) -> np.ndarray:
        return self._empty

    def full(self) -> np.ndarray:
        return self.valid

    def from_mask(self, mask) -> np.ndarray:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_cells,):
            raise SpecError("mask", f"of shape {m.shape}", f"give one of shape ({self.n_cells},)")
        return m & self.valid

    def to_mask(self, s) -> np.ndarray:
        return np.asarray(s, dtype=bool)

    def _record(self, out, base, cells, added):
        """Remember that out = base ∪ cells (added) or base ∖ cells, to update counts cheaply.

        ``out`` and ``base`` are held weakly: a record lives only while its result does (a
        dead result is never asked about), and a dead base has no counter slot to start from
        (the slots hold their masks) — so a ν-loop's records do not keep a mask per outer
        iteration alive (issue 21: 63 records held 75 MB on VdP refined)."""
        prov = self._provenance
        if len(prov) > 64:
            prov.clear()
        key = id(out)

        def gone(ref, key=key, prov=prov):    # the result died: drop its record, not a newer one
            rec = prov.get(key)
            if rec is not None and rec[0] is ref:
                del prov[key]

        prov[key] = (weakref.ref(out, gone), weakref.ref(base), cells, added)
        return out

    def _hint(self, t):
        rec = self._provenance.get(id(t))
        if rec is None or rec[0]() is not t:
            return None
        base = rec[1]()
        return None if base is None else (base, rec[2], rec[3])

    def union(self, a, b) -> np.ndarray:
        return self._record(a | b, a, b, True)

    def intersection(self, a, b) -> np.ndarray:
        return a & b

    def difference(self, a, b) -> np.ndarray:
        return self._record(a & ~b, a, b, False)

    def equal(self, a, b) -> bool:
        return a is b or bool(np.array_equal(a, b))

    def count(self, a) -> int:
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

    def _meets_at(self, rel, t, pairs):
        """:meth:`_meets` at the given pairs alone (:meth:`PairCounts.at`)."""
        h = self._hint(t)
        if rel == "fo-fu":
            return self._counts["fo"].at(t, pairs, h)[0] > self._counts["fu"].at(t, pairs, h)[0]
        return self._counts[rel].at(t, pairs, h)[2]

    def _reduce(self, pairs, u, within):
        """∃u (or the input u) of a per-pair mask, inside ``within``."""
        if self.n_inputs == 1:
            out = pairs & self.valid
        else:
            grid = pairs.reshape(self.n_cells, self.n_inputs)
            out = (grid[:, u] if u is not None else grid.any(axis=1)) & self.valid
        if within is not None:
            out &= within
        return out

    def _few_pairs(self, u, within):
        """``(cells, pairs)`` of ``within``'s valid cells (input u, or every input) when they
        are at most a quarter of all pairs — an operator then asks the counters about those
        pairs alone (:meth:`PairCounts.at`) — else None."""
        if within is None:
            return None
        cells = np.flatnonzero(within & self.valid)
        n_u = self.n_inputs
        if 4 * len(cells) * (1 if u is not None else n_u) > self.n_cells * n_u:
            return None
        if u is not None or n_u == 1:
            return cells, cells * n_u + (u or 0)
        return cells, (cells[:, None] * n_u + np.arange(n_u)).reshape(-1)

    def _cells_with(self, few, hit, u):
        """The cells of ``few`` (:meth:`_few_pairs`) with a pair in ``hit`` (what
        :meth:`_reduce` gives from all pairs' mask)."""
        cells = few[0]
        if u is None and self.n_inputs > 1:
            hit = hit.reshape(len(cells), self.n_inputs).any(axis=1)
        out = np.zeros(self.n_cells, dtype=bool)
        out[cells[hit]] = True
        return out

    def cpre(self, rel, t, u=None, within=None) -> np.ndarray:
        with self._times.timed(f"cpre_{rel}"):
            few = self._few_pairs(u, within)
            if few is not None:
                return self._cells_with(few, self._counts[rel].at(t, few[1], self._hint(t))[1], u)
            return self._reduce(self._subset(rel, t), u, within)

    def pre(self, rel, t, u=None, within=None) -> np.ndarray:
        with self._times.timed(f"pre_{rel}"):
            few = self._few_pairs(u, within)
            if few is not None:
                return self._cells_with(few, self._meets_at(rel, t, few[1]), u)
            return self._reduce(self._meets(rel, t), u, within)

    def _stay_progress(self, op, t, s, u, within):
        stay, progress = STAY_PROGRESS[op]
        with self._times.timed(op):
            few = self._few_pairs(u, within)
            if few is not None:
                ok = self._counts[stay].at(t, few[1], self._hint(t))[1]
                ok &= self._meets_at(progress, s, few[1])
                return self._cells_with(few, ok, u)
            return self._reduce(self._subset(stay, t) & self._meets(progress, s), u, within)

    def apre(self, t, s, u=None, within=None) -> np.ndarray:
        return self._stay_progress("apre", t, s, u, within)

    def upre(self, t, s, u=None, within=None) -> np.ndarray:
        return self._stay_progress("upre", t, s, u, within)

    # -- least fixed points in one pass ---------------------------------------------------
    def lfp(self, step) -> tuple[np.ndarray, int] | None:
        """μZ.F(Z) for a :class:`~satsynth.synthesis.fixpoints.Step` and the number of
        F-evaluations, by :meth:`Worklist.run <satsynth.algebra.explicit_lfp.Worklist.run>`;
        None (the caller iterates) without the worklist or for ``Pre_{Fo∖Fu}`` terms."""
        if not self.worklist:
            return None
        with self._times.timed("lfp") as call:
            out = self._worklist.run(step)
            if out is None:
                call.cancel()
        return out

    def pair_counts(self, rel: str) -> PairCounts:
        """The per-pair successor counters of relation ``rel`` ("fo" or "fu")."""
        return self._counts[rel]

    def subset_pairs(self, rel: str, t) -> np.ndarray:
        """The per-pair mask ``F_rel(p) ⊆ T`` (no sink, every successor cell in T)."""
        return self._subset(rel, t)

    def product_lfp(self, product, step) -> tuple | None:
        """μZ.F(Z) for a μ-step over the product states of ``product`` (a
        :class:`~satsynth.algebra.product.ProductAlgebra` on this backend), by
        :class:`~satsynth.algebra.product_lfp.ProductWorklist`; None without the worklist."""
        if not self.worklist:
            return None
        if self._product_worklist is None or self._product_worklist.product is not product:
            self._product_worklist = ProductWorklist(product, self)
        with self._times.timed("lfp") as call:
            out = self._product_worklist.run(step)
            if out is None:
                call.cancel()
        return out

    def stats(self) -> dict:
        lfp = self._times.records.get("lfp", {"calls": 0, "seconds": 0.0})
        return {"counts": {r: dict(c.stats, reverse_edges=c.n_edges)
                           for r, c in self._counts.items()},
                "lfp": dict(self._worklist.stats, calls=lfp["calls"],
                            seconds=round(lfp["seconds"], 4)),
                "operator_calls": {k: v for k, v in self._times.calls().items() if k != "lfp"},
                "operators": self._times.rounded()}


@register("explicit")
def _factory(abstraction, **options):
    return ExplicitAlgebra(abstraction, **options)
