"""The BDD backend (``--backend bdd``): the set algebra of SPEC §4 on CUDD through ``dd.cudd``
(docs/bdd-backend.md).

Variables and levels are those of :class:`~satsynth.algebra.bdd_manager.BddManager`. Sets of
cells are BDDs over the current bits and always imply ``valid(x)`` (index below n_d in every
dimension, cell not removed, ``s = 0``) — the validity constraint against phantom codes.
Relations ``F(x, u, x')`` are built from the index boxes by
:func:`~satsynth.algebra.bdd_relations.relation_bdd`.

Operators (T' = T renamed to the primed bits; ∃x'/∀x' by CUDD's and_exists / exist):
``Pre_F(T) = ∃u x'. F ∧ T'``, ``Cpre_F(T) = ∃u. valid(u) ∧ ¬∃x'. F ∧ ¬T'``, Apre/Upre as the
conjunction of the two per-pair parts before ∃u, and per input u the cofactor at u. The
per-pair parts are cached per set and updated incrementally (:meth:`BddAlgebra._part`).
"""
from __future__ import annotations

import os
import time

import numpy as np

from ..errors import SpecError
from .bdd_lfp import frontier_lfp
from .bdd_manager import ORDERS, BddManager
from .bdd_relations import relation_bdd
from .box_tables import PairCodes
from .encoding import Encoding
from .protocol import OperatorTimes, SetAlgebraBase, register

REORDER_MODES = ("auto", "off", "once", "dynamic")
#: "auto" is "off": sifting (once or dynamically) shrinks the relations but slows the
#: relational products with the iterates — VdP η = 0.05 and dubins η = 0.1 took 1.7× and 1.6×
#: the CPU with one sifting, 4.1× and 2.2× with dynamic reordering (docs/performance.md)


class BddAlgebra(SetAlgebraBase):
    """Sets of cells and relations as CUDD BDDs; exact, equal to the explicit backend.

    ``reorder``: one of :data:`REORDER_MODES` ("auto" keeps the initial order);
    ``memory_gb``: CUDD's memory estimate; ``cache_slots``: per-pair parts kept per operator
    half; ``incremental``: derive a part from a recent one; ``restrict``: simplify the
    differences by Coudert's restrict; ``lfp``: solve whole μ-loops by frontiers
    (:func:`~satsynth.algebra.bdd_lfp.frontier_lfp`) instead of the generic Kleene loop;
    ``order``: the initial variable order, one of
    :data:`~satsynth.algebra.bdd_manager.ORDERS`."""

    name = "bdd"
    cheap_masks = False   # to_mask walks the diagram (bdd_manager.to_table)

    def __init__(self, abstraction, reorder: str = "auto", memory_gb: float | None = None,
                 cache_slots: int = 4, incremental: bool = True, restrict: bool = True,
                 lfp: bool = True, order: str = "interleaved"):
        if reorder not in REORDER_MODES:
            raise SpecError("reorder", f"unknown mode {reorder!r}", f"choose one of {REORDER_MODES}")
        if order not in ORDERS:
            raise SpecError("order", f"unknown variable order {order!r}", f"choose one of {ORDERS}")
        t0 = time.perf_counter()
        a = abstraction
        self.abstraction = a
        self.enc = enc = Encoding(a)
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.mgr = mgr = BddManager(enc, memory_gb, order)
        self.bdd = mgr.bdd
        nx = enc.n_index_bits
        self.index_vars = enc.state_vars[:nx]
        self.next_index_vars = enc.next_vars[:nx]
        self.input_vars = list(enc.input_vars)
        self.next_vars = list(enc.next_vars)
        self.rename = dict(zip(enc.state_vars, enc.next_vars))
        self.input_next_vars = self.input_vars + self.next_vars
        self._valid = self.valid_set()
        self._empty = mgr.false
        self.valid_u = self._input_validity()
        self._rel = {}
        tr = time.perf_counter()
        codes = self.relation_codes()
        for key, rel in (("fo", a.f_over), ("fu", a.f_under)):
            self._rel[key] = self.relation_of(key, rel, codes)
        self._t_relations = time.perf_counter() - tr
        self._derived: dict = {}
        self._restricted: list = []
        self._hist: dict = {}
        self._inc = [0, 0, 0]          # cache hits, incremental updates, full computations
        self._cache_slots = cache_slots
        self._incremental = incremental
        self._restrict = restrict
        self._lfp = lfp
        self._order = order
        self._times = OperatorTimes()
        if reorder == "auto":
            reorder = "off"
        self._reorder = reorder
        self._t_reorder = 0.0
        if reorder == "once":
            tr = time.perf_counter()
            mgr.bdd.reorder()
            self._t_reorder = time.perf_counter() - tr
        elif reorder == "dynamic":
            mgr.bdd.configure(reordering=True)
        self._t_setup = time.perf_counter() - t0

    def valid_set(self):
        """valid(x): a valid code (index below n_d, cell not removed) and ``s = 0``."""
        return self.mgr.from_table(self.enc.valid_code_mask(), self.index_vars) \
            & ~self.mgr.var("s")

    def relation_codes(self) -> PairCodes | None:
        """The (x, u) code space the relations are built over (:meth:`relation_of`)."""
        return PairCodes(self.enc)

    def relation_of(self, key: str, rel, codes):
        """F(x, u, x′) of Fo (``key = "fo"``) or Fu as a BDD (a partition's backend,
        :mod:`~satsynth.algebra.bdd_partition`, builds its own)."""
        return relation_bdd(self.mgr, codes, rel)

    def _input_validity(self):
        enc, mgr = self.enc, self.mgr
        if enc.n_input_bits == 0:
            return mgr.true
        t = np.arange(1 << enc.n_input_bits) < enc.n_inputs
        return mgr.from_table(t, self.input_vars)

    # -- Boolean operations ------------------------------------------------------------------
    def empty(self):
        return self._empty

    def full(self):
        return self._valid

    def from_mask(self, mask):
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_cells,):
            raise SpecError("mask", f"of shape {m.shape}", f"give one of shape ({self.n_cells},)")
        t = self.enc.code_mask(m & self.enc.valid)
        return self.mgr.from_table(t, self.index_vars) & ~self.mgr.var("s")

    def to_mask(self, s):
        f = self.bdd.let({"s": False}, s)
        t = self.mgr.to_table(f, self.index_vars)
        return self.enc.mask_of_code_mask(t) & self.enc.valid

    def union(self, a, b):
        return a | b

    def intersection(self, a, b):
        return a & b

    def difference(self, a, b):
        return a & ~b

    def equal(self, a, b):
        return a == b

    def count(self, a):
        if a == self._empty:
            return 0
        return int(round(self.bdd.count(a, nvars=self.enc.n_state_bits)))

    def is_empty(self, a):
        return a == self._empty

    # -- predecessor parts, cached per set -----------------------------------------------------
    def primed(self, t):
        """T′: a set renamed to the primed (successor) bits."""
        return self.bdd.let(self.rename, t)

    def relation(self, rel):
        """F(x, u, x′) of ``rel`` ∈ {"fo", "fu", "fo-fu"} (Fo ∧ ¬Fu, built once)."""
        if rel == "fo-fu":
            r = self._derived.get("fo-fu")
            if r is None:
                r = self._derived["fo-fu"] = self._rel["fo"] & ~self._rel["fu"]
            return r
        return self._rel[rel]

    def simplify(self, f, care):
        """A BDD equal to f wherever ``care`` holds (Coudert's restrict), when enabled."""
        if not self._restrict:
            return f & care
        return self.mgr.restrict(f, care)

    def _meets_raw(self, R, t):
        """(x, u) with R(x, u, ·) ∩ T ≠ ∅."""
        return self.mgr.and_exists(R, self.primed(t), self.next_vars)

    def _part(self, kind: str, rel: str, t, care=None):
        """The per-pair part of an operator for the set T, over (x, u):

        ``kind = "sub"``: F(x,u) ⊆ T (valid inputs only); ``kind = "meet"``: F(x,u) ∩ T ≠ ∅ —
        with ``care`` (a formula over (x, u), meet only) ``care ∧ (F(x,u) ∩ T ≠ ∅)``, on the
        relation conjoined with ``care`` (:meth:`_relation_in`).

        Computed incrementally from a recent set S with S ⊆ T or T ⊆ S (μ-loops grow Z, ν-loops
        shrink Y), from the difference D only — ∃x' distributes over ∨:
        meet(S ∪ D) = meet(S) ∨ meet(D) and sub(S ∖ D) = sub(S) ∧ ¬meet(D); in the two other
        directions only pairs that meet D can change, and only those are recomputed, on the
        relation restricted to them.
        """
        key = (kind, rel, None if care is None else int(care))
        hist = self._hist.setdefault(key, [])
        for s_, r_ in hist:
            if s_ == t:
                self._inc[0] += 1
                return r_
        R = self.relation(rel) if care is None else self._relation_in(rel, care)
        F = self.mgr.false
        r = None
        for s_, r_ in reversed(hist):
            if (s_ & ~t) == F:                       # T ⊇ S: D = T ∖ S
                # any D* with D ⊆ D* ⊆ T will do (meet(S) is already in): the smallest BDD
                # agreeing with D outside S
                d = self.simplify(t & ~s_, ~s_)
                if kind == "meet":
                    r = r_ | self._meets_raw(R, d)
                else:
                    cand = self._meets_raw(R, d) & ~r_ & self.valid_u
                    if cand != F:
                        bad = self.mgr.and_exists(R & cand, ~self.primed(t),
                                                  self.next_vars)
                        r = r_ | (cand & ~bad)
                    else:
                        r = r_
                break
            if (t & ~s_) == F:                       # T ⊆ S: D = S ∖ T
                if kind == "sub":
                    # pairs of sub(S) have F ⊆ S: any D* agreeing with D inside S will do
                    d = self.simplify(s_ & ~t, s_)
                    r = r_ & ~self._meets_raw(R, d)
                else:
                    cand = r_ & self._meets_raw(R, s_ & ~t)
                    if cand != F:
                        again = self.mgr.and_exists(R & cand, self.primed(t),
                                                    self.next_vars)
                        r = (r_ & ~cand) | (cand & again)
                    else:
                        r = r_
                break
        if r is None or not self._incremental:
            self._inc[2] += 1
            if kind == "meet":
                r = self._meets_raw(R, t)
            else:
                bad = self.mgr.and_exists(R, ~self.primed(t), self.next_vars)
                r = self.valid_u & ~bad
        else:
            self._inc[1] += 1
        hist.append((t, r))      # holding the set keeps its node (and id) alive
        if len(hist) > self._cache_slots:
            hist.pop(0)
        return r

    def _relation_in(self, rel, care):
        """``F ∧ care``, kept for the last two ``care`` formulas. Holding ``care`` keeps its
        node alive, so its id (in the parts' cache keys) cannot name another formula; the
        parts computed inside a ``care`` are dropped with it."""
        for c_, r_ in self._restricted:
            if c_ == care and r_[0] == rel:
                return r_[1]
        r = self.relation(rel) & care
        self._restricted.append((care, (rel, r)))
        if len(self._restricted) > 2:
            old, (old_rel, _) = self._restricted.pop(0)
            self._hist.pop(("meet", old_rel, int(old)), None)
        return r

    def subset_part(self, rel, t):
        """(x, u) with F(x,u) ⊆ T, for valid inputs: valid(u) ∧ ¬∃x'. F ∧ ¬T'."""
        return self._part("sub", rel, t)

    def _meet_part(self, rel, t, care=None):
        """(x, u) with F(x,u) ∩ T ≠ ∅: ∃x'. F ∧ T' (inside ``care``, when given)."""
        return self._part("meet", rel, t, care)

    def exists_u(self, xu):
        """∃u of a formula over (x, u)."""
        return self.bdd.exist(self.input_vars, xu) if self.input_vars else xu

    def _reduce(self, xu, u, within):
        """∃u (or the cofactor at the input u) of a formula over (x, u), inside ``within``."""
        if u is None:
            out = self.exists_u(xu)
        else:
            lits = self.mgr.lits(self.enc.input_cube(u))
            out = self.bdd.let(lits, xu) if lits else xu
        return self._within(out, within)

    def _within(self, out, within):
        out = out & self._valid
        if within is not None:
            out = out & within
        return out

    def cpre(self, rel, t, u=None, within=None):
        with self._times.timed(f"cpre_{rel}"):
            return self._reduce(self.subset_part(rel, t), u, within)

    def pre(self, rel, t, u=None, within=None):
        with self._times.timed(f"pre_{rel}"):
            return self._reduce(self._meet_part(rel, t), u, within)

    def _reduce2(self, a, b, u, within):
        """∃u. a ∧ b (one fused relational product) or, per input, the cofactor of a ∧ b."""
        if u is not None or not self.input_vars:
            return self._reduce(a & b, u, within)
        return self._within(self.mgr.and_exists(a, b, self.input_vars), within)

    def _stay_progress(self, stay, progress, t, s, u, within):
        """∃u. (F_stay(x,u) ⊆ T) ∧ (F_progress(x,u) ∩ S ≠ ∅): the progress half is needed only
        where the stay half holds, so it is computed on the relation restricted to it (a μ-loop
        keeps T and grows S)."""
        sub = self.subset_part(stay, t)
        return self._reduce2(sub, self._meet_part(progress, s, sub), u, within)

    def apre(self, t, s, u=None, within=None):
        with self._times.timed("apre"):
            return self._stay_progress("fo", "fu", t, s, u, within)

    def upre(self, t, s, u=None, within=None):
        with self._times.timed("upre"):
            return self._stay_progress("fu", "fo", t, s, u, within)

    # -- least fixed points by frontiers ---------------------------------------------------------
    def lfp(self, step):
        """μZ.F(Z) for a :class:`~satsynth.synthesis.fixpoints.Step` and the number of
        F-evaluations (the Kleene iteration's levels, by
        :func:`~satsynth.algebra.bdd_lfp.frontier_lfp`); None (the caller iterates) when the
        option ``lfp`` is off."""
        if not self._lfp:
            return None
        with self._times.timed("lfp"):
            return frontier_lfp(self, step)

    # -- statistics ------------------------------------------------------------------------------
    def stats(self) -> dict:
        st = self.mgr.statistics()
        return {
            "library": self.mgr.library,
            "variables": len(self.mgr.order),
            "relation_nodes": {k: int(v.dag_size) for k, v in self._rel.items()},
            "valid_nodes": int(self._valid.dag_size),
            "setup_seconds": round(self._t_setup, 4),
            "relation_seconds": round(self._t_relations, 4),
            "reorder": self._reorder,
            "order": self._order,
            "sift_seconds": round(self._t_reorder, 4),
            "peak_nodes": int(st.get("peak_nodes", 0)),
            "peak_live_nodes": int(st.get("peak_live_nodes", 0)),
            "n_reorderings": int(st.get("n_reorderings", 0)),
            "reordering_seconds": float(st.get("reordering_time", 0.0)),
            "operator_calls": self._times.calls(),
            "operators": self._times.rounded(),
            "parts": {"cached": self._inc[0], "incremental": self._inc[1], "full": self._inc[2]},
        }


@register("bdd")
def _factory(abstraction, **options):
    opts = dict(options)
    env = os.environ.get("SATSYNTH_BDD_REORDER")
    if env and "reorder" not in opts:
        opts["reorder"] = env
    return BddAlgebra(abstraction, **opts)
