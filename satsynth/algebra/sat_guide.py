"""Guided cube covers of the SAT backend (docs/sat-backend.md "Guided enumeration"; issue 20).

A cover of ``q`` (a formula over the state bits) that :meth:`Covers.enum_cells
<satsynth.algebra.sat_covers.Covers.enum_cells>` needs is found here without a SAT call per
cube: :class:`CellSim` simulates the AIG of ``q`` bit-parallel on the code of every grid cell
(one Python integer per node, bit i = cell i, removed cells included), and
:meth:`CellSim.cover` grows each cube greedily from an uncovered cell of ``q`` against the cells
where ``q`` is false — the same cell-exact test as the SAT lift (``cube ∧ cell(x) ∧ ¬q``
unsatisfiable: no grid-cell code of the cube, removed or not, falsifies ``q``; phantom codes are
don't-cares). The SAT solver then *checks* the whole cover with two calls
(:meth:`SolverContext.check_cover <satsynth.algebra.sat_solver.SolverContext.check_cover>`):
every cube lies in ``q`` and ``q`` has no cell outside the cubes. Only a cover the solver
confirms is used; a refuted one falls back to the SAT enumeration, so every answer stays
SAT-justified and the simulation can only cost time, never soundness.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from .aig import AIG, bits_as_int, int_as_bits
from .encoding import Encoding


class _Unsupported(Exception):
    """The formula depends on a variable that is not a state bit (simulation impossible)."""


class CellSim:
    """Bit-parallel values of AIG literals over x on every grid cell (module docstring), or
    on the grid cells ``cells`` only (a block of the code space: its queries are formulas of
    the block's free bits, so their values on its own cells are all a cover needs — words of
    a few hundred bits instead of every cell's; bit i is then ``cells[i]``).

    ``pinned`` nodes (the base circuits, :meth:`pin`) keep their values; other nodes' values
    are memoised until the memo exceeds ``budget_bytes`` and is dropped."""

    def __init__(self, enc: Encoding, aig: AIG, budget_bytes: int = 48 << 20,
                 cells: np.ndarray | None = None):
        self.enc, self.aig = enc, aig
        self.cells = np.arange(enc.n_cells) if cells is None else np.asarray(cells)
        n = len(self.cells)
        self.all = (1 << n) - 1
        codes = enc.code_of_cells(self.cells)
        self.codes: list[int] = [int(c) for c in codes]
        #: variable number -> cells whose code has that bit (the sink bit: none)
        self.var_mask: dict[int, int] = {enc.sink_var(): 0}
        for d in range(enc.dim):
            for k in range(enc.bits[d]):
                v = enc.state_var(d, k)
                self.var_mask[v] = bits_as_int((codes >> (enc.offsets[d] + k)) & 1)
        self._lit_mask: dict[int, int] = {}
        for v, m in self.var_mask.items():
            self._lit_mask[v], self._lit_mask[-v] = m, self.all ^ m
        self.pinned: dict[int, int] = {}
        #: node -> value, the pinned ones included (dropped back to them when too large)
        self.memo: dict[int, int] = {}
        self.max_memo = max(1024, budget_bytes // max(1, n // 8))
        # cube literals per dimension, least significant bit first (expansion order)
        self.dim_vars = [[enc.state_var(d, k) for k in range(enc.bits[d])] for d in range(enc.dim)]

    def spread(self, words: Sequence[tuple["CellSim", int]]) -> int:
        """The union of words of simulators ``sub`` (each on some of the cells: ``(sub,
        word)``) as a word of this one (on every grid cell): their cells' bits, no other —
        packed once for all of them."""
        out = np.zeros(len(self.cells), dtype=bool)
        whole = 0
        for sub, word in words:
            if sub is self:
                whole |= word
            else:
                out[sub.cells] |= int_as_bits(word, len(sub.cells))
        return whole | bits_as_int(out) if out.any() else whole

    def lit_mask(self, lit: int) -> int:
        """The cells whose code satisfies the DIMACS literal ``lit`` of a state bit."""
        return self._lit_mask[lit]

    def cube_mask(self, cube: Iterable[int]) -> int:
        """The cells (removed included) whose code lies in the cube."""
        m = self.all
        for l in cube:
            m &= self._lit_mask[l]
        return m

    def pin(self, roots: Sequence[int]) -> None:
        """Simulate ``roots`` and keep their values for good (the base circuits every query
        is built on); the nodes below them are not kept."""
        for r, v in zip(roots, self._simulate(roots, dict(self.pinned))):
            if r >> 1:
                self.pinned[r >> 1] = v ^ self.all if r & 1 else v
        self.memo = dict(self.pinned)

    def assume(self, lit: int, cells: int) -> None:
        """Memoise ``cells`` as the value of ``lit`` (the caller knows it: a cover's formula
        takes its query's cells, :meth:`Covers.share_cells
        <satsynth.algebra.sat_covers.Covers.share_cells>`)."""
        n = lit >> 1
        if n and n not in self.pinned:
            self.memo[n] = cells ^ self.all if lit & 1 else cells

    def value(self, lit: int) -> int | None:
        """The cells whose code satisfies ``lit`` (None when ``lit`` depends on a variable
        other than the state bits)."""
        if len(self.memo) > self.limit():
            self.memo = dict(self.pinned)
        try:
            return self._simulate([lit], self.memo)[0]
        except _Unsupported:
            return None

    def limit(self) -> int:
        """The most values the memo holds (the pinned ones and ``max_memo`` more)."""
        return self.max_memo + len(self.pinned)

    def _simulate(self, roots: Sequence[int], memo: dict[int, int]) -> list[int]:
        aig, full = self.aig, self.all
        left, right, input_var, var_mask = aig.left, aig.right, aig.input_var, self.var_mask

        order = aig.cone(roots, stop=memo)
        # a cone too large for the memo is simulated on its own, each value freed after its
        # last use (bounded memory), and nothing of it is kept
        own: dict[int, int] = memo if len(memo) + len(order) <= self.limit() else {}
        last: dict[int, int] = {}
        if own is not memo:
            for i, n in enumerate(order):
                last[left[n] >> 1] = last[right[n] >> 1] = i
            for r in roots:
                last[r >> 1] = len(order)

        def node_val(n: int) -> int:
            if n == 0:
                return 0
            got = own.get(n)
            if got is None:
                got = memo.get(n)
            if got is None:
                v = input_var.get(n)
                m = var_mask.get(v) if v is not None else None
                if m is None:
                    raise _Unsupported(v)
                got = m
            return got

        for i, n in enumerate(order):
            a, b = left[n], right[n]
            va = node_val(a >> 1)
            if a & 1:
                va ^= full
            vb = node_val(b >> 1)
            if b & 1:
                vb ^= full
            own[n] = va & vb
            if last:
                for c in (a >> 1, b >> 1):
                    if last.get(c) == i:
                        own.pop(c, None)
        out = []
        for r in roots:
            v = node_val(r >> 1)
            out.append(v ^ full if r & 1 else v)
        return out

    def cover(self, good: int, universe: int, covered: int, fixed: Sequence[int]
              ) -> list[tuple]:
        """Cubes over the index bits (``fixed`` literals in front of each) covering every cell
        of ``good ∩ universe`` not in ``covered``, each holding no cell outside ``good``
        (``universe`` must lie inside the cube of ``fixed``). Each cube starts as an uncovered
        cell's minterm and drops literals, least significant bits first, while it holds no
        cell where ``good`` is false; once a bit of a dimension must stay, the higher bits of
        that dimension stay too (as in the SAT expansion), so every cube is one index interval
        per dimension — one comparator pair per dimension in :meth:`Circuits.meets
        <satsynth.algebra.sat_circuits.Circuits.meets>` when it is a target (a cube with a low
        bit kept and a higher one dropped is a strided union of up to 2^k intervals)."""
        bad = self.all ^ good
        todo = good & universe & ~covered
        fixed_vars = {abs(l) for l in fixed}
        codes, lit_mask = self.codes, self._lit_mask
        dim_of = {v: d for d, vs in enumerate(self.dim_vars) for v in vs}
        order = sorted((v for vs in self.dim_vars for v in vs if v not in fixed_vars),
                       key=self.enc.bit_rank.__getitem__)
        fmask = self.cube_mask(fixed)
        cubes: list[tuple] = []
        n = len(order)
        while todo:
            i = (todo & -todo).bit_length() - 1
            code = codes[i]
            lits = [v if (code >> (v - 1)) & 1 else -v for v in order]
            # suffix[j]: the cells of the literals after position j (all still undecided)
            suffix = [self.all] * (n + 1)
            for j in range(n - 1, -1, -1):
                suffix[j] = suffix[j + 1] & lit_mask[lits[j]]
            kept_mask, kept, stuck = fmask, [], set()
            for j, v in enumerate(order):
                # the cube without literal j: the kept literals before it, all after it
                if dim_of[v] not in stuck and not kept_mask & suffix[j + 1] & bad:
                    continue                      # dropped
                if dim_of[v] not in stuck:
                    stuck.add(dim_of[v])
                kept_mask &= lit_mask[lits[j]]
                kept.append(lits[j])
            cube = tuple(fixed) + tuple(kept)
            todo &= ~self.cube_mask(cube)
            cubes.append(cube)
        return cubes
