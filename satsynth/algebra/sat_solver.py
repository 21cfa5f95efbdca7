"""The SAT backend's solvers (docs/sat-backend.md "Predecessors by incremental SAT").

A :class:`SolverContext` is one incremental solver (CaDiCaL 1.9.5 through pysat by default)
together with the CNF encoding of the AIG gates it holds: the node → CNF variable map, the next
free variable, the constant variable (forced TRUE) and the number of variables of its base (the
circuits encoded when it is built). Gates are Tseitin-encoded once, by :meth:`AIG.tseitin
<satsynth.algebra.aig.AIG.tseitin>`, when a query first uses them; queries are assumptions.
The backend keeps one context per purpose (a relation, plain set queries, a block of the code
space; :mod:`satsynth.algebra.sat_contexts`) — a SAT call assigns every variable of its solver, so each one is kept small — and
rebuilds a context from its base once the gates of past queries outnumber it.

:meth:`SolverContext.enumerate_cubes` is the one enumerate → lift-by-unsat-core → block loop
of the SAT backend: the predecessor enumerations and cube covers of
:mod:`satsynth.algebra.sat` and the formula API's cube covers
(:meth:`SatAlgebra.model_cubes <satsynth.algebra.sat.SatAlgebra.model_cubes>`) use it.
"""
from __future__ import annotations

import functools
import time
from typing import Any, Callable, Iterable, Sequence

from ..errors import InternalError, SolverError
from .aig import AIG

#: the C entry points of pysat's solvers that take one clause (name -> (function, handle))
_ADD_CL = {"minisat22": ("minisat22_add_cl", "minisat"), "m22": ("minisat22_add_cl", "minisat"),
           "cadical195": ("cadical195_add_cl", "cadical"), "cd195": ("cadical195_add_cl", "cadical"),
           "glucose4": ("glucose41_add_cl", "glucose"), "g4": ("glucose41_add_cl", "glucose")}

#: a refinement of a lifted cube: ``refine(cube, core, kept) -> cube`` (see enumerate_cubes)
Refine = Callable[[list[int], list[int], set[int]], list[int]]


class SolverContext:
    """One incremental SAT solver and the CNF encoding of the AIG gates it holds.

    ``roots()`` gives the AIG literals encoded into every (re)built solver; variables
    1..``n_enc`` are the encoding's own (:class:`~satsynth.algebra.encoding.Encoding`), gate
    variables follow. ``counters`` is the backend's statistics dict: ``sat_calls``,
    ``lift_calls``, ``solver_rebuilds`` and ``solve_cpu_seconds`` (CPU seconds inside the
    solver's ``solve``) are counted in it."""

    def __init__(self, aig: AIG, roots: Callable[[], list[int]], n_enc: int, counters: dict,
                 solver: str = "cadical195", options: dict | None = None,
                 retire_limit: int | None = None):
        self.aig, self.roots, self.n_enc, self.counters = aig, roots, n_enc, counters
        #: retire past queries' gates instead of rebuilding, until this many variables
        #: beyond the base have been allocated (None: rebuild; see :meth:`refresh`)
        self.retire_limit = retire_limit
        #: the activation variable of the live queries' gate clauses (0: none yet)
        self.group = 0
        self.group_start = 0
        counters.setdefault("solve_cpu_seconds", 0.0)
        self.solver_name, self.options = solver, options
        self.solver: Any = None
        self.add: Callable[[list[int]], Any] = lambda clause: None     # set by build()
        self.var_of: dict[int, int] = {}
        self.next_var = n_enc
        self.const = 0
        self.base_vars = 0
        #: (roots, clauses, gate map, next variable, constant) of the base, for rebuilds
        self._base: tuple | None = None
        self.build()

    def build(self) -> None:
        """(Re)build the solver: the constant, then the Tseitin encoding of ``roots()``."""
        from pysat.solvers import Solver
        if self.solver is not None:
            self.solver.delete()
            self.counters["solver_rebuilds"] += 1
        self.solver = Solver(name=self.solver_name)
        if self.options and hasattr(self.solver.solver, "configure"):
            self.solver.solver.configure(dict(self.options))
        self.add = self._adder()
        self.group = 0
        roots = tuple(self.roots())
        if self._base is not None and self._base[0] == roots:
            # the same base: its clauses and gate map again, no second Tseitin walk
            _, cached, var_of, self.next_var, self.const = self._base
            self.add_all(cached)
            self.var_of = dict(var_of)
            self.base_vars = self.group_start = self.next_var
            return
        self.next_var = self.n_enc
        self.const = self.fresh()
        self.var_of = {}
        # the relation circuits are encoded once per solver
        clauses: list[list[int]] = [[self.const]]
        self.aig.tseitin(list(roots), self.var_of, self.fresh, clauses.append, self.const)
        self.add_all(clauses)
        self.base_vars = self.group_start = self.next_var
        self._base = (roots, clauses, dict(self.var_of), self.next_var, self.const)

    def _adder(self) -> Callable[[list[int]], Any]:
        """The solver's one-clause C entry point, bound to its handle (pysat's ``add_clause``
        wraps it in Python that costs as much as the call; docs/performance.md "Session 3"),
        or ``add_clause`` for a solver not in :data:`_ADD_CL`."""
        import pysat.solvers as ps
        name, handle = _ADD_CL.get(self.solver_name, (None, None))
        h = getattr(self.solver.solver, handle, None) if handle else None
        fn = getattr(ps.pysolvers, name, None) if name else None
        if fn is None or h is None:
            return self.solver.add_clause
        return functools.partial(fn, h)

    def add_all(self, clauses: Iterable[list[int]]) -> None:
        """Add clauses one C call each."""
        add = self.add
        for cl in clauses:
            add(cl)

    def refresh(self, refresh_vars: int) -> None:
        """Rebuild once the gates added since the last build exceed ``refresh_vars`` and an
        eighth of the base. Every Tseitin gate is a function of the encoding's variables, so a
        call propagates all gates its solver holds, dead queries' too: a call costs in
        proportion to the solver's size, and a rebuild (the base's clauses again, no Tseitin
        walk) is cheap — docs/performance.md "Backends at solver speed".

        With ``retire_limit`` the queries' gate clauses carry ``¬g`` for one activation
        variable g that every call assumes; instead of a rebuild, the unit clause ``¬g``
        retires them all (satisfied at level 0, so the solver drops them: no propagation
        through dead gates, and the base is not added again) and the next query starts a new
        group with its gates encoded afresh; a rebuild happens only once ``retire_limit``
        variables beyond the base have been allocated (retired variables stay in the solver,
        with no clause)."""
        if self.next_var - self.group_start <= max(refresh_vars, self.base_vars // 8):
            return
        if self.retire_limit is None or self.next_var - self.base_vars > self.retire_limit \
                or self._base is None:
            self.build()
            return
        if self.group:
            self.add([-self.group])
            self.counters["retired_groups"] = self.counters.get("retired_groups", 0) + 1
        self.group = 0
        self.var_of = dict(self._base[2])
        self.group_start = self.next_var

    def fresh(self) -> int:
        """A new CNF variable."""
        self.next_var += 1
        return self.next_var

    def encode(self, lits: Sequence[int]) -> list[int]:
        """The solver literals of AIG literals (Tseitin-encoding the gates not yet held)."""
        if self.retire_limit is not None and not self.group:
            self.group = self.fresh()
        # each clause straight into the solver's C entry point (no list in between)
        return self.aig.tseitin(lits, self.var_of, self.fresh, self.add, self.const,
                                -self.group if self.retire_limit is not None else 0,
                                native=True)

    def solve(self, assumptions: list[int], lift: bool = False) -> bool:
        """One SAT call under assumptions (counted as a lifting call with ``lift``)."""
        if lift:
            self.counters["lift_calls"] += 1
        else:
            self.counters["sat_calls"] += 1
        if self.group:
            assumptions = list(assumptions) + [self.group]
        c0 = time.process_time()
        res = self.solver.solve(assumptions=assumptions)
        self.counters["solve_cpu_seconds"] += time.process_time() - c0
        if res is None:
            raise SolverError("the SAT solver returned unknown")
        return res

    def core(self) -> list[int]:
        """The failed assumptions of the last unsatisfiable call."""
        return self.solver.get_core() or []

    def size(self) -> dict[str, int]:
        """The solver's variables and clauses."""
        return {"vars": self.solver.nof_vars(), "clauses": self.solver.nof_clauses()}

    def check_cover(self, query: list[int], frame: list[int], cubes: Sequence[tuple],
                    blocked: Sequence[tuple] = (), fixed: Sequence[int] = ()) -> bool:
        """Does ``blocked + cubes`` cover exactly the models of ``query`` (solver literals,
        assumed with ``fixed``)? Two SAT calls: *sound* — ``(∨ cubes) ∧ frame ∧ fixed`` is
        unsatisfiable (``frame`` as in :meth:`enumerate_cubes`: the query's complement), so
        every cube lies in the query; *complete* — ``query ∧ fixed`` with every cube blocked
        is unsatisfiable. Both under activation literals retired afterwards (the cube
        selectors of the first call are fresh variables, free once it is retired)."""
        add = self.add
        sound = self.fresh()
        sel = []
        for cube in cubes:
            y = self.fresh()
            sel.append(y)
            for l in cube:
                add([-y, l])
        add([-sound] + sel)
        ok = not self.solve([sound] + list(frame) + list(fixed))
        add([-sound])
        if not ok:
            return False
        complete = self.fresh()
        for cube in list(blocked) + list(cubes):
            add([-complete] + [-l for l in cube])
        ok = not self.solve(list(query) + [complete] + list(fixed))
        add([-complete])
        return ok

    def enumerate_cubes(self, query: list[int], frame: list[int], model_vars: Sequence[int],
                        keep_vars: set[int] | None = None, fixed: Iterable[int] = (),
                        blocked: Iterable[tuple] = (), refine: Refine | None = None
                        ) -> list[tuple]:
        """Cubes covering the models of ``query`` (solver literals, assumed) — enumerate, lift,
        block, under an activation literal that is retired afterwards.

        Each model is read on ``model_vars`` and lifted by the unsat core of ``model ∧ frame``
        (``frame``: the literals of the query's complement, or of what the cube must avoid; it
        must be unsatisfiable with every model): the cube is the core's literals of the
        variables in ``keep_vars`` (default all of ``model_vars``). ``fixed`` literals are
        assumed with the query and put in front of every cube; ``blocked`` cubes are blocked
        from the start; ``refine(cube, core, kept)`` (for cubes of two literals or more) may
        replace a cube by a larger implicant, ``kept`` being the model's literals the cube may
        use. Each cube is blocked before the next call."""
        act = self.fresh()
        solver, add = self.solver, self.add
        for cube in blocked:
            add([-act] + [-l for l in cube])
        fixed = list(fixed)
        drop = set(fixed)
        assumptions = list(query) + [act] + fixed
        cubes: list[tuple] = []
        while self.solve(assumptions):
            m = solver.get_model()
            fix = [m[v - 1] for v in model_vars]
            if self.solve(fix + frame, lift=True):
                raise InternalError("lifting query satisfiable: the model is not in the query")
            core = self.core()
            if keep_vars is None:
                kept = set(fix) - drop
            else:
                kept = set(l for l in fix if abs(l) in keep_vars) - drop
            lits = [l for l in core if l in kept]
            if refine is not None and len(lits) > 1:
                lits = refine(lits, core, kept)
            cube = tuple(fixed) + tuple(lits)
            cubes.append(cube)
            add([-act] + [-l for l in cube])
        add([-act])
        return cubes
