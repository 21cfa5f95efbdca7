"""The conditions of a certificate (SPEC §10) as incremental SAT queries over the SAT backend's
encoding (docs/checking.md, "The SAT queries").

W̲, the allowed inputs A_u, the rank layers ``L_k = {x ∈ W̲ | r(x) = k}`` and B̲ become formulas
over the state bits of :class:`~satsynth.algebra.encoding.Encoding` (reduced decision diagrams
of their code masks, in one :class:`~satsynth.algebra.aig.AIG`); the relations are the SAT
backend's circuits (:class:`~satsynth.algebra.sat_circuits.Circuits`), whose
``hits(rel, u, cover)`` is ``F_rel(x, u) ∩ T ≠ ∅`` with ∃x′ eliminated structurally for a
cube cover of T. Every query is the **negation** of a condition, asked of one incremental
solver (:class:`~satsynth.algebra.sat_solver.SolverContext`) under an assumption; UNSAT means
the condition holds, a model is a counterexample cell (and, where the query ranges over the
inputs, the input, read from the encoding's input bits):

* domain (one query): ``W̲(x) ∧ (¬state(x) ∨ ¬∨_u A_u(x) ∨ unranked(x))``;
* closure (one query per input u): ``state(x) ∧ A_u(x) ∧ (sink_Fo(x,u) ∨ Fo(x,u) ∩ ¬W̲ ≠ ∅)``;
* rank (one query): ``state(x) ∧ W̲(x) ∧ (L_0(x) ⊕ B̲(x))``;
* progress (one query per rank layer k > 0): ``L_k(x) ∧ ∨_u [u ∧ A_u(x) ∧ ¬∨_{j<k} hits(Fu, u,
  L_j) ∧ (sink_Fo ∨ hits(Fo, u, ¬ranked) ∨ ∨_{j≥k} hits(Fo, u, L_j))]`` — "Fu meets no lower
  layer, and Fo leaves the lower layers"; the per-layer hits are built once and combined by
  prefix and suffix disjunctions, so the queries share every gate.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import BoxRelation
from ..algebra.aig import AIG, FALSE, neg
from ..algebra.encoding import Encoding
from ..algebra.sat_circuits import Circuits
from ..algebra.sat_solver import SolverContext
from ..errors import SpecError


@dataclass
class SatAnswer:
    """One condition's SAT verdict: ``None`` for holds (every query UNSAT), else the
    counterexample's cell and input (None where the query does not range over inputs)."""

    condition: str
    queries: int = 0
    counterexample: tuple[int, int | None] | None = None
    seconds: float = 0.0


@dataclass
class SatCheck:
    """The SAT side of the checker for one abstraction and certificate (module docstring)."""

    abstraction: Abstraction
    w_under: np.ndarray
    allowed: np.ndarray
    rank: np.ndarray
    counters: dict = field(default_factory=lambda: {"sat_calls": 0, "lift_calls": 0,
                                                    "solver_rebuilds": 0})

    def __post_init__(self):
        a = self.abstraction
        if not (isinstance(a.f_over, BoxRelation) and isinstance(a.f_under, BoxRelation)):
            raise SpecError("spec", "check needs a grid abstraction (index-box relations)",
                            "give a system spec")
        t0 = time.perf_counter()
        self.enc = e = Encoding(a)
        self.aig = AIG()
        self.c = Circuits(e, self.aig)
        self.ctx = SolverContext(self.aig, lambda: [self.c.valid_x], len(e.all_vars),
                                 self.counters)
        valid = np.asarray(a.valid, dtype=bool)
        self.w_all = np.asarray(self.w_under, dtype=bool)
        self.w = self.w_all & valid
        self.A = np.asarray(self.allowed, dtype=bool) & self.w[:, None]
        self.r = np.asarray(self.rank, dtype=np.int64)
        self.ranked = self.w & (self.r >= 0)
        self.setup_seconds = time.perf_counter() - t0

    # -- formulas ------------------------------------------------------------------------------
    def cells(self, mask: np.ndarray) -> int:
        """A set of grid cells (removed ones included) as a formula over the index bits."""
        return self.aig.from_truth_table(self.enc.code_mask(mask), self.c.x_bits)

    def cover(self, mask: np.ndarray) -> list[tuple]:
        """An exact cube cover of a set of grid cells (removed ones included)."""
        return self.enc.code_mask_cubes(self.enc.code_mask(mask))

    def input_lit(self, u: int) -> int:
        """The input code of u on the encoding's input bits."""
        return self.aig.cube(self.enc.input_cube(u))

    def hits(self, rel: str, u: int, cubes: list[tuple]) -> int:
        """``F_rel(x, u) ∩ ∪cubes ≠ ∅`` over x (the SAT backend's structural ∃x′)."""
        return self.c.hits(rel, u, cubes) if cubes else FALSE

    # -- solving -------------------------------------------------------------------------------
    def _cell_of_model(self) -> tuple[int, int]:
        """The cell (removed or not) and the input code of the solver's model."""
        e = self.enc
        m = self.ctx.solver.get_model()
        val = {abs(v): v > 0 for v in m}
        idx = []
        for d in range(e.dim):
            idx.append(sum(1 << k for k in range(e.bits[d]) if val.get(e.state_var(d, k), False)))
        cell = int(e.flat(np.array(idx))) if all(i < n for i, n in zip(idx, e.n)) else -1
        u = sum(1 << k for k in range(e.n_input_bits) if val.get(e.input_var(k), False))
        return cell, u

    def ask(self, q: int) -> tuple[int, int] | None:
        """One SAT call on the negation ``q`` of a condition: None if UNSAT, else the model's
        (cell, input code)."""
        if q == FALSE:
            return None
        (lit,) = self.ctx.encode([q])
        if not self.ctx.solve([lit]):
            return None
        return self._cell_of_model()

    # -- the conditions ------------------------------------------------------------------------
    def domain(self) -> SatAnswer:
        """Every cell of W̲ a state, with an allowed input and a rank (one query)."""
        t0 = time.perf_counter()
        aig, c = self.aig, self.c
        any_input = aig.or_all(self.cells(self.A[:, u]) for u in range(self.A.shape[1]))
        unranked = self.cells(self.w_all & (self.r < 0))
        bad = aig.or_all([neg(c.valid_x), neg(any_input), unranked])
        q = aig.and_all([c.cell_x, self.cells(self.w_all), bad])
        got = self.ask(q)
        return SatAnswer("domain", 1, None if got is None else (got[0], None),
                         time.perf_counter() - t0)

    def closure(self) -> SatAnswer:
        """``φ ∉ Fo(x, u) ⊆ W̲`` for every allowed pair (one query per input)."""
        t0 = time.perf_counter()
        aig, c = self.aig, self.c
        outside = self.cover(~self.w)
        ans = SatAnswer("closure")
        for u in range(self.A.shape[1]):
            if not self.A[:, u].any():
                continue
            leave = aig.OR(c.fix_u(c.sink["fo"], u), self.hits("fo", u, outside))
            ans.queries += 1
            got = self.ask(aig.and_all([c.valid_x, self.cells(self.A[:, u]), leave]))
            if got is not None:
                ans.counterexample = (got[0], u)
                break
        ans.seconds = time.perf_counter() - t0
        return ans

    def rank_zero(self) -> SatAnswer:
        """``r(x) = 0`` iff ``x ∈ B̲`` on W̲ (one query)."""
        t0 = time.perf_counter()
        aig, c = self.aig, self.c
        r0 = self.cells(self.w & (self.r == 0))
        b = self.cells(np.asarray(self.abstraction.b_under, dtype=bool))
        got = self.ask(aig.and_all([c.valid_x, self.cells(self.w), aig.XOR(r0, b)]))
        return SatAnswer("rank", 1, None if got is None else (got[0], None),
                         time.perf_counter() - t0)

    def progress(self) -> SatAnswer:
        """Apre or Cpre progress from every ranked cell of W̲ (one query per rank layer)."""
        t0 = time.perf_counter()
        aig, c = self.aig, self.c
        U = self.A.shape[1]
        ks = np.unique(self.r[self.ranked])
        layers = [self.cover(self.ranked & (self.r == k)) for k in ks]
        inputs = [u for u in range(U) if self.A[:, u].any()]
        fu_hit = {u: [self.hits("fu", u, cv) for cv in layers] for u in inputs}
        fo_hit = {u: [self.hits("fo", u, cv) for cv in layers] for u in inputs}
        unranked = self.cover(~self.ranked)
        leave = {u: aig.OR(c.fix_u(c.sink["fo"], u), self.hits("fo", u, unranked))
                 for u in inputs}
        A_lit = {u: self.cells(self.A[:, u]) for u in inputs}
        # prefix (Fu meets a lower layer) and suffix (Fo meets this layer or a higher one)
        below = {u: [FALSE] for u in inputs}
        above = {u: [FALSE] for u in inputs}
        for u in inputs:
            for h in fu_hit[u][:-1]:
                below[u].append(aig.OR(below[u][-1], h))
            for h in reversed(fo_hit[u]):
                above[u].append(aig.OR(above[u][-1], h))
            above[u] = above[u][::-1]          # above[u][i] = ∨_{j ≥ i} fo_hit[u][j]
        ans = SatAnswer("progress")
        for i, k in enumerate(ks):
            if k <= 0:
                continue
            layer = self.cells(self.ranked & (self.r == k))
            fail = aig.or_all(aig.and_all([self.input_lit(u), A_lit[u], neg(below[u][i]),
                                           aig.OR(leave[u], above[u][i])]) for u in inputs)
            ans.queries += 1
            got = self.ask(aig.and_all([c.valid_x, layer, fail]))
            if got is not None:
                ans.counterexample = got
                break
        ans.seconds = time.perf_counter() - t0
        return ans

    def run(self) -> dict[str, SatAnswer]:
        """Every condition, in the order of :data:`~.check_conditions.CONDITIONS`."""
        return {"domain": self.domain(), "closure": self.closure(), "rank": self.rank_zero(),
                "progress": self.progress()}

    def stats(self) -> dict:
        """SAT calls, AIG nodes and the solver's size."""
        return {"sat_calls": self.counters["sat_calls"], "aig_nodes": self.aig.n_nodes,
                "setup_seconds": round(self.setup_seconds, 3), **self.ctx.size()}

