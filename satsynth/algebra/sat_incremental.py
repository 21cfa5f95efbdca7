"""A solver context whose query gates sit under activation literals (docs/sat-backend.md
"Incremental solvers"; issue 20).

:class:`SolverContext <satsynth.algebra.sat_solver.SolverContext>` rebuilds its solver once the
gates of past queries outnumber its base, because every Tseitin gate is a function of the
encoding's variables and a call propagates all of them: the next query then encodes again
what it shares with the last one (robot η = 0.025: 382 k gates encoded for 44 k distinct
ones). :class:`IncrementalContext` keeps them instead. Each :meth:`encode` call that adds gates
makes one *group*: its Tseitin clauses carry the negation of a fresh activation variable
``g`` (``¬g ∨ clause``), and the group records the groups its gates' children belong to.
:meth:`solve` assumes ``g`` for every group its assumptions reach (the closure of the groups of
the assumed gate variables over those dependencies) and ``¬g`` for every other, so the solver
sees exactly the base, the gates of the query's cone (and their group-mates) and nothing else:

* *the same answers*: an inactive group's clauses are satisfied by ``¬g`` and its gate
  variables occur nowhere else, and an active group's gates are full Tseitin equivalences of
  their children, themselves active or in the base — the formula solved is the base ∧ the
  definitions of the active gates ∧ the assumptions, with the other variables free;
* *the contract*: a gate variable may appear in assumptions only, never in a clause a caller
  adds (the blocking and selector clauses of :mod:`satsynth.algebra.sat_solver` hold literals
  of the encoding's variables and fresh selectors only); ``add`` refuses a clause holding one
  (:class:`~satsynth.errors.InternalError`), as it would escape its group's activation.

The solver is still rebuilt from its base once the encoded gates exceed ``dead_vars`` (every
variable of a satisfiable call is assigned, the inactive ones too), which happens a few times
per run instead of after nearly every query.
"""
from __future__ import annotations

from typing import Iterable, Sequence

from ..errors import InternalError
from .sat_solver import SolverContext


class IncrementalContext(SolverContext):
    """A :class:`~satsynth.algebra.sat_solver.SolverContext` that keeps the gates of past
    queries under activation literals (module docstring) and rebuilds only once they exceed
    ``dead_vars`` variables beyond the base."""

    def __init__(self, *args, dead_vars: int = 20_000, share: float = 0.6, **kw):
        #: gate variable -> its group's activation variable (gates of the base: none)
        self.group_of: dict[int, int] = {}
        #: activation variable -> the activation variables of the groups it depends on
        self.deps: dict[int, tuple[int, ...]] = {}
        #: activation variable -> the number of gates of its group
        self.size_of: dict[int, int] = {}
        self.dead_vars, self.share = dead_vars, share
        self._base_var_of: dict[int, int] = {}
        self._closure: dict[frozenset, list[int]] = {}
        super().__init__(*args, **kw)
        self.counters.setdefault("groups", 0)

    def build(self) -> None:
        """(Re)build from the base (:meth:`SolverContext.build`); every group is dropped."""
        self.group_of, self.deps, self._closure, self.size_of = {}, {}, {}, {}
        super().build()
        self._base_var_of = dict(self.var_of)
        self._raw_add, self.add = self.add, self._checked_add

    def _checked_add(self, clause: list[int]) -> None:
        """Add a caller's clause (module docstring's contract: no gate variable of a group)."""
        group_of = self.group_of
        for l in clause:
            if (l if l > 0 else -l) in group_of:
                raise InternalError(f"clause {clause} holds the gate variable {abs(l)}")
        self._raw_add(clause)

    def refresh(self, refresh_vars: int) -> None:
        """Rebuild once the gates beyond the base exceed ``dead_vars`` (``refresh_vars``, the
        plain context's bound, does not apply: dead gates are switched off, not propagated)."""
        if self.next_var - self.base_vars > self.dead_vars:
            self.build()

    def encode(self, lits: Sequence[int]) -> list[int]:
        """The solver literals of AIG literals. The query's cone (beyond the base) is walked
        once: a group the cone uses for at least ``share`` of its gates is reused (with its
        dependencies), the cone's other gates are encoded again into one new group (the copy
        is what later queries find), so a query activates little more than its own cone."""
        aig, var_of, group_of = self.aig, self.var_of, self.group_of
        cone = aig.cone(lits, stop=self._base_var_of)
        if not cone:
            return [aig.cnf_lit(l, var_of, self.const) for l in lits]
        use: dict[int, int] = {}
        for n in cone:
            v = var_of.get(n)
            if v is not None:
                g = group_of[v]
                use[g] = use.get(g, 0) + 1
        size = self.size_of
        ok = [g for g, k in use.items() if k >= self.share * size[g]]
        act = set(self._reach(ok))
        # the walk's leaves: reused gates, and the base gates under the cone's gates
        base, left, right = self._base_var_of, aig.left, aig.right
        local: dict[int, int] = {}
        reused = 0
        for n in cone:
            v = var_of.get(n)
            if v is not None and group_of[v] in act:
                local[n] = v
                reused += 1
            for c in (left[n] >> 1, right[n] >> 1):
                if c in base:
                    local[c] = base[c]
        for l in lits:
            if l >> 1 in base:
                local[l >> 1] = base[l >> 1]
        if reused == len(cone):          # every gate reused
            return [aig.cnf_lit(l, local, self.const) for l in lits]
        g = self.fresh()                 # below the group's gates: MiniSat watches ¬g first
        first = self.next_var
        clauses: list[list[int]] = []
        out = aig.tseitin(lits, local, self.fresh, clauses.append, self.const)
        for v in range(first + 1, self.next_var + 1):
            group_of[v] = g
        for n in cone:                   # (gates under a reused one were not walked)
            v = local.get(n, 0)
            if v > first:
                var_of[n] = v
        size[g] = self.next_var - first
        deps = set()
        add = self._raw_add
        for cl in clauses:
            for l in cl:
                h = group_of.get(l if l > 0 else -l)
                if h is not None and h != g:
                    deps.add(h)
            cl.append(-g)
            add(cl)
        self.deps[g] = tuple(deps)
        self.counters["groups"] += 1
        self._closure.clear()
        return out

    def _reach(self, groups: Iterable[int]) -> set[int]:
        """The groups and, transitively, those they depend on."""
        need: set[int] = set()
        stack = list(groups)
        deps = self.deps
        while stack:
            g = stack.pop()
            if g not in need:
                need.add(g)
                stack.extend(deps[g])
        return need

    def activation(self, assumptions: Sequence[int]) -> list[int]:
        """``g`` for every group the assumptions reach, ``¬g`` for the others."""
        group_of = self.group_of
        roots = frozenset(group_of[abs(l)] for l in assumptions if abs(l) in group_of)
        got = self._closure.get(roots)
        if got is None:
            need = self._reach(roots)
            got = self._closure[roots] = [g if g in need else -g for g in self.deps]
        return got

    def solve(self, assumptions: list[int], lift: bool = False) -> bool:
        """One SAT call under the assumptions and the activation of the groups they reach."""
        if not self.deps:
            return super().solve(assumptions, lift)
        return super().solve(self.activation(assumptions) + list(assumptions), lift)
