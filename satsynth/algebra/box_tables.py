"""Relations as tables over the (x, u) code space: what the SAT and BDD backends build their
relation circuits from (SPEC §4; docs/sat-backend.md "Relations", docs/bdd-backend.md).

A pair (cell, input) — pair id ``p = cell·|U| + u`` as in :mod:`satsynth.abstraction.relation`
— has the code ``code(cell) | u << n_index_bits`` in the Boolean encoding
(:class:`~satsynth.algebra.encoding.Encoding`). An integer function of pairs (a box bound, a
flag) becomes a truth table over those codes; each backend turns the table into its own
representation (AIG multiplexers in :mod:`.sat_circuits`, BDDs in :mod:`.bdd_relations`) and
builds the comparator chains ``lo_d ≤ x′_d ≤ hi_d`` itself.

:class:`PairCodes` is the code space (positions, the care mask of valid pairs, the two ways
to fill a table); :class:`BoxTables` reads a :class:`~satsynth.abstraction.relation.BoxRelation`
into per-pair flags and per-dimension :class:`Bounds` (``lo``, ``hi mod n_d``, wrap flag).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable

import numpy as np

from ..abstraction.relation import BoxRelation
from ..errors import InternalError
from .encoding import Encoding


def forward_fill(vals: np.ndarray, care: np.ndarray) -> np.ndarray:
    """``vals`` with every don't-care entry (``care`` False) replaced by the previous cared-for
    value (entries before the first one keep entry 0's value): keeps decision diagrams small."""
    if care.all():
        return vals
    idx = np.where(care, np.arange(len(vals)), 0)
    np.maximum.accumulate(idx, out=idx)
    return vals[idx]


def merge_ranges(ranges: Iterable[tuple[int, int]]) -> tuple[tuple[int, int], ...]:
    """Inclusive index ranges as the fewest disjoint ones with the same union (overlapping
    and adjacent ranges joined), sorted: a box meets a union of ranges iff it meets one of
    them (the structural ∃x′, :meth:`Circuits.hits
    <satsynth.algebra.sat_circuits.Circuits.hits>`)."""
    out: list[list[int]] = []
    for a, b in sorted(ranges):
        if out and a <= out[-1][1] + 1:
            out[-1][1] = max(out[-1][1], b)
        else:
            out.append([a, b])
    return tuple((a, b) for a, b in out)


def union_tree(ranges: list, dims: tuple) -> tuple:
    """A union of products of ranges (one per cube: per dimension a tuple of ranges; ``dims``
    read) as a tree, the same for every input (:meth:`Circuits.hits
    <satsynth.algebra.sat_circuits.Circuits.hits>`): ``("dim", d, R)``, one merged range
    union, or ``("or", [(f, F, sub), …])``: the products grouped on the dimension f with the
    fewest distinct ranges, ``∪_k F × R_k = F × ∪_k R_k`` (sub: the rest one dimension down),
    groups with the same rest joined, ``(F₁ × R) ∪ (F₂ × R) = (F₁ ∪ F₂) × R``. A box meets a
    union of ranges iff it meets one of them, a product iff each projection does."""
    if len(dims) == 1:
        d = dims[0]
        return ("dim", d, merge_ranges(r for rg in ranges for r in rg[d]))
    f = min(dims, key=lambda d: len({rg[d] for rg in ranges}))
    rest = tuple(d for d in dims if d != f)
    by_f: dict[tuple, list] = {}
    for rg in ranges:
        by_f.setdefault(rg[f], []).append(rg)
    by_rest: dict[tuple, list] = {}
    for first, group in by_f.items():
        by_rest.setdefault(union_tree(group, rest), []).extend(first)
    return ("or", tuple((f, merge_ranges(fs), sub) for sub, fs in by_rest.items()))


class PairCodes:
    """The pairs of an encoding's abstraction as codes of the (x, u) space.

    ``pos[p]`` is pair p's code, ``size`` the number of codes (2^(index bits + input bits)),
    ``valid[p]`` whether p's cell is a valid (not removed) cell, ``care`` the codes of valid
    pairs (everything else — phantom codes, removed cells, input codes ≥ |U| — is a
    don't-care, since every query conjoins the validity constraint)."""

    def __init__(self, enc: Encoding):
        self.enc = enc
        codes = enc.code_of_cells(np.arange(enc.n_cells))
        n_u = enc.n_inputs
        self.pos: np.ndarray = (codes[:, None] | (np.arange(n_u)[None, :] << enc.n_index_bits)
                                ).reshape(-1)
        self.size: int = 1 << (enc.n_index_bits + enc.n_input_bits)
        self.valid: np.ndarray = np.repeat(enc.valid, n_u)
        self.care = np.zeros(self.size, dtype=bool)
        self.care[self.pos] = self.valid

    def filled(self, values: np.ndarray, care: np.ndarray | None = None) -> np.ndarray:
        """An int64 table with ``values[p]`` at every pair's code and the entries outside
        ``care`` (default: the valid pairs) forward-filled (:func:`forward_fill`) — the SAT
        backend's tables, whose don't-cares may be anything."""
        full = np.zeros(self.size, dtype=np.int64)
        full[self.pos] = values
        return forward_fill(full, self.care if care is None else care)

    def sparse(self, values, where: np.ndarray) -> np.ndarray:
        """A bool table with ``values`` (one per pair in the mask ``where``, in order, or one
        for all) at the codes of those pairs and False everywhere else — the BDD backend's
        tables."""
        t = np.zeros(self.size, dtype=bool)
        t[self.pos[where]] = values
        return t


@dataclass(frozen=True)
class Bounds:
    """One dimension's bounds of the successor boxes of every pair: the box is
    ``[lo, hi]``, or where ``wrap`` (periodic dimensions only) ``[lo, n_d) ∪ [0, hi]``;
    ``lo`` and ``hi`` are below n_d."""

    lo: np.ndarray
    hi: np.ndarray
    wrap: np.ndarray


class BoxTables:
    """The per-pair tables of a :class:`~satsynth.abstraction.relation.BoxRelation`.

    ``empty[p]``: the box of p is empty; ``sink[p]``: p reaches φ; ``live[p]``: p's cell is
    valid and its box is not empty. Boxes are unwrapped (``lo ∈ [0, n_d)``, ``hi < lo + n_d``
    on a periodic dimension, SPEC §3); :meth:`canonical_bounds` and :meth:`live_bounds` give a
    dimension's bounds reduced below n_d."""

    def __init__(self, codes: PairCodes, rel: BoxRelation):
        self.codes, self.enc = codes, codes.enc
        self.lo = rel.lo.astype(np.int64)
        self.hi = rel.hi.astype(np.int64)
        self.empty: np.ndarray = np.asarray((self.hi < self.lo).any(axis=1))
        self.sink: np.ndarray = rel.sink
        self.live: np.ndarray = ~self.empty & codes.valid

    def canonical_bounds(self, d: int) -> Bounds:
        """Dimension d's bounds for every pair, valid or not (the SAT backend fills its
        don't-cares from them): an empty box reads ``[0, 0]``, ``lo`` is normalised into
        [0, n_d), and a box around the whole circle is ``[0, n_d − 1]`` without wrap."""
        e = self.enc
        n = e.n[d]
        lo: np.ndarray = self.lo[:, d].copy()
        hi: np.ndarray = self.hi[:, d].copy()
        lo[self.empty], hi[self.empty] = 0, 0
        wrap = np.asarray(hi >= n)
        if e.periodic[d]:
            shift = np.floor_divide(lo, n) * n      # normalise lo into [0, n)
            lo, hi = lo - shift, hi - shift
            full_circle = (hi - lo + 1) >= n
            lo = np.where(full_circle, 0, lo)
            hi = np.where(full_circle, n - 1, hi)
            wrap = np.asarray(hi >= n)
            hi = np.where(wrap, hi - n, hi)
        elif wrap.any() or (lo < 0).any():
            raise InternalError(f"a successor box outside the grid on non-periodic dimension {d}")
        return Bounds(lo, hi, wrap)

    def live_bounds(self, d: int) -> Bounds:
        """Dimension d's bounds of the live pairs only (arrays indexed like
        ``np.flatnonzero(live)``), as given: a box around the whole circle stays a wrapped
        box (the BDD backend reads nothing else)."""
        n = self.enc.n[d]
        lo = self.lo[self.live, d]
        hi = self.hi[self.live, d]
        wrap = hi >= n
        if wrap.any() and not self.enc.periodic[d]:
            raise InternalError(f"a successor box beyond the grid on non-periodic dimension {d}")
        return Bounds(lo, np.where(wrap, hi - n, hi), wrap)
