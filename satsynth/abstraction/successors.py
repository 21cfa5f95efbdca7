"""From Φ to successors: S1 and the per-point Fu bounds, the index boxes of Fo and Fu with
their sink flags, faces decided exactly (SPEC §3) — the one implementation, used by
:func:`~.core.abstract` (both paths) and by :func:`satsynth.verify.tighten.could_change`.

* ``Fo``: the cells overlapping ``S1 = Φ ⊕ D̄`` (rounded outward) with positive volume, plus φ
  when S1 has positive volume outside the working box or in a removed cell.
* ``Fu`` (per point): cell j with ``Φ_hi + d̲_lo < b_j`` and ``Φ_lo + d̲_hi > a_j`` in every
  dimension (the bounds rounded inward); where ``S2 = [Φ_hi + d̲_lo, Φ_lo + d̲_hi]`` is
  non-empty these are the cells overlapping S2 with positive volume, where it is empty at most
  one cell per dimension. φ ∈ Fu when in a non-periodic dimension ``Φ_lo + d̲_hi > hi`` or
  ``Φ_hi + d̲_lo < lo``, or a removed cell is in the Fu box.
* The outermost layer of each range, wherever its float bound lies within
  :data:`~.faces.FACE_WINDOW` of the deciding line, is decided from the true image
  (:class:`~.faces.FaceBatch`).

Everything is vectorised over cells (arrays that broadcast over a slab, or columns of a list).
"""
from __future__ import annotations

import functools
from typing import Any

import numpy as np

from ..model.grid import Grid
from ..model.interval import add_down, add_up, fraction_bounds
from ..model.system import Box, System
from .faces import FACE_WINDOW, FaceBatch
from .index_boxes import meets_boxes


class NoiseBounds:
    """The noise boxes D (for S1) and D̲ (for Fu) as pairs of doubles enclosing each exact
    rational bound, and the sums of SPEC §3 rounded the sound way."""

    def __init__(self, noise: Box, noise_under: Box):
        self.lo, self.hi = noise_bounds(noise)              # (n, 2): [rounded down, rounded up]
        self.under_lo, self.under_hi = noise_bounds(noise_under)
        #: Fu needs every point's noise box to have positive volume: D̲ not flat
        self.under_flat = bool(np.any(noise_bounds_flat(noise_under)))

    def s1(self, p_lo, p_hi, d=slice(None)):
        """``S1 = [Φ_lo + d_lo, Φ_hi + d_hi]`` rounded outward (of dimension ``d``, or all)."""
        return add_down(p_lo, self.lo[d, 0]), add_up(p_hi, self.hi[d, 1])

    def s2(self, p_lo, p_hi, d=slice(None)):
        """The per-point Fu bounds ``(Φ_hi + d̲_lo, Φ_lo + d̲_hi)`` rounded inward — S2's
        bounds (S2 empty where the first is not below the second)."""
        return add_up(p_hi, self.under_lo[d, 1]), add_down(p_lo, self.under_hi[d, 0])


def noise_bounds(box: Box):
    """Per dimension the doubles just below and just above each bound of ``box``: (lo, hi),
    each ``(n, 2)``."""
    lo = np.array([fraction_bounds(v) for v in box[0]])  # (n, 2): lower/upper float of each
    hi = np.array([fraction_bounds(v) for v in box[1]])
    return lo, hi


def noise_bounds_flat(box: Box) -> list[bool]:
    """Per dimension whether the box is flat (lo = hi exactly)."""
    return [a == b for a, b in zip(box[0], box[1])]


@functools.lru_cache(maxsize=64)
def _line_lows(grid: Grid, d: int) -> tuple[int, np.ndarray]:
    """``(k0, t)`` with ``t[k - k0] = grid.line_bounds(d, k)[0]`` for every k that
    :meth:`~.grid.Grid.index_range` can give, and one more on each side (its indices are
    clipped to ``±(4n + 8)``, :meth:`~.grid.Grid._floor_ratio`): the same doubles, computed once
    per grid instead of once per face group (SPEC §3, faces: they only select candidates)."""
    big = 4 * grid.n[d] + 8 + 2
    t = grid.line_bounds(d, np.arange(-big, big + 1))[0]
    t.setflags(write=False)
    return -big, t


def _line_low(grid: Grid, d: int, k) -> np.ndarray:
    """``grid.line_bounds(d, k)[0]`` (a float near line k), read from :func:`_line_lows`."""
    k0, t = _line_lows(grid, d)
    k = np.asarray(k)
    i = k - k0
    if i.size and (i.min() < 0 or i.max() >= len(t)):     # (never, by _floor_ratio's clip)
        return grid.line_bounds(d, k)[0]
    return t[i]


def _near(gap, x):
    """Candidates: the float gap between a bound x and its deciding line is within the window."""
    with np.errstate(invalid="ignore", over="ignore"):
        return gap <= FACE_WINDOW * (1.0 + np.abs(x))


def successors(grid: Grid, noise: NoiseBounds, p_lo: list, p_hi: list,
               faces: FaceBatch | None = None, boxes: list | None = None):
    """Fo and Fu of Φ given per dimension (arrays that broadcast to one shape; SPEC §3, the
    module docstring): ``(fo_lo, fo_hi, fo_sink, fu_lo, fu_hi, fu_sink)`` — per dimension the
    first/last index of each box (int32, unwrapped on periodic dimensions, empty as 0/−1 in
    every dimension) and the sink flags, all still broadcastable. ``faces`` decides the faces
    near a line (without it the float rule stands); ``boxes`` are the removed cells as index
    boxes (:func:`~.index_boxes.removed_boxes`), whose meeting sends a box to φ."""
    n = grid.dim
    raw: list[list[Any]] = [[], [], [], []]      # fo first, fo last, fu first, fu last
    s1, s2 = [], []
    fo_empty: Any = False
    for d in range(n):
        a, b = noise.s1(p_lo[d], p_hi[d], d)
        s1.append((a, b))
        f, l_ = grid.index_range(a, b, d)
        raw[0].append(f)
        raw[1].append(l_)
        fo_empty = fo_empty | ~(a < b)
        a, b = noise.s2(p_lo[d], p_hi[d], d)
        s2.append((a, b))
        f, l_ = grid.index_range(a, b, d)
        raw[2].append(f)
        raw[3].append(l_)
    if faces is not None:
        _decide(grid, faces, raw, s1, s2, fo_empty, noise.under_flat)
    return _boxes(grid, raw, fo_empty, noise.under_flat, boxes)


def _decide(grid, faces, raw, s1, s2, fo_empty, fu_flat):
    """The face decisions of every dimension (:class:`~.faces.FaceBatch`), in place on the raw
    ranges: a proved claim drops an Fo layer or adds an Fu layer."""
    n = grid.dim
    clamped = [[grid.clamp_range(raw[2 * r][d], raw[2 * r + 1][d], d)[:2] for d in range(n)]
               for r in (0, 1)]
    for d in range(n):
        fo_f, fo_l, fu_f, fu_l = raw[0][d], raw[1][d], raw[2][d], raw[3][d]
        (s1_lo, s1_hi), (a, b) = s1[d], s2[d]
        line = lambda k: _line_low(grid, d, k)          # noqa: E731 (a float near line k)
        ok_fo = ~np.asarray(fo_empty)
        ok_fu = not fu_flat
        m = grid.n[d]
        if grid.periodic[d]:
            top = bottom = lambda j: True              # noqa: E731 (every layer counts)
        else:   # a layer matters only up to the sink's layer (-1 or n) beyond a region face
            top = lambda j: (j >= 0) & (j <= m)        # noqa: E731 (a layer dropped/added
            bottom = lambda j: (j >= -1) & (j < m)     # noqa: E731  at the top / bottom)
        hi_groups = [(0, fo_l, fo_l, _near(s1_hi - line(fo_l), s1_hi) & ok_fo & top(fo_l),
                      clamped[0])]
        lo_groups = [(0, fo_f + 1, fo_f, _near(line(fo_f + 1) - s1_lo, s1_lo) & ok_fo
                      & bottom(fo_f), clamped[0])]
        if ok_fu:
            hi_groups.append((1, fu_f, fu_f - 1, _near(a - line(fu_f), a) & bottom(fu_f - 1),
                              clamped[1]))
            lo_groups.append((1, fu_l + 1, fu_l + 1, _near(line(fu_l + 1) - b, b)
                              & top(fu_l + 1), clamped[1]))
        moves = [(raw[1], -1), (raw[2], -1)], [(raw[0], +1), (raw[3], +1)]
        for side, groups, mv in (("hi", hi_groups, moves[0]), ("lo", lo_groups, moves[1])):
            proved = faces.decide(d, side, groups)
            for (store, delta), idx in zip(mv[:len(groups)], proved):
                if len(idx):
                    arr = np.array(np.broadcast_to(store[d], faces.shape), dtype=np.int64,
                                   order="C")      # (a C copy: reshape(-1) is then a view)
                    arr.reshape(-1)[idx] += delta
                    store[d] = arr


def _boxes(grid, raw, fo_empty, fu_flat, boxes):
    """Clamp / wrap the raw ranges into boxes and sink flags (the module docstring)."""
    n = grid.dim
    out = []
    for r in (0, 1):
        firsts, lasts = [], []
        sink: Any = False
        empty: Any = fo_empty if r == 0 else False
        for d in range(n):
            f, l_, o = grid.clamp_range(raw[2 * r][d], raw[2 * r + 1][d], d)
            firsts.append(f)
            lasts.append(l_)
            sink = sink | o
            if r == 1:
                empty = empty | (l_ < f)
        if r == 0:      # an S1 with zero volume (an inverted Φ) has nothing, not even φ
            sink = sink & ~np.asarray(empty)
        elif fu_flat:   # a flat D̲: no point's noise box has volume anywhere
            empty, sink = True, False
        if np.any(empty):
            firsts = [np.where(empty, 0, f) for f in firsts]
            lasts = [np.where(empty, -1, l_) for l_ in lasts]
        firsts = [np.asarray(f, dtype=np.int32) for f in firsts]
        lasts = [np.asarray(l_, dtype=np.int32) for l_ in lasts]
        if boxes:       # a box meeting a removed cell reaches φ
            sink = sink | meets_boxes(grid, firsts, lasts, boxes)
        out += [firsts, lasts, sink]
    return tuple(out)


def successor_boxes(system: System, p_lo: np.ndarray, p_hi: np.ndarray,
                    faces: FaceBatch | None = None, boxes: list | None = None):
    """:func:`successors` for boxes given as arrays ``(M, n)`` (a list of cells): Fo and Fu
    as ``(fo_lo, fo_hi, fo_sink, fu_lo, fu_hi, fu_sink)`` with ``(M, n)`` index arrays and
    ``(M,)`` flags."""
    g = system.grid
    M, n = p_lo.shape
    noise = NoiseBounds(system.noise, system.noise_under)
    r = successors(g, noise, [p_lo[:, d] for d in range(n)], [p_hi[:, d] for d in range(n)],
                   faces, boxes)
    out: list = []
    for lo, hi, sink in (r[:3], r[3:]):
        out += [np.stack([np.broadcast_to(v, (M,)) for v in lo], axis=1).astype(np.int32),
                np.stack([np.broadcast_to(v, (M,)) for v in hi], axis=1).astype(np.int32),
                np.array(np.broadcast_to(sink, (M,)), dtype=bool)]
    return tuple(out)
