"""Φ(x̂, u): a sound box around the image ``f(cl(x̂), u)`` of a closed cell (paper Sec. 5; SPEC §3).

Three sound enclosures, intersected (each is sound, so is their meet):

* ``natural`` — the natural interval extension of f over the cell;
* ``centred`` — the mean-value form ``f(c) + J(X)·(X − c)`` with an interval Jacobian;
* ``monotone`` — the mixed-monotone enclosure of Sec. 5.1 (Prop. 6): wherever an entry
  ``J_ij`` has a fixed sign over the cell, f_i is monotone in x_j and its extremes lie on a
  face, so that coordinate is fixed to the face before evaluating (natural and centred forms).

Everything is vectorised: the bounds of a box are arrays that broadcast to one shape, so one
call encloses a whole slab of the grid (:func:`phi_vars`) or a list of boxes (:func:`phi`).
"""
from __future__ import annotations

import functools

import numpy as np

from ..model import expr as E
from ..model.grid import Grid
from ..model.interval import Interval, IntervalOps, iv_add, iv_mul, iv_sub
from ..model.system import System

METHODS = ("natural", "centred", "monotone")
_SUBSET_FRACTION = 0.25  # the centred form on face boxes: on a subset below this fraction


def _env(names, lo, hi):
    return {x: Interval(lo[j], hi[j]) for j, x in enumerate(names)}


def _evaluate(e: E.Expr, env, memo: dict):
    """:func:`satsynth.expr.evaluate` with :class:`IntervalOps` and a ``memo`` shared between
    all expressions evaluated over the same ``env``."""
    return E.evaluate(e, env, IntervalOps, memo)


def _is_zero(e: E.Expr) -> bool:
    return e.op == "const" and e.value == 0


def jacobian(fs, names):
    """The symbolic Jacobian ∂f_i/∂x_j (for the centred and mixed-monotone forms, Sec. 5.1)."""
    return [[E.diff(f, x) for x in names] for f in fs]


def phi_vars(fs, names, lo, hi, methods=METHODS, jac_exprs=None, extremes=None):
    """Φ of the boxes ``Π_j [lo[j], hi[j]]``: ``lo[j]``, ``hi[j]`` are arrays that broadcast to
    one common shape (a column per box, or one axis per grid dimension, so that a subexpression
    is evaluated once per value of the variables it depends on). Returns two lists of n arrays
    (each broadcastable to that shape): Φ_lo[i], Φ_hi[i], the intersection of the methods.

    ``extremes`` (a dict, filled when given and "monotone" is a method): where every coordinate
    of f_i has a fixed monotonicity over the box, the extreme of f_i over the box (and over
    every sub-box, the closed cell included) is taken at one corner — the face box is a point
    (paper Sec. 5.1). ``extremes[(i, side)] = (point, at_hi)``: ``point`` a broadcastable bool
    array (the face box of that side is a point), ``at_hi[j]`` whether coordinate j of that
    corner is the box's upper bound. The exact face decisions of SPEC §3 evaluate f_i there
    (:mod:`.faces`).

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
                if extremes is not None:
                    point = functools.reduce(np.logical_and, [p | q for p, q in zip(inc, dec)])
                    extremes[(i, side)] = (point, [inc[j] if side == "hi" else ~inc[j]
                                                   for j in range(n)])
                if "centred" in methods:
                    # Where every coordinate is fixed, the face box is a point: there the
                    # centred form is f(point) + Σ J·[0, 0], the natural value just computed
                    # (or unbounded where J is not finite) — it cannot tighten. Evaluate it
                    # only on the cells whose face box is not a point.
                    free = ~functools.reduce(np.logical_and, [p | q for p, q in zip(inc, dec)])
                    n_free = int(np.count_nonzero(free))
                    used = [j for j in range(n) if names[j] in used_vars[i]]
                    # The common shape includes the bounds found so far: a Jacobian entry that
                    # is zero but not the literal 0 (∂ sin(exp(x1))/∂x2) broadcasts them over
                    # axes of variables f_i does not use (issue 19 D1).
                    shape = np.broadcast_shapes(np.shape(free), np.shape(out_lo[i]),
                                                np.shape(out_hi[i]),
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
    p_lo, p_hi = phi_vars(system.dynamics[k], names, [lo[:, j] for j in range(n)],
                           [hi[:, j] for j in range(n)], methods)
    out_lo = np.empty((M, n))
    out_hi = np.empty((M, n))
    for i in range(n):
        out_lo[:, i] = p_lo[i]
        out_hi[:, i] = p_hi[i]
    return out_lo, out_hi


def sibling_blocks(grid: Grid, ids: np.ndarray, dims) -> tuple[np.ndarray, list, list] | None:
    """The cells of ``ids`` (ids of ``grid``) that form whole sibling blocks — the 2^r children
    of one parent cell, r the dimensions ``dims`` halves, as a partition's split makes them
    (issue 21) — as broadcastable variables: ``(pos, lo, hi)`` with ``pos`` their positions in
    ``ids``, block after block and each block in child-rank order (bit j of the rank: the
    child's offset along the j-th halved dimension), and per dimension the bounds of
    :meth:`~satsynth.model.grid.Grid.cell_box` shaped to broadcast over ``(B, 2, …, 2)`` (the
    j-th halved dimension on axis r − j, any other on none). None when no block is whole."""
    split = [d for d in range(grid.dim) if dims[d]]
    r, M = len(split), len(ids)
    if not r or M < (1 << r):
        return None
    idx = grid.unflat(ids)
    rank = np.zeros(M, dtype=np.int64)
    par = idx.copy()
    for j, d in enumerate(split):
        rank |= (idx[:, d] & 1) << j
        par[:, d] >>= 1
    key = grid.flat(par)                     # one key per parent (its indices lie in the grid)
    order = np.lexsort((rank, key))
    key, rank = key[order], rank[order]
    cut = np.flatnonzero(np.r_[True, key[1:] != key[:-1], True])
    size = np.diff(cut)
    in_rank = (rank == np.arange(M) - np.repeat(cut[:-1], size)).astype(np.int64)
    whole = np.repeat((size == 1 << r) & (np.add.reduceat(in_rank, cut[:-1]) == size), size)
    if not whole.any():
        return None
    pos = order[whole]
    first = idx[pos[::1 << r]]                                  # (B, n): each block's child 0
    B = len(first)
    lo, hi = [], []
    for d in range(grid.dim):
        shape = [B] + [1] * r
        k = first[:, d][:, None]
        if d in split:
            shape[r - split.index(d)] = 2
            k = k + np.arange(2)
        lo.append(grid.line_bounds(d, k)[0].reshape(shape))
        hi.append(grid.line_bounds(d, k + 1)[1].reshape(shape))
    return pos, lo, hi


def blocks_pay(system: System) -> bool:
    """Whether Φ by sibling blocks (:func:`cell_parts` with ``dims``) pays on ``system``: some
    function (sin, cos, exp, sqrt) of its dynamics has an argument of fewer variables than
    the state has, which the blocks evaluate once per value of those instead of once per
    cell (refined Dubins' round 1, sin x3 and cos x3: 0.85 → 0.53 s CPU for Φ of its 47,440
    new cells). On polynomials (Van der Pol) the blocks were slower than the list (the
    centred form's face-box subsets on broadcast shapes), so they are left out there: the
    bits are the same either way."""
    n = system.dim
    return any(node.op in E.FUNCTIONS and len(E.variables(node)) < n
               for fs in system.dynamics for f in fs for node in E.postorder(f))


def cell_parts(grid: Grid, ids: np.ndarray, dims=None) -> tuple[int, list]:
    """The cells ``ids`` of ``grid`` as the parts :func:`cells_phi` encloses: ``(M, parts)``,
    each part ``(pos, lo, hi, shape)`` — positions in ``ids``, per dimension the bounds of
    :meth:`~satsynth.model.grid.Grid.cell_box` broadcasting to ``shape``. With ``dims`` (a
    partition's halved dimensions) the cells that form whole sibling blocks
    (:func:`sibling_blocks`) are one part of shape ``(B, 2, …, 2)``; the rest (all of them
    without ``dims``) a list. Made once for every input's Φ."""
    M, n = len(ids), grid.dim
    blocks = sibling_blocks(grid, ids, dims) if dims is not None else None
    parts: list = []
    rest = np.arange(M)
    if blocks is not None:
        pos, lo, hi = blocks
        parts.append((pos, lo, hi, (len(lo[0]),) + (2,) * int(np.sum(dims))))
        keep = np.ones(M, dtype=bool)
        keep[pos] = False
        rest = np.flatnonzero(keep)
    if len(rest):
        clo, chi = grid.cell_box(ids[rest])
        parts.append((rest if blocks is not None else slice(None),     # (all: no scatter)
                      [clo[:, j] for j in range(n)], [chi[:, j] for j in range(n)],
                      (len(rest),)))
    return M, parts


def cells_phi(system: System, k: int, cells: tuple[int, list], methods=METHODS,
              jac_exprs=None) -> tuple[np.ndarray, np.ndarray, dict]:
    """Φ under input k of the cells given as :func:`cell_parts` (``cells``): ``(Φ_lo, Φ_hi)``
    as ``(M, n)`` arrays and :func:`phi_vars`' ``extremes`` with ``(M,)`` arrays, in the order
    of the ids. A part of sibling blocks has every variable on its own axis, so that a
    subexpression of few variables is evaluated once per value of those — bit for bit what
    the list alone gives (:func:`phi_vars`: every operation is elementwise)."""
    names, n = system.state_names, system.dim
    M, parts = cells
    p_lo, p_hi = np.empty((M, n)), np.empty((M, n))
    extremes: dict = {}
    for pos, lo, hi, shape in parts:
        ext: dict = {}
        a, b = phi_vars(system.dynamics[k], names, lo, hi, methods, jac_exprs, extremes=ext)
        for i in range(n):
            p_lo[pos, i] = np.broadcast_to(a[i], shape).reshape(-1)
            p_hi[pos, i] = np.broadcast_to(b[i], shape).reshape(-1)
        for key, (point, at_hi) in ext.items():   # a key a part lacks: no point face box there
            if key not in extremes:
                extremes[key] = (np.zeros(M, dtype=bool), [np.zeros(M, dtype=bool)
                                                           for _ in range(n)])
            all_point, all_at = extremes[key]
            all_point[pos] = np.broadcast_to(point, shape).reshape(-1)
            for j in range(n):
                all_at[j][pos] = np.broadcast_to(at_hi[j], shape).reshape(-1)
    return p_lo, p_hi, extremes
