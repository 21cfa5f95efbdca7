"""The conditions of a certificate (SPEC §10) as incremental SAT queries over the SAT backend's
encoding (docs/checking.md, "The SAT queries").

W̲, the allowed inputs A_u, the rank layers ``L_k = {x ∈ W̲ | r(x) = k}`` and B̲ become formulas
over the state bits of :class:`~satsynth.algebra.encoding.Encoding` (reduced decision diagrams
of their code masks in an :class:`~satsynth.algebra.aig.AIG`); Fo and Fu become bound circuits
``lo_d(x, u)``, ``hi_d(x, u)`` (bit vectors), a wrap flag on periodic dimensions, a non-empty and
a sink flag, and ``F(x, u) ∩ T ≠ ∅`` is eliminated structurally for a cube cover of T (a box
meets a product of ranges iff each projection does — as the SAT backend's circuits do). Every
query is the **negation** of a condition, asked of an incremental solver
(:class:`~satsynth.algebra.sat_solver.SolverContext`) under an assumption; UNSAT means the
condition holds, a model is a counterexample cell (and, where the query ranges over the inputs,
the input, read from the encoding's input bits):

* domain: ``W̲(x) ∧ (¬state(x) ∨ ¬∨_u A_u(x) ∨ unranked(x))``;
* closure, per input u: ``state(x) ∧ A_u(x) ∧ (sink_Fo(x,u) ∨ Fo(x,u) ∩ ¬W̲ ≠ ∅)``;
* rank: ``state(x) ∧ W̲(x) ∧ (L_0(x) ⊕ B̲(x))``;
* progress, per rank layer k > 0: ``L_k(x) ∧ ∨_u [u ∧ A_u(x) ∧ ¬∨_{j<k} hits(Fu, u, L_j) ∧
  (sink_Fo ∨ hits(Fo, u, ¬ranked) ∨ ∨_{j≥k} hits(Fo, u, L_j))]`` — the per-layer hits are built
  once and combined by prefix and suffix disjunctions.

**Blocks.** A SAT solver proves such a query UNSAT cell by cell in effect, and every step pays
for the whole relation circuit it holds: one solver over VdP's 250,000 codes spent a minute on
closure alone. So the code space is cut into blocks of about 2^:data:`BLOCK_LOG2` codes (the low
``BLOCK_LOG2 / n`` index bits of each dimension free, the others fixed), and each query is asked
block by block — the query is the disjunction of its
blocks — in a solver of the block's own circuits (built from the block's tables over its low
bits, never by cofactoring a global circuit). A block's targets are cut to N, the bounding box
of its cells' Fo and Fu boxes, and the queries add "the box leaves N" so that the cut is exact.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import BoxRelation
from ..algebra.aig import AIG, FALSE, neg
from ..algebra.box_tables import forward_fill
from ..algebra.encoding import Encoding
from ..algebra.sat_solver import SolverContext
from ..errors import SpecError

#: a block of the code space has about 2^BLOCK_LOG2 codes (32 × 32 cells in 2-D): measured on
#: VdP η = 0.02, blocks of 64², 32² and 16² cells took 62, 27 and 24 s CPU
BLOCK_LOG2 = 10


@dataclass
class SatAnswer:
    """One condition's SAT verdict: ``None`` for holds (every query UNSAT), else the
    counterexample's cell and input (None where the query does not range over inputs)."""

    condition: str
    queries: int = 0
    counterexample: tuple[int, int | None] | None = None
    seconds: float = 0.0


class _Block:
    """One block of the code space: its cells, its low-bit variables, and its circuits."""

    def __init__(self, chk: "SatCheck", ranges: list[tuple[int, int]]):
        e = chk.enc
        self.chk, self.aig = chk, chk.aig
        self.ranges = ranges
        self.low = low = chk.low
        self.lvars = [self.aig.var(e.state_var(d, k)) for d in range(e.dim) for k in range(low[d])]
        self.size = 1 << sum(low)
        # local code (low bits, dimension 0 first) of every local cell, and its cell id
        axes = [np.arange(a, b + 1) for a, b in ranges]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, e.dim)
        self.ids = e.flat(mesh)
        code = np.zeros(len(mesh), dtype=np.int64)
        off = 0
        for d in range(e.dim):
            code |= (mesh[:, d] - ranges[d][0]) << off
            off += low[d]
        self.code = code
        self.idx = mesh
        self.ctx = SolverContext(self.aig, lambda: [], len(e.all_vars), chk.counters)
        self._rel: dict = {}
        self._meet: dict = {}

    # -- tables over the block's low bits ---------------------------------------------------
    def table(self, values: np.ndarray, width: int, care: np.ndarray | None = None) -> list[int]:
        """Bit vector (LSB first) of an integer function of the block's cells."""
        full = np.zeros(self.size, dtype=np.int64)
        full[self.code] = values
        if care is not None:
            cm = np.zeros(self.size, dtype=bool)
            cm[self.code] = care
            full = forward_fill(full, cm)
        tabs = [((full >> k) & 1).astype(bool) for k in range(width)]
        return self.aig.from_truth_tables(tabs, self.lvars) if width else []

    def cells(self, mask: np.ndarray) -> int:
        """A set of cells as a formula (restricted to the block)."""
        return self.table(np.asarray(mask, dtype=np.int64)[self.ids], 1)[0]

    def grid_cell(self) -> int:
        """The local codes that name a grid cell (removed or not)."""
        return self.table(np.ones(len(self.ids), dtype=np.int64), 1)[0]

    # -- relation circuits --------------------------------------------------------------------
    def relation(self, rel: str, u: int):
        """(nonempty, sink, per dimension (lo bits, hi bits, wrap)) of F_rel(·, u) here."""
        key = (rel, u)
        if key in self._rel:
            return self._rel[key]
        chk, e = self.chk, self.chk.enc
        r = chk.rels[rel]
        p = self.ids * chk.U + u
        lo, hi = r.lo[p].astype(np.int64), r.hi[p].astype(np.int64)
        empty = (hi < lo).any(axis=1)
        care = chk.A[self.ids, u] & ~empty
        out = []
        for d in range(e.dim):
            n = e.n[d]
            l, h = lo[:, d].copy(), hi[:, d].copy()
            l[empty], h[empty] = 0, 0
            wrap = np.zeros(len(l), dtype=bool)
            if e.periodic[d]:
                shift = np.floor_divide(l, n) * n
                l, h = l - shift, h - shift
                full = (h - l + 1) >= n
                l, h = np.where(full, 0, l), np.where(full, n - 1, h)
                wrap = h >= n
                h = np.where(wrap, h - n, h)
            w = self.table(wrap.astype(np.int64), 1, care)[0] if wrap.any() else FALSE
            out.append((self.table(l, e.bits[d], care), self.table(h, e.bits[d], care), w))
        res = (self.table((~empty).astype(np.int64), 1)[0],
               self.table(r.sink[p].astype(np.int64), 1)[0], out)
        self._rel[key] = res
        return res

    def meets(self, rel: str, u: int, ranges: tuple) -> int:
        """``F_rel(x, u)`` meets the product of per-dimension range tuples (∃x′ eliminated)."""
        aig, e = self.aig, self.chk.enc
        nonempty, _, bounds = self.relation(rel, u)
        parts = [nonempty]
        for d, rs in enumerate(ranges):
            if rs == ((0, e.n[d] - 1),):
                continue
            key = (rel, u, d, rs)
            m = self._meet.get(key)
            if m is None:
                lo_b, hi_b, w = bounds[d]
                alts = []
                for a, b in rs:
                    A, B = aig.leq_const(lo_b, b), aig.geq_const(hi_b, a)
                    alts.append(aig.MUX(w, aig.OR(A, B), aig.AND(A, B)))
                m = self._meet[key] = aig.or_all(alts)
            parts.append(m)
        return aig.and_all(parts)

    def hits(self, rel: str, u: int, mask: np.ndarray, within: list[tuple[int, int]]) -> int:
        """``F_rel(x, u) ∩ (mask ∩ within) ≠ ∅``, ``within`` a box of cell indices."""
        return self.aig.or_all(self.meets(rel, u, b) for b in self.chk.boxes(mask, within))

    def escapes(self, rel: str, u: int, box: list[tuple[int, int]]) -> int:
        """``F_rel(x, u) ⊄ box`` on the non-periodic dimensions where the box is not whole (on a
        periodic dimension the box is always whole)."""
        aig, e = self.aig, self.chk.enc
        nonempty, _, bounds = self.relation(rel, u)
        alts = []
        for d, (a, b) in enumerate(box):
            if e.periodic[d]:
                continue
            lo_b, hi_b, _ = bounds[d]
            if a > 0:
                alts.append(neg(aig.geq_const(lo_b, a)))
            if b < e.n[d] - 1:
                alts.append(neg(aig.leq_const(hi_b, b)))
        return aig.AND(nonempty, aig.or_all(alts))

    def sink(self, rel: str, u: int) -> int:
        """The sink flag of F_rel(·, u)."""
        return self.relation(rel, u)[1]

    def ask(self, q: int) -> int | None:
        """One SAT call on ``q``: None if UNSAT, else the model's cell; the input code of the
        model is left in ``self.last_input``."""
        if q == FALSE:
            return None
        (lit,) = self.ctx.encode([q])
        if not self.ctx.solve([lit]):
            return None
        e = self.chk.enc
        val = {abs(v): v > 0 for v in self.ctx.solver.get_model()}
        code, off = 0, 0
        for d in range(e.dim):
            for k in range(self.low[d]):
                if val.get(e.state_var(d, k), False):
                    code |= 1 << (off + k)
            off += self.low[d]
        self.last_input = sum(1 << k for k in range(e.n_input_bits)
                              if val.get(e.input_var(k), False))
        hit = np.flatnonzero(self.code == code)
        return int(self.ids[hit[0]]) if len(hit) else -1

    def close(self) -> None:
        """Free the solver."""
        self.ctx.solver.delete()


@dataclass
class SatCheck:
    """The SAT side of the checker for one abstraction and certificate (module docstring)."""

    abstraction: Abstraction
    w_under: np.ndarray
    allowed: np.ndarray
    rank: np.ndarray
    block_log2: int = BLOCK_LOG2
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
        self.rels = {"fo": a.f_over, "fu": a.f_under}
        self.U = a.n_inputs
        valid = np.asarray(a.valid, dtype=bool)
        self.valid = valid
        self.w_all = np.asarray(self.w_under, dtype=bool)
        self.w = self.w_all & valid
        self.A = np.asarray(self.allowed, dtype=bool) & self.w[:, None]
        self.r = np.asarray(self.rank, dtype=np.int64)
        self.ranked = self.w & (self.r >= 0)
        self.b = np.asarray(a.b_under, dtype=bool)
        # the blocks that hold a cell of W̲ (nothing is claimed elsewhere)
        self.low = [min(e.bits[d], max(1, self.block_log2 // e.dim)) for d in range(e.dim)]
        per_dim = []
        for d in range(e.dim):
            step = 1 << self.low[d]
            per_dim.append([(s, min(s + step, e.n[d]) - 1) for s in range(0, e.n[d], step)])
        self.blocks: list[list[tuple[int, int]]] = []
        idx = e.unflat(np.flatnonzero(self.w_all))
        for combo in np.ndindex(*[len(p) for p in per_dim]):
            rng = [per_dim[d][i] for d, i in enumerate(combo)]
            if len(idx) and np.all([(idx[:, d] >= a_) & (idx[:, d] <= b_)
                                    for d, (a_, b_) in enumerate(rng)], axis=0).any():
                self.blocks.append(rng)
        self.setup_seconds = time.perf_counter() - t0

    def grid_shape_mask(self, mask: np.ndarray, box: list[tuple[int, int]]) -> np.ndarray:
        """``mask`` restricted to an index box."""
        g = self.enc.grid.to_grid(np.asarray(mask, dtype=bool))
        out = np.zeros_like(g)
        sl = tuple(slice(a, b + 1) for a, b in box)
        out[sl] = g[sl]
        return self.enc.grid.from_grid(out)

    def boxes(self, mask: np.ndarray, box: list[tuple[int, int]]) -> list[tuple]:
        """``mask ∩ box`` as disjoint index boxes (per dimension a one-range tuple): runs along
        dimension 0, merged along dimension 1 where consecutive rows have equal runs — an exact
        cover, the targets of :meth:`_Block.meets`."""
        g = self.enc.grid.to_grid(np.asarray(mask, dtype=bool))
        sub = g[tuple(slice(a, b + 1) for a, b in box)]
        if not sub.any():
            return []
        dim = sub.ndim
        rows = np.moveaxis(sub, 0, -1).reshape(-1, sub.shape[0])
        pad = np.zeros((rows.shape[0], rows.shape[1] + 2), dtype=np.int8)
        pad[:, 1:-1] = rows
        dif = np.diff(pad, axis=1)
        r_s, c_s = np.nonzero(dif == 1)
        _, c_e = np.nonzero(dif == -1)
        rest = np.stack(np.unravel_index(r_s, sub.shape[1:]), axis=1) if dim > 1 else \
            np.zeros((len(r_s), 0), dtype=np.int64)
        # merge along dimension 1: same run, same higher coordinates, consecutive rows
        key = np.column_stack([rest[:, 1:], c_s, c_e, rest[:, :1]]) if dim > 1 else \
            np.column_stack([c_s, c_e])
        order = np.lexsort(key.T[::-1])
        key = key[order]
        out = []
        off = [a for a, _ in box]
        i = 0
        while i < len(key):
            j = i
            if dim > 1:
                while (j + 1 < len(key) and (key[j + 1, :-1] == key[i, :-1]).all()
                       and key[j + 1, -1] == key[j, -1] + 1):
                    j += 1
                hi_rest = key[i, :dim - 2]
                a0, b0 = int(key[i, dim - 2]), int(key[i, dim - 1]) - 1
                r1a, r1b = int(key[i, -1]), int(key[j, -1])
                rng = [((off[0] + a0, off[0] + b0),), ((off[1] + r1a, off[1] + r1b),)]
                rng += [((off[d] + int(v), off[d] + int(v)),) for d, v in
                        zip(range(2, dim), hi_rest)]
            else:
                rng = [((off[0] + int(key[i, 0]), off[0] + int(key[i, 1]) - 1),)]
            out.append(tuple(rng))
            i = j + 1
        return out

    def _reach(self, blk: _Block) -> list[tuple[int, int]]:
        """N: the bounding box of the block's used Fo and Fu boxes (whole on periodic
        dimensions)."""
        e = self.enc
        pairs = (blk.ids[:, None] * self.U + np.arange(self.U)[None, :])[self.A[blk.ids]]
        box = []
        for d in range(e.dim):
            if e.periodic[d] or not len(pairs):
                box.append((0, e.n[d] - 1))
                continue
            lo, hi = [], []
            for r in self.rels.values():
                ne = (r.hi[pairs] >= r.lo[pairs]).all(axis=1)
                if ne.any():
                    lo.append(int(r.lo[pairs[ne], d].min()))
                    hi.append(int(r.hi[pairs[ne], d].max()))
            box.append((max(0, min(lo)), min(e.n[d] - 1, max(hi))) if lo else (0, 0))
        return box

    # -- the conditions ------------------------------------------------------------------------
    def run(self) -> dict[str, SatAnswer]:
        """Every condition, block by block (:data:`~.check_conditions.CONDITIONS` order)."""
        out = {c: SatAnswer(c) for c in ("domain", "closure", "rank", "progress")}
        aig = self.aig
        inputs = [u for u in range(self.U) if self.A[:, u].any()]
        for rng in self.blocks:
            blk = _Block(self, rng)
            t0 = time.perf_counter()
            state, cell = blk.cells(self.valid), blk.grid_cell()
            W = blk.cells(self.w)
            if out["domain"].counterexample is None:
                any_in = blk.cells(self.A.any(axis=1))
                bad = aig.or_all([neg(state), neg(any_in), blk.cells(self.w_all & (self.r < 0))])
                got = blk.ask(aig.and_all([cell, blk.cells(self.w_all), bad]))
                out["domain"].queries += 1
                if got is not None:
                    out["domain"].counterexample = (got, None)
            t1 = time.perf_counter()
            out["domain"].seconds += t1 - t0
            if out["rank"].counterexample is None:
                q = aig.and_all([state, W, aig.XOR(blk.cells(self.w & (self.r == 0)),
                                                    blk.cells(self.b))])
                got = blk.ask(q)
                out["rank"].queries += 1
                if got is not None:
                    out["rank"].counterexample = (got, None)
            t2 = time.perf_counter()
            out["rank"].seconds += t2 - t1
            N = self._reach(blk)
            here = [u for u in inputs if self.A[blk.ids, u].any()]
            if out["closure"].counterexample is None:
                for u in here:
                    leave = aig.or_all([blk.sink("fo", u), blk.escapes("fo", u, N),
                                        blk.hits("fo", u, ~self.w, N)])
                    got = blk.ask(aig.and_all([state, blk.cells(self.A[:, u]), leave]))
                    out["closure"].queries += 1
                    if got is not None:
                        out["closure"].counterexample = (got, u)
                        break
            t3 = time.perf_counter()
            out["closure"].seconds += t3 - t2
            if out["progress"].counterexample is None:
                got2 = self._progress(blk, N, here, out["progress"])
                if got2 is not None:
                    out["progress"].counterexample = got2
            out["progress"].seconds += time.perf_counter() - t3
            blk.close()
        return out

    def _progress(self, blk: _Block, N, inputs: list[int], ans: SatAnswer):
        aig = self.aig
        rb = self.r[blk.ids]
        mine = self.ranked[blk.ids] & (rb > 0)
        if not mine.any():
            return None
        # the layers that N holds, ascending: their hits, prefix and suffix disjunctions
        in_n = self.grid_shape_mask(self.ranked, N)
        ks = np.unique(self.r[in_n])
        state = blk.cells(self.valid)
        hits = {}
        for u in inputs:
            fu = [blk.hits("fu", u, in_n & (self.r == k), N) for k in ks]
            fo = [blk.hits("fo", u, in_n & (self.r == k), N) for k in ks]
            leave = aig.or_all([blk.sink("fo", u), blk.escapes("fo", u, N),
                                blk.hits("fo", u, ~self.ranked, N)])
            below, above = [FALSE], [FALSE]
            for h in fu:
                below.append(aig.OR(below[-1], h))    # below[i] = ∨_{j < i} fu[j]
            for h in reversed(fo):
                above.append(aig.OR(above[-1], h))
            hits[u] = (below, above[::-1], leave, blk.cells(self.A[:, u]))  # above[i]: j ≥ i
        # one query per layer of the block's own cells (its rank need not occur in N)
        for k in np.unique(rb[mine]):
            i = int(np.searchsorted(ks, k))           # layers of N below k: ks[:i]
            layer = blk.cells(self.ranked & (self.r == k))
            fail = aig.or_all(aig.and_all([aig.cube(self.enc.input_cube(u)), A_u, neg(b[i]),
                                           aig.OR(lv, a[i])])
                              for u, (b, a, lv, A_u) in hits.items())
            ans.queries += 1
            got = blk.ask(aig.and_all([state, layer, fail]))
            if got is not None:
                return (got, blk.last_input)
        return None

    def stats(self) -> dict:
        """SAT calls, blocks and AIG nodes."""
        return {"sat_calls": self.counters["sat_calls"], "blocks": len(self.blocks),
                "aig_nodes": self.aig.n_nodes, "setup_seconds": round(self.setup_seconds, 3)}
