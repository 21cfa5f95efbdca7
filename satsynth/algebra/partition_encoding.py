"""A partition abstraction encoded over its finest grid (issue 21 item 3; SPEC §3–4;
docs/method.md "Partitions on the finest grid").

A dyadic partition's cell of level l is an aligned cube of the finest grid L that the run
reached (:mod:`satsynth.model.partition`): per dimension ``2^s`` fine cells, ``s = (L − l)·r_d``,
its fine indices sharing their bits above the lowest ``s``. So the symbolic backends keep their
uniform encoding (:class:`~.encoding.Encoding`) **of the fine grid**:

* a fine cell's *level* is a formula over its bits (a union of aligned cubes per level), and
  a set of partition cells is the set of their fine cells (:meth:`PartitionEncoding.lift`) —
  a union of aligned cubes, *cell-closed*: it holds every fine cell of a partition cell or
  none;
* the relation (a :class:`~satsynth.abstraction.level_relation.LevelRelation`: per pair and
  level m one index box of the level-m grid) is

      F(p, u, p′) ⟺ ¬sp′ ∧ ∨_m [level(p′) = m ∧ live_m(p, u) ∧ coarsen_m(p′) ∈ box_m(cell(p), u)]
                   ∨ sink(cell(p), u) ∧ p′ = φ,

  where ``coarsen_m(p′)_d`` is the top bits of ``p′_d`` (the lowest ``s_{m,d}`` dropped) and
  the bounds of ``box_m`` (:class:`~.box_tables.Bounds`, the uniform backends' tables) are
  functions of the source's (x, u) code **constant on each source cell**. Fo and Fu are read
  the same way: both are level boxes (SPEC §3's Fu per-point rule is already in them,
  :mod:`satsynth.abstraction.refine`).

Every such function — a set, a flag or bound bit of the pairs, a level — is given to the
backends as the codes of the partition's cells on their own level's index bits (the top bits
of the fine code), one per cell and input (:meth:`PartitionEncoding.level_cells`,
:meth:`~PartitionEncoding.cell_sets`, :meth:`~PartitionEncoding.pair_sets`): the union over
the levels is the function on the fine codes exactly, and no table of the finest grid is built.

:class:`FineAbstraction` is the :class:`~satsynth.abstraction.core.Abstraction` of the fine
grid the backends are built on: its cells are fine cells (valid iff their partition cell is),
its relations the partition's level relations, which the backends read through this module
only. :class:`CellClosedSets` turns a backend on it into one over partition cells (masks in
and out through the lift, counts by one representative fine cell per partition cell). The
fixpoints then compute the lifts of the partition's sets: docs/method.md has the argument.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.level_relation import LevelRelation
from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..model.partition import Partition
from .box_tables import Bounds, BoxTables, PairCodes
from .encoding import Encoding


def on_partition(abstraction) -> bool:
    """Whether an abstraction is a partition's (both relations level boxes)."""
    return (isinstance(abstraction.f_over, LevelRelation)
            and isinstance(abstraction.f_under, LevelRelation))


@dataclass(frozen=True)
class LevelBounds:
    """One level's boxes of one relation, per partition pair: ``live`` (source valid, box not
    empty) and per dimension the :class:`~.box_tables.Bounds` on the level's grid (``lo``,
    ``hi mod n``, wrap); ``shift[d]`` = the fine bits below the level's index bits."""

    index: int                 # position in LevelRelation.levels
    level: int
    shift: tuple[int, ...]
    live: np.ndarray
    bounds: tuple[Bounds, ...]


class _LevelRows:
    """The rows of one level's boxes as :class:`~.box_tables.BoxTables` reads them: the
    level grid's sizes (``enc.n``, ``enc.periodic``) and per partition pair its validity."""

    def __init__(self, grid: Grid, valid: np.ndarray):
        self.enc = self
        self.n = tuple(int(k) for k in grid.n)
        self.periodic = tuple(bool(p) for p in grid.periodic)
        self.valid = valid


@dataclass
class FineAbstraction(Abstraction):
    """The abstraction of a partition seen on its finest grid (module docstring): cells are
    fine cells; ``part`` (the :class:`PartitionEncoding`) says how its relations (the partition's) are read."""

    part: Any = None      # the PartitionEncoding


class PartitionEncoding:
    """A partition abstraction over its finest grid (module docstring): the fine cell →
    partition cell map (the partition's own, :meth:`~satsynth.model.partition.Partition.owner`),
    one representative fine cell per partition cell (its lowest corner), per level its cells'
    codes, and the per-level bound tables of Fo and Fu."""

    def __init__(self, abstraction: Abstraction):
        a = abstraction
        if not on_partition(a):
            raise InternalError("a partition encoding of an abstraction without level boxes")
        p = a.partition
        if not isinstance(p, Partition) or p.size != a.n_cells:
            raise InternalError("a partition abstraction without its partition "
                                "(Abstraction.partition, set by partition_abstraction)")
        self.source, self.partition = a, p
        fo = cast(LevelRelation, a.f_over)
        fu = cast(LevelRelation, a.f_under)
        if fo.levels != fu.levels or fo.levels != sorted(p.counts()):
            raise InternalError(f"Fo has levels {fo.levels}, Fu {fu.levels}, the partition "
                                f"{sorted(p.counts())}")
        self.levels: list[int] = list(fo.levels)
        self.grids: list[Grid] = [b.grid for b in fo.boxes]
        self.fine: Grid = p.grid()
        self.n_cells, self.n_inputs = int(a.n_cells), int(a.n_inputs)
        self.shifts = [self._shift(g) for g in self.grids]
        for m, g, t in zip(self.levels, self.grids, fo.tables):    # O(cells): the same cells
            ids = np.flatnonzero(p.level == m)
            if g.n != p.grid(m).n or not np.array_equal(t[g.flat(p.index[ids])], ids):
                raise InternalError(f"level {m}: the level boxes are not the partition's")
        # the partition's own map (Partition.owner): one fine cell -> cell map per run
        self.owner = p.owner()
        self.rep = p.corner_keys()
        self._cells: dict[int, tuple[np.ndarray, np.ndarray, list[int]]] = {}
        self._bounds: dict[str, list[LevelBounds]] = {}
        lift = self.lift
        self.abstraction = FineAbstraction(
            self.fine.size, self.n_inputs, lift(a.valid), lift(a.b_under), lift(a.b_over),
            fo, fu, grid=self.fine, inputs=a.inputs, info=dict(a.info, fine_grid=True),
            part=self)

    def _shift(self, g: Grid) -> tuple[int, ...]:
        """Per dimension the halvings between the grid ``g`` and the finest (a power of 2)."""
        out = []
        for k, f in zip(g.n, self.fine.n):
            s = (f // k).bit_length() - 1
            if k << s != f:
                raise InternalError(f"grid {g.n} is no dyadic coarsening of {self.fine.n}")
            out.append(s)
        return tuple(out)

    # -- sets ------------------------------------------------------------------------------
    def lift(self, mask: np.ndarray) -> np.ndarray:
        """A per-partition-cell array seen on the fine cells (a cell-closed set for a mask)."""
        m = np.asarray(mask)
        if m.shape != (self.n_cells,):
            raise SpecError("mask", f"of shape {m.shape}", f"give one of shape ({self.n_cells},)")
        return m[self.owner]

    # -- sets as codes of the cells present (docs/method.md "Partitions on the finest grid") --
    def level_cells(self, k: int, enc: Encoding) -> tuple[np.ndarray, np.ndarray, list[int]]:
        """The partition cells of level ``levels[k]`` as codes over that level's index bits:
        (their ids, their codes, the bits' positions among the fine encoding's index bits).
        A level-m cell is the aligned cube of the fine codes whose top bits per dimension
        are its own index (the lowest ``shifts[k][d]`` free), so these codes describe it
        exactly, one code per cell: no table over the finest grid."""
        got = self._cells.get(k)
        if got is None:
            p, s = self.partition, self.shifts[k]
            ids = np.flatnonzero(p.level == self.levels[k])
            codes = np.zeros(len(ids), dtype=np.int64)
            pos: list[int] = []
            for d in range(enc.dim):
                codes |= p.index[ids, d].astype(np.int64) << len(pos)
                pos += [enc.offsets[d] + j for j in range(s[d], enc.bits[d])]
            got = self._cells[k] = (ids, codes, pos)
        return got

    def cell_sets(self, mask: np.ndarray, enc: Encoding) -> list[tuple[list[np.ndarray],
                                                                         list[int]]]:
        """A set of partition cells (mask over them) per level as ([codes], positions) of
        :meth:`level_cells`: the union over the levels of the sets of those codes is the
        set's lift (its fine cells), exactly."""
        m = np.asarray(mask, dtype=bool)
        out = []
        for k in range(len(self.levels)):
            ids, codes, pos = self.level_cells(k, enc)
            out.append(([codes[m[ids]]], pos))
        return out

    def pair_sets(self, masks, enc: Encoding) -> list[tuple[list[np.ndarray], list[int]]]:
        """Sets of partition pairs (masks over ``cell·|U| + u``) per source level as (codes per
        mask, positions) over the (x, u) bits — the index bits of :meth:`level_cells`, then
        the input bits at ``n_index_bits + j`` (:class:`~.box_tables.PairCodes`' layout): per
        mask the union over the levels is the set's lift to the fine pairs, a function
        constant on each source cell."""
        ms = [np.asarray(m, dtype=bool).reshape(self.n_cells, self.n_inputs) for m in masks]
        nx = enc.n_index_bits
        out = []
        for k in range(len(self.levels)):
            ids, codes, pos = self.level_cells(k, enc)
            per = []
            for m in ms:
                c, u = np.nonzero(m[ids])
                per.append(codes[c] | (u.astype(np.int64) << len(pos)))
            out.append((per, pos + [nx + j for j in range(enc.n_input_bits)]))
        return out

    # -- relations -------------------------------------------------------------------------
    def relation(self, key: str) -> LevelRelation:
        """The partition's Fo (``"fo"``) or Fu (``"fu"``)."""
        return cast(LevelRelation, self.source.relation(key))

    def level_bounds(self, key: str) -> list[LevelBounds]:
        """Per level the bound tables of Fo or Fu over the partition pairs (a level with no
        live box is left out)."""
        got = self._bounds.get(key)
        if got is None:
            rel = self.relation(key)
            valid = np.repeat(np.asarray(self.source.valid, dtype=bool), self.n_inputs)
            got = []
            for k, boxes in enumerate(rel.boxes):
                rows = _LevelRows(boxes.grid, valid)
                tables = BoxTables(cast(PairCodes, rows), boxes)
                if not tables.live.any():
                    continue
                got.append(LevelBounds(k, self.levels[k], self.shifts[k], tables.live,
                                       tuple(tables.canonical_bounds(d)
                                             for d in range(self.fine.dim))))
            self._bounds[key] = got
        return got


class CellClosedSets:
    """A mixin for a backend built on :attr:`PartitionEncoding.abstraction` (its class after
    this one in the bases): sets of partition cells in and out — ``from_mask`` lifts a mask,
    ``to_mask`` reads each partition cell's representative fine cell (every set is cell-closed,
    docs/method.md). Everything else is the fine backend's own."""

    part: PartitionEncoding

    def from_mask(self, mask):
        """The lift of a mask over partition cells."""
        return super().from_mask(self.part.lift(np.asarray(mask, dtype=bool)))

    def to_mask(self, s) -> np.ndarray:
        """The partition cells of a (cell-closed) set."""
        fine = super().to_mask(s)  # type: ignore[misc]
        return np.asarray(fine)[self.part.rep] & np.asarray(self.part.source.valid, dtype=bool)

    def stats(self) -> dict:
        """The fine backend's statistics and the partition's sizes."""
        st = dict(super().stats())  # type: ignore[misc]
        p = self.part
        st["partition"] = {"cells": p.n_cells, "fine_grid": list(p.fine.n), "levels": p.levels}
        return st
