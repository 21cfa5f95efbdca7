"""Successor relations F(x, u) of an abstraction: index boxes plus sink flags (SPEC §3).

A relation holds, for every pair ``p = x·|U| + u`` (cell-major), a successor set of cells and a
flag for the sink φ. Two storage forms, one interface:

* :class:`BoxRelation` — per pair an index box ``[lo_d, hi_d]`` per dimension (unwrapped on
  periodic dimensions, so ``lo_d`` in ``[0, n_d)`` and ``hi_d < lo_d + n_d``); a box with
  ``hi_d < lo_d`` in some dimension is empty. This is what the grid abstraction produces and it
  is never expanded into an edge list unless a backend asks for :meth:`reverse`.
* :class:`ListRelation` — explicit successor lists (CSR), for finite abstractions given
  directly (the two-cell example) or imported from elsewhere.

:class:`ExplicitBounds` are the probability bounds a finite abstraction may give per edge of
its Fo list (SPEC §9), held by the :class:`~.core.Abstraction` beside its relations.

Counting a set's members inside every box costs O(2^n) per pair with a summed-area table.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Iterator

import numpy as np

from ..model.grid import Grid

_EDGE_CHUNK = 1 << 22
#: :meth:`Relation.reverse` sorts and places a chunk's keys this many at a time (its
#: temporaries, ~48 bytes an edge, are what the memory guard counts: resources.estimate)
SORT_SLICE = 1 << 20
#: a summed-area table sums along an outer axis by adding planes when a plane holds at least
#: this many cells (fewer: numpy's cumsum, without a Python step per plane)
_PLANE_ADDS = 256


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """``a`` made, in place, its prefix sums along every axis (a summed-area table; returned):
    along its contiguous axis by numpy's cumsum, along each other axis by adding whole planes
    one after the other — numpy's cumsum along a strided axis is 4–10× slower than those adds
    — unless its planes hold fewer than :data:`_PLANE_ADDS` entries."""
    inner = int(np.argmin(a.strides))
    for d in range(a.ndim):
        if d == inner or a.size < _PLANE_ADDS * a.shape[d]:
            np.cumsum(a, axis=d, out=a)
            continue
        lead = (slice(None),) * d
        for i in range(1, a.shape[d]):
            a[lead + (i,)] += a[lead + (i - 1,)]
    return a


class Relation:
    """Interface shared by both storage forms."""

    n_cells: int          # cells of the abstraction (successor ids are below this)
    n_inputs: int
    sink: np.ndarray  # bool[P]

    @property
    def n_pairs(self) -> int:
        return self.n_cells * self.n_inputs

    def sizes(self) -> np.ndarray:
        """Number of cells in each successor set (φ not counted), int64[P]."""
        raise NotImplementedError

    def count_in(self, mask: np.ndarray, pairs: np.ndarray | None = None) -> np.ndarray:
        """For each pair (or the given ones), how many of its successor cells are in ``mask``."""
        raise NotImplementedError

    def members(self, p: int) -> np.ndarray:
        """The successor cell ids of pair p."""
        raise NotImplementedError

    def edges(self, pairs: np.ndarray | None = None) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Chunks of (pair ids, cell ids), every (p, successor) once — of the given pairs
        (an array of distinct ids) or of all; no order is promised."""
        raise NotImplementedError

    def n_edges(self) -> int:
        return int(self.sizes().sum())

    def cover_counts(self, pairs: np.ndarray | None = None) -> np.ndarray:
        """For every cell, how many of the (given) pairs have it as a successor, int64[N]."""
        counts = np.zeros(self.n_cells, dtype=np.int64)
        for _, cells in self.edges(pairs):
            counts += np.bincount(cells, minlength=self.n_cells)
        return counts

    def reverse(self, pairs: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """CSR from cell to the pairs whose successor set contains it: (indptr, pairs:int32);
        with ``pairs``, of the relation restricted to those pairs.

        The edges arrive in chunks; each chunk is sorted by the key ``cell·2³² + pair`` (one
        integer sort, far cheaper than an argsort) and written behind what earlier chunks
        wrote for the same cells.
        """
        indptr = np.zeros(self.n_cells + 1, dtype=np.int64)
        np.cumsum(self.cover_counts(pairs), out=indptr[1:])
        out = np.empty(int(indptr[-1]), dtype=np.int32)
        fill = indptr[:-1].copy()
        for whole in self.edge_keys(pairs):
            for at in range(0, len(whole), SORT_SLICE):   # slices bound the temporaries
                key = whole[at:at + SORT_SLICE]
                key.sort()
                halves = key.view(np.int32)          # [low, high] = [pair, cell] on little-endian
                c = halves[1::2] if np.little_endian else halves[0::2]
                starts = np.flatnonzero(np.r_[True, c[1:] != c[:-1]])
                runs = np.diff(np.r_[starts, len(c)])
                first = c[starts].astype(np.int64)
                pos = np.repeat(fill[first] - starts, runs) + np.arange(len(c))
                out[pos] = halves[0::2] if np.little_endian else halves[1::2]
                fill[first] += runs
        return indptr, out

    def edge_keys(self, pairs: np.ndarray | None = None) -> Iterator[np.ndarray]:
        """The edges as int64 keys ``cell·2³² + pair``, in chunks (what :meth:`reverse` sorts)."""
        for chunk_pairs, cells in self.edges(pairs):
            yield (cells.astype(np.int64) << 32) | chunk_pairs.astype(np.int64)

    def select_inputs(self, u: int) -> np.ndarray:
        """Pair ids of input u for every cell."""
        return np.arange(self.n_cells, dtype=np.int64) * self.n_inputs + u

    def as_list(self) -> "ListRelation":
        """The same relation as explicit successor lists (sorted per pair), for a consumer that
        needs lists (SPEC §3: boxes are expanded only where a backend must)."""
        keys = [(p.astype(np.int64) * self.n_cells) + c for p, c in self.edges()]
        key = np.sort(np.concatenate(keys)) if keys else np.zeros(0, dtype=np.int64)
        indptr = np.zeros(self.n_pairs + 1, dtype=np.int64)
        np.cumsum(np.bincount(key // self.n_cells, minlength=self.n_pairs), out=indptr[1:])
        return ListRelation(self.n_cells, self.n_inputs, indptr, key % self.n_cells,
                            self.sink.copy())


def read_corners(flat: np.ndarray, idx: np.ndarray, signs: np.ndarray, rows=None) -> np.ndarray:
    """Per box (or per box of ``rows``) the sum of a flat summed-area table ``flat`` at its
    corners ``idx`` (``(2^n, boxes)``) with their ``signs``: the cells of the box counted by
    inclusion–exclusion, in int32 — exact modulo 2³², and every box holds < 2³¹ cells, so even
    a table whose prefix sums wrapped gives the right counts (SPEC §3's successor boxes)."""
    total = np.zeros(idx.shape[1] if rows is None else len(rows), dtype=np.int32)
    for k in range(len(signs)):
        v = flat[idx[k] if rows is None else idx[k, rows]]
        if signs[k] > 0:
            total += v
        else:
            total -= v
    return total

@dataclass
class BoxRelation(Relation):
    """Per pair an index box per dimension (unwrapped on periodic dimensions) and a sink flag: how
    the grid abstraction stores Fo and Fu (SPEC §3), never expanded unless asked."""
    grid: Grid
    n_inputs: int
    lo: np.ndarray     # int32[P, dim]
    hi: np.ndarray     # int32[P, dim]
    sink: np.ndarray   # bool[P]
    _corner_cache: tuple | None = field(default=None, repr=False, compare=False)
    n_cells: int = field(init=False, repr=False)

    def __post_init__(self):
        self.n_cells = self.grid.size

    def empty(self) -> np.ndarray:
        """Per pair: the box is empty (hi < lo in some dimension)."""
        return np.asarray((self.hi < self.lo).any(axis=1))

    def sizes(self) -> np.ndarray:
        ext = np.maximum(self.hi.astype(np.int64) - self.lo + 1, 0)
        return ext.prod(axis=1)

    def _tiled_shape(self) -> list[int]:
        """Per dimension the extent of the grid with periodic dimensions tiled twice (what an
        unwrapped index box lives in: lo in [0, n), hi < lo + n)."""
        return [2 * k if p else k for k, p in zip(self.grid.n, self.grid.periodic)]

    def count_table(self, mask: np.ndarray) -> np.ndarray:
        """Summed-area table of mask, tiled twice along periodic dimensions, zero-padded: the
        mask written into the padded array once per tile, then :func:`prefix_sums`."""
        g = self.grid.to_grid(mask)
        tiled = self._tiled_shape()
        pad = np.zeros(tuple(s + 1 for s in tiled), dtype=np.int32)
        tiles = [[slice(1, k + 1)] + ([slice(k + 1, 2 * k + 1)] if per else [])
                 for k, per in zip(g.shape, self.grid.periodic)]
        for where in itertools.product(*tiles):
            pad[where] = g
        return prefix_sums(pad)

    def _nonempty_boxes(self, pairs):
        """(ids, lo, hi + 1), int64, of the given (or all) pairs whose box is not empty."""
        if pairs is None:     # (all pairs: the arrays themselves, no gather of every row)
            lo, hi = self.lo, self.hi
            keep = np.flatnonzero((hi >= lo).all(axis=1))
            ids = keep
        else:
            ids = np.asarray(pairs, np.int64)
            lo, hi = np.take(self.lo, ids, axis=0), np.take(self.hi, ids, axis=0)
            keep = np.flatnonzero((hi >= lo).all(axis=1))
            ids = ids[keep]
        lo, hi1 = np.take(lo, keep, axis=0).astype(np.int64), np.take(hi, keep, axis=0) + 1
        return ids.astype(np.int64, copy=False), lo, hi1.astype(np.int64)

    def _box_corners(self, lo, hi1, strides):
        """Per corner of the boxes ``[lo, hi1)`` (lo or hi + 1 in each dimension): how many of
        its coordinates are hi + 1, and its flat index Σ_d coordinate_d · strides_d."""
        terms = [(lo[:, d] * int(strides[d]), hi1[:, d] * int(strides[d]))   # (contiguous)
                 for d in range(self.grid.dim)]
        for corner in itertools.product((0, 1), repeat=self.grid.dim):
            idx = terms[0][corner[0]].copy()
            for d in range(1, self.grid.dim):
                idx += terms[d][corner[d]]
            yield sum(corner), idx

    def corner_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Per corner of every pair's box, its flat index into :meth:`count_table` (int32[2^n, P],
        int64 for tables of 2³¹ entries or more; 0 for empty boxes, whose table entry is 0) and
        the corner's sign — computed once (2^n·P integers kept with the relation, whose boxes
        never change)."""
        if self._corner_cache is None:
            shape = [k + 1 for k in self._tiled_shape()]       # count_table's zero-padded array
            strides = np.ones(len(shape), dtype=np.int64)      # C order, as count_table's array
            for d in range(len(shape) - 2, -1, -1):
                strides[d] = strides[d + 1] * shape[d + 1]
            dtype = np.int32 if int(np.prod(shape)) < 2 ** 31 else np.int64
            empty = self.empty()
            # per dimension the two terms lo·stride and (hi + 1)·stride as contiguous rows of
            # the index dtype (every corner's index is < the table's size), 0 for empty boxes
            terms = []
            for d in range(self.grid.dim):
                step = int(strides[d])
                lo_d: np.ndarray = self.lo[:, d].astype(dtype)
                hi_d: np.ndarray = self.hi[:, d].astype(dtype)
                np.add(hi_d, 1, out=hi_d)
                np.multiply(lo_d, step, out=lo_d)
                np.multiply(hi_d, step, out=hi_d)
                lo_d[empty], hi_d[empty] = 0, 0
                terms.append((lo_d, hi_d))
            idx = np.empty((2 ** self.grid.dim, self.n_pairs), dtype=dtype)
            signs = np.empty(2 ** self.grid.dim, dtype=np.int64)
            for k, corner in enumerate(itertools.product((0, 1), repeat=self.grid.dim)):
                np.copyto(idx[k], terms[0][corner[0]])
                for d in range(1, self.grid.dim):
                    idx[k] += terms[d][corner[d]]
                signs[k] = (-1) ** (self.grid.dim - sum(corner))
            self._corner_cache = (idx, signs)
        return self._corner_cache

    def count_in(self, mask, pairs=None):
        idx, signs = self.corner_index()
        return read_corners(self.count_table(mask).reshape(-1), idx, signs, pairs).astype(np.int64)

    def members(self, p: int) -> np.ndarray:
        lo, hi = self.lo[p], self.hi[p]
        if (hi < lo).any():
            return np.zeros(0, dtype=np.int64)
        axes = [np.arange(a, b + 1) % k for a, b, k in zip(lo, hi, self.grid.n)]
        mesh = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.grid.dim)
        return np.sort(self.grid.flat(mesh))

    def _shape_groups(self, pairs):
        """The given (or all) non-empty pairs grouped by their box's extent per dimension."""
        ids, lo, hi1 = self._nonempty_boxes(pairs)
        ext = hi1 - lo
        if len(ids) == 0:
            return
        base = int(ext.max()) + 1
        if base ** self.grid.dim < 2 ** 62:      # extents as one mixed-radix integer
            key = ext @ (base ** np.arange(self.grid.dim, dtype=np.int64))
        else:                                    # (it would overflow): rank the rows instead
            key = np.unique(ext, axis=0, return_inverse=True)[1].reshape(-1)
        order = np.argsort(key, kind="stable")
        key = key[order]
        cut = np.flatnonzero(np.r_[True, key[1:] != key[:-1], True])
        for a, b in zip(cut[:-1], cut[1:]):
            yield ids[order[a:b]], tuple(int(e) for e in ext[order[a]])

    def _broadcast(self, pairs, keyed: bool, chunk: int = _EDGE_CHUNK, dtype=np.int64):
        """Chunks ``(pair ids, successors per pair, values)``: per edge the cell id, or with
        ``keyed`` the key ``cell·2³² + pair``; within a pair, dimension 0 fastest; at most
        ``chunk`` values a chunk (or one pair's), of ``dtype``.

        Pairs are taken group by group of equal box extents, so a chunk is one broadcast sum
        of per-dimension index rows (wrapped on periodic dimensions) — no per-edge division.
        """
        n, strides, dim = self.grid.n, self.grid.strides, self.grid.dim
        scale = 1 << 32 if keyed else 1
        for group, ext in self._shape_groups(pairs):
            size = int(np.prod(ext))
            step = max(1, chunk // size)
            for a in range(0, len(group), step):
                g = group[a:a + step]
                out = np.zeros((len(g),) + tuple(reversed(ext)), dtype=dtype)
                if keyed:
                    out += g.reshape((len(g),) + (1,) * dim)
                for d in range(dim):
                    idx = self.lo[g, d].astype(dtype)[:, None] + np.arange(ext[d], dtype=dtype)
                    if self.grid.periodic[d]:
                        idx %= n[d]
                    shape = [len(g)] + [1] * dim
                    shape[dim - d] = ext[d]
                    idx *= int(strides[d]) * scale
                    out += idx.reshape(shape)
                yield g, size, out.reshape(-1)

    def edge_groups(self, pairs=None, chunk: int = _EDGE_CHUNK):
        """Chunks ``(pair ids, successors per pair, cell ids)`` of at most ``chunk`` cells
        (or one pair's): every pair of the chunk has the same number of successors, listed
        pair by pair (what :meth:`edges` repeats the pair ids of; a caller that maps the cells
        first need not make them). The cell ids are int32 on a grid of fewer than 2³¹ cells
        (half the bytes to write and read), else int64."""
        dtype = np.int32 if self.grid.size < 2 ** 31 else np.int64
        return self._broadcast(pairs, keyed=False, chunk=chunk, dtype=dtype)

    def edges(self, pairs=None):
        for g, size, cells in self._broadcast(pairs, keyed=False):
            yield np.repeat(g, size).astype(np.int32), cells

    def edge_keys(self, pairs=None):
        for _, _, keys in self._broadcast(pairs, keyed=True):
            yield keys

    def cover_counts(self, pairs=None):
        """Per cell, the number of boxes containing it: ±1 at the 2^n corners of every box in
        a difference array (periodic dimensions doubled, then folded), then prefix sums."""
        _, lo, hi1 = self._nonempty_boxes(pairs)
        n = self.grid.n
        per = self.grid.periodic
        tiled = self._tiled_shape()
        shape = [k + 1 for k in tiled]
        strides = np.cumprod([1] + shape[:-1])          # axis 0 fastest, as the grid's ids
        acc = np.zeros(int(np.prod(shape)), dtype=np.int64)
        for n_hi, idx in self._box_corners(lo, hi1, strides):   # one corner at a time
            acc += (-1) ** n_hi * np.bincount(idx, minlength=len(acc))
        acc = prefix_sums(acc.reshape(shape, order="F"))
        acc = acc[tuple(slice(0, k) for k in tiled)]
        for d, (k, p) in enumerate(zip(n, per)):
            if p:
                acc = np.take(acc, range(k), axis=d) + np.take(acc, range(k, 2 * k), axis=d)
        return acc.reshape(-1, order="F")


@dataclass
class ListRelation(Relation):
    """Explicit successor lists (CSR) and sink flags: finite abstractions given directly or
    imported (SPEC §6.1)."""
    n_cells: int
    n_inputs: int
    indptr: np.ndarray   # int64[P+1]
    indices: np.ndarray  # int64[E]
    sink: np.ndarray     # bool[P]

    @staticmethod
    def from_lists(n_cells: int, n_inputs: int, succ: list[list[int]], sink: list[bool]):
        idx = np.array([c for s in succ for c in sorted(set(s))], dtype=np.int64)
        indptr = np.zeros(len(succ) + 1, dtype=np.int64)
        np.cumsum([len(set(s)) for s in succ], out=indptr[1:])
        return ListRelation(n_cells, n_inputs, indptr, idx, np.asarray(sink, dtype=bool))

    def sizes(self):
        return np.diff(self.indptr)

    def count_in(self, mask, pairs=None):
        mask = np.asarray(mask)
        if pairs is not None and mask.dtype == bool and 8 * len(pairs) < self.n_pairs:
            pairs = np.asarray(pairs, dtype=np.int64)      # only the given pairs' edges
            sz = self.sizes()[pairs]
            ends = np.cumsum(sz)
            offs = np.repeat(self.indptr[pairs] - (ends - sz), sz) + np.arange(int(ends[-1])
                                                                             if len(ends) else 0)
            c = np.zeros(len(offs) + 1, dtype=np.int64)
            np.cumsum(mask[self.indices[offs]], out=c[1:])
            return c[ends] - c[ends - sz]
        hit = mask.astype(np.int64)[self.indices] if mask.dtype != bool else mask[self.indices]
        c = np.zeros(len(hit) + 1, dtype=np.int64)
        np.cumsum(hit, out=c[1:])
        tot = c[self.indptr[1:]] - c[self.indptr[:-1]]
        return tot if pairs is None else tot[pairs]

    def members(self, p):
        return self.indices[self.indptr[p]:self.indptr[p + 1]]

    def as_list(self) -> "ListRelation":
        return self

    def edges(self, pairs=None):
        if pairs is None:
            ids = np.repeat(np.arange(self.n_pairs, dtype=np.int32), self.sizes())
            yield ids, self.indices.astype(np.int64)
            return
        pairs = np.asarray(pairs, dtype=np.int64)
        sz = self.sizes()[pairs]
        starts = self.indptr[pairs]
        offs = np.repeat(starts - (np.cumsum(sz) - sz), sz) + np.arange(int(sz.sum()))
        yield np.repeat(pairs, sz).astype(np.int32), self.indices[offs].astype(np.int64)


@dataclass
class ExplicitBounds:
    """Probability bounds a finite abstraction gives directly (docs/spec-format.md): per edge
    of its Fo (a :class:`ListRelation`, same order as ``indices``) ``p_lo``, ``p_hi``, and per
    pair the sink's ``out_lo``, ``out_hi``."""

    p_lo: np.ndarray
    p_hi: np.ndarray
    out_lo: np.ndarray
    out_hi: np.ndarray
