"""From Φ to successors: S1, S2 and the index boxes of Fo and Fu with their sink flags (SPEC §3).

``S1 = Φ ⊕ D`` (rounded outward) and ``S2 = D̲ ⊖ (−Φ)`` (rounded inward); the successors are the
cells meeting S with positive volume, as an index box per pair (unwrapped on periodic
dimensions), plus a flag for the sink φ when S has positive volume outside the working box or
in a removed cell. Everything is vectorised over cells (arrays that broadcast over a slab).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..model.grid import Grid
from ..model.interval import add_down, add_up, fraction_bounds
from ..model.system import Box, System


class NoiseBounds:
    """The noise boxes D (for S1) and D̲ (for S2) as pairs of doubles enclosing each exact
    rational bound, and the two Minkowski operations of SPEC §3 rounded the sound way."""

    def __init__(self, noise: Box, noise_under: Box):
        self.lo, self.hi = noise_bounds(noise)              # (n, 2): [rounded down, rounded up]
        self.under_lo, self.under_hi = noise_bounds(noise_under)

    def s1(self, p_lo, p_hi, d=slice(None)):
        """``S1 = [Φ_lo + d_lo, Φ_hi + d_hi]`` rounded outward (of dimension ``d``, or all)."""
        return add_down(p_lo, self.lo[d, 0]), add_up(p_hi, self.hi[d, 1])

    def s2(self, p_lo, p_hi, d=slice(None)):
        """``S2 = [Φ_hi + d̲_lo, Φ_lo + d̲_hi]`` rounded inward (empty where lower ≥ upper)."""
        return add_up(p_hi, self.under_lo[d, 1]), add_down(p_lo, self.under_hi[d, 0])


def noise_bounds(box: Box):
    """Per dimension the doubles just below and just above each bound of ``box``: (lo, hi),
    each ``(n, 2)``."""
    lo = np.array([fraction_bounds(v) for v in box[0]])  # (n, 2): lower/upper float of each
    hi = np.array([fraction_bounds(v) for v in box[1]])
    return lo, hi


def successor_boxes(grid: Grid, s_lo: np.ndarray, s_hi: np.ndarray):
    """Index boxes of the cells overlapping [s_lo, s_hi] with positive volume, + outside flag."""
    M, n = s_lo.shape
    lo = np.empty((M, n), dtype=np.int32)
    hi = np.empty((M, n), dtype=np.int32)
    outside = np.zeros(M, dtype=bool)
    empty = np.zeros(M, dtype=bool)
    for d in range(n):
        f, l, out = grid.overlap(s_lo[:, d], s_hi[:, d], d)
        lo[:, d], hi[:, d] = f, l
        outside |= out
        empty |= ~(s_lo[:, d] < s_hi[:, d])
    # an S with zero volume in some dimension has no positive-volume overlap at all
    outside &= ~empty
    lo[empty] = 0
    hi[empty] = -1
    return lo, hi, outside


def reduced_boxes(grid: Grid, s_lo: list, s_hi: list):
    """:func:`successor_boxes` for S given per dimension as arrays that broadcast over a slab
    of the grid (each decided once per distinct value): first/last index per dimension, and
    the outside flag, still broadcastable."""
    firsts, lasts = [], []
    outside: Any = False      # bool, or a broadcastable bool array once a dimension says so
    empty: Any = False
    for d in range(grid.dim):
        f, l, out = grid.overlap(s_lo[d], s_hi[d], d)
        firsts.append(f)
        lasts.append(l)
        outside = outside | out
        empty = empty | ~(s_lo[d] < s_hi[d])
    # an S with zero volume in some dimension has no positive-volume overlap at all (where no
    # S is empty, the arrays keep their reduced shapes)
    if np.any(empty):
        outside = outside & ~empty
        firsts = [np.where(empty, 0, f) for f in firsts]
        lasts = [np.where(empty, -1, l) for l in lasts]
    return ([np.asarray(f, dtype=np.int32) for f in firsts],
            [np.asarray(l, dtype=np.int32) for l in lasts], outside)


def removed_boxes(system: System, grid: Grid, removed: np.ndarray):
    """The removed cells as index boxes ``[(first, last) per dimension]`` (one per obstacle
    that removes cells), or ``None`` unless their union is exactly ``removed``."""
    boxes = []
    for lo, hi in system.obstacles:
        r = [grid.overlap_exact(a, b, d)[:2] for d, (a, b) in enumerate(zip(lo, hi))]
        r = [(max(f, 0), min(l, k - 1)) for (f, l), k in zip(r, grid.n)]
        if all(f <= l for f, l in r):
            boxes.append(r)
    union = np.zeros(grid.size, dtype=bool)
    for r in boxes:
        union |= grid.box_mask(r)
    return boxes if np.array_equal(union, removed) else None


def meets_boxes(grid: Grid, lo: list, hi: list, boxes) -> np.ndarray | bool:
    """Whether the successor index boxes ``[lo_d, hi_d]`` (broadcastable, unwrapped on periodic
    dimensions: ``0 <= lo_d < n_d``, ``hi_d < lo_d + n_d``; empty: ``hi_d = -1``) share a cell
    with one of ``boxes`` — what ``count_in(removed) > 0`` says, without the summed-area
    table. On a periodic dimension cell k of the box is k mod n_d, k < 2 n_d."""
    hit = False
    for box in boxes:
        h = True
        for d, (f, l) in enumerate(box):
            m = (lo[d] <= l) & (hi[d] >= f)
            if grid.periodic[d]:
                m = m | (hi[d] >= f + grid.n[d])
            h = h & m
        hit = hit | h
    return hit


def slab_vars(grid: Grid, r0: int, r1: int):
    """Float bounds of the cells of rows ``r0:r1`` of the last dimension, one array per
    dimension shaped to broadcast over the slab (axis ``dim-1-d`` for dimension d, so that the
    slab in C order is in cell-id order). The same bounds as :meth:`Grid.cell_box`."""
    n = grid.dim
    lo, hi = [], []
    for d in range(n):
        k = np.arange(r0, r1) if d == n - 1 else np.arange(grid.n[d])
        shape = [1] * n
        shape[n - 1 - d] = len(k)
        lo.append(grid.line_bounds(d, k)[0].reshape(shape))
        hi.append(grid.line_bounds(d, k + 1)[1].reshape(shape))
    return lo, hi
