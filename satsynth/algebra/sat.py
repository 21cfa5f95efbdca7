"""The SAT backend (``--backend sat``) and its quantifier-elimination twin (``--backend sat-qe``).

Sets of cells are Boolean formulas over the state bits of :class:`~satsynth.encoding.Encoding`,
stored as literals of one hash-consed :class:`~satsynth.aig.AIG`. A set literal ``a`` denotes
the cells ``{x | valid(x) ∧ a(x)}``: the validity constraint (no phantom code, no removed cell,
sink bit 0) is conjoined in every query, so ``full()`` is TRUE and ``¬a`` is the complement.

Relations. For each of Fo, Fu the abstraction's per-pair index boxes become bound functions
``lo_d(x,u)``, ``hi_d(x,u) mod n_d``, a wrap flag (periodic dimensions), a non-empty flag and the
sink flag, each bit built as a reduced decision diagram over the (x,u) bits turned into
multiplexers (identical sub-functions shared through the AIG's hash table); membership of x′ is
``lo_d ≤ x′_d ≤ hi_d`` (or the wrapped union) by comparator circuits. A
:class:`~satsynth.relation.ListRelation` (finite abstraction) is a decision diagram over
(x,u,x′) directly.

Predecessors by incremental SAT (CaDiCaL 1.9.5 through pysat; one solver kept alive, every AIG
node Tseitin-encoded once, queries by assumptions, blocking clauses under an activation
literal that is retired afterwards):

* ``Pre_u(T) ∩ G``: enumerate solutions of ``G(x) ∧ valid(x) ∧ valid(u) ∧ F(x,u,x′) ∧
  T(x′) ∧ valid(x′)``; each solution (x*,u*,x′*) is lifted to a cube over x by the unsat core
  of ``x* ∧ u* ∧ x′* ∧ ¬(G(x) ∧ valid(x) ∧ F(x,u,x′))`` (every x of the cube has x′* ∈ T as
  an F-successor under u*, and lies in G), then blocked.
* ``Cpre_u(T) ∩ W`` = ``W₁ ∖ Pre_u(¬T)`` with ``W₁ = W ∧ ¬sink_u ∧ (F_u = ∅ ∨ Pre_u(T))``
  — the valid, enabled complement of ``Pre_u(¬T)``; first restricting to ``Pre_u(T)`` keeps a
  μ-loop's enumeration on the frontier band.
* ``Apre``/``Upre`` per input: ``Cpre_{Fo,u}(T) ∩ Pre_{Fu,u}(S)`` and symmetrically.

``equal`` is a SAT miter, ``is_empty`` a SAT call. ``to_mask``/``count`` decode by bit-parallel
simulation of the AIG on every cell code (exact; used for output, never for fixed points).

The ``sat-qe`` engine computes the same operators by z3 quantifier elimination (tactic
``qe``) of ∃x′ / ∀x′ per input and re-canonicalises every result into a cube cover
(:meth:`Encoding.code_mask_cubes` of its truth table) so iterates do not grow.
"""
from __future__ import annotations

import time

import numpy as np

from .aig import AIG, FALSE, TRUE, neg
from .protocol import SetAlgebraBase, register
from .encoding import Encoding
from ..errors import SolverFailure
from ..abstraction.relation import BoxRelation, ListRelation

#: truth tables larger than this (entries) are refused (the relation would not fit anyway)
MAX_TABLE = 1 << 27


def _ffill(vals: np.ndarray, care: np.ndarray) -> np.ndarray:
    """Fill don't-care entries with the previous cared-for value (keeps diagrams small)."""
    if care.all():
        return vals
    idx = np.where(care, np.arange(len(vals)), 0)
    np.maximum.accumulate(idx, out=idx)
    return vals[idx]


class Circuits:
    """Validity and relation circuits of one abstraction in an AIG."""

    def __init__(self, enc: Encoding, aig: AIG):
        self.enc, self.aig = enc, aig
        e = enc
        self.x_bits = [aig.var(v) for v in range(1, e.n_index_bits + 1)]
        self.u_bits = [aig.var(e.input_var(k)) for k in range(e.n_input_bits)]
        self.xp_bits = [aig.var(e.state_var(*e._bit_owner(j), primed=True))
                        for j in range(e.n_index_bits)]
        s, sp = aig.var(e.sink_var()), aig.var(e.sink_var(True))
        vc = e.valid_code_mask()
        self.valid_x = aig.AND(neg(s), aig.from_truth_table(vc, self.x_bits))
        self.valid_xp = aig.AND(neg(sp), aig.from_truth_table(vc, self.xp_bits))
        # a successor code naming a grid cell, removed or not (a box may contain removed cells:
        # such a pair never has F ⊆ T, exactly as in the explicit backend)
        cells = e.code_mask(np.ones(e.n_cells, dtype=bool))
        self.cell_xp = aig.AND(neg(sp), aig.from_truth_table(cells, self.xp_bits))
        ucodes = np.arange(1 << e.n_input_bits) < e.n_inputs
        self.valid_u = aig.from_truth_table(ucodes, self.u_bits) if e.n_input_bits else TRUE
        self.box, self.sink, self.nonempty = {}, {}, {}
        # a code naming a grid cell (removed or not): the don't-care frame of cell-exact covers
        self.cell_x = aig.AND(neg(s), aig.from_truth_table(cells, self.x_bits))
        # per box relation and dimension: the bound bit vectors over (x, u) and the wrap flag
        self.bounds: dict = {}
        self._meet: dict = {}
        a = enc.abstraction
        for r, rel in (("fo", a.f_over), ("fu", a.f_under)):
            if isinstance(rel, BoxRelation):
                self._box_relation(r, rel)
            elif isinstance(rel, ListRelation):
                self._list_relation(r, rel)
            else:
                raise TypeError(f"unsupported relation {type(rel).__name__}")
        self.box["fo-fu"] = aig.AND(self.box["fo"], neg(self.box["fu"]))
        self._cof: dict = {}

    # -- tables over (x code, u code) ------------------------------------------------------
    def _pair_index(self):
        e = self.enc
        cells = np.arange(e.n_cells)
        codes = e.code_of_cells(cells)
        U = e.n_inputs
        idx = (codes[:, None] | (np.arange(U)[None, :] << e.n_index_bits)).reshape(-1)
        size = 1 << (e.n_index_bits + e.n_input_bits)
        if size > MAX_TABLE:
            raise SolverFailure(f"relation tables of 2^{e.n_index_bits + e.n_input_bits} entries "
                                "are too large for the SAT backend")
        care = np.zeros(size, dtype=bool)
        care[idx] = np.repeat(e.valid, U)
        return idx, size, care

    def _table_fn(self, values: np.ndarray, width: int, idx, size, care) -> list[int]:
        """Bit vector (LSB first) of an integer function of pairs as shared diagrams."""
        full = np.zeros(size, dtype=np.int64)
        full[idx] = values
        full = _ffill(full, care)
        tables = [((full >> k) & 1).astype(bool) for k in range(width)]
        return self.aig.from_truth_tables(tables, self.x_bits + self.u_bits)

    def _bound_fn(self, values: np.ndarray, d: int, idx, size, care) -> list[int]:
        """A bound (an index of dimension d per pair) as a bit vector over (x, u): either one
        diagram per bit, or — whichever circuit is smaller — the cell's own index plus a
        diagram of the offset ``value − x_d`` (two's complement, one extra bit) through a
        ripple-carry adder. Offsets of a smooth map vary slowly, so their diagrams are small
        where the direct ones (an adder's worth of carries per bit) are not."""
        e, aig = self.enc, self.aig
        nb = e.bits[d]
        direct = self._table_fn(values, nb, idx, size, care)
        xd = np.repeat(e.unflat(np.arange(e.n_cells))[..., d], e.n_inputs)
        W = nb + 1
        delta = np.mod(values - xd, 1 << W)
        dbits = self._table_fn(delta, W, idx, size, care)
        xb = [self.x_bits[e.offsets[d] + k] for k in range(nb)] + [FALSE]
        total, carry = [], FALSE
        for a, b in zip(xb, dbits):     # x_d + offset mod 2^W; the true sum is in [0, n_d)
            t = aig.XOR(a, b)
            total.append(aig.XOR(t, carry))
            carry = aig.OR(aig.AND(a, b), aig.AND(t, carry))
        offset = total[:nb]
        return offset if aig.size(offset) < aig.size(direct) else direct

    def _box_relation(self, r, rel: BoxRelation):
        e, aig = self.enc, self.aig
        idx, size, care = self._pair_index()
        lo = rel.lo.astype(np.int64)
        hi = rel.hi.astype(np.int64)
        empty = (hi < lo).any(axis=1)
        ne_care = care.copy()
        # bounds of empty boxes are don't-cares too
        pcare = np.zeros(size, dtype=bool)
        pcare[idx] = np.repeat(e.valid, e.n_inputs) & ~empty
        self.nonempty[r] = self._table_fn((~empty).astype(np.int64), 1, idx, size, ne_care)[0]
        self.sink[r] = self._table_fn(rel.sink.astype(np.int64), 1, idx, size, ne_care)[0]
        members = [self.nonempty[r]]
        bounds = []
        for d in range(e.dim):
            n = e.n[d]
            l, h = lo[:, d].copy(), hi[:, d].copy()
            l[empty], h[empty] = 0, 0
            wrap = h >= n
            if e.periodic[d]:
                shift = np.floor_divide(l, n) * n      # normalise lo into [0, n)
                l, h = l - shift, h - shift
                full_circle = (h - l + 1) >= n
                l = np.where(full_circle, 0, l)
                h = np.where(full_circle, n - 1, h)
                wrap = h >= n
                hw = np.where(wrap, h - n, h)
            else:
                assert not wrap.any() and (l >= 0).all(), "non-periodic box outside the grid"
                hw = h
            lo_bits = self._bound_fn(l, d, idx, size, pcare)
            hi_bits = self._bound_fn(hw, d, idx, size, pcare)
            xp = [self.xp_bits[e.offsets[d] + k] for k in range(e.bits[d])]
            ge_lo = aig.leq(lo_bits, xp)
            le_hi = aig.leq(xp, hi_bits)
            inside = aig.AND(ge_lo, le_hi)
            w = FALSE
            if e.periodic[d] and wrap.any():
                w = self._table_fn(wrap.astype(np.int64), 1, idx, size, pcare)[0]
                inside = aig.MUX(w, aig.OR(ge_lo, le_hi), inside)
            members.append(inside)
            bounds.append((lo_bits, hi_bits, w))
        self.box[r] = aig.and_all(members)
        self.bounds[r] = bounds

    def _list_relation(self, r, rel: ListRelation):
        e, aig = self.enc, self.aig
        idx, size, care = self._pair_index()
        total = size << e.n_index_bits
        if total > MAX_TABLE:
            raise SolverFailure("the finite relation is too large for a truth table")
        sizes = rel.sizes()
        self.nonempty[r] = self._table_fn((sizes > 0).astype(np.int64), 1, idx, size, care)[0]
        self.sink[r] = self._table_fn(rel.sink.astype(np.int64), 1, idx, size, care)[0]
        tab = np.zeros(total, dtype=bool)
        pairs = np.repeat(np.arange(rel.n_pairs), sizes)
        pidx = idx[pairs]
        succ = e.code_of_cells(rel.indices)
        tab[pidx | (succ << (e.n_index_bits + e.n_input_bits))] = True
        self.box[r] = aig.from_truth_table(tab, self.x_bits + self.u_bits + self.xp_bits)

    # -- box meets box, structurally -----------------------------------------------------------
    def meets(self, r: str, u: int, ranges) -> int:
        """``F_r(x, u) ∩ R ≠ ∅`` as a formula over x, for a fixed input u and a target
        ``R = Π_d ∪ ranges[d]`` (per dimension a tuple of inclusive index ranges inside
        [0, n_d)): the successor box is non-empty and, in every dimension, meets one of the
        ranges — ``lo_d ≤ b ∧ a ≤ hi_d`` for a plain box, ``lo_d ≤ b ∨ a ≤ hi_d`` for a box
        wrapping around a periodic dimension ([lo_d, n_d) ∪ [0, hi_d]). This is ∃x′ eliminated
        exactly: a box meets a product of ranges iff each of its projections does."""
        key = (r, u, ranges)
        out = self._meet.get(key)
        if out is not None:
            return out
        aig, e = self.aig, self.enc
        parts = [self.fix_u(self.nonempty[r], u)]
        for d, rs in enumerate(ranges):
            if rs == ((0, e.n[d] - 1),):
                continue            # a non-empty box always meets the whole dimension
            dk = (r, u, d, rs)
            m = self._meet.get(dk)
            if m is None:
                lo_bits, hi_bits, w = self.bounds[r][d]
                lo_u = [self.fix_u(b, u) for b in lo_bits]
                hi_u = [self.fix_u(b, u) for b in hi_bits]
                w_u = self.fix_u(w, u)
                alts = []
                for a, b in rs:
                    A = aig.leq_const(lo_u, b)
                    B = aig.geq_const(hi_u, a)
                    alts.append(aig.MUX(w_u, aig.OR(A, B), aig.AND(A, B)))
                m = aig.or_all(alts)
                self._meet[dk] = m
            parts.append(m)
        out = aig.and_all(parts)
        self._meet[key] = out
        return out

    # -- per-input cofactors -----------------------------------------------------------------
    def fix_u(self, lit: int, u: int) -> int:
        """``lit`` with the input bits set to the code of u (a formula over x, x′)."""
        if not self.u_bits:
            return lit
        key = (lit, u)
        if key not in self._cof:
            sub = {self.enc.input_var(k): (TRUE if (u >> k) & 1 else FALSE)
                   for k in range(self.enc.n_input_bits)}
            memo = self._cof.setdefault(("memo", u), {})
            self._cof[key] = self.aig.compose(lit, sub, memo)
        return self._cof[key]


class SatAlgebra(SetAlgebraBase):
    """Sets as AIG literals over the state bits; predecessors by incremental SAT enumeration."""

    name = "sat"
    #: predecessors of box relations by the structural ∃x′ (box meets box) and enumeration over x
    structural = True

    def __init__(self, abstraction, solver: str = "cadical195", refresh_vars: int = 5_000,
                 minimize_cores: bool = False, compact_gates: int = 600, expand: bool = True,
                 solver_options: dict | None = None, block_gates: int | None = 20_000,
                 block_bits: int = 2):
        t0 = time.perf_counter()
        self.abstraction = abstraction
        self.enc = Encoding(abstraction)
        self.aig = AIG()
        self.c = Circuits(self.enc, self.aig)
        self.n_cells, self.n_inputs = abstraction.n_cells, abstraction.n_inputs
        self.solver_name = solver
        self.refresh_vars = refresh_vars
        self.minimize_cores = minimize_cores
        self.expand = expand
        self.solver_options = solver_options
        e = self.enc
        self._prime_sub = {e.state_var(*e._bit_owner(j)): self.aig.var(e.state_var(*e._bit_owner(j), True))
                           for j in range(e.n_index_bits)}
        self._prime_sub[e.sink_var()] = self.aig.var(e.sink_var(True))
        self._prime_memo: dict = {}
        self._n_enc = len(e.all_vars)
        self._solver = None
        self._ctxs: dict = {}
        self._ctx_key = None
        self._st = {"sat_calls": 0, "lift_calls": 0, "cubes": 0, "enumerations": 0,
                    "solver_rebuilds": 0, "operators": {}}
        self._codes = None
        self._sizes: dict[int, int] = {}
        self._compacted: dict[int, int] = {}
        self.compact_gates = compact_gates
        self._st["compactions"] = 0
        self._st["compaction_cubes"] = 0
        # the structural engine (box relations): predecessors over x only, see _box_query
        self.structural = (self.structural and isinstance(abstraction.f_over, BoxRelation)
                           and isinstance(abstraction.f_under, BoxRelation))
        self._covers: dict[int, list] = {FALSE: []}     # set literal -> cell-exact cube cover
        self._bad: dict[int, list] = {}                 # set literal -> cover of cells ∖ set
        self._union_of: dict[int, tuple[int, int]] = {}
        self._sup: dict[int, frozenset] = {}            # set literal -> literals containing it
        self._ranges: dict[tuple, tuple | None] = {}
        self._grown: dict[int, tuple[int, int]] = {}    # r -> (a, b) with r = a ∪ b
        self._cube_masks: dict[tuple, tuple[int, int]] = {}
        self._last: dict = {}                           # semi-naive memory, see _increment
        # bit significance of every state variable (expansion drops low bits first)
        self._bit_rank = {e.sink_var(): 10 ** 6}
        for d in range(e.dim):
            for k in range(e.bits[d]):
                self._bit_rank[e.state_var(d, k)] = k * e.dim + d
        self._bit_dim = {e.state_var(d, k): d for d in range(e.dim) for k in range(e.bits[d])}
        for k in ("cover_cubes", "target_enumerations", "shortcuts", "kept_cubes", "expanded",
                  "seminaive", "seminaive_checks"):
            self._st[k] = 0
        self._use("fo")
        rel_gates = self.aig.size([self.c.box["fo"], self.c.box["fu"], self.c.sink["fo"],
                                   self.c.sink["fu"], self.c.valid_x, self.c.valid_xp,
                                   self.c.valid_u])
        self._st["relation"] = {
            "aig_gates": rel_gates,
            "fo_gates": self.aig.size([self.c.box["fo"], self.c.sink["fo"]]),
            "fu_gates": self.aig.size([self.c.box["fu"], self.c.sink["fu"]]),
            "encoding_vars": self._n_enc,
            "cnf_vars": self._solver.nof_vars(),
            "cnf_clauses": self._solver.nof_clauses(),
        }
        # blocks of the code space for the structural queries (large relations only)
        self._blocks = None
        self._block_memo: list[dict] = []
        if self.structural and block_gates is not None \
                and self._st["relation"]["aig_gates"] > block_gates:
            top = [(d, k) for d in range(e.dim)
                   for k in range(max(0, e.bits[d] - block_bits), e.bits[d]) if e.bits[d] > block_bits]
            if top:
                vs = [e.state_var(d, k) for d, k in top]
                self._blocks = []
                for code in range(1 << len(vs)):
                    lits = tuple(v if (code >> i) & 1 else -v for i, v in enumerate(vs))
                    self._blocks.append((lits, {v: TRUE if l > 0 else FALSE
                                                for v, l in zip(vs, lits)}))
                self._block_memo = [{} for _ in self._blocks]
        self._st["blocks"] = len(self._blocks or [])
        self._st["setup_seconds"] = round(time.perf_counter() - t0, 4)

    # -- the solver ------------------------------------------------------------------------
    _CTX_ATTRS = ("_solver", "_var_of", "_next", "_const", "_base_vars")

    def _roots(self, key):
        c = self.c
        common = [c.valid_x, c.valid_xp, c.cell_xp, c.valid_u]
        if key == "sets":
            return [c.valid_x, c.cell_x]
        if key.startswith("x/"):             # a block of the x solver: its cofactors
            b = int(key[2:])
            return [self.aig.compose(r, self._blocks[b][1], self._block_memo[b])
                    for r in self._roots("x")]
        if key == "x":
            # the bound circuits (per input) of the box relations: encoded once per solver
            out = [c.valid_x, c.cell_x]
            for r, bounds in c.bounds.items():
                for u in range(self.n_inputs):
                    out += [c.fix_u(c.nonempty[r], u), c.fix_u(c.sink[r], u)]
                    for lo_bits, hi_bits, w in bounds:
                        out += [c.fix_u(b, u) for b in lo_bits + hi_bits + [w]]
            return out
        rels = ["fo", "fu"] if key == "fo-fu" else [key]
        return common + [c.box[key]] + [f(r) for r in rels
                                        for f in (lambda r: c.sink[r], lambda r: c.nonempty[r])]

    def _use(self, key):
        """Switch to the solver of one relation ("fo", "fu", "fo-fu") or of plain set queries
        ("sets"). Separate solvers keep each one small: a SAT call assigns every variable of
        its solver, so its cost grows with everything the solver holds."""
        if key == self._ctx_key:
            return
        if self._ctx_key is not None:
            self._ctxs[self._ctx_key] = {k: getattr(self, k) for k in self._CTX_ATTRS}
        self._ctx_key = key
        if key in self._ctxs:
            for k, v in self._ctxs[key].items():
                setattr(self, k, v)
        else:
            self._solver = None
            self._new_solver()

    def _new_solver(self):
        from pysat.solvers import Solver
        if self._solver is not None:
            self._solver.delete()
            self._st["solver_rebuilds"] += 1
        self._solver = Solver(name=self.solver_name)
        if self.solver_options and hasattr(self._solver.solver, "configure"):
            self._solver.solver.configure(dict(self.solver_options))
        self._next = self._n_enc
        self._const = self._fresh()
        self._solver.add_clause([self._const])
        self._var_of: dict[int, int] = {}
        # the relation circuits are encoded once per solver
        self._slit(self._roots(self._ctx_key))
        self._base_vars = self._next

    def _fresh(self) -> int:
        self._next += 1
        return self._next

    def _slit(self, lits):
        """Solver literals of AIG literals (Tseitin-encoding new gates, iteratively)."""
        single = isinstance(lits, int)
        roots = [lits] if single else list(lits)
        aig = self.aig
        todo = []
        var_of = self._var_of
        stack = [r >> 1 for r in roots]
        while stack:                       # gates not yet in the solver, children first
            n = stack[-1]
            if n in var_of or not aig.is_and(n):
                stack.pop()
                continue
            l, r = aig.left[n] >> 1, aig.right[n] >> 1
            pend = [ch for ch in (l, r) if aig.is_and(ch) and ch not in var_of]
            if pend:
                stack.extend(pend)
                continue
            stack.pop()
            v = self._fresh()
            var_of[n] = v
            a = aig.cnf_lit(aig.left[n], var_of, self._const)
            b = aig.cnf_lit(aig.right[n], var_of, self._const)
            todo.append([-v, a])
            todo.append([-v, b])
            todo.append([v, -a, -b])
        if todo:
            self._solver.append_formula(todo)
        out = [aig.cnf_lit(r, self._var_of, self._const) for r in roots]
        return out[0] if single else out

    def _maybe_refresh(self):
        if self._next - self._base_vars > max(self.refresh_vars, self._base_vars):
            self._new_solver()

    def _solve(self, assumptions, lift=False) -> bool:
        if lift:
            self._st["lift_calls"] += 1
        else:
            self._st["sat_calls"] += 1
        res = self._solver.solve(assumptions=assumptions)
        if res is None:
            raise SolverFailure("the SAT solver returned unknown")
        return res

    # -- Boolean operations ----------------------------------------------------------------
    def empty(self):
        return FALSE

    def full(self):
        return TRUE

    def from_mask(self, mask):
        m = np.asarray(mask, dtype=bool)
        assert m.shape == (self.n_cells,), f"mask of shape {m.shape}, expected ({self.n_cells},)"
        return self.aig.cover(self.enc.mask_cubes(m))

    def _cell_codes(self):
        if self._codes is None:
            e = self.enc
            codes = e.code_of_cells(np.arange(self.n_cells))
            self._codes = {v: ((codes >> (v - 1)) & 1).astype(bool)
                           for v in range(1, e.n_index_bits + 1)}
        return self._codes

    def to_mask(self, s):
        """Decode by simulating the formula on every cell's code (∧ validity)."""
        val = self.aig.evaluate([s], self._cell_codes())[0]
        return val & self.enc.valid

    # Bookkeeping that saves SAT calls without changing any set: ``_sup[r]`` holds literals
    # known to contain r (r ⊆ a for r = a ∩ b or a ∖ b, r ⊆ within for an operator result), so
    # ``r ∩ a`` is r itself; ``_union_of`` remembers unions, whose cover is the concatenation.
    def _contains(self, big, small) -> bool:
        return big == TRUE or big == small or big in self._sup.get(small, ())

    def _note_sup(self, r, *sups):
        if r in (TRUE, FALSE):
            return
        acc = set(self._sup.get(r, ()))
        for a in sups:
            if a not in (TRUE, r):
                acc.add(a)
                acc |= self._sup.get(a, frozenset())
        acc.discard(r)
        if len(acc) > 64:           # keep the bookkeeping small (it is only a shortcut)
            acc = set(list(acc)[-64:])
        self._sup[r] = frozenset(acc)

    def union(self, a, b):
        if self._contains(a, b):
            return a
        if self._contains(b, a):
            return b
        out = self._keep_small(self.aig.OR(a, b), a, b)
        if out not in (TRUE, FALSE, a, b):
            self._grown.setdefault(out, (a, b))
            if out not in self._covers:
                self._union_of.setdefault(out, (a, b))
        common = self._sup.get(a, frozenset()) & self._sup.get(b, frozenset())
        if common:
            self._sup[out] = self._sup.get(out, frozenset()) | common
        return out

    def intersection(self, a, b):
        if self._contains(b, a):
            self._st["shortcuts"] += 1
            return a
        if self._contains(a, b):
            self._st["shortcuts"] += 1
            return b
        out = self._keep_small(self.aig.AND(a, b), a, b)
        self._note_sup(out, a, b)
        return out

    def difference(self, a, b):
        out = self._keep_small(self.aig.AND(a, neg(b)), a, b)
        self._note_sup(out, a)
        return out

    # -- compaction ----------------------------------------------------------------------------
    def _size_of(self, lit) -> int:
        n = self._sizes.get(lit >> 1)
        if n is None:
            n = self.aig.size([lit])
            self._sizes[lit >> 1] = n
        return n

    def _keep_small(self, out, a, b):
        """Iterates are re-canonicalised into a SAT-enumerated cube cover when their AIG grows
        (every SAT call pays for the cone of its formulas)."""
        if out >> 1 in self._sizes:
            return out
        est = self._size_of(a) + self._size_of(b) + 1
        if est <= self.compact_gates:
            self._sizes[out >> 1] = est
            return out
        real = self.aig.size([out])
        if real <= self.compact_gates:
            self._sizes[out >> 1] = real
            return out
        small = self.compact(out)
        self._sizes[small >> 1] = self.aig.size([small])
        self._sizes[out >> 1] = self._sizes[small >> 1]
        self._st["compactions"] += 1
        self._compacted[out] = small
        self.compact_gates = max(self.compact_gates, 2 * self._sizes[small >> 1])
        return small

    def compact(self, a) -> int:
        """An equivalent cube cover of a set: its cells enumerated by SAT, each lifted to a cube
        by an unsat core (see :meth:`_enum_cells`); the cover is remembered for later use as a
        predecessor target."""
        if a in (TRUE, FALSE):
            return a
        cubes = self._cover(a)
        out = self.aig.cover(cubes)
        self._covers.setdefault(out, cubes)
        self._st["compaction_cubes"] += len(cubes)
        return out

    def _enum_cells(self, q: int, ctx, blocked=(), fixed=()) -> list[tuple]:
        """Cubes over the state bits covering exactly the grid-cell codes that satisfy ``q``
        (a formula over x): enumerate solutions of ``cell(x) ∧ q`` and lift each solution x* to
        a cube by the unsat core of ``x* ∧ cell(x) ∧ ¬q`` — phantom codes (index ≥ n_d, sink
        bit) are don't-cares, removed cells are not, so every cube is cell-exact and decodes
        into index boxes that may serve as a predecessor target — then block the cube.
        Cubes in ``blocked`` (known to lie inside ``q``) are blocked from the start: the new
        cubes cover the rest (they may overlap the blocked ones). ``fixed`` literals (a block
        of the code space, see :meth:`_box_query`) are assumed and kept in every cube."""
        if q == FALSE:
            return []
        self._use(ctx)
        self._maybe_refresh()
        e = self.enc
        sq, scell = self._slit([q, self.c.cell_x])
        act = self._fresh()
        xs = range(1, e.n_state_bits + 1)
        cubes = []
        solver = self._solver
        self._st["enumerations"] += 1
        for cube in blocked:
            solver.add_clause([-act] + [-l for l in cube])
        fixed = list(fixed)
        while self._solve([sq, scell, act] + fixed):
            m = solver.get_model()
            fix = [m[v - 1] for v in xs]
            ok = self._solve(fix + [-sq, scell], lift=True)
            assert not ok, "lifting query satisfiable"
            fixset = set(fix) - set(fixed)
            cube = [l for l in (solver.get_core() or []) if l in fixset]
            if self.expand and len(cube) > 1:
                cube = self._expand(cube, [-sq, scell] + fixed, fixset)
            cube = tuple(fixed) + tuple(cube)
            cubes.append(cube)
            solver.add_clause([-act] + [-l for l in cube])
        solver.add_clause([-act])
        self._st["cubes"] += len(cubes)
        return cubes

    def _expand(self, cube, frame, fixset):
        """Greedy expansion of a lifted cube towards a larger implicant: drop one literal at a
        time, least significant index bits first, keeping the drop when ``cube ∖ {l} ∧ frame``
        is still unsatisfiable (and narrowing to the new core). Once a bit of a dimension must
        stay, the higher bits of that dimension are kept too (cubes stay box-like and a failed
        trial — a satisfiable call, the expensive kind — is paid once per dimension). The sink
        literal ¬s goes without a call: the frame fixes it."""
        sink = -self.enc.sink_var()
        order = sorted((l for l in cube if l != sink), key=lambda l: self._bit_rank[abs(l)])
        keep = set(order)
        stuck = set()
        for l in order:
            if l not in keep or len(keep) <= 1:
                continue
            d = self._bit_dim[abs(l)]
            if d in stuck:
                continue
            trial = [m for m in order if m in keep and m != l]
            if not self._solve(trial + frame, lift=True):
                core = set(self._solver.get_core() or [])
                keep = {m for m in trial if m in core}
                self._st["expanded"] += 1
            else:
                stuck.add(d)
        return [m for m in order if m in keep]

    def _cover(self, a) -> list[tuple]:
        """The cell-exact cube cover of the set ``a`` (cached; unions concatenate)."""
        got = self._covers.get(a)
        if got is not None:
            return got
        stack = [a]
        while stack:                          # expand remembered unions, children first
            x = stack[-1]
            if x in self._covers:
                stack.pop()
                continue
            if x in self._union_of:
                l, r = self._union_of[x]
                pend = [y for y in (l, r) if y not in self._covers]
                if pend:
                    stack.extend(pend)
                    continue
                self._covers[x] = self._covers[l] + self._covers[r]
                stack.pop()
                continue
            self._st["target_enumerations"] += 1
            self._covers[x] = self._enum_cells(self.aig.AND(self.c.valid_x, x), "sets")
            self._st["cover_cubes"] += len(self._covers[x])
            stack.pop()
        return self._covers[a]

    def _bad_cover(self, a) -> list[tuple]:
        """Cover of the grid cells (removed ones included) outside the set ``a``: the
        successors that make ``F ⊆ a`` fail. When ``a = p ∪ n`` and the cover of ``p`` is
        known, its cubes disjoint from every cube of ``n`` are kept (they lie outside a) and
        only the rest is enumerated."""
        got = self._bad.get(a)
        if got is not None:
            return got
        kept = []
        grown = self._grown.get(a)
        if grown is not None:
            p, n = grown
            if p not in self._bad and n in self._bad:
                p, n = n, p
            if p in self._bad:
                ncov = [self._masks(c) for c in self._cover(n)]
                for c in self._bad[p]:
                    cp, cn = self._masks(c)
                    if all((cp & dn) | (cn & dp) for dp, dn in ncov):
                        kept.append(c)
        self._st["target_enumerations"] += 1
        got = kept + self._enum_cells(neg(self.aig.AND(self.c.valid_x, a)), "sets", kept)
        self._st["cover_cubes"] += len(got) - len(kept)
        self._st["kept_cubes"] += len(kept)
        self._bad[a] = got
        return got

    def _masks(self, cube) -> tuple[int, int]:
        """(positive, negative) literal bit masks of a cube: two cubes are disjoint iff one
        has a literal whose negation the other has."""
        got = self._cube_masks.get(cube)
        if got is None:
            pos = neg_ = 0
            for l in cube:
                if l > 0:
                    pos |= 1 << l
                else:
                    neg_ |= 1 << -l
            got = self._cube_masks[cube] = (pos, neg_)
        return got

    def is_empty(self, a):
        if a == FALSE:
            return True
        self._use("sets")
        self._maybe_refresh()
        return not self._solve(self._slit([self.c.valid_x, a]))

    def equal(self, a, b):
        if a == b:
            return True
        return self.is_empty(self.aig.XOR(a, b))

    def count(self, a):
        return int(np.count_nonzero(self.to_mask(a)))

    def formula_size(self, a) -> int:
        return self.aig.size([a])

    def prime(self, a):
        """The set formula over the successor bits."""
        return self.aig.compose(a, self._prime_sub, self._prime_memo)

    # -- enumeration ---------------------------------------------------------------------------
    def _enumerate(self, guard: int, rel: str, target: int, outside: bool = False) -> list[tuple]:
        """Cubes over (x, u) covering exactly ``{(x,u) ∈ guard | valid(x) ∧ valid(u) ∧
        F_rel(x,u) ∩ target ≠ ∅}`` (``guard`` a formula over x and u, ``target`` over x).
        With ``outside``: successors that are grid cells not in ``valid ∧ target``."""
        if guard == FALSE or target == FALSE:
            return []
        self._use(rel)
        self._maybe_refresh()
        aig, c, e = self.aig, self.c, self.enc
        g = aig.and_all([guard, c.valid_x, c.valid_u])
        core_f = aig.AND(g, c.box[rel])
        if outside:
            q = aig.and_all([core_f, neg(aig.AND(self.prime(target), c.valid_xp)), c.cell_xp])
        else:
            q = aig.and_all([core_f, self.prime(target), c.valid_xp])
        if q == FALSE:
            return []
        # the guard-including negation; invalid (x,u) codes are don't-cares, so the lifted
        # cube may span phantom codes (every query conjoins the validity anyway)
        lift_f = aig.and_all([c.valid_x, c.valid_u, neg(aig.AND(guard, c.box[rel]))])
        sq, sneg = self._slit([q, lift_f])
        act = self._fresh()
        base = [sq, act]
        xs = list(range(1, e.n_state_bits + 1))
        us = [e.input_var(k) for k in range(e.n_input_bits)]
        xps = [e.state_var(*e._bit_owner(j), True) for j in range(e.n_index_bits)] + [e.sink_var(True)]
        keep = set(xs) | set(us)
        cubes = []
        self._st["enumerations"] += 1
        solver = self._solver
        while self._solve(base):
            m = solver.get_model()
            fix = [m[v - 1] for v in xs] + [m[v - 1] for v in us] + [m[v - 1] for v in xps]
            ok = self._solve(fix + [sneg], lift=True)
            assert not ok, "lifting query satisfiable: the solution is not in the guard"
            core = solver.get_core() or []
            keepl = set(l for l in fix if abs(l) in keep)   # x and u literals of the solution
            cube = [l for l in core if l in keepl]
            if self.minimize_cores and len(cube) > 1:
                rest = [l for l in core if l not in keepl]
                if not self._solve(cube + rest, lift=True):
                    cube2 = [l for l in (solver.get_core() or []) if l in keepl]
                    if len(cube2) < len(cube):
                        cube = cube2
            cubes.append(tuple(cube))
            solver.add_clause([-act] + [-l for l in cube])
        solver.add_clause([-act])
        self._st["cubes"] += len(cubes)
        return cubes

    def _pairs_hit(self, guard: int, rel: str, target: int) -> int:
        """{(x,u) ∈ guard | F_rel(x,u) ∩ target ≠ ∅} as a formula over (x, u)."""
        return self.aig.cover(self._enumerate(guard, rel, target))

    def _pairs_subset(self, guard: int, rel: str, target: int, restrict: bool = True) -> int:
        """{(x,u) ∈ guard | F_rel(x,u) ⊆ target} (cells only; the caller excludes sinks): the
        complement inside ``guard`` of the pairs with a successor outside ``target``, after
        restricting the guard to pairs that are empty or hit the target (the frontier band)."""
        aig, c = self.aig, self.c
        g = guard
        if restrict:
            hit = self._pairs_hit(guard, rel, target)
            g = aig.OR(hit, aig.AND(guard, neg(c.nonempty[rel])))
        bad = aig.cover(self._enumerate(g, rel, target, outside=True))
        return aig.AND(g, neg(bad))

    def _ucond(self, u):
        if u is None:
            return self.c.valid_u
        return self.aig.cube(self.enc.input_cube(u))

    def _project(self, lit: int, u) -> int:
        """∃u of a formula over (x, u) (or its cofactor at the given input)."""
        if u is not None:
            return self.c.fix_u(lit, u)
        return self.aig.or_all(self.c.fix_u(lit, uu) for uu in range(self.n_inputs))

    # -- the operators -------------------------------------------------------------------------
    def _timed(self, op, fn):
        t0 = time.perf_counter()
        c0, k0 = self._st["sat_calls"] + self._st["lift_calls"], self._st["cubes"]
        out = fn()
        rec = self._st["operators"].setdefault(op, {"calls": 0, "seconds": 0.0, "sat_calls": 0,
                                                    "cubes": 0})
        rec["calls"] += 1
        rec["seconds"] += time.perf_counter() - t0
        rec["sat_calls"] += self._st["sat_calls"] + self._st["lift_calls"] - c0
        rec["cubes"] += self._st["cubes"] - k0
        return out

    def _guard(self, within, u, no_sink=None):
        aig = self.aig
        g = aig.AND(TRUE if within is None else within, self._ucond(u))
        if no_sink is not None:
            g = aig.AND(g, neg(self.c.sink[no_sink]))
        return g

    # -- the structural engine (box relations) -------------------------------------------------
    def _cube_ranges(self, cube):
        r = self._ranges.get(cube, 0)
        if r == 0:
            rr = self.enc.cube_ranges(cube)
            r = None if rr is None or any(len(x) == 0 for x in rr) else \
                tuple(tuple(x) for x in rr)
            self._ranges[cube] = r
        return r

    def _hits(self, rel: str, u: int, cubes) -> int:
        """``F_rel(x, u) ∩ ∪cubes ≠ ∅`` over x (cubes cell-exact, so no removed cell counts)."""
        parts = []
        for cube in cubes:
            rg = self._cube_ranges(cube)
            if rg is not None:
                parts.append(self.c.meets(rel, u, rg))
        return self.aig.or_all(parts)

    def _stays(self, rel: str, u: int, t) -> int:
        """``F_rel(x, u) ⊆ t`` over x: no sink and no successor cell outside t."""
        return self.aig.AND(neg(self.c.fix_u(self.c.sink[rel], u)),
                            neg(self._hits(rel, u, self._bad_cover(t))))

    def _box_query(self, within, u, per_u) -> int:
        """``{x ∈ within | ∃u. per_u(u)(x)}`` by SAT enumeration over x (lifted cubes).

        With large relation circuits (every SAT call pays for everything its solver holds)
        the code space is split into blocks by the top index bits: the query is cofactored
        per block (``q = ∨_b (block_b ∧ q|_b)``, the bound diagrams fall apart into their
        sub-diagrams) and enumerated in that block's solver, every cube keeping the block."""
        us = range(self.n_inputs) if u is None else [u]
        body = self.aig.or_all(per_u(uu) for uu in us)
        q = self.aig.and_all([self.c.valid_x, TRUE if within is None else within, body])
        if self._blocks is None or q == FALSE:
            cubes = self._enum_cells(q, "x")
        else:
            cubes = []
            for b, (lits, sub) in enumerate(self._blocks):
                qb = self.aig.compose(q, sub, self._block_memo[b])
                if qb != FALSE:
                    cubes += self._enum_cells(qb, f"x/{b}", fixed=lits)
        out = self.aig.cover(cubes)
        self._covers.setdefault(out, cubes)
        if within is not None:
            self._note_sup(out, within)
        return out

    def _increment(self, key, s, within) -> int:
        """Semi-naive evaluation of an operator ``Op(s) = {x | ∃u. A_u(x) ∧ F_u(x) ∩ s ≠ ∅}``
        (pre, and apre/upre with the same T). If the previous call of the same key had
        ``(s₀, w₀, R₀ = Op(s₀) ∩ w₀)``, the new target is ``s = s₀ ∪ d`` and SAT shows
        ``w ⊆ w₀`` and ``w ∩ R₀ = ∅``, then no x of w is in Op(s₀), so a witness u of
        ``x ∈ Op(s)`` meets d: ``Op(s) ∩ w = Op(d) ∩ w`` (d ⊆ s). Returns the target to use."""
        prev = self._last.get(key)
        if prev is None or within is None:
            return s
        s0, w0, r0 = prev
        if s0 == s:
            d = FALSE
        else:
            g = self._grown.get(s)
            if g is None or s0 not in g or s0 == FALSE:
                return s
            d = g[1] if g[0] == s0 else g[0]
        self._st["seminaive_checks"] += 1
        aig = self.aig
        if not (self.is_empty(aig.AND(within, neg(w0))) and self.is_empty(aig.AND(within, r0))):
            return s
        self._st["seminaive"] += 1
        return d

    def _structural(self, rel) -> bool:
        return self.structural and rel in ("fo", "fu")

    # -- the operators -------------------------------------------------------------------------
    def cpre(self, rel, t, u=None, within=None):
        if self._structural(rel):
            return self._timed(f"cpre_{rel}", lambda: self._box_query(
                within, u, lambda uu: self._stays(rel, uu, t)))

        def run():
            return self._project(self._pairs_subset(self._guard(within, u, rel), rel, t), u)
        return self._timed(f"cpre_{rel}", run)

    def pre(self, rel, t, u=None, within=None):
        if self._structural(rel):
            def run():
                key = ("pre", rel, u)
                cov = self._cover(self._increment(key, t, within))
                out = self._box_query(within, u, lambda uu: self._hits(rel, uu, cov)) \
                    if cov else FALSE
                self._last[key] = (t, within, out)
                return out
            return self._timed(f"pre_{rel}", run)
        return self._timed(f"pre_{rel}",
                           lambda: self._project(self._pairs_hit(self._guard(within, u), rel, t), u))

    def _two_stage(self, first, second, t, s, u, within):
        band = self._pairs_hit(self._guard(within, u, second), first, s)
        # the band already lies on the frontier: no restriction to Pre(T) first
        return self._project(self._pairs_subset(band, second, t, restrict=False), u)

    def _mixed(self, stay, hit, t, s, u, within):
        """``∃u. F_stay(x,u) ⊆ t ∧ F_hit(x,u) ∩ s ≠ ∅`` inside ``within``."""
        key = (stay, t, u)
        cov = self._cover(self._increment(key, s, within))
        out = self._box_query(within, u, lambda uu: self.aig.AND(
            self._hits(hit, uu, cov), self._stays(stay, uu, t))) if cov else FALSE
        self._last[key] = (s, within, out)
        return out

    def apre(self, t, s, u=None, within=None):
        """Fo(x,u) ⊆ T (no sink) and Fu(x,u) ∩ S ≠ ∅."""
        if self.structural:
            return self._timed("apre", lambda: self._mixed("fo", "fu", t, s, u, within))
        return self._timed("apre", lambda: self._two_stage("fu", "fo", t, s, u, within))

    def upre(self, t, s, u=None, within=None):
        """Fu(x,u) ⊆ T (no sink) and Fo(x,u) ∩ S ≠ ∅."""
        if self.structural:
            return self._timed("upre", lambda: self._mixed("fu", "fo", t, s, u, within))
        return self._timed("upre", lambda: self._two_stage("fo", "fu", t, s, u, within))

    def stats(self):
        st = dict(self._st)
        st["operators"] = {k: dict(v, seconds=round(v["seconds"], 4))
                           for k, v in self._st["operators"].items()}
        st["aig_nodes"] = self.aig.n_nodes
        self._ctxs[self._ctx_key] = {k: getattr(self, k) for k in self._CTX_ATTRS}
        st["solvers"] = {k: {"vars": v["_solver"].nof_vars(), "clauses": v["_solver"].nof_clauses()}
                         for k, v in self._ctxs.items()}
        st["engine"] = self.name
        return st


class SatQEAlgebra(SatAlgebra):
    """The same operators by z3 quantifier elimination of ∃x′ / ∀x′ (small cases)."""

    name = "sat-qe"
    structural = False

    def __init__(self, abstraction, max_index_bits: int = 14, **kw):
        enc = Encoding(abstraction)
        if enc.n_index_bits > max_index_bits:
            raise SolverFailure(f"sat-qe is for small abstractions: {enc.n_index_bits} index bits "
                                f"> {max_index_bits} (use --backend sat)")
        super().__init__(abstraction, **kw)
        import z3
        self.z3 = z3
        self._zvars = {v: z3.Bool(name) for v, name in enumerate(self.enc.all_vars, start=1)}
        self._zmemo: dict = {}
        self._st["qe_calls"] = 0
        xs = list(range(1, self.enc.n_index_bits + 1))
        self._all_codes = {v: ((np.arange(self.enc.code_space) >> (v - 1)) & 1).astype(bool)
                           for v in xs}

    def _z3(self, lit):
        z3, aig = self.z3, self.aig
        memo = self._zmemo

        def term(l):
            n = l >> 1
            if n == 0:
                t = z3.BoolVal(False)
            elif n in aig.input_var:
                t = self._zvars[aig.input_var[n]]
            else:
                t = memo[n]
            return z3.Not(t) if l & 1 else t

        for n in aig.cone([lit]):
            if n not in memo:
                memo[n] = z3.And(term(aig.left[n]), term(aig.right[n]))
        return term(lit)

    def _from_z3(self, expr) -> int:
        """A quantifier-free z3 Boolean term → AIG literal (iterative)."""
        z3, aig = self.z3, self.aig
        names = {name: v for v, name in enumerate(self.enc.all_vars, start=1)}
        memo = {}
        stack = [expr]
        while stack:
            t = stack[-1]
            key = t.get_id()
            if key in memo:
                stack.pop()
                continue
            kids = [ch for ch in t.children() if ch.get_id() not in memo]
            if kids:
                stack.extend(kids)
                continue
            stack.pop()
            ch = [memo[c.get_id()] for c in t.children()]
            if z3.is_true(t):
                r = TRUE
            elif z3.is_false(t):
                r = FALSE
            elif z3.is_const(t):
                r = aig.var(names[str(t)])
            elif z3.is_not(t):
                r = neg(ch[0])
            elif z3.is_and(t):
                r = aig.and_all(ch)
            elif z3.is_or(t):
                r = aig.or_all(ch)
            elif z3.is_app_of(t, z3.Z3_OP_IFF) or z3.is_eq(t):
                r = neg(aig.XOR(ch[0], ch[1]))
            elif z3.is_app_of(t, z3.Z3_OP_XOR):
                r = aig.XOR(ch[0], ch[1])
            elif z3.is_app_of(t, z3.Z3_OP_ITE):
                r = aig.MUX(ch[0], ch[1], ch[2])
            elif z3.is_implies(t):
                r = aig.OR(neg(ch[0]), ch[1])
            else:
                raise SolverFailure(f"unexpected term from z3 qe: {t.decl()}")
            memo[key] = r
        return memo[expr.get_id()]

    def _qe(self, body, forall: bool) -> int:
        z3 = self.z3
        e = self.enc
        xps = [self._zvars[e.state_var(*e._bit_owner(j), True)] for j in range(e.n_index_bits)]
        xps.append(self._zvars[e.sink_var(True)])
        q = z3.ForAll(xps, body) if forall else z3.Exists(xps, body)
        self._st["qe_calls"] += 1
        goal = z3.Goal()
        goal.add(q)
        res = z3.Then(z3.Tactic("simplify"), z3.Tactic("qe"), z3.Tactic("simplify"))(goal)
        parts = [f for sub in res for f in sub]
        out = self.aig.and_all(self._from_z3(f) for f in parts) if parts else TRUE
        return self._canonical(out)

    def _canonical(self, lit) -> int:
        """Re-canonicalise: the exact cube cover of the set's truth table over index codes."""
        e = self.enc
        vals = self.aig.evaluate([lit], self._all_codes)[0]
        cm = vals & e.valid_code_mask()
        return self.aig.cover(e.code_mask_cubes(cm))

    def _per_input(self, guard, fn) -> int:
        """OR over inputs of (u-code ∧ canonical(guard[u] ∧ valid ∧ fn(u))), over (x, u)."""
        c, aig = self.c, self.aig
        out = FALSE
        for uu in range(self.n_inputs):
            gu = c.fix_u(guard, uu)
            if gu == FALSE:
                continue
            part = self._canonical(aig.and_all([gu, c.valid_x, fn(uu)]))
            out = aig.OR(out, aig.AND(self._ucond(uu), part))
        return out

    def _pairs_hit(self, guard, rel, target):
        """∃x′. F(x,u,x′) ∧ target(x′) ∧ valid(x′), eliminated by z3 per input."""
        if guard == FALSE or target == FALSE:
            return FALSE
        c, aig = self.c, self.aig
        tp = self.prime(target)
        return self._per_input(guard, lambda uu: self._qe(self._z3(
            aig.and_all([c.fix_u(c.box[rel], uu), tp, c.valid_xp])), forall=False))

    def _pairs_subset(self, guard, rel, target, restrict=True):
        """∀x′. (F(x,u,x′) ∧ valid(x′)) → target(x′), eliminated by z3 per input (an empty
        successor set satisfies it vacuously)."""
        if guard == FALSE:
            return FALSE
        c, aig = self.c, self.aig
        tp = self.prime(target)
        return self._per_input(guard, lambda uu: self._qe(self._z3(
            aig.OR(neg(aig.AND(c.fix_u(c.box[rel], uu), c.cell_xp)),
                   aig.AND(tp, c.valid_xp))), forall=True))


@register("sat")
def _factory(abstraction, **options):
    return SatAlgebra(abstraction, **options)


@register("sat-qe")
def _factory_qe(abstraction, **options):
    return SatQEAlgebra(abstraction, **options)
