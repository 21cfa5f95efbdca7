"""Truth tables of sat-qe's set formulas over the index codes (docs/sat-backend.md "sat-qe").

sat-qe is for small abstractions (at most 14 index bits), and it canonicalises every result
into the reduced decision diagram of its truth table, as multiplexers in the AIG
(:meth:`CodeTables.cover_of`; a cube cover from the table was twice as slow to build and
larger). The tables are evaluated here
*incrementally*: each AIG node's value on the whole code space is one Python integer (bit c =
the node's value on code c), remembered, so a new formula — an iterate's union, a guard — costs
only its new gates, not a walk of its whole cone (the walk was most of sat-qe's time once the
eliminations were per dimension). Variables other than the index bits evaluate to False, as in
:meth:`AIG.evaluate <satsynth.algebra.aig.AIG.evaluate>`.
"""
from __future__ import annotations

import numpy as np

from .aig import AIG, bits_as_int
from .encoding import Encoding

#: bytes of node values kept before the memory is started afresh
MAX_BYTES = 1 << 26


class CodeTables:
    """Incremental truth tables over the index codes (module docstring); ``table`` gives a
    bool array, ``bits`` the integer; ``cover_of`` the canonical literal of a table."""

    def __init__(self, enc: Encoding, aig: AIG):
        self.enc, self.aig = enc, aig
        self.n = enc.code_space
        self.full = (1 << self.n) - 1
        codes = np.arange(self.n)
        self._inputs = {v: bits_as_int(((codes >> (v - 1)) & 1).astype(bool))
                        for v in range(1, enc.n_index_bits + 1)}
        self._val: dict[int, int] = {0: 0}
        self._limit = max(1024, MAX_BYTES // max(1, self.n // 8))
        self.valid = bits_as_int(enc.valid_code_mask())
        self._covers: dict[int, int] = {}          # table ∧ valid -> canonical literal
        self._x_lits = [aig.var(v) for v in range(1, enc.n_index_bits + 1)]
        self._no_sink = aig.var(enc.sink_var()) ^ 1

    def to_table(self, x: int) -> np.ndarray:
        raw = np.frombuffer(x.to_bytes((self.n + 7) // 8, "little"), dtype=np.uint8)
        return np.unpackbits(raw, bitorder="little")[: self.n].astype(bool)

    def bits(self, lit: int) -> int:
        """The value of an AIG literal on every code, as an integer."""
        aig, val, full = self.aig, self._val, self.full
        if len(val) > self._limit:
            val.clear()
            val[0] = 0
        left, right = aig.left, aig.right

        def get(m: int) -> int:
            got = val.get(m)
            if got is None:       # an input node (AND nodes come children first)
                got = val[m] = self._inputs.get(aig.input_var.get(m, 0), 0)
            return got

        if (lit >> 1) not in val:
            for m in aig.cone([lit], stop=val):
                a, b = left[m], right[m]
                x, y = get(a >> 1), get(b >> 1)
                val[m] = (x ^ full if a & 1 else x) & (y ^ full if b & 1 else y)
        x = get(lit >> 1)
        return x ^ full if lit & 1 else x

    def table(self, lit: int) -> np.ndarray:
        return self.to_table(self.bits(lit))

    def cover_of(self, x: int) -> int:
        """The canonical formula of the valid codes of the integer table ``x``: its reduced
        decision diagram over the index bits as multiplexers (:meth:`AIG.from_truth_table
        <satsynth.algebra.aig.AIG.from_truth_table>`), ∧ ¬s; one literal per set — the same
        set always gives the same literal."""
        x &= self.valid
        got = self._covers.get(x)
        if got is None:
            dd = self.aig.from_truth_table(self.to_table(x), self._x_lits)
            got = self._covers[x] = self.aig.AND(dd, self._no_sink)
        return got
