"""Successor sets on a dyadic partition kept as index boxes, one per level (issue 21; SPEC §3:
"keep them as boxes: never expand them into edge lists unless a backend must").

A partition's cells of level m are cells of the uniform level-m grid, and a set of fine cells
that is an index box meets exactly the level-m cells inside the box coarsened to level m (its
indices shifted right by the level's halvings). So a successor set of the abstraction on a
partition is, per level m, one index box of the level-m grid, and its members are the partition
cells of level m inside it (:attr:`LevelRelation.tables` says which level-m grid cells are
partition cells). Counting a set's members in every box is then one summed-area table per level
(:class:`~.relation.BoxRelation`'s, on the level's grid), O(levels · 2^n) per pair: nothing per
edge is stored, and the explicit backend's reverse adjacency (built only if it pays) is the
one per-edge array, as on a uniform grid.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.grid import Grid
from .relation import BoxRelation, Relation, read_corners


#: grid cells of the boxes read per chunk of :meth:`LevelRelation.edges`
EDGE_BLOCK = 1 << 20


class LevelBoxes(BoxRelation):
    """One level's boxes: a :class:`~.relation.BoxRelation` on the level's grid whose rows are
    the pairs of the partition's abstraction (``n_pairs`` = rows, not grid cells × inputs)."""

    @property
    def n_pairs(self) -> int:
        """Rows: one per cell–input pair of the partition."""
        return int(len(self.lo))


def level_boxes(grid: Grid, n_inputs: int, lo: np.ndarray, hi: np.ndarray,
                sink: np.ndarray) -> LevelBoxes:
    """The boxes ``(P, n)`` of one level as int32, empty as 0/−1 in every dimension."""
    lo, hi = lo.astype(np.int32, copy=False), hi.astype(np.int32, copy=False)
    empty = (hi < lo).any(axis=1)
    lo[empty], hi[empty] = 0, -1
    return LevelBoxes(grid, n_inputs, lo, hi, sink)


@dataclass
class LevelRelation(Relation):
    """Fo or Fu on a partition: per level m (``levels[k]``) the map ``tables[k]`` from level-m
    grid cell to partition cell (−1 where it is none) and ``boxes[k]``, per pair an index box of
    the level-m grid; the successors of pair p are the partition cells ``tables[k][c]`` for c in
    ``boxes[k]``'s box of p, over every level (each partition cell has one level, so each is
    listed once). ``sink`` per pair."""

    n_cells: int
    n_inputs: int
    levels: list[int]
    tables: list[np.ndarray]
    boxes: list[LevelBoxes]
    sink: np.ndarray
    _where: list = field(default_factory=list, repr=False, compare=False)
    _sizes: np.ndarray | None = field(default=None, repr=False, compare=False)
    _level_sizes: list | None = field(default=None, repr=False, compare=False)
    _cover: np.ndarray | None = field(default=None, repr=False, compare=False)
    _rows: list | None = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        self._where = [np.flatnonzero(t >= 0) for t in self.tables]

    def _lift(self, k: int, mask: np.ndarray) -> np.ndarray:
        """A mask (or per-cell weights) over partition cells seen on level ``levels[k]``'s grid:
        zero where the grid cell is no partition cell."""
        mask = np.asarray(mask)
        out = np.zeros(len(self.tables[k]), dtype=mask.dtype)
        w = self._where[k]
        out[w] = mask[self.tables[k][w]]
        return out

    def level_sizes(self) -> list[np.ndarray]:
        """Per level, per pair the number of its successors of that level (cached): a box
        also spans grid cells of other levels, and a pair with none of this level's cells in
        its box lists no edge there."""
        if self._level_sizes is None:
            self._level_sizes = [b.count_in(t >= 0).astype(np.int32)   # (< 2³¹ cells a box)
                                 for t, b in zip(self.tables, self.boxes)]
        return self._level_sizes

    def _level_rows(self) -> list[tuple]:
        """Per level ``(at, pos, corners, signs)``: the pairs with a cell of the level in their
        box (:meth:`level_sizes`), each pair's position among them (−1 if none), and their
        rows of the level's box corners (:meth:`BoxRelation.corner_index`) gathered once, so that
        a count reads the summed-area table straight at them (SPEC §3); the level's full
        corner array is dropped (on a partition refined in a small part of the region most
        fine-level boxes hold no cell of the level)."""
        if self._rows is None:
            rows = []
            for b, n in zip(self.boxes, self.level_sizes()):
                at = np.flatnonzero(n > 0)
                pos = np.full(self.n_pairs, -1, dtype=np.int32)    # (P < 2³¹: PairCounts)
                pos[at] = np.arange(len(at))
                idx, signs = b.corner_index()
                rows.append((at, pos, np.ascontiguousarray(idx[:, at]), signs))
                b._corner_cache = None
            self._rows = rows
        return self._rows

    def sizes(self) -> np.ndarray:
        if self._sizes is None:
            total = np.zeros(self.n_pairs, dtype=np.int64)
            for n in self.level_sizes():
                total += n
            self._sizes = total
        return self._sizes

    def count_in(self, mask, pairs=None):
        """Per level a summed-area table of the mask on the level's grid, read at the corners
        of the boxes that hold a cell of the level (:meth:`_level_rows`; the others count
        nothing there: on a partition refined in a small part of the region, most fine-level
        boxes; :func:`~.relation.read_corners`, SPEC §3's successor boxes counted exactly)."""
        ids = None if pairs is None else np.asarray(pairs, dtype=np.int64)
        total = np.zeros(self.n_pairs if ids is None else len(ids), dtype=np.int64)
        for k, (b, (at, pos, idx, signs)) in enumerate(zip(self.boxes, self._level_rows())):
            if ids is None:
                where, rows = at, None
            else:
                p = pos[ids]
                where = np.flatnonzero(p >= 0)
                rows = p[where]
            if not len(where):
                continue
            total[where] += read_corners(b.count_table(self._lift(k, mask)).reshape(-1), idx, signs,
                                         rows)
        return total

    def members(self, p: int) -> np.ndarray:
        out = [t[b.members(p)] for t, b in zip(self.tables, self.boxes)]
        cells = np.concatenate(out) if out else np.zeros(0, dtype=np.int64)
        return np.sort(cells[cells >= 0]).astype(np.int64)

    def _level_groups(self, pairs=None):
        """Per level, chunks ``(table, pair ids, successors per pair, grid cells)`` of the given
        (or all) pairs' boxes on the level's grid (:meth:`BoxRelation.edge_groups`, at most
        :data:`EDGE_BLOCK` grid cells a chunk: the temporaries of a reverse adjacency's keys
        stay small, a box also spanning grid cells that are no partition cell). A pair's box
        on a level is read only if it holds a cell of that level (:meth:`level_sizes`): on a
        partition refined in a small part of the region most fine-level boxes hold none.
        The pairs of a level are grouped by box shape once, not per chunk."""
        ids = np.arange(self.n_pairs, dtype=np.int64) if pairs is None else \
            np.asarray(pairs, dtype=np.int64)
        for t, b, n in zip(self.tables, self.boxes, self.level_sizes()):
            for g, size, cells in b.edge_groups(ids[n[ids] > 0], chunk=EDGE_BLOCK):
                yield t, g, size, cells

    def edges(self, pairs=None):
        """Chunks of (pairs, partition cells), level by level (:meth:`_level_groups`)."""
        for t, g, size, cells in self._level_groups(pairs):
            pid = t[cells]
            keep = pid >= 0
            yield np.repeat(g, size).astype(np.int32)[keep], pid[keep].astype(np.int64)

    def edge_keys(self, pairs=None):
        """The edges as keys ``cell·2³² + pair`` (:meth:`Relation.edge_keys`), made straight
        from each level's grid cells: the table read at them, widened and shifted in place
        (−1, no partition cell, stays negative), the chunk's pair ids or-ed in by
        broadcasting, and the negative keys dropped — no pair ids repeated per grid cell."""
        for t, g, size, cells in self._level_groups(pairs):
            key = t[cells].astype(np.int64).reshape(len(g), size)
            key <<= 32
            key |= g[:, None]
            key = key.reshape(-1)
            yield key[key >= 0]

    def cover_counts(self, pairs=None):
        """Per partition cell the number of (given) pairs with it as a successor: each level's
        box cover counts (a difference array on the level's grid) read at its partition cells,
        of the pairs with a cell of the level in their box (:meth:`level_sizes`; the others
        count only grid cells that are no partition cell of the level). All pairs' counts are
        kept (read-only): the explicit backend asks for them twice, as the reverse adjacency's
        row lengths and as the cells' degrees of its cost model."""
        if pairs is None and self._cover is not None:
            return self._cover
        counts = np.zeros(self.n_cells, dtype=np.int64)
        ids = np.arange(self.n_pairs, dtype=np.int64) if pairs is None else \
            np.asarray(pairs, dtype=np.int64)
        for k, (t, b, n) in enumerate(zip(self.tables, self.boxes, self.level_sizes())):
            w = self._where[k]
            counts[t[w]] += b.cover_counts(ids[n[ids] > 0])[w]
        if pairs is None:
            counts.flags.writeable = False
            self._cover = counts
        return counts
