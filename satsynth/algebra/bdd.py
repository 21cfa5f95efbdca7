"""The BDD backend: the set algebra of SPEC §4 on CUDD through ``dd.cudd`` (docs/bdd-backend.md).

Bits come from :mod:`satsynth.encoding` (the layout the SAT backend uses too): per dimension the
cell index in binary, a sink bit ``s``, input bits ``u_k`` and a primed copy ``x{d}_{k}p``/``sp``
for the successor. Levels, top to bottom: the input bits (most significant first), ``s``,
``sp``, then dimension by dimension the index bits from the most significant down with each
current bit directly above its primed copy (current/next interleaved).

Sets of cells are BDDs over the current bits and always imply ``valid(x)`` (index below n_d in
every dimension, cell not removed, ``s = 0``) — the validity constraint against phantom codes.

A relation ``F(x, u, x')`` is built from the index boxes, never from an edge list: for every
(cell, input) code the per-dimension box bounds are integer functions of (x, u); each bit of
``lo_d``, ``hi_d mod n_d``, the wrap flag, "non-empty" and "reaches φ" becomes a BDD (built level
by level from its truth table over the (x, u) code space), and the relation is

    F = (nonempty ∧ ∧_d [lo_d ≤ x'_d ≤ hi_d] ∧ x'_d < n_d ∧ ¬sp)  ∨  (sink ∧ x' = φ)

with the interval a comparator chain over the primed bits (on a periodic dimension a wrapped box
is ``x'_d ≥ lo_d ∨ x'_d ≤ hi_d − n_d``). A :class:`~satsynth.relation.ListRelation` (a finite
abstraction given directly) is built from its successor lists.

Operators (T' = T renamed to the primed bits; ∃x'/∀x' by CUDD's and_exists / exist):
``Pre_F(T) = ∃u x'. F ∧ T'``, ``Cpre_F(T) = ∃u. valid(u) ∧ ¬∃x'. F ∧ ¬T'``, Apre/Upre as the
conjunction of the two per-pair parts before ∃u, and per input u the cofactor at u.
"""
from __future__ import annotations

import os
import time
import warnings

import numpy as np

from .protocol import SetAlgebraBase, register
from .encoding import Encoding
from ..abstraction.relation import BoxRelation

try:
    import dd.cudd as _dd
    HAVE_CUDD = True
except ImportError:  # pragma: no cover - the dd wheel ships dd.cudd
    import dd.autoref as _dd
    HAVE_CUDD = False

REORDER_MODES = ("auto", "off", "once", "dynamic")
#: "auto" sifts once only when the relations are at most this many nodes together (sifting
#: half a million nodes — Van der Pol at η = 0.02 — takes longer than the whole synthesis)
AUTO_SIFT_NODES = 100_000


class _Manager:
    """A BDD manager with satsynth's variable layout and table ↔ BDD conversions."""

    def __init__(self, enc: Encoding, memory_gb: float | None = None):
        if not HAVE_CUDD:
            warnings.warn("dd.cudd is not available: the BDD backend falls back to the pure-"
                          "Python dd.autoref (same results, much slower)", RuntimeWarning)
            self.bdd = _dd.BDD()
        else:
            mem = int((memory_gb or 2.0) * 2 ** 30)
            self.bdd = _dd.BDD(memory_estimate=mem)
        self.enc = enc
        order = [f"u_{k}" for k in reversed(range(enc.n_input_bits))] + ["s", "sp"]
        for d in range(enc.dim):
            for k in reversed(range(enc.bits[d])):
                order += [f"x{d}_{k}", f"x{d}_{k}p"]
        self.order = order
        for v in order:
            self.bdd.add_var(v)
        self.bdd.configure(reordering=False)
        self.true, self.false = self.bdd.true, self.bdd.false

    def var(self, name):
        return self.bdd.var(name)

    def level(self, name) -> int:
        return self.bdd.level_of_var(name)

    def and_exists(self, u, v, qvars):
        if HAVE_CUDD:
            return _dd.and_exists(u, v, qvars)
        return self.bdd.exist(qvars, u & v)  # pragma: no cover

    # -- truth tables ---------------------------------------------------------------------
    def from_table(self, table: np.ndarray, bit_vars: list[str]):
        """The BDD of a boolean truth table; bit j of the table index is variable bit_vars[j].

        Built bottom-up level by level: at each level the pairs (low, high) of sub-functions
        are deduplicated with numpy and one node is made per distinct pair.
        """
        m = len(bit_vars)
        table = np.asarray(table, dtype=bool)
        assert table.shape == (1 << m,), (table.shape, m)
        # find_or_add needs the variable above its children: no reordering meanwhile
        dyn = self.bdd.configure(reordering=False)["reordering"]
        try:
            return self._from_table(table, bit_vars, m)
        finally:
            if dyn:
                self.bdd.configure(reordering=True)

    def _from_table(self, table, bit_vars, m):
        if m == 0:
            return self.true if table[0] else self.false
        if not table.any():
            return self.false
        if table.all():
            return self.true
        lv = [self.level(v) for v in bit_vars]
        top_first = sorted(range(m), key=lambda j: lv[j])
        # axis i of the C-order reshape is index bit m-1-i; put the top variable first
        t = table.reshape((2,) * m).transpose([m - 1 - j for j in top_first]).reshape(-1)
        ids = t.astype(np.int64)
        nodes = [self.false, self.true]
        for step in range(m):
            var = bit_vars[top_first[m - 1 - step]]
            lo, hi = ids[0::2], ids[1::2]
            diff = lo != hi
            new = lo.copy()
            if diff.any():
                K = len(nodes)
                key = lo[diff] * K + hi[diff]
                uniq, inv = np.unique(key, return_inverse=True)
                base = len(nodes)
                fa = self.bdd.find_or_add
                for k in uniq.tolist():
                    a, b = divmod(k, K)
                    lo_f, hi_f = nodes[a], nodes[b]
                    # CUDD keeps the then-edge regular: complement both children and the result
                    if hi_f.negated:
                        nodes.append(~fa(var, ~lo_f, ~hi_f))
                    else:
                        nodes.append(fa(var, lo_f, hi_f))
                new[diff] = base + inv.reshape(-1)
            ids = new
        return nodes[int(ids[0])]

    def to_table(self, u, bit_vars: list[str]) -> np.ndarray:
        """The truth table of u over bit_vars (u must not depend on other variables)."""
        m = len(bit_vars)
        if m == 0:
            return np.array([u == self.true])
        lv = [self.level(v) for v in bit_vars]
        top_first = sorted(range(m), key=lambda j: lv[j])
        levels = [lv[j] for j in top_first]
        t = _TableWalker(self, m, levels, bit_vars).val(u, 0)
        # axis a of the reshape is variable top_first[a]; reorder so axis i is index bit m-1-i
        pos = {j: a for a, j in enumerate(top_first)}
        return t.reshape((2,) * m).transpose([pos[m - 1 - i] for i in range(m)]).reshape(-1)

    def cube(self, lits: dict):
        return self.bdd.cube(lits) if lits else self.true


class _TableWalker:
    """Truth tables of BDD nodes over a list of levels (memoised; a class, not a recursive
    closure, so that no reference cycle holds BDD nodes: a cycle collected by the garbage
    collector may free the manager before its nodes)."""

    def __init__(self, mgr, m, levels, bit_vars):
        self.true, self.false = mgr.true, mgr.false
        self.m, self.levels, self.bit_vars = m, levels, bit_vars
        self.memo: dict = {}

    def val(self, f, i):
        """Table over variables top_first[i:], the top one as most significant index bit."""
        size = 1 << (self.m - i)
        if f == self.true:
            return np.ones(size, dtype=bool)
        if f == self.false:
            return np.zeros(size, dtype=bool)
        key = (int(f), i)
        r = self.memo.get(key)
        if r is not None:
            return r
        flev = f.level
        if flev < self.levels[i]:
            raise ValueError(f"the BDD depends on {f.var}, outside {self.bit_vars}")
        if flev == self.levels[i]:
            lo, hi = f.low, f.high
            if f.negated:
                lo, hi = ~lo, ~hi
            r = np.concatenate([self.val(lo, i + 1), self.val(hi, i + 1)])
        else:
            sub = self.val(f, i + 1)
            r = np.concatenate([sub, sub])
        self.memo[key] = r
        return r


def _ge(mgr, ys, bits):
    """x' ≥ A over LSB-first primed variables ys and LSB-first bit functions (BDDs or bools)."""
    g = mgr.true
    for y, a in zip(ys, bits):
        yv = mgr.var(y)
        a = _const(mgr, a)
        g = mgr.bdd.ite(yv, mgr.bdd.ite(a, g, mgr.true), mgr.bdd.ite(a, mgr.false, g))
    return g


def _le(mgr, ys, bits):
    """x' ≤ B."""
    g = mgr.true
    for y, b in zip(ys, bits):
        yv = mgr.var(y)
        b = _const(mgr, b)
        g = mgr.bdd.ite(yv, b & g, b | g)
    return g


def _const(mgr, a):
    if isinstance(a, (bool, np.bool_)):
        return mgr.true if a else mgr.false
    return a


class BddAlgebra(SetAlgebraBase):
    """Sets of cells and relations as CUDD BDDs; exact, equal to the explicit backend."""

    name = "bdd"

    def __init__(self, abstraction, reorder: str = "auto", memory_gb: float | None = None,
                 cache_slots: int = 4, incremental: bool = True, restrict: bool = True):
        if reorder not in REORDER_MODES:
            from ..errors import SpecError
            raise SpecError("reorder", f"unknown mode {reorder!r}", f"choose one of {REORDER_MODES}")
        t0 = time.perf_counter()
        a = abstraction
        self.abstraction = a
        self.enc = enc = Encoding(a)
        self.n_cells, self.n_inputs = a.n_cells, a.n_inputs
        self.mgr = mgr = _Manager(enc, memory_gb)
        self.bdd = mgr.bdd
        nx = enc.n_index_bits
        self.index_vars = enc.state_vars[:nx]
        self.next_index_vars = enc.next_vars[:nx]
        self.input_vars = list(enc.input_vars)
        self.next_vars = list(enc.next_vars)
        self.rename = dict(zip(enc.state_vars, enc.next_vars))
        self.input_next_vars = self.input_vars + self.next_vars
        not_s = ~mgr.var("s")
        self._valid = mgr.from_table(enc.valid_code_mask(), self.index_vars) & not_s
        self._empty = mgr.false
        self._valid_u = self._input_validity()
        self._rel = {}
        tr = time.perf_counter()
        for key, rel in (("fo", a.f_over), ("fu", a.f_under)):
            self._rel[key] = self._relation(rel)
        self._t_relations = time.perf_counter() - tr
        self._derived: dict = {}
        self._hist: dict = {}
        self._inc = [0, 0, 0]          # cache hits, incremental updates, full computations
        self._cache_slots = cache_slots
        self._incremental = incremental
        self._restrict = restrict
        self._calls: dict = {}
        if reorder == "auto":
            total = sum(r.dag_size for r in self._rel.values())
            reorder = "once" if total <= AUTO_SIFT_NODES else "off"
        self._reorder = reorder
        self._t_reorder = 0.0
        if reorder == "once":
            tr = time.perf_counter()
            mgr.bdd.reorder()
            self._t_reorder = time.perf_counter() - tr
        elif reorder == "dynamic":
            mgr.bdd.configure(reordering=True)
        self._t_setup = time.perf_counter() - t0

    # -- construction ----------------------------------------------------------------------
    def _input_validity(self):
        enc, mgr = self.enc, self.mgr
        if enc.n_input_bits == 0:
            return mgr.true
        t = np.arange(1 << enc.n_input_bits) < enc.n_inputs
        return mgr.from_table(t, self.input_vars)

    def _pair_positions(self):
        """Position of every pair (cell, input) in the (x, u) code space: x code | u << nx."""
        enc = self.enc
        cells = np.repeat(np.arange(self.n_cells, dtype=np.int64), self.n_inputs)
        us = np.tile(np.arange(self.n_inputs, dtype=np.int64), self.n_cells)
        return enc.code_of_cells(cells) | (us << enc.n_index_bits)

    def _xu_vars(self):
        return self.index_vars + self.input_vars

    def _sink_code_next(self):
        mgr = self.mgr
        lits = {v: False for v in self.next_index_vars}
        lits["sp"] = True
        return mgr.cube(lits)

    def _relation(self, rel):
        enc, mgr = self.enc, self.mgr
        space = 1 << (enc.n_index_bits + enc.n_input_bits)
        pos = self._pair_positions()
        pair_ok = np.repeat(enc.valid, self.n_inputs)
        xu = self._xu_vars()
        sink_t = np.zeros(space, dtype=bool)
        sink_t[pos[pair_ok]] = rel.sink[pair_ok]
        sink = mgr.from_table(sink_t, xu)
        if not isinstance(rel, BoxRelation):
            return self._list_relation(rel, sink)
        lo_all = rel.lo.astype(np.int64)
        hi_all = rel.hi.astype(np.int64)
        nonempty = (hi_all >= lo_all).all(axis=1) & pair_ok
        ne_t = np.zeros(space, dtype=bool)
        ne_t[pos[nonempty]] = True
        body = mgr.from_table(ne_t, xu) & ~mgr.var("sp")
        p_ok = pos[nonempty]
        for d in range(enc.dim):
            n_d, b_d = enc.n[d], enc.bits[d]
            lo = lo_all[nonempty, d]
            hi = hi_all[nonempty, d]
            wrap = hi >= n_d
            if wrap.any() and not enc.periodic[d]:
                raise AssertionError(f"box beyond the grid on non-periodic dimension {d}")
            hiw = np.where(wrap, hi - n_d, hi)
            ys = [f"x{d}_{k}p" for k in range(b_d)]
            lob, hib = [], []
            for vals, out in ((lo, lob), (hiw, hib)):
                for k in range(b_d):
                    t = np.zeros(space, dtype=bool)
                    t[p_ok] = (vals >> k) & 1
                    out.append(mgr.from_table(t, xu))
            ge = _ge(mgr, ys, lob)
            le = _le(mgr, ys, hib)
            if wrap.any():
                t = np.zeros(space, dtype=bool)
                t[p_ok] = wrap
                w = mgr.from_table(t, xu)
                interval = mgr.bdd.ite(w, ge | le, ge & le)
            else:
                interval = ge & le
            in_range = _le(mgr, ys, [bool(((n_d - 1) >> k) & 1) for k in range(b_d)])
            body = body & interval & in_range
        return body | (sink & self._sink_code_next())

    def _list_relation(self, rel, sink):
        enc, mgr = self.enc, self.mgr
        out = sink & self._sink_code_next()
        sizes = rel.sizes()
        for p in np.flatnonzero(sizes).tolist():
            cell, u = divmod(p, self.n_inputs)
            if not enc.valid[cell]:
                continue
            cur = self._lits(enc.cell_cube(cell)) | self._lits(enc.input_cube(u))
            cur.pop("s", None)
            succ = np.zeros(self.n_cells, dtype=bool)
            succ[rel.members(p)] = True
            t = np.zeros(enc.code_space, dtype=bool)
            t[enc.code_of_cells(np.flatnonzero(succ))] = True
            nxt = mgr.from_table(t, self.next_index_vars) & ~mgr.var("sp")
            out = out | (mgr.cube(cur) & nxt)
        return out

    def _lits(self, cube) -> dict:
        names = self.enc.all_vars
        return {names[abs(v) - 1]: v > 0 for v in cube}

    # -- Boolean operations ------------------------------------------------------------------
    def empty(self):
        return self._empty

    def full(self):
        return self._valid

    def from_mask(self, mask):
        m = np.asarray(mask, dtype=bool)
        assert m.shape == (self.n_cells,), f"mask of shape {m.shape}, expected ({self.n_cells},)"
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
    def _primed(self, t):
        return self.bdd.let(self.rename, t)

    def _rel_of(self, rel):
        if rel == "fo-fu":
            r = self._derived.get("fo-fu")
            if r is None:
                r = self._derived["fo-fu"] = self._rel["fo"] & ~self._rel["fu"]
            return r
        return self._rel[rel]

    def _simplify(self, f, care):
        """A BDD equal to f wherever ``care`` holds (Coudert's restrict), when enabled."""
        if not self._restrict or not HAVE_CUDD:
            return f & care
        return _dd.restrict(f, care)

    def _meets_raw(self, R, t):
        """(x, u) with R(x, u, ·) ∩ T ≠ ∅."""
        return self.mgr.and_exists(R, self._primed(t), self.next_vars)

    def _part(self, kind: str, rel: str, t):
        """The per-pair part of an operator for the set T, over (x, u):

        ``kind = "sub"``: F(x,u) ⊆ T (valid inputs only); ``kind = "meet"``: F(x,u) ∩ T ≠ ∅.

        Computed incrementally from a recent set S with S ⊆ T or T ⊆ S (μ-loops grow Z, ν-loops
        shrink Y), from the difference D only — ∃x' distributes over ∨:
        meet(S ∪ D) = meet(S) ∨ meet(D) and sub(S ∖ D) = sub(S) ∧ ¬meet(D); in the two other
        directions only pairs that meet D can change, and only those are recomputed, on the
        relation restricted to them.
        """
        key = (kind, rel)
        hist = self._hist.setdefault(key, [])
        for s_, r_ in hist:
            if s_ == t:
                self._inc[0] += 1
                return r_
        R = self._rel_of(rel)
        F = self.mgr.false
        r = None
        for s_, r_ in reversed(hist):
            if (s_ & ~t) == F:                       # T ⊇ S: D = T ∖ S
                # any D* with D ⊆ D* ⊆ T will do (meet(S) is already in): the smallest BDD
                # agreeing with D outside S
                d = self._simplify(t & ~s_, ~s_)
                if kind == "meet":
                    r = r_ | self._meets_raw(R, d)
                else:
                    cand = self._meets_raw(R, d) & ~r_ & self._valid_u
                    if cand != F:
                        bad = self.mgr.and_exists(self._simplify(R, cand), ~self._primed(t),
                                                  self.next_vars)
                        r = r_ | (cand & ~bad)
                    else:
                        r = r_
                break
            if (t & ~s_) == F:                       # T ⊆ S: D = S ∖ T
                if kind == "sub":
                    # pairs of sub(S) have F ⊆ S: any D* agreeing with D inside S will do
                    d = self._simplify(s_ & ~t, s_)
                    r = r_ & ~self._meets_raw(R, d)
                else:
                    cand = r_ & self._meets_raw(R, s_ & ~t)
                    if cand != F:
                        again = self.mgr.and_exists(self._simplify(R, cand), self._primed(t),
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
                bad = self.mgr.and_exists(R, ~self._primed(t), self.next_vars)
                r = self._valid_u & ~bad
        else:
            self._inc[1] += 1
        hist.append((t, r))      # holding the set keeps its node (and id) alive
        if len(hist) > self._cache_slots:
            hist.pop(0)
        return r

    def _subset_part(self, rel, t):
        """(x, u) with F(x,u) ⊆ T, for valid inputs: valid(u) ∧ ¬∃x'. F ∧ ¬T'."""
        return self._part("sub", rel, t)

    def _meet_part(self, rel, t):
        """(x, u) with F(x,u) ∩ T ≠ ∅: ∃x'. F ∧ T'."""
        return self._part("meet", rel, t)

    def _reduce(self, op, xu, u, within):
        t0 = time.perf_counter()
        if u is None:
            out = self.bdd.exist(self.input_vars, xu) if self.input_vars else xu
        else:
            lits = self._lits(self.enc.input_cube(u))
            out = self.bdd.let(lits, xu) if lits else xu
        out = out & self._valid
        if within is not None:
            out = out & within
        rec = self._calls.setdefault(op, [0, 0.0])
        rec[0] += 1
        rec[1] += time.perf_counter() - t0
        return out

    def cpre(self, rel, t, u=None, within=None):
        return self._reduce(f"cpre_{rel}", self._subset_part(rel, t), u, within)

    def pre(self, rel, t, u=None, within=None):
        return self._reduce(f"pre_{rel}", self._meet_part(rel, t), u, within)

    def _reduce2(self, op, a, b, u, within):
        """∃u. a ∧ b (one fused relational product) or, per input, the cofactor of a ∧ b."""
        if u is not None or not self.input_vars:
            return self._reduce(op, a & b, u, within)
        t0 = time.perf_counter()
        out = self.mgr.and_exists(a, b, self.input_vars) & self._valid
        if within is not None:
            out = out & within
        rec = self._calls.setdefault(op, [0, 0.0])
        rec[0] += 1
        rec[1] += time.perf_counter() - t0
        return out

    def apre(self, t, s, u=None, within=None):
        return self._reduce2("apre", self._subset_part("fo", t), self._meet_part("fu", s), u, within)

    def upre(self, t, s, u=None, within=None):
        return self._reduce2("upre", self._subset_part("fu", t), self._meet_part("fo", s), u, within)

    # -- statistics ------------------------------------------------------------------------------
    def stats(self):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            st = self.bdd.statistics() if HAVE_CUDD else {}
        return {
            "library": "dd.cudd (CUDD)" if HAVE_CUDD else "dd.autoref (pure Python)",
            "variables": len(self.mgr.order),
            "relation_nodes": {k: int(v.dag_size) for k, v in self._rel.items()},
            "valid_nodes": int(self._valid.dag_size),
            "setup_seconds": round(self._t_setup, 4),
            "relation_seconds": round(self._t_relations, 4),
            "reorder": self._reorder,
            "sift_seconds": round(self._t_reorder, 4),
            "peak_nodes": int(st.get("peak_nodes", 0)),
            "n_reorderings": int(st.get("n_reorderings", 0)),
            "reordering_seconds": float(st.get("reordering_time", 0.0)),
            "operator_calls": {k: v[0] for k, v in self._calls.items()},
            "parts": {"cached": self._inc[0], "incremental": self._inc[1], "full": self._inc[2]},
        }


@register("bdd")
def _factory(abstraction, **options):
    opts = dict(options)
    env = os.environ.get("SATSYNTH_BDD_REORDER")
    if env and "reorder" not in opts:
        opts["reorder"] = env
    return BddAlgebra(abstraction, **opts)
