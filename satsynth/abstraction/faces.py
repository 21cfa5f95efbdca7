"""Faces decided exactly (SPEC §3, "Faces are decided exactly"; docs/method.md §3).

Every successor index range is decided by comparing a float bound with a grid line (or a region
face, the lines 0 and n). A float rounded outward can sit just past a line on which the exact
bound lies; the layer it adds has probability zero (Fo), or a layer is lost to rounding (Fu).
Wherever a bound lies within :data:`FACE_WINDOW` (relative) of the line that decides its
outermost layer, the question is asked of the true image instead — one *face claim* about f
over the closed cell:

====================  ====================================  ==============================
layer                 claim (∀ s ∈ cl(x̂))                   if proved
====================  ====================================  ==============================
Fo, top (cell j)      ``f_d(s) ≤ line(j) − d̄_hi,d``          drop cell j
Fo, bottom (cell j)   ``f_d(s) ≥ line(j+1) − d̄_lo,d``        drop cell j
Fu, below (cell j)    ``f_d(s) < line(j+1) − d̲_lo,d``        add cell j
Fu, above (cell j)    ``f_d(s) > line(j) − d̲_hi,d``          add cell j
====================  ====================================  ==============================

(j = −1 or n on a non-periodic dimension is the sink's layer: a region face.) A claim is
decided

1. **exactly**, where the face box of that side is a point (every coordinate of f_d has a fixed
   monotonicity over the cell, :func:`~.phi.phi_vars`' ``extremes``): the extreme of f_d over
   the closed cell is f_d at one exact rational corner, evaluated by
   :class:`satsynth.model.exact.ExactOps` (exact for rational f; an enclosure 2^-119 wide for
   sin, cos, exp, sqrt) and compared with the rational bound;
2. else by the injected ``decider`` (a :data:`FaceDecider`, e.g. the z3 one of
   :mod:`satsynth.verify.faces`), which proves or refutes the claim over the closed cell;
3. else it stays **undecided**, and the layer stays as the float rule has it (Fo keeps it, Fu
   does not add it). Nothing is ever decided by a tolerance: the window only selects.

:class:`FaceStats` counts the claims per kind (:data:`KINDS`) and :class:`FaceRecord` keeps
every proved claim, so that a checker can prove each again (SPEC §10).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Callable, NamedTuple, Sequence

import numpy as np

from ..model import expr as E
from ..model.exact import ExactOps, QArray, QInterval, q_le, q_lt
from ..model.grid import Grid
from .index_boxes import meets_boxes

#: a bound within this fraction of ``1 + |bound|`` of its deciding line is a candidate: far
#: above the rounding error of any float evaluation of f (a few ulps of its terms), far below
#: a cell. It selects which faces are asked; it never decides one.
FACE_WINDOW = 2.0 ** -30
#: the kinds of faces counted: a layer of Fo, a layer of Fu, the sink's layer at a region face,
#: and a layer of cells that contains removed (obstacle) cells
KINDS = ("fo_layer", "fu_layer", "sink", "obstacle")
#: per kind: claims asked; decided by exact evaluation; sent to the decider; decided there;
#: undecided in the end; and how many changed the abstraction (a layer dropped or added)
COUNTS = ("faces", "exact", "z3", "z3_decided", "undecided", "changed")


class FaceClaim(NamedTuple):
    """``∀ s ∈ cl(cell): f_dim(s, u_input) ≤ bound`` (side "hi"; ``<`` when strict) or
    ``≥ bound`` (side "lo"; ``>`` when strict) — the question a decider answers."""

    cell: int
    input: int
    dim: int
    side: str
    bound: Fraction
    strict: bool


#: ``decider(claims) -> [True (proved) | False (refuted) | None (undecided)]``, in order
FaceDecider = Callable[[Sequence[FaceClaim]], list]


def _zero_counts() -> dict[str, dict[str, int]]:
    return {k: {c: 0 for c in COUNTS} for k in KINDS}


@dataclass
class FaceStats:
    """Counts per kind (:data:`KINDS` × :data:`COUNTS`) and the decider's CPU seconds
    (``summary.json`` under ``abstraction.faces``)."""

    counts: dict = field(default_factory=_zero_counts)
    decider_seconds: float = 0.0

    def as_dict(self) -> dict:
        """The counts as plain JSON data."""
        return {**{k: dict(v) for k, v in self.counts.items()},
                "decider_cpu_seconds": round(self.decider_seconds, 4)}


@dataclass
class FaceRecord:
    """Every proved face claim: cell, input, dim, relation (0 Fo, 1 Fu), side (0 lo, 1 hi), the
    line index k of its bound, and how it was decided (0 exact, 1 decider). The claim is
    :meth:`claims` (bound = line(k) − the noise bound of the table in the module docstring),
    line k of the grid whose lines decided (:class:`FaceBatch`'s ``lines``: the cells' own
    grid, or a partition's finest grid, :meth:`~.refine.LevelCache.fine_record`)."""

    parts: list = field(default_factory=list)

    def add(self, cells, k, dim, rel, side, lines, method) -> None:
        """Append proved claims (arrays of one group)."""
        m = len(cells)
        if m:
            self.parts.append(np.stack([np.asarray(cells, np.int64), np.full(m, k),
                                        np.full(m, dim), np.full(m, rel), np.full(m, side),
                                        np.asarray(lines, np.int64),
                                        np.asarray(method, np.int64)], axis=1))

    def table(self) -> np.ndarray:
        """``int64[M, 7]``: cell, input, dim, relation, side, line, method (sorted)."""
        if not self.parts:
            return np.zeros((0, 7), dtype=np.int64)
        t = np.concatenate(self.parts)
        return t[np.lexsort(t.T[::-1])]

    def claims(self, grid: Grid, noise, noise_under) -> list[tuple[FaceClaim, str]]:
        """Every proved claim with how it was decided ("exact" or "decider"); ``grid`` is the
        grid of the recorded line indices."""
        out = []
        for cell, k, d, rel, side, line, method in self.table().tolist():
            out.append((claim_of(grid, noise, noise_under, cell, k, d, rel, side, line),
                        "exact" if method == 0 else "decider"))
        return out


def claim_of(grid: Grid, noise, noise_under, cell: int, k: int, d: int, rel: int, side: int,
             line: int) -> FaceClaim:
    """The :class:`FaceClaim` of one face (the module docstring's table)."""
    c = _noise_term(noise, noise_under, rel, side, d)
    return FaceClaim(cell, k, d, "hi" if side else "lo", grid.line(d, line) - c, bool(rel))


def _noise_term(noise, noise_under, rel: int, side: int, d: int) -> Fraction:
    """Fo: d̄_hi (side hi) or d̄_lo (side lo); Fu: d̲_lo (side hi) or d̲_hi (side lo)."""
    if rel == 0:
        return noise[1][d] if side else noise[0][d]
    return noise_under[0][d] if side else noise_under[1][d]


class FaceBatch:
    """The face decisions of one batch of cells (a slab of the grid, or a list of cells) for
    one input k: ``shape`` the batch's array shape, ``cells_of(idx)`` the cell ids of flat
    element indices, ``valid`` (broadcastable) the elements that are states, ``extremes`` from
    :func:`~.phi.phi_vars` (or ``None``: nothing is a point). An entry of ``extremes`` may
    also be a callable ``cells -> (known, QInterval)`` giving the extreme of f_d over those
    cells directly (a reference that is not f's analysis, benchmarks/_hull.py); or
    ``extremes`` as a whole is a callable ``cells -> dict`` (the same dict for those cells
    only, arrays of their length): the analysis is then run on the candidates alone.

    ``grid`` is the grid of the source cells (their ids, their exact corners); ``lines`` the
    grid whose lines decide the faces (default ``grid``). They differ on a partition (issue
    21): a source of level l has successors on the finest grid's lines, and a claim is about
    f over the level-l cell against the exact rational value of a fine line — the same claim,
    decided the same way, whatever grid the line belongs to (:class:`FaceClaim` carries the
    bound, not a line index)."""

    def __init__(self, grid: Grid, fs: Sequence[E.Expr], names: Sequence[str], k: int,
                 shape: tuple, cells_of: Callable[[np.ndarray], np.ndarray], valid,
                 extremes: dict | Callable[[np.ndarray], dict] | None, noise, noise_under,
                 decider: FaceDecider | None, stats: FaceStats, record: FaceRecord | None,
                 removed_boxes=None, lines: Grid | None = None):
        self.grid, self.fs, self.names, self.k, self.shape = grid, fs, names, k, shape
        self.lines = grid if lines is None else lines
        self.cells_of, self.valid, self.extremes = cells_of, valid, extremes or {}
        self.noise, self.noise_under, self.decider = noise, noise_under, decider
        self.stats, self.record, self.boxes = stats, record, removed_boxes

    def _flat(self, a, idx):
        return np.broadcast_to(a, self.shape).reshape(-1)[idx]

    def extreme(self, d: int, side: str, idx: np.ndarray, cells: np.ndarray
                ) -> tuple[np.ndarray, QInterval | None]:
        """Which of the elements ``idx`` have a point face box on ``side`` of f_d, and the exact
        value (enclosure) of f_d at that corner for those."""
        pick = self._flat
        if callable(self.extremes):     # the analysis of these cells alone
            ext, idx = self.extremes(cells), np.arange(len(cells))
            pick = lambda a, i: np.broadcast_to(a, (len(cells),))[i]    # noqa: E731
        else:
            ext = self.extremes
        info = ext.get((d, side))
        if info is None:
            return np.zeros(len(idx), dtype=bool), None
        if callable(info):          # given directly: (known, enclosure) for these cells
            return info(cells)
        point, at_hi = info
        known = np.asarray(pick(point, idx), dtype=bool)
        if not known.any():
            return known, None
        mi = self.grid.unflat(cells[known])
        env = {}
        for j, x in enumerate(self.names):
            h = np.asarray(pick(at_hi[j], idx[known]), dtype=np.int64)
            A, B, D = self.grid.line_parts(j)
            env[x] = QInterval(QArray(A + (mi[:, j] + h).astype(object) * B, D))
        return known, E.evaluate(self.fs[d], env, ExactOps)

    def decide(self, d: int, side: str, groups: list) -> list:
        """Decide the candidate faces of output d on one side. ``groups``: per relation
        ``(rel, line, layer, mask, ranges)`` — broadcastable arrays of the deciding line index
        and the layer's cell index, the candidate mask, and that relation's clamped index
        ranges per dimension (for the kind). Returns per group the flat element indices whose
        claim was proved (the caller moves their range by one)."""
        grid = self.lines
        masks = [np.broadcast_to(g[3], self.shape) & np.broadcast_to(self.valid, self.shape)
                 for g in groups]
        union = np.flatnonzero(np.logical_or.reduce([m.reshape(-1) for m in masks]))
        if len(union) == 0:
            return [np.zeros(0, dtype=np.int64) for _ in groups]
        cells = self.cells_of(union)
        known, value = self.extreme(d, side, union, cells)
        s = 1 if side == "hi" else 0
        out = []
        for (rel, line, layer, _, ranges), m in zip(groups, masks):
            sel = np.flatnonzero(m.reshape(-1)[union])       # positions in union
            idx = union[sel]
            lines = np.asarray(self._flat(line, idx), dtype=np.int64)
            c = _noise_term(self.noise, self.noise_under, rel, s, d)
            A, B, D = grid.line_parts(d)
            target = QArray((A + lines.astype(object) * B) * c.denominator - c.numerator * D,
                            D * c.denominator)
            res = np.zeros(len(idx), dtype=np.int8)          # 1 proved, -1 refuted, 0 open
            kn = known[sel]
            if value is not None and kn.any():
                pos = np.cumsum(known) - 1                   # index into value's arrays
                at = pos[sel[kn]]
                lo = QArray(_take(value.lo.n, at), _take(value.lo.d, at))
                hi = QArray(_take(value.hi.n, at), _take(value.hi.d, at))
                t = QArray(_take(target.n, np.flatnonzero(kn)), target.d)
                bad = np.asarray(_take(value.bad, at), dtype=bool)
                yes, no = _compare(lo, hi, t, side, bool(rel))
                r = np.where(yes, 1, np.where(no, -1, 0)).astype(np.int8)
                r[bad] = 0
                res[kn] = r
            exact_done = res != 0
            z3 = np.flatnonzero(res == 0)
            sent = np.zeros(len(idx), dtype=bool)
            if self.decider is not None and len(z3):
                claims = [FaceClaim(int(cells[sel[i]]), self.k, d, side,
                                    Fraction(int(target.n[i]), target.d), bool(rel))
                          for i in z3]
                t0 = time.process_time()
                answers = self.decider(claims)
                self.stats.decider_seconds += time.process_time() - t0
                for i, a in zip(z3, answers):
                    res[i] = 1 if a is True else -1 if a is False else 0
                sent[z3] = True
            proved = res == 1
            kinds = self._kinds(d, rel, np.asarray(self._flat(layer, idx), np.int64), idx,
                                ranges)
            for kind in KINDS:
                w = kinds == kind
                if not w.any():
                    continue
                cnt = self.stats.counts[kind]
                cnt["faces"] += int(w.sum())
                cnt["exact"] += int((w & exact_done).sum())
                cnt["z3"] += int((w & sent).sum())
                cnt["z3_decided"] += int((w & sent & (res != 0)).sum())
                cnt["undecided"] += int((w & (res == 0)).sum())
                cnt["changed"] += int((w & proved).sum())
            if self.record is not None and proved.any():
                self.record.add(cells[sel[proved]], self.k, d, rel, s, lines[proved],
                                np.where(exact_done[proved], 0, 1))
            out.append(idx[proved])
        return out

    def _kinds(self, d: int, rel: int, layer: np.ndarray, idx: np.ndarray, ranges) -> np.ndarray:
        """The kind of each face: the sink's layer beyond a region face, a layer holding
        removed cells, or a plain Fo / Fu layer."""
        grid = self.lines
        n = grid.n[d]
        kinds = np.full(len(idx), "fu_layer" if rel else "fo_layer", dtype=object)
        region = (~np.bool_(grid.periodic[d])) & ((layer < 0) | (layer > n - 1))
        if self.boxes:
            lo = [np.asarray(self._flat(f, idx), np.int64) for f, _ in ranges]
            hi = [np.asarray(self._flat(l_, idx), np.int64) for _, l_ in ranges]
            lo[d] = hi[d] = np.mod(layer, n) if grid.periodic[d] else np.clip(layer, 0, n - 1)
            hit = np.asarray(meets_boxes(grid, lo, hi, self.boxes), dtype=bool)
            hit = np.broadcast_to(hit, (len(idx),))
            kinds[hit & ~region] = "obstacle"
        kinds[region] = "sink"
        return kinds


def _take(a, at):
    """Elements ``at`` of a QArray part (a scalar stays a scalar)."""
    if isinstance(a, np.ndarray) and a.ndim:
        return a[at]
    return a


def _compare(lo: QArray, hi: QArray, t: QArray, side: str, strict: bool):
    """(claim certainly true, claim certainly false) for an extreme enclosed by [lo, hi] against
    the bound t (the module docstring's claims)."""
    if side == "hi":       # sup ≤ t (strict: sup < t)
        yes = q_lt(hi, t) if strict else q_le(hi, t)
        no = q_le(t, lo) if strict else q_lt(t, lo)
    else:                  # inf ≥ t (strict: inf > t)
        yes = q_lt(t, lo) if strict else q_le(t, lo)
        no = q_le(hi, t) if strict else q_lt(hi, t)
    return yes, no
