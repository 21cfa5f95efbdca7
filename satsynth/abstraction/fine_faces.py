"""Faces on the finest grid's lines, decided exactly for sources of every level (issue 21;
SPEC §3 "Faces are decided exactly" per partition cell; docs/method.md "Mixed cell sizes").

A source of level l < L (L the partition's finest level) has its successors of Fo and Fu
computed on the finest grid (:func:`~.refine.partition_abstraction`): S1 rounded outward and the
per-point Fu bounds rounded inward, against the fine lines. Where such a bound lies within
:data:`~.faces.FACE_WINDOW` of a fine line, the outermost layer is decided from the true image —
by :class:`~.faces.FaceBatch`, the one decider of SPEC §3, with the source cells on level l's
grid (their exact corners, the decider of level l's system) and the deciding lines on the fine
grid's (``FaceBatch(..., lines=fine)``). A claim is ``∀ s ∈ cl(x̂): f_d(s) ≤ b`` (or ``≥``,
``<``, ``>``) with b the exact rational fine line less the noise bound: the same claim whatever
grid the line belongs to, so a level-l line (a fine line too) is decided here as it is on level
l's grid, and a fine line that is no level-l line is decided exactly as well.

The mixed-monotone analysis that gives the exact corners (:func:`~.phi.phi_vars`' ``extremes``)
is not kept across rounds; it is run again on the candidate cells alone (:class:`_Extremes`).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from ..model.grid import Grid
from ..model.system import System
from .faces import FaceBatch, FaceDecider, FaceRecord, FaceStats
from .phi import jacobian, phi_vars
from .successors import NoiseBounds, successors

#: per source level: (the level's system, its face decider or None, the record of its claims)
SourceOf = Callable[[int], "tuple[System, FaceDecider | None, FaceRecord | None]"]


class Remembered:
    """``decider`` with its answers kept in ``memo`` (claim → answer): the fine boxes are built
    again every round (the finest grid changes), and a claim asked before gets its first answer
    without a second query — the same in every round, and no z3 budget spent twice."""

    def __init__(self, decider: FaceDecider, memo: dict):
        self.decider, self.memo = decider, memo

    def __call__(self, claims) -> list:
        todo = list(dict.fromkeys(c for c in claims if c not in self.memo))
        if todo:
            self.memo.update(zip(todo, self.decider(todo)))
        return [self.memo[c] for c in claims]


class _Extremes:
    """``cells -> extremes`` (:func:`~.phi.phi_vars`' dict) of cells of ``system``'s grid under
    input k, the last answer kept (:meth:`FaceBatch.decide` asks once per output and side)."""

    def __init__(self, system: System, k: int):
        self.system, self.k = system, k
        self.jac = jacobian(system.dynamics[k], system.state_names)
        self.last: tuple[np.ndarray, dict] | None = None

    def __call__(self, cells: np.ndarray) -> dict:
        if self.last is not None and np.array_equal(self.last[0], cells):
            return self.last[1]
        lo, hi = self.system.grid.cell_box(cells)
        n = self.system.dim
        out: dict = {}
        phi_vars(self.system.dynamics[self.k], self.system.state_names,
                 [lo[:, j] for j in range(n)], [hi[:, j] for j in range(n)], ("monotone",),
                 self.jac, extremes=out)
        self.last = (np.array(cells), out)
        return out


def fine_boxes(fine: Grid, noise: NoiseBounds, source_of: SourceOf, level: np.ndarray,
               cell: np.ndarray, inp: np.ndarray, valid: np.ndarray, p_lo: np.ndarray,
               p_hi: np.ndarray, stats: FaceStats, monotone: bool = True
               ) -> list[np.ndarray]:
    """Fo's and Fu's raw index boxes on ``fine`` of the pairs given by their source ``level``,
    ``cell`` (ids of that level's grid), input ``inp`` and Φ ``(M, n)``: ``[fo_lo, fo_hi,
    fu_lo, fu_hi]``, each int64 ``(M, n)`` (:func:`~.successors.successors`' boxes, empty as
    0/−1), faces decided on the fine lines (the module docstring) for the ``valid`` pairs. A
    pair of the finest level itself (its own grid is ``fine``) keeps the float rule here: its
    level boxes decide the very same faces (the partition's abstraction takes those and does
    not ask for these, :func:`~.refine._level_box_arrays`).
    ``monotone``: the exact corner rule is used (Φ's methods include "monotone")."""
    M, n = p_lo.shape
    out = [np.empty((M, n), dtype=np.int64) for _ in range(4)]
    for lv in np.unique(level).tolist():
        sys_l, decider, record = source_of(int(lv))
        at_level = level == lv
        for k in np.unique(inp[at_level]).tolist():
            sel = np.flatnonzero(at_level & (inp == k))
            ids = np.asarray(cell[sel], dtype=np.int64)
            fb = None
            if sys_l.grid != fine:
                fb = FaceBatch(sys_l.grid, sys_l.dynamics[k], sys_l.state_names, int(k),
                               (len(sel),), ids.__getitem__, valid[sel],
                               _Extremes(sys_l, int(k)) if monotone else None,
                               sys_l.noise, sys_l.noise_under, decider, stats, record,
                               lines=fine)
            r = successors(fine, noise, [p_lo[sel, d] for d in range(n)],
                           [p_hi[sel, d] for d in range(n)], fb)
            for o, v in zip(out, (r[0], r[1], r[3], r[4])):
                o[sel] = np.stack([np.broadcast_to(x, (len(sel),)) for x in v], axis=1)
    return out
