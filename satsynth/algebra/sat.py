"""The SAT backend (``--backend sat``, docs/sat-backend.md; the z3 twin ``sat-qe`` is
:mod:`satsynth.algebra.sat_qe`).

Sets of cells are Boolean formulas over the state bits of
:class:`~satsynth.algebra.encoding.Encoding`, stored as literals of one hash-consed
:class:`~satsynth.algebra.aig.AIG`. A set literal ``a`` denotes the cells
``{x | valid(x) ∧ a(x)}``: the validity constraint (no phantom code, no removed cell, sink bit
0) is conjoined in every query, so ``full()`` is TRUE and ``¬a`` is the complement. The
relations are circuits (:mod:`satsynth.algebra.sat_circuits`).

Predecessors by incremental SAT (:mod:`satsynth.algebra.sat_solver`: one solver per purpose
kept alive, every AIG node Tseitin-encoded once, queries by assumptions, blocking clauses under
an activation literal that is retired afterwards):

* ``Pre_u(T) ∩ G``: enumerate solutions of ``G(x) ∧ valid(x) ∧ valid(u) ∧ F(x,u,x′) ∧
  T(x′) ∧ valid(x′)``; each solution (x*,u*,x′*) is lifted to a cube over x by the unsat core
  of ``x* ∧ u* ∧ x′* ∧ ¬(G(x) ∧ valid(x) ∧ F(x,u,x′))`` (every x of the cube has x′* ∈ T as
  an F-successor under u*, and lies in G), then blocked.
* ``Cpre_u(T) ∩ W`` = ``W₁ ∖ Pre_u(¬T)`` with ``W₁ = W ∧ ¬sink_u ∧ (F_u = ∅ ∨ Pre_u(T))``
  — the valid, enabled complement of ``Pre_u(¬T)``; first restricting to ``Pre_u(T)`` keeps a
  μ-loop's enumeration on the frontier band.
* ``Apre``/``Upre`` per input: ``Cpre_{Fo,u}(T) ∩ Pre_{Fu,u}(S)`` and symmetrically.

For box relations the structural engine eliminates ∃x′ in the circuit (a box meets the
cell-exact cube cover of the target, :mod:`satsynth.algebra.sat_covers`) and covers the result
over x only, semi-naively where a μ-loop allows: by default a cover proposed by bit-parallel
simulation of the query and accepted only once two SAT calls prove it equal to the query
(:mod:`satsynth.algebra.sat_guide`), else enumerated. ``equal`` is a SAT miter, ``is_empty`` a
SAT call; ``to_mask``/``count`` decode by simulation on every cell code (output only)."""
from __future__ import annotations

import time
from typing import Callable, Sequence

import numpy as np

from ..abstraction.relation import BoxRelation
from ..errors import SpecError
from .aig import AIG, FALSE, TRUE, int_as_bits, neg
from .encoding import Encoding
from .protocol import OperatorTimes, SetAlgebraBase, register
from .sat_cells import apre_cells, cpre_cells, stays
from .sat_circuits import Circuits
from .sat_contexts import Contexts
from .sat_covers import Covers
from .sat_facts import SetFacts
from .sat_guide import CellSim
from .sat_pairs import enumerate_pairs
from .sat_solver import SolverContext


class SatAlgebra(SetAlgebraBase):
    """The set algebra of SPEC §4 with sets as AIG literals over the state bits and
    predecessors by incremental SAT enumeration (module docstring).

    ``solver``: the pysat solver name (default MiniSat 2.2 with ``guide``, whose SAT calls
    are the covers' unsatisfiable checks, CaDiCaL 1.9.5 without); ``refresh_vars``: gate variables a solver may gain
    before it is rebuilt; ``minimize_cores``: shrink lifted (x, u) cubes by a second core;
    ``compact_gates``: iterates larger than this are re-canonicalised into a cube cover;
    ``expand``: expand lifted cell cubes greedily; ``solver_options``: passed to the solver's
    ``configure``; ``block_gates``/``block_bits``: split the structural queries into blocks of
    the code space by the top ``block_bits`` index bits of every dimension (None: 16 cells a
    side) where a bound couples dimensions ("coupled", the default) and, for an int, the
    relation circuits exceed ``block_gates`` AND gates (0: always; None: never); ``guide``:
    covers proposed by bit-parallel simulation and checked by the solver (``sat_guide``);
    ``dead_vars``: incremental solvers that keep past queries' gates under activation literals
    and rebuild beyond this many (None: plain solvers rebuilt by ``refresh_vars``,
    :mod:`satsynth.algebra.sat_contexts`); ``prove``: "sat" (the guided covers and emptiness
    tests proved by SAT calls) or "simulation" (by the exhaustive simulation on every cell
    code: no SAT call decides them, docs/sat-backend.md "Simulation as the proof")."""

    name = "sat"
    #: predecessors of box relations by the structural ∃x′ (box meets box) and enumeration over x
    structural = True
    #: the relation circuits' builder (a partition's backend has its own, sat_partition.py)
    circuits_class: type[Circuits] = Circuits
    #: operators as cell masks, for answers only ever decoded (sat_cells.py)
    cpre_cells, apre_cells = cpre_cells, apre_cells

    def __init__(self, abstraction, solver: str | None = None, refresh_vars: int = 300,
                 minimize_cores: bool = False, compact_gates: int = 600, expand: bool = True,
                 solver_options: dict | None = None, block_gates: int | str | None = "coupled",
                 block_bits: int | None = None, guide: bool = True,
                 dead_vars: int | None = None, prove: str = "sat"):
        t0 = time.perf_counter()
        self.abstraction = abstraction
        self.enc = Encoding(abstraction)
        self.aig = AIG()
        self.c = self.circuits_class(self.enc, self.aig)
        self.n_cells, self.n_inputs = abstraction.n_cells, abstraction.n_inputs
        self.solver_name = solver or ("minisat22" if guide else "cadical195")
        self.minimize_cores = minimize_cores
        self.expand = expand
        e = self.enc
        self._prime_sub = {e.state_var(*e.bit_owner(j)): self.aig.var(e.state_var(*e.bit_owner(j), True))
                           for j in range(e.n_index_bits)}
        self._prime_sub[e.sink_var()] = self.aig.var(e.sink_var(True))
        self._prime_memo: dict = {}
        self._n_enc = len(e.all_vars)
        #: the statistics counters (``backend_stats``); "operators" is filled in by stats()
        self.counters: dict = {"sat_calls": 0, "lift_calls": 0, "cubes": 0, "enumerations": 0,
                               "solver_rebuilds": 0, "operators": {}}
        st = self.counters
        #: the solver contexts by key: "fo", "fu", "fo-fu", "sets", "x", "x/<block>"
        self.contexts = Contexts(e, self.aig, self.c, st, self.solver_name, solver_options,
                                 refresh_vars, dead_vars)
        self._times = OperatorTimes(lambda: {"sat_calls": st["sat_calls"] + st["lift_calls"],
                                             "cubes": st["cubes"]})
        self._codes = None
        self._sizes: dict[int, int] = {}
        self.compact_gates = compact_gates
        # the structural engine (box relations): predecessors over x only, see _box_query
        self.structural = (self.structural and isinstance(abstraction.f_over, BoxRelation)
                           and isinstance(abstraction.f_under, BoxRelation))
        sim = None
        if guide:
            sim = CellSim(e, self.aig)
            sim.pin([self.c.valid_x, self.c.cell_x])
            for group in self.c.bound_groups():
                sim.pin(group)
        if prove not in ("sat", "simulation"):
            raise SpecError("prove", f"{prove!r}", "give 'sat' or 'simulation'")
        self.covers = Covers(e, self.aig, self.c, self._context, st, expand, sim,
                             by_simulation=prove == "simulation")
        self._sup: dict[int, frozenset] = {}            # set literal -> literals containing it
        self.facts = SetFacts(self._sup, self.covers.grown)   # subsets shown without SAT
        self._last: dict = {}                           # semi-naive memory, see _increment
        self._results: dict[tuple, int] = {}            # operator results by their arguments
        self._compacted: dict[int, int] = {}            # iterate -> its compacted cover
        self._emptiness: dict[int, bool] = {}           # set literal -> is it empty
        for k in ("cover_cubes", "target_enumerations", "shortcuts", "kept_cubes", "expanded",
                  "seminaive", "seminaive_checks", "memo_hits", "compactions", "compaction_cubes"):
            st[k] = 0
        st["relation"] = {"encoding_vars": self._n_enc, "built": False}
        # blocks of the code space for the structural queries (docs/sat-backend.md "Blocks")
        if not (block_gates is None or block_gates == "coupled" or
                (isinstance(block_gates, int) and not isinstance(block_gates, bool))):
            raise SpecError("block_gates", f"{block_gates!r}", "give 'coupled', 0, N or None")
        if self.structural and block_gates is not None and (block_gates == 0 or (
                self.c.coupled() and (isinstance(block_gates, str) or
                                      self.contexts.relation_stats()["aig_gates"] > block_gates))):
            self.contexts.split(block_bits)
        st["blocks"] = len(self.contexts.blocks or [])
        st["setup_seconds"] = round(time.perf_counter() - t0, 4)

    # -- the solvers (sat_contexts.py) --------------------------------------------------------
    def _context(self, key: str) -> SolverContext:
        """The ready solver of a key (:class:`~satsynth.algebra.sat_contexts.Contexts`)."""
        return self.contexts(key)

    def satisfiable(self, roots: Sequence[int], assumptions: Sequence[int] = ()) -> bool:
        """Is the conjunction of the AIG literals ``roots`` satisfiable together with the
        DIMACS literals ``assumptions`` (variables of the encoding)? One call on the solver of
        set queries."""
        ctx = self._context("sets")
        return ctx.solve(ctx.encode(list(roots)) + list(assumptions))

    def model_cubes(self, root: int) -> list[tuple]:
        """A cube cover over the state bits of the models of the formula ``root`` (a formula
        over the state bits), by SAT enumeration on the solver of set queries: each model is
        lifted to a cube by the unsat core of ``model ∧ ¬root`` and blocked."""
        ctx = self._context("sets")
        sroot, sneg = ctx.encode([root, neg(root)])
        return ctx.enumerate_cubes([sroot], [sneg], range(1, self.enc.n_state_bits + 1))

    # -- Boolean operations ----------------------------------------------------------------
    def empty(self) -> int:
        return FALSE

    def full(self) -> int:
        return TRUE

    def from_mask(self, mask) -> int:
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_cells,):
            raise SpecError("mask", f"of shape {m.shape}", f"give one of shape ({self.n_cells},)")
        return self.aig.cover(self.enc.mask_cubes(m))

    def _cell_codes(self):
        if self._codes is None:
            e = self.enc
            codes = e.code_of_cells(np.arange(self.n_cells))
            self._codes = {v: ((codes >> (v - 1)) & 1).astype(bool)
                           for v in range(1, e.n_index_bits + 1)}
        return self._codes

    def to_mask(self, s) -> np.ndarray:
        """Decode by simulating the formula on every cell's code (∧ validity): bit-parallel
        with the guide's memo of the base circuits (:class:`~.sat_guide.CellSim`) if any."""
        word = self.covers.sim.value(s) if self.covers.sim is not None else None
        if word is not None:
            return int_as_bits(word, self.n_cells) & self.enc.valid
        return self.aig.evaluate([s], self._cell_codes())[0] & self.enc.valid

    # Bookkeeping that saves SAT calls without changing any set (sat_facts.py): ``_sup[r]``
    # holds literals containing r (r ⊆ a for r = a ∩ b or a ∖ b, r ⊆ an operator's within),
    # so ``r ∩ a`` is r; ``covers.union_of`` remembers unions (covers concatenate).
    def union(self, a, b) -> int:
        if self.facts.contains(a, b):
            return a
        if self.facts.contains(b, a):
            return b
        out = self._keep_small(self.aig.OR(a, b), a, b, "join")
        if out not in (TRUE, FALSE, a, b):
            self.covers.grown.setdefault(out, (a, b))
            if out not in self.covers.of:
                self.covers.union_of.setdefault(out, (a, b))
        common = self._sup.get(a, frozenset()) & self._sup.get(b, frozenset())
        if common:
            self._sup[out] = self._sup.get(out, frozenset()) | common
        return out

    def intersection(self, a, b) -> int:
        if self.facts.contains(b, a):
            self.counters["shortcuts"] += 1
            return a
        if self.facts.contains(a, b):
            self.counters["shortcuts"] += 1
            return b
        out = self._keep_small(self.aig.AND(a, b), a, b, "meet")
        self.facts.note_sup(out, a, b)
        self.facts.note_meet(out, a, b)
        return out

    def difference(self, a, b) -> int:
        out = self._keep_small(self.aig.AND(a, neg(b)), a, neg(b), "meet")
        self.facts.note_sup(out, a)
        self.facts.note_meet(out, a, neg(b))
        return out

    def _size_of(self, lit) -> int:
        n = self._sizes.get(lit >> 1)
        if n is None:
            n = self.aig.size([lit])
            self._sizes[lit >> 1] = n
        return n

    def _keep_small(self, out, a, b, how: str):
        """Iterates are re-canonicalised into a SAT-enumerated cube cover when their AIG grows
        (every SAT call pays for the cone of its formulas); ``out`` is ``a ∩ b`` (``how`` =
        "meet") or ``a ∪ b`` ("join"). With blocks a meet is kept as it is: each block's
        query composes only its cofactor, the covers in it seeded by their block parts
        (docs/sat-backend.md "Blocks"), so a whole-space cover of ``W ∩ ¬Z`` is never asked."""
        if out >> 1 in self._sizes or a == TRUE:     # (a complement: the same gates)
            return self._compacted.get(out, out)
        est = self._size_of(a) + self._size_of(b) + 1
        if est <= self.compact_gates or (how == "meet" and self.contexts.blocks is not None):
            self._sizes[out >> 1] = est
            return out
        real = self.aig.size([out], limit=self.compact_gates)
        if real <= self.compact_gates:
            self._sizes[out >> 1] = real
            return out
        small = self._compacted[out] = (self._compact_meet(out, a, b) if how == "meet"
                                        else self.compact(out))
        self._sizes[small >> 1] = self.aig.size([small])
        self._sizes[out >> 1] = self._sizes[small >> 1]
        self.counters["compactions"] += 1
        self.compact_gates = max(self.compact_gates, 2 * self._sizes[small >> 1])
        return small

    def _compact_meet(self, out: int, a: int, b: int) -> int:
        """:meth:`compact` of ``out = a ∩ b``; where ``b = ¬z`` with ``z = z₀ ∪ d`` recorded
        and ``a ∩ ¬z₀`` has a cover (a μ-loop's ``W ∩ ¬Z``: Z grows by d each step), that
        cover cut by d (:meth:`Covers.cut <satsynth.algebra.sat_covers.Covers.cut>`)."""
        for base, other in ((a, b), (b, a)):
            g = self.covers.grown.get(neg(other))
            for z0, d in ((g, g[::-1]) if g else ()):
                prev = self.facts.meet_result(base, neg(z0))
                if prev is not None and prev in self.covers.of:
                    cubes = self.covers.cut(out, prev, d)
                    self.counters["compaction_cubes"] += len(cubes)
                    return self._cover_formula(cubes, self.covers.queries.get(out))
        return self.compact(out)

    def compact(self, a: int) -> int:
        """An equivalent cube cover of a set: its cells enumerated by SAT, each lifted to a cube
        by an unsat core (:meth:`Covers.enum_cells <satsynth.algebra.sat_covers.Covers.enum_cells>`);
        the cover is remembered for later use as a predecessor target."""
        if a in (TRUE, FALSE):
            return a
        cubes = self.covers.cover(a)
        self.counters["compaction_cubes"] += len(cubes)
        return self._cover_formula(cubes, self.covers.queries.get(a))

    def _cover_formula(self, cubes: list, parts: list | None = None) -> int:
        """The formula of a proved cover of the queries ``parts`` (their simulated cells are
        its own, ``Covers.share_cells``), remembered with it (and cut per block)."""
        out = self.aig.cover(cubes)
        self.covers.share_cells(out, parts)
        self.covers.of.setdefault(out, cubes)
        if self.contexts.blocks is not None:
            self.c.block_covers.note(out, cubes)
        return out

    def is_empty(self, a) -> bool:
        if a == FALSE:
            return True
        got = self._emptiness.get(a)
        if got is None:
            got = self.covers.known_empty(a)
        if got is None:
            got = self.covers.simulated_empty(a)
            if got is None:
                got = not self.satisfiable([self.c.valid_x, a])
            self._emptiness[a] = got
        return got

    def equal(self, a, b) -> bool:
        return a == b or self.is_empty(self.aig.XOR(a, b))

    def count(self, a) -> int:
        return int(np.count_nonzero(self.to_mask(a)))

    def prime(self, a: int) -> int:
        """The set formula over the successor bits."""
        return self.aig.compose(a, self._prime_sub, self._prime_memo)

    # -- predecessors by enumeration over (x, u) -----------------------------------------------
    def _enumerate(self, guard: int, rel: str, target: int, outside: bool = False) -> list[tuple]:
        """The cubes over (x, u) of :func:`~satsynth.algebra.sat_pairs.enumerate_pairs`."""
        if guard == FALSE or (target == FALSE and not outside):
            return []
        return enumerate_pairs(self, self._context(rel), guard, rel, target, outside)

    def pairs_hit(self, guard: int, rel: str, target: int) -> int:
        """{(x,u) ∈ guard | F_rel(x,u) ∩ target ≠ ∅} as a formula over (x, u) (the engine of
        relations without the structural ∃x′; :class:`~satsynth.algebra.sat_qe.SatQEAlgebra`
        overrides it)."""
        return self.aig.cover(self._enumerate(guard, rel, target))

    def pairs_subset(self, guard: int, rel: str, target: int, restrict: bool = True) -> int:
        """{(x,u) ∈ guard | F_rel(x,u) ⊆ target} (cells only; the caller excludes sinks): the
        complement inside ``guard`` of the pairs with a successor outside ``target``, after
        restricting the guard to pairs that are empty or hit the target (the frontier band)."""
        aig, c = self.aig, self.c
        g = guard
        if restrict:
            hit = self.pairs_hit(guard, rel, target)
            g = aig.OR(hit, aig.AND(guard, neg(c.nonempty[rel])))
        bad = aig.cover(self._enumerate(g, rel, target, outside=True))
        return aig.AND(g, neg(bad))

    def input_lit(self, u: int | None) -> int:
        """The formula of the input u's code (of every valid input for None)."""
        if u is None:
            return self.c.valid_u
        return self.aig.cube(self.enc.input_cube(u))

    def _project(self, lit: int, u) -> int:
        """∃u of a formula over (x, u) (or its cofactor at the given input)."""
        if u is not None:
            return self.c.fix_u(lit, u)
        return self.aig.or_all(self.c.fix_u(lit, uu) for uu in range(self.n_inputs))

    def _guard(self, within, u, no_sink=None):
        g = self.aig.AND(TRUE if within is None else within, self.input_lit(u))
        return g if no_sink is None else self.aig.AND(g, neg(self.c.sink[no_sink]))

    def _two_stage(self, first, second, t, s, u, within):
        band = self.pairs_hit(self._guard(within, u, second), first, s)
        # the band already lies on the frontier: no restriction to Pre(T) first
        return self._project(self.pairs_subset(band, second, t, restrict=False), u)

    # -- the structural engine (box relations) -------------------------------------------------
    def _box_query(self, within, u, per_u: Callable[[int], int], near=None) -> int:
        """``{x ∈ within | ∃u. per_u(u)(x)}`` by SAT enumeration over x (lifted cubes).

        With large relation circuits (every SAT call pays for everything its solver holds)
        the code space is split into blocks by the top index bits: the query is cofactored
        per block (``q = ∨_b (block_b ∧ q|_b)``, :meth:`Circuits.block_part
        <satsynth.algebra.sat_circuits.Circuits.block_part>`) and enumerated in that block's
        solver, every cube keeping the block. ``near = (rel, cubes)``: per_u(u) is FALSE but
        where ``F_rel(x, u)`` can meet a cube (:class:`~.sat_blocks.BlockHulls`)."""
        us = range(self.n_inputs) if u is None else [u]
        w = TRUE if within is None else within
        blocks = self.contexts.blocks
        cubes, parts = [], []      # the cover, and the queries it covers (q, block cube)
        if blocks is None:
            q = self.aig.and_all([self.c.valid_x, w, self.aig.or_all(per_u(uu) for uu in us)])
            cubes, parts = self.covers.enum_cells(q, "x"), [(q, ())]
        elif w != FALSE:        # each block's query is its own guide (no whole-space query)
            for b in self.contexts.near_blocks(near, us):
                (lits, sub), memo = blocks[b], self.contexts.block_memo[b]
                qb = self.c.block_part(lits, sub, memo, [self.c.valid_x, w], per_u, us)
                if qb != FALSE:
                    cubes += self.covers.enum_cells(qb, f"x/{b}", fixed=lits)
                    parts.append((qb, lits))
        out = self._cover_formula(cubes, parts)
        if within is not None:
            self.facts.note_sup(out, within)
        return out

    def _increment(self, key, s, within) -> int:
        """Semi-naive evaluation of an operator ``Op(s) = {x | ∃u. A_u(x) ∧ F_u(x) ∩ s ≠ ∅}``
        (pre, and apre/upre with the same T). If the previous call of the same key had
        ``(s₀, w₀, R₀ = Op(s₀) ∩ w₀)``, the new target is ``s = s₀ ∪ d`` and
        ``w ⊆ w₀`` and ``w ∩ R₀ = ∅`` (shown from the records of the μ-loop's construction,
        :class:`~.sat_facts.SetFacts`, without a SAT call; not shown: the whole target), then no
        x of w is in Op(s₀), so a witness u of ``x ∈ Op(s)`` meets d: ``Op(s) ∩ w = Op(d) ∩ w``
        (d ⊆ s). Returns the target to use."""
        prev = self._last.get(key)
        if prev is None or within is None or prev[1] is None:   # no w₀ to compare w with
            return s
        s0, w0, r0 = prev
        if s0 == s:
            d = FALSE
        else:
            g = self.covers.grown.get(s)
            if g is None or s0 not in g or s0 == FALSE:
                return s
            d = g[1] if g[0] == s0 else g[0]
        self.counters["seminaive_checks"] += 1
        if not (self.facts.subset(within, w0) and self.facts.disjoint(within, r0)):
            return s
        self.counters["seminaive"] += 1
        return d

    def _structural(self, rel) -> bool:
        return self.structural and (rel in ("fo", "fu")
                                    or (rel == "fo-fu" and self.c.diff_structural))

    def _mixed(self, stay, hit, t, s, u, within):
        """``∃u. F_stay(x,u) ⊆ t ∧ F_hit(x,u) ∩ s ≠ ∅`` inside ``within``."""
        key = (stay, t, u)
        cov = self.covers.cover(self._increment(key, s, within))

        def per_u(uu):      # the stay part only where a target cube is near (blocks: few)
            h = self.c.hits(hit, uu, cov)
            return h if h == FALSE else self.aig.AND(h, stays(self, stay, uu, t))
        out = self._box_query(within, u, per_u, (hit, cov)) if cov else FALSE
        self._last[key] = (s, within, out)
        return out

    # -- the operators -------------------------------------------------------------------------
    def _remembered(self, key: tuple, timer: str, compute: Callable[[], int],
                    last: tuple | None = None) -> int:
        """An operator's result remembered by its arguments (AIG literals, hash-consed: the
        same literal is the same formula), so a repeated query — the controller's replay of
        W̲'s last μ-loop, the seeds Cpre_Fo(Y) — costs no SAT call. On a repeat, ``last =
        (semi-naive key, target)`` records the call for :meth:`_increment` as if computed."""
        got = self._results.get(key)
        if got is None:
            with self._times.timed(timer):
                got = self._results[key] = compute()
        else:
            self.counters["memo_hits"] += 1
            if last is not None:
                self._last[last[0]] = (last[1], key[-1], got)
        return got

    def cpre(self, rel, t, u=None, within=None) -> int:
        return self._remembered(("cpre", rel, t, u, within), f"cpre_{rel}", lambda: (
            self._box_query(within, u, lambda uu: stays(self, rel, uu, t))
            if self._structural(rel) else
            self._project(self.pairs_subset(self._guard(within, u, rel), rel, t), u)))

    def pre(self, rel, t, u=None, within=None) -> int:
        key = ("pre", rel, u)

        def compute():
            if not self._structural(rel):
                return self._project(self.pairs_hit(self._guard(within, u), rel, t), u)
            cov = self.covers.cover(self._increment(key, t, within))
            out = self._box_query(within, u, lambda uu: self.c.hits(rel, uu, cov),
                                  (rel, cov)) if cov else FALSE
            self._last[key] = (t, within, out)
            return out
        return self._remembered(("pre", rel, t, u, within), f"pre_{rel}", compute,
                                (key, t) if self._structural(rel) else None)

    def apre(self, t, s, u=None, within=None) -> int:
        """Fo(x,u) ⊆ T (no sink) and Fu(x,u) ∩ S ≠ ∅."""
        return self._mixed_op("apre", "fo", "fu", t, s, u, within)

    def upre(self, t, s, u=None, within=None) -> int:
        """Fu(x,u) ⊆ T (no sink) and Fo(x,u) ∩ S ≠ ∅."""
        return self._mixed_op("upre", "fu", "fo", t, s, u, within)

    def _mixed_op(self, op, stay, hit, t, s, u, within) -> int:
        return self._remembered((op, t, s, u, within), op, lambda: (
            self._mixed(stay, hit, t, s, u, within) if self.structural
            else self._two_stage(hit, stay, t, s, u, within)),
            ((stay, t, u), s) if self.structural else None)

    def stats(self) -> dict:
        if self.c.relations_built and not self.counters["relation"].get("built"):
            self.counters["relation"] = self.contexts.relation_stats()
        st = dict(self.counters)
        st["operators"] = self._times.rounded()
        st["solve_cpu_seconds"] = round(st.get("solve_cpu_seconds", 0.0), 4)
        st["aig_nodes"] = self.aig.n_nodes
        st["solvers"] = self.contexts.sizes()
        st["engine"] = self.name
        return st


@register("sat")
def _factory(abstraction, **options):
    return SatAlgebra(abstraction, **options)
