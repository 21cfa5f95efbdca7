"""The finite abstraction (paper Sec. 5, Thm. 3; SPEC §3): Φ, S1, S2, Fo and Fu.

For every cell x̂ and input u, :func:`phi` encloses ``f(cl(x̂), u)`` by three sound methods and
keeps their intersection:

* ``natural`` — the natural interval extension of f over the cell;
* ``centred`` — the mean-value form ``f(c) + J(X)·(X − c)`` with an interval Jacobian;
* ``monotone`` — the mixed-monotone enclosure of Sec. 5.1 (Prop. 6): wherever an entry
  ``J_ij`` has a fixed sign over the cell, f_i is monotone in x_j and its extremes lie on a
  face, so that coordinate is fixed to the face before evaluating (natural and centred forms).

Then ``S1 = Φ ⊕ D̄`` (rounded outward), ``S2 = D̲ ⊖ (−Φ)`` (rounded inward) and the successor
index boxes with sink flags, vectorised over all cells of a chunk.
"""
from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import expr as E
from .errors import SpecError
from .grid import Grid
from .interval import Interval, IntervalOps, add_down, add_up, fraction_bounds, iv_add, iv_mul, iv_sub
from .relation import BoxRelation, ListRelation, Relation
from .system import System

METHODS = ("natural", "centred", "monotone")
_CHUNK = 1 << 17
_SLAB = 1 << 15       # elements per array of the Φ evaluation of a slab (stay in cache)
_SUBSET_FRACTION = 0.25  # the centred form on face boxes: on a subset below this fraction
_SLAB_MAX = 1 << 18   # cells per slab at most (the boxes and flags are full-size)
_CHECK_PAIRS = 1 << 14  # pairs per block of the Fu ⊆ Fo check
_WRITE_BYTES = 1 << 17  # bytes of an (N, U, n) float array written per round (see _write_rows)


@dataclass
class Abstraction:
    """A finite abstraction (X̂, U, Fo, Fu) with its target sets and the cell validity mask.

    ``valid`` marks the cells that are states (not removed by an obstacle); φ is implicit.
    ``grid`` is ``None`` for a finite abstraction given directly (then there is no geometry).
    """

    n_cells: int
    n_inputs: int
    valid: np.ndarray
    b_under: np.ndarray
    b_over: np.ndarray
    f_over: Relation
    f_under: Relation
    grid: Grid | None = None
    inputs: list | None = None
    cell_names: list[str] | None = None
    phi_lo: np.ndarray | None = None   # float[N, U, n] when computed from a system
    phi_hi: np.ndarray | None = None
    info: dict = field(default_factory=dict)

    def relation(self, which: str) -> Relation:
        return {"fo": self.f_over, "fu": self.f_under}[which]

    def stats(self) -> dict:
        return {
            "cells": int(self.valid.sum()),
            "grid_cells": int(self.n_cells),
            "inputs": int(self.n_inputs),
            "fo_successor_cells": int(self.f_over.n_edges()),
            "fu_successor_cells": int(self.f_under.n_edges()),
            "b_under": int(self.b_under.sum()),
            "b_over": int(self.b_over.sum()),
        }


# -- Φ ---------------------------------------------------------------------------------------
def _env(names, lo, hi):
    return {x: Interval(lo[j], hi[j]) for j, x in enumerate(names)}


def _evaluate(e: E.Expr, env, memo: dict):
    """:func:`satsynth.expr.evaluate` with :class:`IntervalOps` and a ``memo`` shared between
    all expressions evaluated over the same ``env``."""
    return E.evaluate(e, env, IntervalOps, memo)


def _is_zero(e: E.Expr) -> bool:
    return e.op == "const" and e.value == 0


def jacobian(fs, names):
    """The symbolic Jacobian ∂f_i/∂x_j (for the centred and mixed-monotone forms)."""
    return [[E.diff(f, x) for x in names] for f in fs]


def _phi_vars(fs, names, lo, hi, methods=METHODS, jac_exprs=None):
    """Φ of the boxes ``Π_j [lo[j], hi[j]]``: ``lo[j]``, ``hi[j]`` are arrays that broadcast to
    one common shape (a column per box, or one axis per grid dimension, so that a subexpression
    is evaluated once per value of the variables it depends on). Returns two lists of n arrays
    (each broadcastable to that shape): Φ_lo[i], Φ_hi[i], the intersection of the methods.

    Every array operation is elementwise, so each box gets exactly the floating-point operations
    it would get alone: sharing over broadcast axes, and between expressions through
    :func:`_evaluate`'s memo, changes no bit of the result.
    """
    n = len(names)
    out_lo: list = [-np.inf] * n
    out_hi: list = [np.inf] * n
    X = _env(names, lo, hi)
    mX: dict = {}
    need_jac = "centred" in methods or "monotone" in methods
    if need_jac and jac_exprs is None:
        jac_exprs = jacobian(fs, names)

    def mid(blo, bhi):
        return [np.clip(a + (b - a) / 2, a, b) for a, b in zip(blo, bhi)]

    class _Centre:
        """The point env at the box centre and the offsets X − c, shared by every output i."""

        def __init__(self, env, blo, bhi):
            self.env, self.cc = env, mid(blo, bhi)
            self.cenv = _env(names, self.cc, self.cc)
            self.memo: dict = {}
            self.dx: dict = {}

        def form(self, i, jrow):
            val = _evaluate(fs[i], self.cenv, self.memo)
            for j in range(n):
                if _is_zero(jac_exprs[i][j]):
                    continue
                dx = self.dx.get(j)
                if dx is None:
                    dx = self.dx[j] = iv_sub(self.env[names[j]], Interval(self.cc[j]))
                val = iv_add(val, iv_mul(jrow[j], dx))
            return val

    jac = None
    if need_jac:
        jac = [[_evaluate(jac_exprs[i][j], X, mX) for j in range(n)] for i in range(n)]
    cX = _Centre(X, lo, hi) if "centred" in methods else None
    used_vars = [E.variables(f) for f in fs]
    for i in range(n):
        if "natural" in methods:
            iv = _evaluate(fs[i], X, mX)
            out_lo[i] = np.fmax(out_lo[i], iv.lo)
            out_hi[i] = np.fmin(out_hi[i], iv.hi)
        if "centred" in methods:
            iv = cX.form(i, jac[i])
            out_lo[i] = np.fmax(out_lo[i], iv.lo)
            out_hi[i] = np.fmin(out_hi[i], iv.hi)
        if "monotone" in methods:
            inc = [jac[i][j].lo >= 0 for j in range(n)]
            dec = [jac[i][j].hi <= 0 for j in range(n)]
            # nowhere a fixed sign: the face boxes are the cell itself (nothing to gain)
            if not any(np.any(a | b) for a, b in zip(inc, dec)):
                continue
            # lower bound: fix increasing coordinates at lo, decreasing at hi (and vice versa)
            for side in ("lo", "hi"):
                if side == "lo":
                    a = [np.where(inc[j], lo[j], np.where(dec[j], hi[j], lo[j])) for j in range(n)]
                    b = [np.where(inc[j], lo[j], np.where(dec[j], hi[j], hi[j])) for j in range(n)]
                else:
                    a = [np.where(inc[j], hi[j], np.where(dec[j], lo[j], lo[j])) for j in range(n)]
                    b = [np.where(inc[j], hi[j], np.where(dec[j], lo[j], hi[j])) for j in range(n)]
                env = _env(names, a, b)
                memo: dict = {}
                cand = [_evaluate(fs[i], env, memo)]
                sub = None
                if "centred" in methods:
                    # Where every coordinate is fixed, the face box is a point: there the
                    # centred form is f(point) + Σ J·[0, 0], the natural value just computed
                    # (or unbounded where J is not finite) — it cannot tighten. Evaluate it
                    # only on the cells whose face box is not a point.
                    free = ~functools.reduce(np.logical_and, [p | q for p, q in zip(inc, dec)])
                    n_free = int(np.count_nonzero(free))
                    used = [j for j in range(n) if names[j] in used_vars[i]]
                    shape = np.broadcast_shapes(np.shape(free),
                                                *[np.shape(v[j]) for v in (a, b) for j in used])
                    total = int(np.prod(shape))
                    if n_free == 0:
                        pass
                    elif n_free > total * _SUBSET_FRACTION:
                        jr = [None if _is_zero(jac_exprs[i][j]) else
                              _evaluate(jac_exprs[i][j], env, memo) for j in range(n)]
                        cand.append(_Centre(env, a, b).form(i, jr))
                    else:
                        # (a variable f_i does not use is never read: any placeholder)
                        mask = np.broadcast_to(free, shape)
                        sa = [np.broadcast_to(a[j], shape)[mask] if j in used else
                              np.zeros(1) for j in range(n)]
                        sb = [np.broadcast_to(b[j], shape)[mask] if j in used else
                              np.zeros(1) for j in range(n)]
                        senv = _env(names, sa, sb)
                        smemo: dict = {}
                        jr = [None if _is_zero(jac_exprs[i][j]) else
                              _evaluate(jac_exprs[i][j], senv, smemo) for j in range(n)]
                        sub = (mask, _Centre(senv, sa, sb).form(i, jr))
                for iv in cand:
                    if side == "lo":
                        out_lo[i] = np.fmax(out_lo[i], iv.lo)
                    else:
                        out_hi[i] = np.fmin(out_hi[i], iv.hi)
                if sub is not None:   # the centred form on the cells with a free coordinate
                    mask, iv = sub
                    if side == "lo":
                        o = np.array(np.broadcast_to(out_lo[i], mask.shape))
                        o[mask] = np.fmax(o[mask], np.broadcast_to(iv.lo, o[mask].shape))
                        out_lo[i] = o
                    else:
                        o = np.array(np.broadcast_to(out_hi[i], mask.shape))
                        o[mask] = np.fmin(o[mask], np.broadcast_to(iv.hi, o[mask].shape))
                        out_hi[i] = o
    # (posinf/neginf given: by default nan_to_num turns ±inf into ±max float, which is unsound
    # for an unbounded f — e.g. 1/x on [5e-324, 0.5] — Φ_hi would be 1.8e308 < 1/5e-324)
    out_lo = [np.nan_to_num(np.asarray(v, dtype=float), nan=-np.inf, posinf=np.inf, neginf=-np.inf)
              for v in out_lo]
    out_hi = [np.nan_to_num(np.asarray(v, dtype=float), nan=np.inf, posinf=np.inf, neginf=-np.inf)
              for v in out_hi]
    return out_lo, out_hi


def phi(system: System, k: int, lo: np.ndarray, hi: np.ndarray,
        methods=METHODS) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of f(box, inputs[k]) for boxes ``[lo, hi]`` (arrays ``(M, n)``): (Φ_lo, Φ_hi).

    Every method is sound; the result is their intersection (the tightest sound box).
    """
    names = system.state_names
    n = len(names)
    M = lo.shape[0]
    p_lo, p_hi = _phi_vars(system.dynamics[k], names, [lo[:, j] for j in range(n)],
                           [hi[:, j] for j in range(n)], methods)
    out_lo = np.empty((M, n))
    out_hi = np.empty((M, n))
    for i in range(n):
        out_lo[:, i] = p_lo[i]
        out_hi[:, i] = p_hi[i]
    return out_lo, out_hi


# -- boxes -----------------------------------------------------------------------------------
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


def _reduced_boxes(grid: Grid, s_lo: list, s_hi: list):
    """:func:`successor_boxes` for S given per dimension as arrays that broadcast over a slab
    of the grid (each decided once per distinct value): first/last index per dimension, and
    the outside flag, still broadcastable."""
    firsts, lasts = [], []
    outside, empty = False, False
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


def _removed_boxes(system: System, grid: Grid, removed: np.ndarray):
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


def _meets_boxes(grid: Grid, lo: list, hi: list, boxes) -> np.ndarray | bool:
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


def _slab_vars(grid: Grid, r0: int, r1: int):
    """Float bounds of the cells of rows ``r0:r1`` of the last dimension, one array per
    dimension shaped to broadcast over the slab (axis ``dim-1-d`` for dimension d, so that the
    slab in C order is in cell-id order). The same bounds as :meth:`Grid.cell_box`."""
    n = grid.dim
    lo, hi = [], []
    for d in range(n):
        k = np.arange(r0, r1) if d == n - 1 else np.arange(grid.n[d])
        shape = [1] * n
        shape[n - 1 - d] = len(k)
        lo.append(grid._line_bounds(d, k)[0].reshape(shape))
        hi.append(grid._line_bounds(d, k + 1)[1].reshape(shape))
    return lo, hi


def _slab_rows(system: System, grid: Grid) -> int:
    """Rows of the last dimension per slab. An array of the Φ evaluation of output i depends
    only on the variables of f_i (the Jacobian, the centre and the face boxes have no others),
    so it has ``Π n_d`` elements per row over those d < last: as many rows as keep that near
    :data:`_SLAB`, and at most :data:`_SLAB_MAX` cells in all."""
    names = system.state_names
    row = grid.size // grid.n[-1]
    per_row = 1
    for fs in system.dynamics:
        for f in fs:
            used = E.variables(f)
            per_row = max(per_row, int(np.prod([grid.n[d] for d, x in enumerate(names[:-1])
                                                if x in used])))
    return max(1, min(_SLAB // per_row, _SLAB_MAX // row))


def _write_rows(writes, shape, row_bytes):
    """Write every broadcastable source into its strided 1-D destination (a column (k, d) of an
    (N, U, n) array, restricted to the slab) seen as ``shape``, a few rows at a time: all the
    columns of those rows are written while their cache lines are hot, instead of one pass
    over the whole slab per column."""
    views = []
    for dst, src in writes:
        view = dst.view()
        view.shape = shape    # raises instead of copying if the view cannot be reshaped
        src = np.asarray(src)
        src = src.reshape((1,) * (len(shape) - src.ndim) + src.shape)
        views.append((view, src, src.shape[0] != 1))
    step = max(1, _WRITE_BYTES // row_bytes)
    for r0 in range(0, shape[0], step):
        r1 = r0 + step
        for view, src, per_row in views:
            view[r0:r1] = src[r0:r1] if per_row else src


def _noise_bounds(box):
    lo = np.array([fraction_bounds(v) for v in box[0]])  # (n, 2): lower/upper float of each
    hi = np.array([fraction_bounds(v) for v in box[1]])
    return lo, hi


def abstract(system: System, methods=METHODS, progress: Callable[[int, int], None] | None = None,
             keep_phi: bool = True, phi_override=None) -> Abstraction:
    """Compute the abstraction of ``system`` on its grid (SPEC §3), vectorised in chunks.

    ``phi_override(k, ids, lo, hi) -> (Φ_lo, Φ_hi)`` replaces Φ (z3-tightened boxes).
    """
    t0 = time.perf_counter()
    grid = system.grid
    N, U, n = grid.size, len(system.inputs), grid.dim
    valid = system.valid_mask()
    removed = ~valid
    b_under, b_over = system.target_masks()
    d_lo, d_hi = _noise_bounds(system.noise)
    du_lo, du_hi = _noise_bounds(system.noise_under)
    if phi_override is not None:
        fo_lo = np.zeros((N, U, n), dtype=np.int32)
        fo_hi = np.full((N, U, n), -1, dtype=np.int32)
        fu_lo = np.zeros((N, U, n), dtype=np.int32)
        fu_hi = np.full((N, U, n), -1, dtype=np.int32)
        fo_sink = np.ones((N, U), dtype=bool)
        fu_sink = np.zeros((N, U), dtype=bool)
        phi_lo = np.full((N, U, n), np.nan) if keep_phi else None
        phi_hi = np.full((N, U, n), np.nan) if keep_phi else None
    else:   # the slabs write every cell (removed ones are reset below)
        fo_lo, fo_hi, fu_lo, fu_hi = (np.empty((N, U, n), dtype=np.int32) for _ in range(4))
        fo_sink, fu_sink = np.empty((N, U), dtype=bool), np.empty((N, U), dtype=bool)
        phi_lo = np.empty((N, U, n)) if keep_phi else None
        phi_hi = np.empty((N, U, n)) if keep_phi else None
    boxes = None
    ids_all = np.flatnonzero(valid)
    done, total = 0, len(ids_all) * U
    if phi_override is not None:   # per-cell boxes from elsewhere (z3-tightened)
        for start in range(0, len(ids_all), _CHUNK):
            ids = ids_all[start:start + _CHUNK]
            clo, chi = grid.cell_box(ids)
            for k in range(U):
                p_lo, p_hi = phi_override(k, ids, clo, chi)
                if keep_phi:
                    phi_lo[ids, k], phi_hi[ids, k] = p_lo, p_hi
                s1_lo = add_down(p_lo, d_lo[:, 0])
                s1_hi = add_up(p_hi, d_hi[:, 1])
                s2_lo = add_up(p_hi, du_lo[:, 1])
                s2_hi = add_down(p_lo, du_hi[:, 0])
                lo, hi, out = successor_boxes(grid, s1_lo, s1_hi)
                fo_lo[ids, k], fo_hi[ids, k], fo_sink[ids, k] = lo, hi, out
                lo, hi, out = successor_boxes(grid, s2_lo, s2_hi)
                fu_lo[ids, k], fu_hi[ids, k], fu_sink[ids, k] = lo, hi, out
                done += len(ids)
                if progress:
                    progress(done, total)
    else:
        # Slabs of whole rows of the last dimension (contiguous cell ids), every cell of the
        # slab at once with the variables on broadcast axes: a subexpression that depends on
        # few variables is evaluated once per value of those (sin x3 once per heading row).
        # Removed cells are computed too and reset below.
        names = system.state_names
        row = grid.size // grid.n[-1]
        rows = _slab_rows(system, grid)
        full = tuple(reversed(grid.n))
        boxes = _removed_boxes(system, grid, removed) if removed.any() else []
        jacs = [jacobian(system.dynamics[k], names) if ("centred" in methods or
                "monotone" in methods) else None for k in range(U)]
        for r0 in range(0, grid.n[-1], rows):
            r1 = min(grid.n[-1], r0 + rows)
            sl = slice(r0 * row, r1 * row)
            shape = (r1 - r0,) + full[1:]
            clo, chi = _slab_vars(grid, r0, r1)
            writes = []   # (destination seen as the slab's shape, broadcastable source)
            for k in range(U):
                p_lo, p_hi = _phi_vars(system.dynamics[k], names, clo, chi, methods, jacs[k])
                s1_lo = [add_down(p_lo[d], d_lo[d, 0]) for d in range(n)]
                s1_hi = [add_up(p_hi[d], d_hi[d, 1]) for d in range(n)]
                s2_lo = [add_up(p_hi[d], du_lo[d, 1]) for d in range(n)]
                s2_hi = [add_down(p_lo[d], du_hi[d, 0]) for d in range(n)]
                o_lo, o_hi, o_out = _reduced_boxes(grid, s1_lo, s1_hi)
                u_lo, u_hi, u_out = _reduced_boxes(grid, s2_lo, s2_hi)
                if boxes:   # S overlapping a removed cell with positive volume reaches φ
                    o_out = o_out | _meets_boxes(grid, o_lo, o_hi, boxes)
                    u_out = u_out | _meets_boxes(grid, u_lo, u_hi, boxes)
                for d in range(n):
                    if keep_phi:
                        writes += [(phi_lo[sl, k, d], p_lo[d]), (phi_hi[sl, k, d], p_hi[d])]
                    writes += [(fo_lo[sl, k, d], o_lo[d]), (fo_hi[sl, k, d], o_hi[d]),
                               (fu_lo[sl, k, d], u_lo[d]), (fu_hi[sl, k, d], u_hi[d])]
                writes += [(fo_sink[sl, k], o_out), (fu_sink[sl, k], u_out)]
            _write_rows(writes, shape, row * U * n * 8)
            done += int(valid[sl].sum()) * U
            if progress:
                progress(done, total)
        if removed.any():   # removed cells are φ: no successor box, Φ undefined
            fo_lo[removed], fo_hi[removed], fo_sink[removed] = 0, -1, True
            fu_lo[removed], fu_hi[removed], fu_sink[removed] = 0, -1, False
            if keep_phi:
                phi_lo[removed], phi_hi[removed] = np.nan, np.nan
    f_over = BoxRelation(grid, U, fo_lo.reshape(N * U, n), fo_hi.reshape(N * U, n),
                         fo_sink.reshape(-1))
    f_under = BoxRelation(grid, U, fu_lo.reshape(N * U, n), fu_hi.reshape(N * U, n),
                          fu_sink.reshape(-1))
    if removed.any() and boxes is None:  # S overlapping a removed cell reaches φ
        f_over.sink |= f_over.count_in(removed) > 0
        f_under.sink |= f_under.count_in(removed) > 0
    _check_fu_in_fo(f_over, f_under, valid)
    info = {"phi_methods": list(methods), "seconds": time.perf_counter() - t0,
            "eta_effective": [float(e) for e in grid.eta], "grid_n": list(grid.n)}
    return Abstraction(N, U, valid, b_under, b_over, f_over, f_under, grid=grid,
                       inputs=[[float(v) for v in u] for u in system.inputs],
                       phi_lo=phi_lo, phi_hi=phi_hi, info=info)


def _check_fu_in_fo(fo: BoxRelation, fu: BoxRelation, valid: np.ndarray):
    """Fu ⊆ Fo always (S2 ⊆ S1); a violation would be a soundness bug, so it is checked."""
    p = first_fu_outside_fo(fo, fu, valid)
    if p is not None:
        raise AssertionError(f"Fu ⊄ Fo at pair {p}: Fu box {fu.lo[p]}..{fu.hi[p]} sink "
                             f"{fu.sink[p]}, Fo box {fo.lo[p]}..{fo.hi[p]} sink {fo.sink[p]}")


def _first_box_pair_outside(fo: BoxRelation, fu: BoxRelation, pv: np.ndarray) -> int | None:
    """Box relations: compared per dimension (in int32, over blocks of pairs that stay in
    cache), without expanding a box."""
    n = fo.grid.n
    P = len(pv)
    for start in range(0, P, _CHECK_PAIRS):
        sl = slice(start, min(P, start + _CHECK_PAIRS))
        a_, b_, c_, e_ = fu.lo[sl], fu.hi[sl], fo.lo[sl], fo.hi[sl]
        fu_nonempty = (b_ >= a_).all(axis=1) & pv[sl]
        bad = np.zeros(len(fu_nonempty), dtype=bool)
        for d, k in enumerate(n):
            # box [a, b] within [c, e] modulo k (a, c in [0, k))
            a, b, c, e = a_[:, d], b_[:, d], c_[:, d], e_[:, d]
            off = (a - c) % k if fo.grid.periodic[d] else a - c
            # a periodic Fo box spanning the whole circle contains every Fu box, wrapped or not
            inside = (off >= 0) & (off + (b - a) <= e - c)
            if fo.grid.periodic[d]:
                inside |= e - c + 1 >= k
            bad |= ~inside
        bad &= fu_nonempty
        bad |= fu.sink[sl] & ~fo.sink[sl] & pv[sl]
        if bad.any():
            return start + int(np.flatnonzero(bad)[0])
    return None


def first_fu_outside_fo(fo, fu, valid: np.ndarray) -> int | None:
    """The first valid pair p with Fu(p) ⊄ Fo(p) (a successor cell, or φ, of Fu missing from
    Fo), or None. SPEC §3 guarantees Fu ⊆ Fo for grid abstractions; an abstraction read from
    a file must be checked, since the fixed points rely on it (fixpoints.py)."""
    pv = np.repeat(valid, fo.n_inputs)
    if isinstance(fo, BoxRelation) and isinstance(fu, BoxRelation):
        return _first_box_pair_outside(fo, fu, pv)
    bad = fu.sink & ~fo.sink
    fo_keys = np.sort(np.concatenate(list(fo.edge_keys()) or [np.zeros(0, np.int64)]))
    for keys in fu.edge_keys():       # cell·2³² + pair, for every edge of Fu
        pos = np.minimum(np.searchsorted(fo_keys, keys), max(len(fo_keys) - 1, 0))
        found = fo_keys[pos] == keys if len(fo_keys) else np.zeros(len(keys), dtype=bool)
        bad[keys[~found] & 0xFFFFFFFF] = True
    hit = np.flatnonzero(bad & pv)
    return int(hit[0]) if len(hit) else None


# -- finite abstractions given directly (SPEC §6.1) ----------------------------------------
def finite(cells: list[str], inputs: list[str], f_over: dict, f_under: dict,
           target_under: list[str], target_over: list[str] | None = None,
           removed: list[str] = ()) -> Abstraction:
    """An abstraction from explicit successor lists: ``f_over[(cell, input)] = [names]``,
    where the name ``"sink"`` (or ``"phi"``) stands for φ. Missing pairs mean the empty set
    for Fu and ``{φ}`` for Fo (a pair with no declared successor leaves the working region);
    an explicitly empty Fo is refused (the system always moves somewhere).
    """
    from .errors import SpecError

    index = {c: i for i, c in enumerate(cells)}
    if len(index) != len(cells):
        raise SpecError("abstraction.cells", "a cell name is listed twice", "name each cell once")
    for reserved in ("sink", "phi"):
        if reserved in index:
            raise SpecError("abstraction.cells", f"{reserved!r} is reserved for the sink φ",
                            "rename that cell")
    N, U = len(cells), len(inputs)

    def build(spec: dict, default_sink: bool, what: str) -> ListRelation:
        succ = [[] for _ in range(N * U)]
        sink = [default_sink] * (N * U)
        for (c, u), targets in spec.items():
            if c not in index:
                raise SpecError(f"abstraction.{what}", f"unknown cell {c!r}",
                                f"use one of {cells}")
            if u not in inputs:
                raise SpecError(f"abstraction.{what}", f"unknown input {u!r}",
                                f"use one of {inputs}")
            p = index[c] * U + inputs.index(u)
            if what == "f_over" and not targets:
                # S1 has positive volume: the system always goes somewhere (a cell or φ). An
                # empty Fo would make Cpre_Fo(∅) hold vacuously, so W̲ ⊄ W̄.
                raise SpecError("abstraction.f_over", f"Fo({c}, {u}) is empty",
                                "list its successor cells, or 'sink' if it leaves the region")
            sink[p] = False
            for t in targets:
                if t in ("sink", "phi"):
                    sink[p] = True
                elif t in index:
                    succ[p].append(index[t])
                else:
                    raise SpecError(f"abstraction.{what}", f"unknown successor {t!r} of {c!r}",
                                    f"use one of {cells} or 'sink'")
        return ListRelation.from_lists(N, U, succ, sink)

    fo = build(f_over, True, "f_over")
    fu = build(f_under, False, "f_under")
    p = first_fu_outside_fo(fo, fu, np.ones(N, dtype=bool))
    if p is not None:
        c, u = cells[p // U], inputs[p % U]
        raise SpecError("abstraction.f_under", f"Fu({c}, {u}) is not a subset of Fo({c}, {u})",
                        "Fu ⊆ Fo must hold: add the missing successors to f_over")

    def mask(names, what):
        m = np.zeros(N, dtype=bool)
        for c in names:
            if c not in index:
                raise SpecError(f"abstraction.{what}", f"unknown cell {c!r}", f"use one of {cells}")
            m[index[c]] = True
        return m

    valid = ~mask(removed, "removed")
    if not valid.all():   # a removed cell is φ (SPEC §2): flag it, as abstract() does
        fo.sink |= fo.count_in(~valid) > 0
        fu.sink |= fu.count_in(~valid) > 0
    bu = mask(target_under, "target") & valid
    bo = (mask(target_over, "target_over") if target_over is not None else bu.copy()) & valid
    if not (bu <= bo).all():
        raise SpecError("abstraction.target_over", "does not contain the target",
                        "B̲ ⊆ B̄ must hold")
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=None, inputs=list(inputs),
                       cell_names=list(cells), info={"kind": "finite"})
