"""The SAT backend's quantifier-elimination twin (``--backend sat-qe``, docs/sat-backend.md).

The same sets and circuits as :class:`~satsynth.algebra.sat.SatAlgebra`, but the per-pair
predecessor parts of SPEC §4 — ``∃x′. F(x,u,x′) ∧ T(x′)`` (Pre) and ``∀x′. F(x,u,x′) → T(x′)``
(Cpre, as ``¬∃x′. F ∧ (cells ∖ T)(x′)``) — are computed by z3 quantifier elimination (tactic
``qe``) per input. For box relations, whose circuits are checked to be products over the
dimensions, ∃x′ is taken one dimension and one cube of the target's exact cover at a time
(:mod:`satsynth.algebra.sat_qe_dims`: one elimination per (dimension, cube factor) for the
whole run); other relations (finite abstractions) are eliminated as one formula, remembered by
the body's literal and by frontier for a recorded union. Every result, and every union,
intersection and difference, is re-canonicalised into the reduced decision diagram of its truth
table over the index codes (:mod:`satsynth.algebra.sat_qe_tables`: incremental tables; the
diagram remembered by table, so equal sets are equal literals and the remembered operator
results of :class:`SatAlgebra` — the controller's replay of W̲'s last μ-loop — cost nothing);
emptiness
and compaction come from the same tables. For small abstractions (≤ 14 index bits): a check of
the SAT engine.
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import SolverError
from .aig import FALSE, TRUE, bits_as_int, neg
from .encoding import Encoding
from .protocol import register
from .sat import SatAlgebra
from .sat_qe_dims import DimensionQE
from .sat_qe_tables import CodeTables


class SatQEAlgebra(SatAlgebra):
    """The SAT backend's operators by z3 quantifier elimination of ∃x′ / ∀x′ (module
    docstring; small cases: at most ``max_index_bits`` index bits)."""

    name = "sat-qe"
    structural = False

    def __init__(self, abstraction, max_index_bits: int = 14, **kw):
        enc = Encoding(abstraction)
        if enc.n_index_bits > max_index_bits:
            raise SolverError(f"sat-qe is for small abstractions: {enc.n_index_bits} index bits "
                              f"> {max_index_bits} (use --backend sat)")
        super().__init__(abstraction, **kw)
        import z3
        self.z3 = z3
        self._zvars = {v: z3.Bool(name) for v, name in enumerate(self.enc.all_vars, start=1)}
        self._zmemo: dict = {}
        self._znots: dict = {}
        self._zctx = z3.main_ctx()
        self._zfalse = z3.BoolVal(False)
        self._tactic = z3.Then(z3.Tactic("simplify"), z3.Tactic("qe"), z3.Tactic("simplify"))
        self._znames = {name: v for v, name in enumerate(self.enc.all_vars, start=1)}
        self.counters["qe_calls"] = 0
        self.counters["qe_hits"] = 0
        self.counters["qe_cpu_seconds"] = 0.0
        self._qe_memo: dict[tuple[int, bool], int] = {}
        self._hits: dict[tuple[str, int, int], int] = {}     # (rel, u, target) -> ∃x′ part
        self.counters["qe_frontier"] = 0
        e = self.enc
        xs = list(range(1, e.n_index_bits + 1))
        self._all_codes = {v: ((np.arange(e.code_space) >> (v - 1)) & 1).astype(bool)
                           for v in xs}
        self._valid_codes = e.valid_code_mask()
        self._cell_codes_mask = e.code_mask(np.ones(e.n_cells, dtype=bool))
        self.tables = CodeTables(e, self.aig)
        self._succ: dict[tuple, list] = {}            # (target, outside) -> successor cubes
        self._dim_parts: dict[tuple, np.ndarray] = {}
        self.dims = DimensionQE(e, self.aig, self.c, self._eliminate_lit, self._declare,
                                self._all_codes, self.n_inputs,
                                lambda a, b: not self.satisfiable([self.aig.XOR(a, b)]))

    def _z3(self, lit):
        """An AIG literal as a z3 Boolean term (its gates memoized; built on z3's C API)."""
        z3, aig = self.z3, self.aig
        C, ctx = z3.z3core, self._zctx
        cref = ctx.ref()
        memo = self._zmemo
        nots = self._znots

        def term(l):
            n = l >> 1
            if n == 0:
                t = self._zfalse
            elif n in aig.input_var:
                t = self._zvars[aig.input_var[n]]
            else:
                t = memo[n]
            if l & 1:
                got = nots.get(n)
                if got is None:
                    got = nots[n] = z3.BoolRef(C.Z3_mk_not(cref, t.as_ast()), ctx)
                return got
            return t

        pair = z3.Ast * 2
        for n in aig.cone([lit]):
            if n not in memo:
                memo[n] = z3.BoolRef(C.Z3_mk_and(cref, 2, pair(term(aig.left[n]).as_ast(),
                                                               term(aig.right[n]).as_ast())), ctx)
        return term(lit)

    def _from_z3(self, expr) -> int:
        """A quantifier-free z3 Boolean term → AIG literal (iterative, on z3's C API: the
        Python wrappers' checks per node cost 15× the elimination itself)."""
        z3, aig = self.z3, self.aig
        C = z3.z3core
        ctx = expr.ctx_ref()
        names = self._znames
        memo: dict[int, int] = {}
        args_of: dict[int, list] = {}
        stack = [expr.as_ast()]
        while stack:
            a = stack[-1]
            key = C.Z3_get_ast_id(ctx, a)
            if key in memo:
                stack.pop()
                continue
            got = args_of.get(key)
            if got is None:
                if C.Z3_get_ast_kind(ctx, a) != z3.Z3_APP_AST:
                    raise SolverError("unexpected term from z3 qe: not an application")
                args = [C.Z3_get_app_arg(ctx, a, i) for i in range(C.Z3_get_app_num_args(ctx, a))]
                got = args_of[key] = [args, [C.Z3_get_ast_id(ctx, b) for b in args]]
            todo = [b for b, k in zip(*got) if k not in memo]
            if todo:
                stack.extend(todo)
                continue
            stack.pop()
            ch = [memo[k] for k in got[1]]
            decl = C.Z3_get_app_decl(ctx, a)
            kind = C.Z3_get_decl_kind(ctx, decl)
            if kind == z3.Z3_OP_TRUE:
                r = TRUE
            elif kind == z3.Z3_OP_FALSE:
                r = FALSE
            elif kind == z3.Z3_OP_UNINTERPRETED and not ch:
                r = aig.var(names[C.Z3_get_symbol_string(ctx, C.Z3_get_decl_name(ctx, decl))])
            elif kind == z3.Z3_OP_NOT:
                r = neg(ch[0])
            elif kind == z3.Z3_OP_AND:
                r = aig.and_all(ch)
            elif kind == z3.Z3_OP_OR:
                r = aig.or_all(ch)
            elif kind in (z3.Z3_OP_IFF, z3.Z3_OP_EQ) and len(ch) == 2:
                r = neg(aig.XOR(ch[0], ch[1]))
            elif kind in (z3.Z3_OP_XOR, z3.Z3_OP_DISTINCT) and len(ch) == 2:
                r = aig.XOR(ch[0], ch[1])
            elif kind == z3.Z3_OP_ITE:
                r = aig.MUX(ch[0], ch[1], ch[2])
            elif kind == z3.Z3_OP_IMPLIES:
                r = aig.OR(neg(ch[0]), ch[1])
            else:
                raise SolverError(f"unexpected term from z3 qe: operator kind {kind}")
            memo[key] = r
        return memo[C.Z3_get_ast_id(ctx, expr.as_ast())]

    def _qe_of(self, lit: int, forall: bool) -> int:
        """``∃x′``/``∀x′`` of the formula ``lit`` over (x, x′), canonical, remembered by the
        literal: the body of a per-input part depends only on the relation, the input and the
        target — not on the guard — so W̲'s inner loop (``∀x′. Fo → Y′`` for one Y), the
        controller's per-input queries and its replay reuse the eliminations."""
        key = (lit, forall)
        got = self._qe_memo.get(key)
        if got is None:
            c0 = time.process_time()
            if forall:      # ∀x′. φ = ¬∃x′. ¬φ: z3's qe of ∃ is the faster (and steadier) one
                got = self._canonical(neg(self._qe(self._z3(neg(lit)), False)))
            else:
                got = self._qe(self._z3(lit), False)
            self._qe_memo[key] = got
            self.counters["qe_cpu_seconds"] += time.process_time() - c0
        else:
            self.counters["qe_hits"] += 1
        return got

    def _qe(self, body, forall: bool) -> int:
        e = self.enc
        xps = [e.state_var(*e.bit_owner(j), True) for j in range(e.n_index_bits)]
        return self._canonical(self._eliminate(body, xps + [e.sink_var(True)], forall))

    def _eliminate(self, body, qvars, forall: bool = False) -> int:
        """``∃qvars. body`` (``∀`` if ``forall``) of a z3 term by z3's ``qe`` tactic, as an
        AIG literal (not canonicalised)."""
        z3 = self.z3
        xs = [self._zvars[v] for v in qvars]
        q = z3.ForAll(xs, body) if forall else z3.Exists(xs, body)
        self.counters["qe_calls"] += 1
        goal = z3.Goal()
        goal.add(q)
        res = self._tactic(goal)
        parts = [f for sub in res for f in sub]
        return self.aig.and_all(self._from_z3(f) for f in parts) if parts else TRUE

    def _eliminate_lit(self, lit: int, qvars) -> int:
        """``∃qvars`` of an AIG literal by z3 (the per-dimension eliminations of
        :class:`~satsynth.algebra.sat_qe_dims.DimensionQE`), its CPU counted."""
        c0 = time.process_time()
        out = self._eliminate(self._z3(lit), qvars)
        self.counters["qe_cpu_seconds"] += time.process_time() - c0
        return out

    def _declare(self, v: int, name: str) -> None:
        """A placeholder variable known to the translations between the AIG and z3."""
        self._zvars[v] = self.z3.Bool(name)
        self._znames[name] = v

    def _table(self, lit) -> np.ndarray:
        """The truth table of a formula over x on every index code (:mod:`.sat_qe_tables`)."""
        return self.tables.table(lit)

    def _cover_of(self, table: np.ndarray) -> int:
        """The canonical formula of a truth table's valid codes (one literal per set)."""
        return self.tables.cover_of(bits_as_int(table))

    def _canonical(self, lit) -> int:
        """Re-canonicalise: the decision diagram of the set's truth table over index codes."""
        return self._cover_of(self._table(lit))

    def _per_input(self, guard, fn) -> int:
        """OR over inputs of (u-code ∧ canonical(guard[u] ∧ valid ∧ fn(u))), over (x, u);
        ``fn(u)`` is a truth table over the index codes."""
        c, aig = self.c, self.aig
        out = FALSE
        for uu in range(self.n_inputs):
            gu = c.fix_u(guard, uu)
            if gu == FALSE:
                continue
            part = self._cover_of(self._table(aig.AND(gu, c.valid_x)) & fn(uu))
            out = aig.OR(out, aig.AND(self.input_lit(uu), part))
        return out

    def _successors(self, target: int, outside: bool) -> list:
        """The exact cube cover over (x′, s′) of the valid codes of ``target`` or, with
        ``outside``, of the grid cells (removed ones included) not in it."""
        key = (target, outside)
        got = self._succ.get(key)
        if got is None:
            cm = self._table(target) & self._valid_codes
            if outside:
                cm = self._cell_codes_mask & ~cm
            got = self._succ[key] = self.enc.code_mask_cubes(cm, primed=True)
        return got

    def _exists(self, rel: str, u: int, target: int, outside: bool) -> np.ndarray:
        """``∃x′. F_rel,u(x,x′) ∧ S(x′)`` per dimension (:mod:`.sat_qe_dims`), S the target's
        valid codes or the cells outside it; remembered by (rel, u, target)."""
        key = (rel, u, target, outside)
        got = self._dim_parts.get(key)
        if got is None:
            got = self._dim_parts[key] = self.dims.exists(rel, u, self._successors(target, outside))
        return got

    def pairs_hit(self, guard, rel, target):
        """∃x′. F(x,u,x′) ∧ target(x′) ∧ valid(x′), eliminated by z3 per input."""
        if guard == FALSE or target == FALSE:
            return FALSE
        if rel in self.dims.product:
            return self._per_input(guard, lambda uu: self._exists(rel, uu, target, False))
        return self._per_input(guard, lambda uu: self._table(self._hit_part(rel, uu, target)))

    def _hit_part(self, rel: str, u: int, target: int) -> int:
        """``∃x′. F_u(x,x′) ∧ target(x′) ∧ valid(x′)``, canonical, as one elimination (the
        relations without the product form). ∃ distributes over ∨, so
        for a recorded union ``target = a ∪ b`` whose part ``a`` was eliminated before (a
        μ-loop's ``Z ∪ new``) only ``b`` is eliminated: the frontier, not the whole iterate.
        Remembered by the target's literal and by its canonical cover's (one literal per set),
        so that the same set built anew — a product translation in the controller's replay —
        is not eliminated again."""
        key = (rel, u, target)
        got = self._hits.get(key)
        if got is not None:
            return got
        canon = self._canonical(target)   # hash-consed: one literal per set
        got = self._hits.get((rel, u, canon))
        grown = self.covers.grown.get(target)
        if got is not None:
            self.counters["qe_hits"] += 1
        elif grown is not None and any((rel, u, p) in self._hits for p in grown):
            got = self._canonical(self.aig.OR(*(self._hit_part(rel, u, p) for p in grown)))
            self.counters["qe_frontier"] += 1
        else:
            c, aig = self.c, self.aig
            got = self._qe_of(aig.and_all([c.fix_u(c.box[rel], u), self.prime(canon),
                                          c.valid_xp]), forall=False)
        self._hits[key] = self._hits[(rel, u, canon)] = got
        return got

    def pairs_subset(self, guard, rel, target, restrict=True):
        """∀x′. (F(x,u,x′) ∧ valid(x′)) → target(x′), eliminated by z3 per input (an empty
        successor set satisfies it vacuously): ``¬∃x′. F ∧ (cells ∖ target)(x′)``."""
        if guard == FALSE:
            return FALSE
        if rel in self.dims.product:
            return self._per_input(guard, lambda uu: ~self._exists(rel, uu, target, True))
        c, aig = self.c, self.aig
        tp = self.prime(self._canonical(target))
        return self._per_input(guard, lambda uu: self._table(self._qe_of(
            aig.OR(neg(aig.AND(c.fix_u(c.box[rel], uu), c.cell_xp)),
                   aig.AND(tp, c.valid_xp)), forall=True)))

    # sat-qe is for small abstractions: emptiness and compaction from the truth tables
    def is_empty(self, a) -> bool:
        """Does the set have no valid code? (its truth table; exact)"""
        return not (self.tables.bits(a) & self.tables.valid)

    def _keep_small(self, out, a, b, how: str):
        """Every union, intersection and difference is re-canonicalised (its truth table is
        incremental, its diagram remembered by table): no AIG size walk decides it, and equal
        sets are equal literals, so the remembered operator results hit more often."""
        return self._canonical(out) if out not in (TRUE, FALSE) else out

    def compact(self, a: int) -> int:
        """The canonical formula of a set (its truth table's decision diagram), not a SAT
        enumeration: the iterate stays a formula, and equal sets get one literal."""
        if a in (TRUE, FALSE):
            return a
        return self._canonical(a)

    def stats(self) -> dict:
        st = super().stats()
        st.update(self.dims.stats())
        st["qe_cpu_seconds"] = round(st["qe_cpu_seconds"], 4)
        return st


@register("sat-qe")
def _factory_qe(abstraction, **options):
    return SatQEAlgebra(abstraction, **options)
