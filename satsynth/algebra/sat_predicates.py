"""Bound predicates over x: the atoms of the structural engine's queries (docs/sat-backend.md
"Bound predicates"; issue 20).

The structural ∃x′ (:meth:`Circuits.meets <satsynth.algebra.sat_circuits.Circuits.meets>`)
asks, per input u and dimension d, comparisons of a successor box's bound with a constant:
``lo_d(x, u) ≤ b``, ``hi_d(x, u) ≥ a``, the wrap flag, and for ``Pre_{Fo∖Fu}`` the gaps
``lo^Fo_d < lo^Fu_d`` and ``hi^Fu_d < hi^Fo_d``. Each is a set of cells — a function of x
alone — and is built here directly from the relation's per-pair tables
(:class:`~satsynth.algebra.box_tables.BoxTables`), as a reduced decision diagram over the x
bits turned into multiplexers, instead of a comparator circuit over the bound's bit vector
(whose cone is the whole bound circuit). The predicate is the same function of x on every
cell where it matters (a live pair: valid cell, non-empty box); elsewhere it is a don't-care,
as the bound circuits' values are (every query conjoins validity and the non-empty flag).

A bound that depends on one dimension's index only (a map whose d-th image coordinate is a
function of ``x_d``, like the robot's ``x + u``) gives predicates over that dimension's bits
only; where it is also monotone in ``x_d`` the predicate ``lo_d ≤ b`` is ``x_d ≤ t`` for one
threshold t, a comparator of a few gates (:meth:`AIG.leq_const`). A query then has no
relation circuit in its cone at all: its SAT checks see only the predicates it uses.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from .aig import AIG, FALSE, TRUE
from .box_tables import BoxTables, Bounds, forward_fill
from .encoding import Encoding


class _Values:
    """One bound (or flag) of one relation and input, per cell: ``vals`` and ``care`` (the
    live pairs) and, when it depends on one dimension ``dim`` only, its values ``along``
    that dimension's index (``has``: the indices with a live pair)."""

    def __init__(self, enc: Encoding, idx: np.ndarray, vals: np.ndarray, care: np.ndarray):
        self.vals, self.care = vals, care
        self.dim: int | None = None
        self.along = self.has = np.zeros(0, dtype=np.int64)
        v = vals[care]
        for d in range(enc.dim):
            col = idx[care, d]
            along = np.zeros(enc.n[d], dtype=vals.dtype)
            along[col] = v
            if (along[col] == v).all():
                has = np.zeros(enc.n[d], dtype=bool)
                has[col] = True
                self.dim, self.along, self.has = d, along, has
                break


class BoundPredicates:
    """The bound predicates of the box relations of one encoding (module docstring), each
    remembered by its key; ``tables[r]`` and ``canon[r]`` are relation r's
    :class:`BoxTables` and per-dimension canonical :class:`Bounds`."""

    def __init__(self, enc: Encoding, aig: AIG, x_bits: list[int]):
        self.enc, self.aig, self.x_bits = enc, aig, x_bits
        self.tables: dict[str, BoxTables] = {}
        self.canon: dict[str, list[Bounds]] = {}
        self._idx = enc.unflat(np.arange(enc.n_cells))
        self._codes = enc.code_of_cells(np.arange(enc.n_cells))
        self._values: dict[tuple, _Values] = {}
        self._preds: dict[tuple, int] = {}

    def add(self, r: str, tables: BoxTables, canon: list[Bounds]) -> None:
        self.tables[r], self.canon[r] = tables, canon

    def coupled(self) -> bool:
        """Whether some live bound depends on more than one dimension's index (its
        predicates are then diagrams over all x bits)."""
        e = self.enc
        return any(self.values(r, u, d, side).dim is None
                   for r in self.canon for u in range(e.n_inputs)
                   for d in range(e.dim) for side in ("lo", "hi"))

    def values(self, r: str, u: int, d: int, side: str) -> _Values:
        """Relation r's ``side`` ("lo", "hi", "wrap") of dimension d under input u, per cell
        (canonical bounds, :meth:`BoxTables.canonical_bounds`)."""
        key = (r, u, d, side)
        got = self._values.get(key)
        if got is None:
            nu = self.enc.n_inputs
            b = self.canon[r][d]
            vals = {"lo": b.lo, "hi": b.hi, "wrap": b.wrap}[side][u::nu].astype(np.int64)
            got = self._values[key] = _Values(self.enc, self._idx, vals,
                                              self.tables[r].live[u::nu])
        return got

    def compare(self, r: str, u: int, d: int, side: str, op: str, c: int) -> int:
        """``side_d(x, u) ≤ c`` (op "≤") or ``≥ c`` (op "≥") over x, remembered."""
        key = (r, u, d, side, op, c)
        got = self._preds.get(key)
        if got is None:
            v = self.values(r, u, d, side)
            got = self._preds[key] = self._threshold(v, op, c) if v.dim is not None else \
                self._diagram([v], (lambda a: a <= c) if op == "≤" else (lambda a: a >= c))
        return got

    def wrap(self, r: str, u: int, d: int) -> int:
        """The wrap flag of dimension d's boxes under input u, over x."""
        if not self.canon[r][d].wrap.any():
            return FALSE
        return self.compare(r, u, d, "wrap", "≥", 1)

    def gap(self, u: int, d: int, side: str) -> int:
        """``lo^Fo_d < lo^Fu_d`` (side "lo") or ``hi^Fu_d < hi^Fo_d`` (side "hi") over x: Fo's
        box reaches past Fu's on that side (care: Fu's live pairs, which are Fo's too)."""
        key = ("gap", u, d, side)
        got = self._preds.get(key)
        if got is None:
            o, f = self.values("fo", u, d, side), self.values("fu", u, d, side)
            care = f.care
            fn: Callable = (lambda a, b: a < b) if side == "lo" else (lambda a, b: b < a)
            got = self._preds[key] = self._diagram([o, f], fn, care)
        return got

    def _threshold(self, v: _Values, op: str, c: int) -> int:
        """A predicate of a bound that depends on dimension ``v.dim`` only: a comparator of
        that dimension's bits with one threshold where the bound is monotone in it, else a
        diagram over that dimension's bits."""
        e, d = self.enc, int(v.dim or 0)
        lits = [self.x_bits[e.offsets[d] + k] for k in range(e.bits[d])]
        pos = np.flatnonzero(v.has)
        seq = v.along[pos]
        if len(seq) == 0:
            return FALSE
        if (np.diff(seq) >= 0).all():       # non-decreasing: {v ≤ c} = {i ≤ t}, {v ≥ c} = {i ≥ t}
            ok = pos[seq <= c] if op == "≤" else pos[seq >= c]
            if len(ok) == 0:
                return FALSE
            if len(ok) == len(pos):
                return TRUE
            return (self.aig.leq_const(lits, int(ok[-1])) if op == "≤"
                    else self.aig.geq_const(lits, int(ok[0])))
        size = 1 << e.bits[d]
        table = np.zeros(size, dtype=bool)
        care = np.zeros(size, dtype=bool)
        table[:e.n[d]] = (v.along <= c) if op == "≤" else (v.along >= c)
        care[:e.n[d]] = v.has
        return self.aig.from_truth_table(forward_fill(table, care), lits)

    def _diagram(self, parts: list[_Values], fn: Callable, care: np.ndarray | None = None
                 ) -> int:
        """``fn(*values)`` per cell as a diagram over x: over one dimension's bits when every
        part depends on that dimension only, else over all x bits (don't-cares outside
        ``care``, default the first part's, forward-filled)."""
        e = self.enc
        care = parts[0].care if care is None else care
        dims = {p.dim for p in parts}
        if len(dims) == 1 and None not in dims:
            d = int(parts[0].dim or 0)
            lits = [self.x_bits[e.offsets[d] + k] for k in range(e.bits[d])]
            size = 1 << e.bits[d]
            table = np.zeros(size, dtype=bool)
            mask = np.zeros(size, dtype=bool)
            table[:e.n[d]] = fn(*(p.along for p in parts))
            col = self._idx[care, d]
            mask[col] = True
            return self.aig.from_truth_table(forward_fill(table, mask), lits)
        size = 1 << e.n_index_bits
        table = np.zeros(size, dtype=bool)
        mask = np.zeros(size, dtype=bool)
        table[self._codes] = fn(*(p.vals for p in parts))
        mask[self._codes] = care
        return self.aig.from_truth_table(forward_fill(table, mask), self.x_bits)
