"""Cells as index boxes: the geometry that the successor rules and the faces share (SPEC §3).

* :func:`removed_boxes` — the removed cells (obstacles) as index boxes of the grid;
* :func:`meets_boxes` — whether successor index boxes share a cell with such boxes (a box
  that meets a removed cell goes to φ), periodic dimensions unwrapped;
* :func:`box_inside` — whether one index box lies inside another, per pair (periodic
  dimensions modulo n);
* :func:`slab_vars` — the float bounds of the cells of a slab of rows, shaped to broadcast.

Used by :mod:`.successors` (the rules), :mod:`.faces` (which layer of a face holds removed
cells), :mod:`.core` and :mod:`.domain`; it imports only the model floor.
"""
from __future__ import annotations

import numpy as np

from ..model.grid import Grid
from ..model.system import System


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


def box_inside(a_lo: np.ndarray, a_hi: np.ndarray, c_lo: np.ndarray, c_hi: np.ndarray,
               n, periodic) -> np.ndarray:
    """Per row: the index box ``[a_lo, a_hi]`` lies inside ``[c_lo, c_hi]`` (``(P, dim)`` each,
    unwrapped on periodic dimensions: a box of n or more cells there is the whole circle,
    which holds every box). An empty ``a`` is not inside unless the caller says so."""
    inside = np.ones(len(a_lo), dtype=bool)
    for d, (k, per) in enumerate(zip(n, periodic)):
        a, b, c, e = a_lo[:, d], a_hi[:, d], c_lo[:, d], c_hi[:, d]
        off = (a - c) % k if per else a - c
        ok = (off >= 0) & (off + (b - a) <= e - c)
        if per:
            ok |= e - c + 1 >= k
        inside &= ok
    return inside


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
