"""The labels of the cells for an ω-regular specification (SPEC §11 "Labels").

An atomic proposition ``p`` is a closed box or a union of closed boxes ``P``. A cell's closure
decides what its points may carry: ``p`` *may be true* iff ``cl(x)`` meets ``P``, *may be
false* iff ``cl(x) ⊄ P``. :class:`Labels` keeps both masks per proposition, computed exactly in
rationals from the grid lines — by the same grid methods that give the target sets B̲ and B̄
(:meth:`~satsynth.model.grid.Grid.meet_closed_exact`, :meth:`~satsynth.model.grid.Grid.inside_exact`;
with one proposition equal to the target, may-true is B̄ and may-false is ¬B̲). A finite cell's
label is exact: may-true = holds, may-false = does not hold.

``Labels(x)`` is the product of the options over all propositions:
:meth:`Labels.valuation_masks` gives, per valuation v (bit k: ``aps[k]``), the cells whose
``Labels(x)`` contains v. Removed cells (φ) carry no label.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..model.partition import Partition

#: a closed box ``(lo, hi)`` with exact bounds
LabelBox = tuple[tuple[Fraction, ...], tuple[Fraction, ...]]


@dataclass(frozen=True, eq=False)
class Labels:
    """Per proposition two cell masks (SPEC §11 "Labels"): ``may_true[p]`` (cl(x) meets P) and
    ``may_false[p]`` (cl(x) ⊄ P); both are False on removed cells (φ carries no label)."""

    n_cells: int
    valid: np.ndarray
    may_true: Mapping[str, np.ndarray]
    may_false: Mapping[str, np.ndarray]

    def __post_init__(self):
        if set(self.may_true) != set(self.may_false):
            raise SpecError("labels", "may_true and may_false name different propositions",
                            "give both masks for every proposition")
        for p in self.may_true:
            for m in (self.may_true[p], self.may_false[p]):
                if np.shape(m) != (self.n_cells,):
                    raise SpecError(f"labels.{p}", f"a mask of shape {np.shape(m)}",
                                    f"give one of shape ({self.n_cells},)")
            if (self.valid & ~(self.may_true[p] | self.may_false[p])).any():
                raise SpecError(f"labels.{p}", "a cell where the proposition can be neither "
                                "true nor false", "every state cell has at least one option")

    @property
    def propositions(self) -> tuple[str, ...]:
        """The propositions labelled, sorted."""
        return tuple(sorted(self.may_true))

    # -- construction ----------------------------------------------------------------------
    @staticmethod
    def from_boxes(grid: Grid, valid: np.ndarray,
                   props: Mapping[str, Sequence[LabelBox]]) -> "Labels":
        """Labels of grid cells for propositions given as unions of closed boxes (exact)."""
        valid = np.asarray(valid, dtype=bool)
        may_true, may_false = {}, {}
        for p, boxes in props.items():
            meet, inside = _union_masks(grid, [(tuple(map(Fraction, lo)), tuple(map(Fraction, hi)))
                                               for lo, hi in boxes], p)
            may_true[p] = meet & valid
            may_false[p] = ~inside & valid
        return Labels(grid.size, valid, may_true, may_false)

    @staticmethod
    def from_cells(valid: np.ndarray, holds: Mapping[str, Any],
                   cell_names: Sequence[str] | None = None) -> "Labels":
        """Exact labels of a finite abstraction's cells: ``holds[p]`` is the mask of the cells
        where p holds, or the list of their names (``cell_names``: the abstraction's)."""
        valid = np.asarray(valid, dtype=bool)
        masks = {}
        for p, h in holds.items():
            if len(h) and isinstance(h[0], str) or (cell_names is not None and len(h) == 0):
                index = {c: i for i, c in enumerate(cell_names or [])}
                m = np.zeros(len(valid), dtype=bool)
                for c in h:
                    if c not in index:
                        raise SpecError(f"labels.{p}", f"unknown cell {c!r}",
                                        f"use one of {list(index)}")
                    m[index[c]] = True
            else:
                m = np.asarray(h, dtype=bool)
            masks[p] = m
        return Labels(len(valid), valid, {p: m & valid for p, m in masks.items()},
                      {p: ~m & valid for p, m in masks.items()})

    @staticmethod
    def from_target(abstraction, name: str = "target") -> "Labels":
        """One proposition equal to the abstraction's target: may-true = B̄, may-false = ¬B̲
        (SPEC §11: for a grid abstraction this is exactly what :meth:`from_boxes` gives for the
        target box)."""
        a = abstraction
        return Labels(a.n_cells, a.valid.copy(), {name: a.b_over & a.valid},
                      {name: ~a.b_under & a.valid})

    # -- the valuations of each cell -------------------------------------------------------
    def valuation_masks(self, aps: Sequence[str]) -> np.ndarray:
        """``L[v]`` = the cells x with ``v ∈ Labels(x)``, a bool array ``(2^|aps|, cells)``:
        ``⋂_k (v_k ? may_true[aps[k]] : may_false[aps[k]])``. A proposition of ``aps`` that is
        not labelled is a :class:`SpecError`."""
        missing = [p for p in aps if p not in self.may_true]
        if missing:
            raise SpecError("spec.automaton", f"the automaton reads propositions without a "
                            f"label: {missing}", f"label them (labelled: {list(self.propositions)})")
        out = np.empty((1 << len(aps), self.n_cells), dtype=bool)
        for v in range(1 << len(aps)):
            m = self.valid.copy()
            for k, p in enumerate(aps):
                m &= self.may_true[p] if v >> k & 1 else self.may_false[p]
            out[v] = m
        return out


def labels_of_spec(abstraction, label_map: Mapping[str, Sequence],
                   partition: Partition | None = None) -> Labels:
    """``Labels(x)`` of every cell of ``abstraction`` for an ω-regular spec's ``label_map``
    (:meth:`~satsynth.model.system.OmegaSpec.label_map`; SPEC §11 "Labels"): exact from the
    boxes on a grid or on a dyadic ``partition``'s cells (:func:`partition_labels`; the
    abstraction of a refined run has no grid), the named cells of a finite abstraction. The one
    place both the product run and ``satsynth check`` (which must not import the fixpoint code)
    compute it."""
    a = abstraction
    props = dict(label_map)
    if partition is not None:
        return partition_labels(partition, a.valid, props)
    if a.grid is not None:
        return Labels.from_boxes(a.grid, a.valid, props)
    names = list(a.cell_names or [])
    index = {c: i for i, c in enumerate(names)}
    holds = {}
    for p, cells in props.items():
        m = np.zeros(a.n_cells, dtype=bool)
        for c in cells:
            if c not in index:
                raise SpecError(f"labels.{c}", "is not a cell of the abstraction",
                                f"use one of {names}")
            m[index[c]] = True
        holds[p] = m
    return Labels.from_cells(a.valid, holds)


def partition_labels(partition: Partition, valid: np.ndarray,
                     props: Mapping[str, Sequence[LabelBox]]) -> Labels:
    """``Labels(J)`` of every cell J of a dyadic partition (issue 21; SPEC §11 "Labels" applied
    to each partition cell's own closed box, exactly as to a uniform cell). J is the union of
    its fine cells (the finest grid's, :meth:`~satsynth.model.partition.Partition.owner`), so
    ``cl(J)`` is the union of their closures: ``cl(J)`` meets P iff some fine closure does, and
    ``cl(J) ⊄ P`` iff some fine closure is not inside P. Both masks are therefore the fine
    grid's (:meth:`Labels.from_boxes`, periodic seams included) reduced per cell by "any", as
    B̄ is (:func:`~satsynth.abstraction.refine.partition_abstraction`). ``valid``: the
    partition's state cells (removed cells carry no label)."""
    valid = np.asarray(valid, dtype=bool)
    fine = partition.grid()
    lab = Labels.from_boxes(fine, np.ones(fine.size, dtype=bool), props)

    def anywhere(m: np.ndarray) -> np.ndarray:
        return partition.some_fine(m) & valid
    return Labels(partition.size, valid, {p: anywhere(m) for p, m in lab.may_true.items()},
                  {p: anywhere(m) for p, m in lab.may_false.items()})


def _union_masks(grid: Grid, boxes: list[LabelBox], p: str) -> tuple[np.ndarray, np.ndarray]:
    """(cells whose closure meets ⋃ boxes, cells whose closure lies inside ⋃ boxes), exactly.

    Meeting a union is meeting one of its boxes; lying inside one box is decided per dimension
    as for B̲. A cell covered only by several boxes together meets at least two of them and
    lies in none: for those few cells the cover is decided on the cell's subdivision by the
    boxes' bounds (a closed cell lies in the closed union iff every piece of positive volume
    does, the pieces' closures covering the cell)."""
    meet = np.zeros(grid.size, dtype=bool)
    inside = np.zeros(grid.size, dtype=bool)
    meets = np.zeros(grid.size, dtype=np.int64)
    for lo, hi in boxes:
        if len(lo) != grid.dim or len(hi) != grid.dim:
            raise SpecError(f"labels.{p}", f"a box of dimension {len(lo)}",
                            f"give boxes of dimension {grid.dim}")
        if any(a > b for a, b in zip(lo, hi)):
            raise SpecError(f"labels.{p}", "a box with lo > hi", "give lo <= hi")
        m = grid.box_mask([grid.meet_closed_exact(a, b, d) for d, (a, b) in enumerate(zip(lo, hi))])
        meet |= m
        meets += m
        inside |= grid.box_mask([grid.inside_exact(a, b, d)
                                 for d, (a, b) in enumerate(zip(lo, hi))])
    for x in np.flatnonzero((meets >= 2) & ~inside):
        inside[x] = _covered(grid, int(x), boxes)
    return meet, inside


def _covered(grid: Grid, x: int, boxes: list[LabelBox]) -> bool:
    """Does the union of the closed boxes cover the closed cell x? (exact)"""
    idx = grid.unflat(np.array([x]))[0]
    cell = [(grid.line(d, int(idx[d])), grid.line(d, int(idx[d]) + 1)) for d in range(grid.dim)]
    cuts = []
    for d, (a, b) in enumerate(cell):
        pts = {a, b} | {c for lo, hi in boxes for c in (lo[d], hi[d]) if a < c < b}
        s = sorted(pts)
        cuts.append(list(zip(s[:-1], s[1:])))
    for piece in itertools.product(*cuts):
        if not any(all(lo[d] <= a and b <= hi[d] for d, (a, b) in enumerate(piece))
                   for lo, hi in boxes):
            return False
    return True


__all__ = ["LabelBox", "Labels", "labels_of_spec", "partition_labels"]
