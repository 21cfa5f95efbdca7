"""Cell-exact cube covers of the SAT backend's sets (docs/sat-backend.md "The structural
engine").

A set literal's cover is a list of cubes over the state bits that covers exactly its grid-cell
codes (phantom codes are don't-cares, removed cells are not), so every cube decodes into index
boxes — what the structural predecessors (:meth:`Circuits.hits
<satsynth.algebra.sat_circuits.Circuits.hits>`) take as a target. :class:`Covers` enumerates
covers by SAT (each model lifted by an unsat core and greedily expanded), caches them per
literal, concatenates the covers of unions, and reuses the complement cover of a set's part
when the set grows.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .aig import AIG, FALSE, neg
from .encoding import Encoding
from .sat_circuits import Circuits
from .sat_guide import CellSim
from .sat_solver import SolverContext


#: the memo budget of one block's simulator (words of its own cells; ``CellSim``)
BLOCK_SIM_BYTES = 128 << 10


class Covers:
    """The cube covers of set literals of one :class:`~satsynth.algebra.sat.SatAlgebra`.

    ``context(key)`` gives the ready solver context of a key ("sets", "x", "x/<block>");
    ``counters`` is the backend's statistics dict; ``expand`` turns the greedy expansion of
    lifted cubes on. ``of[a]`` is the cover of a; ``union_of[r] = (a, b)`` records
    ``r = a ∪ b`` for covers by concatenation, ``grown[r] = (a, b)`` every union (the
    semi-naive steps, :meth:`bad` and :meth:`cut` use it)."""

    def __init__(self, enc: Encoding, aig: AIG, circuits: Circuits,
                 context: Callable[[str], SolverContext], counters: dict, expand: bool = True,
                 sim: CellSim | None = None, by_simulation: bool = False):
        self.enc, self.aig, self.c = enc, aig, circuits
        self.context, self.counters, self.expand = context, counters, expand
        #: the bit-parallel simulator that proposes covers for the solver to check (or None)
        self.sim = sim
        #: the simulator's covers need no SAT check (docs/sat-backend.md "Simulation as the proof")
        self.by_simulation = by_simulation and sim is not None
        for name in ("guided", "guide_fallbacks", "cover_hits", "cuts"):
            counters.setdefault(name, 0)
        self.of: dict[int, list] = {FALSE: []}          # set literal -> cell-exact cube cover
        self.bad_of: dict[int, list] = {}               # set literal -> cover of cells ∖ set
        self.union_of: dict[int, tuple[int, int]] = {}
        self.grown: dict[int, tuple[int, int]] = {}     # r -> (a, b) with r = a ∪ b
        self._cube_masks: dict[tuple, tuple[int, int]] = {}
        #: set -> the queries its cover covers, ``[(q, fixed)]`` (:meth:`share_cells`)
        self.queries: dict[int, list] = {}
        self._enumerated: dict[tuple, list[tuple]] = {}  # (q, key, blocked, fixed) -> cover
        #: a block's own simulator by its literals (:meth:`sim_of`)
        self.block_sims: dict[tuple, CellSim] = {}

    def enum_cells(self, q: int, key: str, blocked=(), fixed=()) -> list[tuple]:
        """Cubes over the state bits covering exactly the grid-cell codes that satisfy ``q``
        (a formula over x): enumerate solutions of ``cell(x) ∧ q`` and lift each solution x* to
        a cube by the unsat core of ``x* ∧ cell(x) ∧ ¬q`` — phantom codes (index ≥ n_d, sink
        bit) are don't-cares, removed cells are not, so every cube is cell-exact and decodes
        into index boxes that may serve as a predecessor target — then block the cube.
        Cubes in ``blocked`` (known to lie inside ``q``) are blocked from the start: the new
        cubes cover the rest (they may overlap the blocked ones). ``fixed`` literals (a block
        of the code space, see :meth:`SatAlgebra._box_query
        <satsynth.algebra.sat.SatAlgebra._box_query>`) are assumed and kept in every cube.

        The same query (formula literal, solver, blocked cubes and fixed literals: the same
        question, hash-consed) is answered once and remembered.

        With a simulator the cover is proposed by :meth:`CellSim.cover
        <satsynth.algebra.sat_guide.CellSim.cover>` on the values of q and used once the solver
        confirms it
        (:meth:`SolverContext.check_cover`); otherwise, and if refuted, by SAT enumeration."""
        if q == FALSE:
            return []
        memo_key = (q, key, tuple(blocked), tuple(fixed))
        got = self._enumerated.get(memo_key)
        if got is None:
            got = self._enumerated[memo_key] = self._enum_cells(q, key, blocked, list(fixed))
        else:
            self.counters["cover_hits"] += 1
        return got

    def _enum_cells(self, q: int, key: str, blocked, fixed: list[int]) -> list[tuple]:
        """The cover of :meth:`enum_cells`, not remembered."""
        if self.sim is not None:
            got = self._guided(key, q, blocked, fixed)
            if got is not None:
                return got
        ctx = self.context(key)
        sq, scell = ctx.encode([q, self.c.cell_x])
        frame = [-sq, scell]
        refine = None
        if self.expand:
            def refine(cube, core, kept):
                return self._expand(ctx, cube, frame + fixed)
        self.counters["enumerations"] += 1
        cubes = ctx.enumerate_cubes([sq, scell], frame, range(1, self.enc.n_state_bits + 1),
                                    fixed=fixed, blocked=blocked, refine=refine)
        self.counters["cubes"] += len(cubes)
        return cubes

    def _guided(self, key: str, q: int, blocked, fixed: list[int]) -> list[tuple] | None:
        """The simulator's cover of ``q`` once it is proved — by the
        solver's two checks in ``key``'s context, or with ``by_simulation`` by the simulation
        itself (module docstring) — or None."""
        sim = self.sim_of(fixed)
        if sim is None:
            return None
        good = sim.value(q)
        if good is None:
            return None
        blocked = list(blocked)
        covered = 0
        for cube in blocked:
            covered |= sim.cube_mask(cube)
        cubes = sim.cover(good, sim.cube_mask(fixed), covered, fixed)
        if not self.by_simulation:
            ctx = self.context(key)
            sq, scell = ctx.encode([q, self.c.cell_x])
            if not ctx.check_cover([sq, scell], [-sq, scell], cubes, blocked, fixed):
                self.counters["guide_fallbacks"] += 1
                return None
        self.counters["guided"] += 1
        self.counters["enumerations"] += 1
        self.counters["cubes"] += len(cubes)
        return cubes

    def sim_of(self, fixed) -> CellSim | None:
        """The simulator of a query inside the cube ``fixed``: for a block of the code space
        (its queries are composed to its free bits) one on the block's own cells, made on
        first use with a share of the memo budget; else the whole one."""
        if self.sim is None or not fixed:
            return self.sim
        key = tuple(fixed)
        got = self.block_sims.get(key)
        if got is None:
            got = self.block_sims[key] = CellSim(self.enc, self.aig, BLOCK_SIM_BYTES,
                                                 self.c.preds.block_cells(key).cells)
        return got

    def known_empty(self, a: int, depth: int = 32) -> bool | None:
        """Is the set ``a`` empty, read off a cover already proved (None: no cover known)?
        Every cube of a cover holds a cell of its set (a cube is grown or lifted from one),
        so the set is empty iff its cover has no cube; a remembered union's cover is its
        operands' (none is enumerated here)."""
        got = self.of.get(a)
        if got is not None:
            return not got
        parts = self.union_of.get(a)
        if parts is None or depth == 0:
            return None
        left, right = (self.known_empty(x, depth - 1) for x in parts)
        if left is False or right is False:
            return False
        return True if left and right else None

    def simulated_empty(self, a: int) -> bool | None:
        """With ``by_simulation``: is the set ``a`` empty (``valid(x) ∧ a`` false on every
        cell code, exhaustively), or None when ``a`` is not a formula over the state bits or
        the simulation is not the proof."""
        if not self.by_simulation or self.sim is None:
            return None
        val = self.sim.value(self.aig.AND(self.c.valid_x, a))
        return None if val is None else val == 0

    def _expand(self, ctx: SolverContext, cube, frame):
        """Greedy expansion of a lifted cube towards a larger implicant: drop one literal at a
        time, least significant index bits first, keeping the drop when ``cube ∖ {l} ∧ frame``
        is still unsatisfiable (and narrowing to the new core). Once a bit of a dimension must
        stay, the higher bits of that dimension are kept too (cubes stay box-like and a failed
        trial — a satisfiable call, the expensive kind — is paid once per dimension). The sink
        literal ¬s goes without a call: the frame fixes it."""
        sink = -self.enc.sink_var()
        rank, owner = self.enc.bit_rank, self.enc.bit_owner
        order = sorted((l for l in cube if l != sink), key=lambda l: rank[abs(l)])
        keep = set(order)
        stuck = set()
        for l in order:
            if l not in keep or len(keep) <= 1:
                continue
            d = owner(abs(l) - 1)[0]
            if d in stuck:
                continue
            trial = [m for m in order if m in keep and m != l]
            if not ctx.solve(trial + frame, lift=True):
                core = set(ctx.core())
                keep = {m for m in trial if m in core}
                self.counters["expanded"] += 1
            else:
                stuck.add(d)
        return [m for m in order if m in keep]

    def cover(self, a: int) -> list[tuple]:
        """The cell-exact cube cover of the set ``a`` (cached; unions concatenate)."""
        got = self.of.get(a)
        if got is not None:
            return got
        stack = [a]
        while stack:                          # expand remembered unions, children first
            x = stack[-1]
            if x in self.of:
                stack.pop()
                continue
            if x in self.union_of:
                l, r = self.union_of[x]
                pend = [y for y in (l, r) if y not in self.of]
                if pend:
                    stack.extend(pend)
                    continue
                self.of[x] = self.of[l] + self.of[r]
                stack.pop()
                continue
            q = self.aig.AND(self.c.valid_x, x)
            self.queries[x] = [(q, ())]
            self.of[x] = self._beside(q, [])
            stack.pop()
        return self.of[a]

    def bad(self, a: int) -> list[tuple]:
        """Cover of the grid cells (removed ones included) outside the set ``a``: the
        successors that make ``F ⊆ a`` fail. When ``a = p ∪ n`` and the cover of ``p`` is
        known, its cubes disjoint from every cube of ``n`` are kept (they lie outside a) and
        only the rest is enumerated."""
        got = self.bad_of.get(a)
        if got is not None:
            return got
        kept: list[tuple] = []
        grown = self.grown.get(a)
        if grown is not None:
            p, n = grown
            if p not in self.bad_of and n in self.bad_of:
                p, n = n, p
            if p in self.bad_of:
                kept = self.disjoint(self.bad_of[p], self.cover(n))
        got = self.bad_of[a] = self._beside(neg(self.aig.AND(self.c.valid_x, a)), kept)
        return got

    def cut(self, q: int, prev: int, d: int) -> list[tuple]:
        """The cell-exact cover of ``q = prev ∖ d`` (the caller knows the equation): the cubes
        of ``prev``'s cover disjoint from every cube of ``d``'s are kept (they lie inside q),
        only the rest is enumerated, as cells of ``valid ∧ prev ∧ ¬d`` (q's equal, built on
        the two proved covers rather than on Z's formula) — as :meth:`bad` does for a grown
        set."""
        kept = self.disjoint(self.of[prev], self.cover(d))
        self.counters["cuts"] += 1
        rest = self.aig.and_all([self.c.valid_x, prev, neg(d)])
        self.queries[q] = [(rest, ())]
        got = self.of[q] = self._beside(rest, kept)
        return got

    def _beside(self, q: int, kept: list[tuple]) -> list[tuple]:
        """``kept`` (cubes known to lie in q) and the cover of the rest of q's cells,
        enumerated in the "sets" solver with them blocked (:meth:`cover`, :meth:`bad`,
        :meth:`cut`), counted."""
        self.counters["target_enumerations"] += 1
        got = kept + self.enum_cells(q, "sets", kept)
        self.counters["cover_cubes"] += len(got) - len(kept)
        self.counters["kept_cubes"] += len(kept)
        return got

    def share_cells(self, f: int, parts: list | None) -> None:
        """``f``, the formula of a proved cover of the queries ``parts`` (``(q, fixed)``: q's
        cells inside the cube of ``fixed``, as :meth:`enum_cells` covers them; ``valid ∧ a``
        for a set a, or :meth:`cut`'s), has their cells: covers are cell-exact, so false on
        removed cells, as valid is. The simulator takes that value where it holds every q's —
        no gate-by-gate simulation of the new formula (a next cut or query reads it)."""
        sim = self.sim
        if sim is None or not parts:
            return
        words = []
        for q, fixed in parts:
            own = self.sim_of(fixed) or sim    # (a block's simulator: only the block's cells)
            v = own.memo.get(q >> 1) if q >> 1 else 0
            if v is None:
                return
            words.append((own, v ^ own.all if q & 1 else v))
        sim.assume(f, sim.spread(words))

    def disjoint(self, cubes: list[tuple], others: list[tuple]) -> list[tuple]:
        """The cubes of ``cubes`` disjoint from every cube of ``others``, by their literals
        (two cubes are disjoint iff one has a literal that the other negates): a syntactic
        fact, no SAT call. Vectorised over the pairs while the variables fit a word."""
        if not others or not cubes:
            return list(cubes)
        cm = [self._masks(c) for c in cubes]
        om = [self._masks(c) for c in others]
        if max(max(p, n) for p, n in cm + om) >> 63:
            return [c for c, (cp, cn) in zip(cubes, cm)
                    if all((cp & dn) | (cn & dp) for dp, dn in om)]
        cp, cn = (np.array(x, dtype=np.uint64)[:, None] for x in zip(*cm))
        dp, dn = (np.array(x, dtype=np.uint64)[None, :] for x in zip(*om))
        step = max(1, (1 << 20) // len(om))       # rows at a time: a few MB of temporaries
        ok = np.concatenate([(((cp[i:i + step] & dn) | (cn[i:i + step] & dp)) != 0).all(axis=1)
                             for i in range(0, len(cm), step)])
        return [c for c, k in zip(cubes, ok.tolist()) if k]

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
