"""The SAT backend's quantifier-elimination twin (``--backend sat-qe``, docs/sat-backend.md).

The same sets and circuits as :class:`~satsynth.algebra.sat.SatAlgebra`, but the per-pair
predecessor parts ``∃x′. F(x,u,x′) ∧ T(x′)`` and ``∀x′. F(x,u,x′) → T(x′)`` are computed by z3
quantifier elimination (tactic ``qe``) per input, and every result is re-canonicalised into a
cube cover (:meth:`Encoding.code_mask_cubes <satsynth.algebra.encoding.Encoding.code_mask_cubes>`
of its truth table) so iterates do not grow. For small abstractions: a check of the SAT engine.
"""
from __future__ import annotations

import numpy as np

from ..errors import SolverError
from .aig import FALSE, TRUE, neg
from .encoding import Encoding
from .protocol import register
from .sat import SatAlgebra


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
        self.counters["qe_calls"] = 0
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
        """A quantifier-free z3 Boolean term → AIG literal (iterative). Each node is visited
        once and asked for its declaration kind and its children once: the z3 Python API costs
        microseconds per call, and this conversion dominated sat-qe's time (docs/performance.md)."""
        z3, aig = self.z3, self.aig
        names = {name: v for v, name in enumerate(self.enc.all_vars, start=1)}
        K = {k: getattr(z3, k) for k in ("Z3_OP_TRUE", "Z3_OP_FALSE", "Z3_OP_UNINTERPRETED",
                                         "Z3_OP_NOT", "Z3_OP_AND", "Z3_OP_OR", "Z3_OP_IFF",
                                         "Z3_OP_EQ", "Z3_OP_XOR", "Z3_OP_ITE", "Z3_OP_IMPLIES")}
        memo: dict[int, int] = {}
        kids_of: dict[int, list] = {}
        stack = [expr]
        while stack:
            t = stack[-1]
            key = t.get_id()
            if key in memo:
                stack.pop()
                continue
            kids = kids_of.get(key)
            if kids is None:
                kids = kids_of[key] = t.children()
                todo = [c for c in kids if c.get_id() not in memo]
                if todo:
                    stack.extend(todo)
                    continue
            stack.pop()
            ch = [memo[c.get_id()] for c in kids]
            k = t.decl().kind()
            if k == K["Z3_OP_TRUE"]:
                r = TRUE
            elif k == K["Z3_OP_FALSE"]:
                r = FALSE
            elif k == K["Z3_OP_UNINTERPRETED"] and not kids:
                r = aig.var(names[str(t)])
            elif k == K["Z3_OP_NOT"]:
                r = neg(ch[0])
            elif k == K["Z3_OP_AND"]:
                r = aig.and_all(ch)
            elif k == K["Z3_OP_OR"]:
                r = aig.or_all(ch)
            elif k in (K["Z3_OP_IFF"], K["Z3_OP_EQ"]):
                r = neg(aig.XOR(ch[0], ch[1]))
            elif k == K["Z3_OP_XOR"]:
                r = aig.XOR(ch[0], ch[1])
            elif k == K["Z3_OP_ITE"]:
                r = aig.MUX(ch[0], ch[1], ch[2])
            elif k == K["Z3_OP_IMPLIES"]:
                r = aig.OR(neg(ch[0]), ch[1])
            else:
                raise SolverError(f"unexpected term from z3 qe: {t.decl()}")
            memo[key] = r
            del kids_of[key]
        return memo[expr.get_id()]

    def _qe(self, body, forall: bool) -> int:
        z3 = self.z3
        e = self.enc
        xps = [self._zvars[e.state_var(*e.bit_owner(j), True)] for j in range(e.n_index_bits)]
        xps.append(self._zvars[e.sink_var(True)])
        q = z3.ForAll(xps, body) if forall else z3.Exists(xps, body)
        self.counters["qe_calls"] += 1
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
            out = aig.OR(out, aig.AND(self.input_lit(uu), part))
        return out

    def pairs_hit(self, guard, rel, target):
        """∃x′. F(x,u,x′) ∧ target(x′) ∧ valid(x′), eliminated by z3 per input."""
        if guard == FALSE or target == FALSE:
            return FALSE
        c, aig = self.c, self.aig
        tp = self.prime(target)
        return self._per_input(guard, lambda uu: self._qe(self._z3(
            aig.and_all([c.fix_u(c.box[rel], uu), tp, c.valid_xp])), forall=False))

    def pairs_subset(self, guard, rel, target, restrict=True):
        """∀x′. (F(x,u,x′) ∧ valid(x′)) → target(x′), eliminated by z3 per input (an empty
        successor set satisfies it vacuously)."""
        if guard == FALSE:
            return FALSE
        c, aig = self.c, self.aig
        tp = self.prime(target)
        return self._per_input(guard, lambda uu: self._qe(self._z3(
            aig.OR(neg(aig.AND(c.fix_u(c.box[rel], uu), c.cell_xp)),
                   aig.AND(tp, c.valid_xp))), forall=True))


@register("sat-qe")
def _factory_qe(abstraction, **options):
    return SatQEAlgebra(abstraction, **options)
