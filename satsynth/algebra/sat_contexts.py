"""The solver contexts of one SAT backend, by purpose (docs/sat-backend.md "Operators" and
"Incremental solvers").

A SAT call assigns every variable of its solver, so the backend keeps one small solver per
purpose: ``"fo"``, ``"fu"``, ``"fo-fu"`` (a relation's circuits over (x, u, x′), for the
generic engine of :mod:`satsynth.algebra.sat_pairs`), ``"sets"`` (plain set queries and target
covers: validity only), ``"x"`` (the structural queries over x: validity and the per-input bound
circuits) and, when the relation circuits are large, ``"x/<block>"`` (the cofactors of
``"x"``'s base on one block of the code space, :func:`~satsynth.algebra.sat_circuits.code_blocks`).
Each is built on first use from its base circuits (:meth:`Contexts.roots`), as an
:class:`~satsynth.algebra.sat_incremental.IncrementalContext` (the default) or a plain
:class:`~satsynth.algebra.sat_solver.SolverContext`, and rebuilt by its own refresh rule.
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from .aig import AIG
from .encoding import Encoding
from .sat_blocks import BlockHulls, seed_flags
from .sat_circuits import Circuits, code_blocks
from .sat_incremental import IncrementalContext
from .sat_solver import SolverContext


#: the structural solver "x" retires past queries' gates under an activation literal instead
#: of rebuilding (its base is large, its calls unsatisfiable checks), and is rebuilt once this
#: many variables beyond the base are allocated (:meth:`SolverContext.refresh
#: <satsynth.algebra.sat_solver.SolverContext.refresh>`); the blocks' solvers ("x/<block>",
#: up to 256 of them, each with a small base) are rebuilt as before, to bound their memory
RETIRE_VARS = 60_000

#: the structural solver "x" retires its live queries' gates only once they hold this many
#: variables (at least; ``refresh_vars`` when larger): its base is validity and the flags
#: only (the bound predicates are built per query, :mod:`~satsynth.algebra.sat_predicates`),
#: so a retirement mostly re-encodes predicates the next queries share (robot η = 0.0125:
#: 2.25 → 1.88 s CPU over four A/B pairs, docs/performance.md "Session 6")
X_GROUP_VARS = 3000

#: a block's solver ("x/<block>") is rebuilt once this many gate variables beyond its base are
#: held (the other solvers: the backend's ``refresh_vars``). Its base is tiny and its calls
#: cheap, so the past queries' gates cost a call little, while keeping them lets the next
#: queries reuse what they share — the block's predicates and the iterate's old parts — instead
#: of encoding them again (docs/performance.md "Session 6": VdP η = 0.07 W̄ 30.8 → 25.6 s)
BLOCK_REFRESH_VARS = 2_000


class Contexts:
    """The solver contexts of one backend by key (module docstring). ``solver``/``options``:
    the pysat solver and its ``configure`` options; ``refresh_vars``: a plain context's rebuild
    bound (:meth:`SolverContext.refresh`); ``dead_vars``: an incremental context's (None: plain
    contexts)."""

    def __init__(self, enc: Encoding, aig: AIG, circuits: Circuits, counters: dict, solver: str,
                 options: dict | None, refresh_vars: int, dead_vars: int | None):
        self.enc, self.aig, self.c, self.counters = enc, aig, circuits, counters
        self.solver, self.options = solver, options
        self.refresh_vars, self.dead_vars = refresh_vars, dead_vars
        self.n_enc = len(enc.all_vars)
        self.by_key: dict[str, SolverContext] = {}
        #: blocks of the code space of the structural queries (None: the whole space)
        self.blocks: Any = None
        self.block_memo: list[dict] = []
        self.hulls = BlockHulls(circuits, [])

    def split(self, block_bits: int | None) -> None:
        """Split the structural queries into blocks by the top ``block_bits`` index bits (None:
        :func:`~satsynth.algebra.sat_circuits.code_blocks`' default, 16 cells a side)."""
        self.blocks = code_blocks(self.enc, block_bits)
        self.block_memo = [{} for _ in self.blocks or []]
        self.hulls = BlockHulls(self.c, self.blocks or [])
        exact = set(self.aig.cone([self.c.valid_x, self.c.cell_x]))
        for (lits, _sub), memo in zip(self.blocks or [], self.block_memo):
            seed_flags(self.c, tuple(lits), memo, exact)

    def near_blocks(self, near: tuple | None, us) -> Sequence[int]:
        """The blocks whose query can be other than FALSE: for ``near = (rel, cubes)`` (a hit
        query of ``F_rel`` on the cubes, for the inputs ``us``) those that
        :meth:`BlockHulls.near <satsynth.algebra.sat_blocks.BlockHulls.near>` keeps, else all."""
        if near is None:
            return range(len(self.blocks))
        return [int(b) for b in np.flatnonzero(self.hulls.near(near[0], us, near[1]))]

    def roots(self, key: str) -> list[int]:
        """The circuits encoded into every (re)built solver of a key."""
        c = self.c
        if key == "sets":
            return [c.valid_x, c.cell_x]
        if key.startswith("x/"):             # a block of the x solver: its cofactors
            b = int(key[2:])
            return [self.aig.compose(r, self.blocks[b][1], self.block_memo[b])
                    for r in self.roots("x")]
        if key == "x":
            return c.bound_roots()
        rels = ["fo", "fu"] if key == "fo-fu" else [key]
        return ([c.valid_x, c.valid_xp, c.cell_xp, c.valid_u, c.box[key]]
                + [f(r) for r in rels for f in (lambda r: c.sink[r], lambda r: c.nonempty[r])])

    def __call__(self, key: str) -> SolverContext:
        """The ready context of a key: built on first use, refreshed by its rule."""
        ctx = self.by_key.get(key)
        if ctx is None:
            if self.dead_vars is None:
                retire = RETIRE_VARS if key == "x" else None
                ctx = SolverContext(self.aig, lambda: self.roots(key), self.n_enc,
                                    self.counters, self.solver, self.options, retire)
            else:
                ctx = IncrementalContext(self.aig, lambda: self.roots(key), self.n_enc,
                                         self.counters, self.solver, self.options,
                                         dead_vars=self.dead_vars)
            self.by_key[key] = ctx
        ctx.refresh(max(self.refresh_vars, X_GROUP_VARS) if key == "x"
                    else BLOCK_REFRESH_VARS if key.startswith("x/") else self.refresh_vars)
        return ctx

    def relation_stats(self) -> dict:
        """The relation circuits' sizes (``backend_stats.relation``), building them if they
        are not built yet: AND gates of Fo and Fu with their sink flags and validity, and
        the Tseitin CNF of Fo's generic-engine base (one variable per gate after the
        encoding's own and the constant; three clauses per gate, the constant's unit being an
        assignment) — counted, no solver is made for it."""
        c, size = self.c, self.aig.size
        fo_base = size(self.roots("fo"))
        return {"aig_gates": size([c.box["fo"], c.box["fu"], c.sink["fo"], c.sink["fu"],
                                   c.valid_x, c.valid_xp, c.valid_u]),
                "fo_gates": size([c.box["fo"], c.sink["fo"]]),
                "fu_gates": size([c.box["fu"], c.sink["fu"]]),
                "encoding_vars": self.n_enc, "cnf_vars": self.n_enc + 1 + fo_base,
                "cnf_clauses": 3 * fo_base, "built": True}

    def sizes(self) -> dict[str, dict[str, int]]:
        """Variables and clauses of every solver (``backend_stats.solvers``)."""
        return {k: ctx.size() for k, ctx in self.by_key.items()}
