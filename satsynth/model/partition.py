"""A dyadic partition of the working region (issue 21; SPEC §2 per cell): the cells of a
multi-resolution abstraction.

A cell of level l is a cell of the base grid halved l times along every dimension named by
``refine_dims`` (all by default): the grid of level l has ``n_d · 2^l`` cells in a refined
dimension and ``n_d`` in the others, and its grid lines are grid lines of every finer level.
A partition holds, per cell, its level and its multi-index on its level's grid. Everything is
seen on the **finest grid reached** (level ``L`` = the largest level of a cell): a cell of
level l is the aligned cube of ``2^((L-l)·r_d)`` fine cells per dimension, so boxes, overlaps
and the locator are those of uniform grids (:mod:`.grid`), exact rationals included.

Cell ids are ordered by the flat fine id of each cell's lowest corner; for a partition whose
cells all have one level l (no split, or every cell split l times) this is exactly the flat
id order of the uniform level-l grid (both orders are lexicographic in (i_{n-1}, ..., i_0)),
so a uniform partition's ids are the uniform grid's ids.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from typing import Sequence

import numpy as np

from ..errors import SpecError
from .grid import Grid


def level_grid(base: Grid, level: int, dims: Sequence[bool]) -> Grid:
    """The uniform grid of ``level`` (SPEC §2): the base grid halved ``level`` times along the
    refined dimensions. Its lines are exact rationals, each a line of every finer level."""
    n = tuple(k << level if r else k for k, r in zip(base.n, dims))
    return Grid(base.lo, base.hi, n, base.periodic)


def parse_dims(names: Sequence[str] | None, state_names: Sequence[str]) -> tuple[bool, ...]:
    """``--refine-dims`` (state names, or 1-based numbers) as a mask over the dimensions; every
    dimension when ``names`` is None (the option not given). Bad input: no name at all (an
    empty option is not "all"), a name that is not a dimension, a dimension named twice."""
    if names is None:
        return tuple(True for _ in state_names)
    fix = f"give a comma-separated subset of {list(state_names)}, or drop --refine-dims for all"
    if not names or any(not n.strip() for n in names):
        raise SpecError("--refine-dims", "names no dimension" if not any(n.strip() for n in names)
                        else "has an empty name", fix)
    out = [False] * len(state_names)
    for name in (n.strip() for n in names):
        if name in state_names:
            d = list(state_names).index(name)
        elif name.isdigit() and 1 <= int(name) <= len(state_names):
            d = int(name) - 1
        else:
            raise SpecError("--refine-dims", f"{name!r} is not a dimension of the state", fix)
        if out[d]:
            raise SpecError("--refine-dims", f"names {state_names[d]!r} twice", fix)
        out[d] = True
    return tuple(out)


@dataclass
class Partition:
    """Cells of a dyadic refinement of ``base``: ``level[i]`` and ``index[i]`` (its multi-index
    on the grid of its level), ids ordered as the module docstring says."""

    base: Grid
    dims: tuple[bool, ...]
    level: np.ndarray    # int8[N]
    index: np.ndarray    # int64[N, dim]
    _owner: np.ndarray | None = field(default=None, repr=False, compare=False)

    @staticmethod
    def uniform(base: Grid, dims: Sequence[bool] | None = None, level: int = 0) -> "Partition":
        """Every cell of the level-``level`` grid (level 0: the base grid itself)."""
        dims = tuple(dims) if dims is not None else tuple(True for _ in base.n)
        g = level_grid(base, level, dims)
        ids = np.arange(g.size, dtype=np.int64)
        return Partition(base, dims, np.full(g.size, level, dtype=np.int8), g.unflat(ids))

    # -- sizes and grids ------------------------------------------------------------------
    @property
    def size(self) -> int:
        """Number of cells."""
        return int(len(self.level))

    @property
    def depth(self) -> int:
        """L: the finest level any cell has."""
        return int(self.level.max()) if self.size else 0

    def grid(self, level: int | None = None) -> Grid:
        """The uniform grid of ``level`` (the finest reached by default)."""
        return level_grid(self.base, self.depth if level is None else level, self.dims)

    def shift(self, level) -> np.ndarray:
        """Per cell (or for the given levels) and dimension the number of halvings between its
        level and the finest: ``(L - l)·r_d``, int64[..., dim]."""
        lv = np.asarray(level, dtype=np.int64)[..., None]
        return (self.depth - lv) * np.asarray(self.dims, dtype=np.int64)

    def fine_range(self, ids=None) -> tuple[np.ndarray, np.ndarray]:
        """Per cell the inclusive fine index range ``[first, last]`` per dimension."""
        ids = np.arange(self.size) if ids is None else np.asarray(ids, dtype=np.int64)
        s = self.shift(self.level[ids])
        first = self.index[ids] << s
        return first, ((self.index[ids] + 1) << s) - 1

    def counts(self) -> dict[int, int]:
        """Cells per level."""
        lv, c = np.unique(self.level, return_counts=True)
        return {int(a): int(b) for a, b in zip(lv, c)}

    def volumes(self) -> np.ndarray:
        """Per cell its volume, as a multiple of the base cell's volume (exact dyadics as
        floats): ``2^(-l·r)`` with r the number of refined dimensions."""
        r = int(np.sum(self.dims))
        return np.ldexp(1.0, -(self.level.astype(np.int64) * r))

    # -- geometry -------------------------------------------------------------------------
    def box(self, i: int) -> tuple[tuple[Fraction, ...], tuple[Fraction, ...]]:
        """The exact closed box of cell i (grid lines of its level)."""
        g = self.grid(int(self.level[i]))
        idx = self.index[i]
        return (tuple(g.line(d, int(idx[d])) for d in range(g.dim)),
                tuple(g.line(d, int(idx[d]) + 1) for d in range(g.dim)))

    def cell_box(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """Float bounds enclosing the closures of the cells (outward), ``(M, dim)`` each."""
        ids = np.asarray(ids, dtype=np.int64)
        g = self.grid()
        first, last = self.fine_range(ids)
        lo, hi = np.empty(first.shape), np.empty(first.shape)
        for d in range(g.dim):
            lo[:, d] = g.line_bounds(d, first[:, d])[0]
            hi[:, d] = g.line_bounds(d, last[:, d] + 1)[1]
        return lo, hi

    def owner(self) -> np.ndarray:
        """The map fine cell → partition cell, int64[fine size] (every fine cell has one)."""
        if self._owner is None:
            g = self.grid()
            out = np.full(g.size, -1, dtype=np.int64)
            view = g.to_grid(out)      # a view (order F of a 1-D array)
            first, last = self.fine_range()
            for lv in np.unique(self.level):
                sel = np.flatnonzero(self.level == lv)
                ext = (last[sel[0]] - first[sel[0]] + 1)
                for off in np.ndindex(*[int(e) for e in ext]):
                    view[tuple(first[sel, d] + off[d] for d in range(g.dim))] = sel
            if (out < 0).any():
                raise SpecError("partition", "the cells do not cover the region",
                                "build partitions by Partition.uniform and split")
            self._owner = out
        return self._owner

    def locate(self, points) -> np.ndarray:
        """The locator Q (SPEC §2, half-open cells except the last): points ``(M, dim)`` → cell
        ids; -1 outside the region."""
        fine = self.grid().cell_of(points)
        fine = np.asarray(fine, dtype=np.int64)
        out = np.full(fine.shape, -1, dtype=np.int64)
        ok = fine >= 0
        out[ok] = self.owner()[fine[ok]]
        return out

    def to_fine(self, mask: np.ndarray) -> np.ndarray:
        """A cell mask (or per-cell array) seen on the finest grid."""
        return np.asarray(mask)[self.owner()]

    def some_fine(self, fine_mask: np.ndarray) -> np.ndarray:
        """The cells holding some fine cell of ``fine_mask`` (the closure of a cell, the union of
        its fine cells' closures, meets a set iff some fine closure does: B̄, labels' may-true
        and may-false)."""
        return np.bincount(self.owner(), weights=fine_mask, minlength=self.size) > 0

    def every_fine(self, fine_mask: np.ndarray) -> np.ndarray:
        """The cells whose fine cells all lie in ``fine_mask`` (B̲: the closure of the cell lies
        in B iff every fine closure does)."""
        own = self.owner()
        return (np.bincount(own, weights=fine_mask, minlength=self.size)
                == np.bincount(own, minlength=self.size))

    def level_table(self, level: int) -> np.ndarray:
        """Over the cells of the level-``level`` grid: the partition id of that cell, -1 where
        it is not a partition cell (split, or inside a coarser one)."""
        g = self.grid(level)
        out = np.full(g.size, -1, dtype=np.int64)
        sel = np.flatnonzero(self.level == level)
        out[g.flat(self.index[sel])] = sel
        return out

    # -- refinement -----------------------------------------------------------------------
    def split(self, which: np.ndarray) -> tuple["Partition", np.ndarray]:
        """Split the cells of the mask ``which`` into their 2^r children (r refined dims).
        Returns the new partition and the map new cell → old cell (its parent or itself)."""
        which = np.asarray(which, dtype=bool)
        keep = np.flatnonzero(~which)
        par = np.flatnonzero(which)
        r = np.asarray(self.dims, dtype=np.int64)
        offs = np.array(list(np.ndindex(*[2 if x else 1 for x in self.dims])), dtype=np.int64)
        kids_idx = ((self.index[par] * (1 + r))[:, None, :] + offs[None, :, :]).reshape(-1, len(r))
        kids_lv = np.repeat(self.level[par].astype(np.int64) + 1, len(offs))
        level = np.concatenate([self.level[keep].astype(np.int64), kids_lv])
        index = np.concatenate([self.index[keep], kids_idx])
        parent = np.concatenate([keep, np.repeat(par, len(offs))])
        if len(level) and level.max() > 60:
            raise SpecError("--refine", "more than 60 levels of refinement",
                            "refine fewer rounds")
        new = Partition(self.base, self.dims, level.astype(np.int8), index)
        order = np.argsort(new.corner_keys(), kind="stable")
        new = Partition(self.base, self.dims, new.level[order], new.index[order])
        return new, parent[order]

    def corner_keys(self) -> np.ndarray:
        """Per cell the flat fine id of its lowest corner (the id order)."""
        g = self.grid()
        return g.flat(self.fine_range()[0])

    def neighbours(self, mask: np.ndarray, band: int) -> np.ndarray:
        """``mask`` grown by ``band`` layers of cells sharing a face or a corner (on the fine
        grid, wrapped on periodic dimensions). The layers stop once one adds no cell, so a
        ``band`` beyond the grid's diameter costs no more than the diameter."""
        out = np.asarray(mask, dtype=bool).copy()
        if band <= 0 or not out.any():
            return out
        g = self.grid()
        own = g.to_grid(self.owner())
        for _ in range(band):
            fine = g.to_grid(out[self.owner()])
            grown = fine.copy()
            for d in range(g.dim):
                for sgn in (1, -1):
                    sh = np.roll(fine, sgn, axis=d)
                    if not g.periodic[d]:
                        edge: list = [slice(None)] * g.dim
                        edge[d] = 0 if sgn == 1 else -1
                        sh[tuple(edge)] = False
                    grown |= sh
                fine = grown.copy()
            nxt = np.zeros(self.size, dtype=bool)
            nxt[np.unique(own[grown])] = True
            if np.array_equal(nxt, out):
                break
            out = nxt
        return out
