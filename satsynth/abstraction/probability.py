"""Transition-probability bounds of the abstraction (SPEC §9, paper §4.5): the interval MDP.

For a pair ``(x̂, u)`` and a successor cell ``j`` of ``Fo(x̂, u)``, every point ``x`` of the closed
cell moves into ``j`` with probability ``P(f(x) + w ∈ j) = Π_d m_{j,d}(f_d(x))``, a product of
one-dimensional masses (the noise components are independent) with
``m_{j,d}(c) = P(w_d ∈ [a_{j,d} − c, b_{j,d} − c])``. Only ``f_d(x) ∈ [Φ_lo,d, Φ_hi,d]`` is known,
so per dimension

* the smallest mass is at an endpoint of Φ's range (``m`` is unimodal: the density is
  log-concave, :mod:`satsynth.model.noise`), ``min(m(Φ_lo), m(Φ_hi))``;
* the largest is at the mode clamped into the range: the mode is ``c* = a − s*`` with ``s*`` the
  lower end of the heaviest window of width η (:meth:`NoiseModel.best_window`); left of the range
  the mass decreases on it (largest at Φ_lo), right of it increases (largest at Φ_hi), and where
  ``c*`` may lie inside, the heaviest window's mass bounds it.

``p_lo(j) = Π_d min_d``, ``p_hi(j) = min(1, Π_d max_d)``, every operation rounded outward (down
for ``p_lo``, up for ``p_hi``). The mass leaving the working box (the sink φ, when Fo's sink flag
is set) is bounded the same way through the window ``[lo_d, hi_d]``: it lies in
``[1 − Π_d max_d, 1 − Π_d min_d]`` — at least as tight as SPEC §9's
``[1 − Σ_j p_hi(j), 1 − Σ_j p_lo(j)]`` on the cells it is intersected with in the iteration.
Removed cells are cells of the box like any other (their value is 0).

:class:`TransitionBounds` keeps, per pair and dimension, the 1-D mass bounds of each index of
Fo's box — ``Σ_d ext_d`` numbers per pair instead of ``Π_d ext_d`` — and expands them into
edge arrays only for the pairs asked (:meth:`TransitionBounds.edges`), chunk by chunk.
:class:`~.relation.ExplicitBounds` holds the bounds a finite abstraction gives directly.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..model.interval import fraction_bounds
from ..model.noise import NoiseModel
from .core import Abstraction
from .relation import BoxRelation, ExplicitBounds, ListRelation

_EDGE_CHUNK = 1 << 22


def _down(x):
    return np.nextafter(x, -np.inf)


def _up(x):
    return np.nextafter(x, np.inf)


def prod_down(factors: list[np.ndarray]) -> np.ndarray:
    """A lower bound of the product of non-negative factors (each product rounded, then moved
    one ulp down)."""
    out = np.asarray(factors[0], dtype=float)
    for f in factors[1:]:
        out = np.maximum(_down(out * f), 0.0)
    return out


def prod_up(factors: list[np.ndarray]) -> np.ndarray:
    """An upper bound of the product of non-negative factors, at most 1."""
    out = np.asarray(factors[0], dtype=float)
    for f in factors[1:]:
        out = _up(out * f)
    return np.minimum(out, 1.0)


@dataclass
class TransitionBounds:
    """Per pair of ``pairs`` and per dimension d: the 1-D mass bounds ``lo[d][r, k]``,
    ``hi[d][r, k]`` of the k-th index of Fo's box (``first[r, d] + k``, unwrapped on periodic
    dimensions; 0 beyond ``ext[r, d]``), and the bounds of the mass that leaves the working box
    (``out_lo``, ``out_hi``; 0 where Fo has no sink flag). SPEC §9."""

    grid: Grid
    pairs: np.ndarray          # int64[M]
    first: np.ndarray          # int64[M, n]
    ext: np.ndarray            # int64[M, n], 0 for an empty box
    lo: list[np.ndarray]       # per d: float64[M, E_d]
    hi: list[np.ndarray]
    out_lo: np.ndarray         # float64[M]
    out_hi: np.ndarray

    def sizes(self) -> np.ndarray:
        """Successor cells per pair (``Π_d ext_d``)."""
        return self.ext.prod(axis=1)

    def edges(self, rows: np.ndarray | None = None) -> Iterator[tuple[np.ndarray, np.ndarray,
                                                                      np.ndarray, np.ndarray]]:
        """Chunks ``(row, cell, p_lo, p_hi)``: per successor cell of the given rows (indices into
        ``pairs``; all by default) its flat id and probability bounds, dimension 0 fastest."""
        rows = np.arange(len(self.pairs)) if rows is None else np.asarray(rows, dtype=np.int64)
        sizes = self.sizes()[rows]
        ends = np.cumsum(sizes)
        start = 0
        while start < len(rows):
            base = int(ends[start - 1]) if start else 0
            stop = int(np.searchsorted(ends, base + _EDGE_CHUNK, side="right"))
            stop = max(stop, start + 1)
            yield self._expand(rows[start:stop], sizes[start:stop])
            start = stop

    def _expand(self, rows, sizes):
        total = int(sizes.sum())
        row_e = np.repeat(rows, sizes)
        local = np.arange(total, dtype=np.int64) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        cell = np.zeros(total, dtype=np.int64)
        los, his = [], []
        for d in range(self.grid.dim):
            ext = self.ext[row_e, d]
            k = local % ext
            local //= ext
            idx = self.first[row_e, d] + k
            if self.grid.periodic[d]:
                idx %= self.grid.n[d]
            cell += idx * int(self.grid.strides[d])
            width = self.lo[d].shape[1]
            los.append(self.lo[d].reshape(-1)[row_e * width + k])
            his.append(self.hi[d].reshape(-1)[row_e * width + k])
        return row_e, cell, prod_down(los), prod_up(his)


def window_bounds(noise: NoiseModel, d: int, a, b, c_lo, c_hi, best):
    """Per window with exact ends in the enclosures ``a = (a_lo, a_hi)``, ``b`` and shifts
    ``c ∈ [c_lo, c_hi]`` (arrays that broadcast): bounds of ``min_c`` and ``max_c`` of
    ``P(w_d ∈ [a − c, b − c])``. ``best = (s_lo, s_hi, top)`` from :meth:`best_window`."""
    a_lo, a_hi = a
    b_lo, b_hi = b

    def at(c):
        lo, _ = noise.mass(d, _up(a_hi - c), _down(b_lo - c), 0.0, 0.0)
        _, hi = noise.mass(d, 0.0, 0.0, _down(a_lo - c), _up(b_hi - c))
        return lo, hi

    lo1, hi1 = at(c_lo)
    lo2, hi2 = at(c_hi)
    s_lo, s_hi, top = best
    mode_lo, mode_hi = _down(a_lo - s_hi), _up(a_hi - s_lo)   # c* = a − s*
    mx = np.where(mode_hi < c_lo, hi1, np.where(mode_lo > c_hi, hi2, top))
    return np.minimum(lo1, lo2), np.minimum(mx, 1.0)


def transition_bounds(a: Abstraction, noise: NoiseModel, pairs: np.ndarray) -> TransitionBounds:
    """The bounds of SPEC §9 for the given pairs (``cell·|U| + u``) of a grid abstraction,
    vectorised over the pairs, one dimension at a time."""
    if a.grid is None or a.phi_lo is None or a.phi_hi is None:
        raise SpecError("abstraction", "has no grid or no Φ to bound probabilities with",
                        "compute the abstraction from a system (keep_phi=True)")
    fo = a.f_over
    if not isinstance(fo, BoxRelation):
        raise InternalError("transition_bounds: Fo of a grid abstraction is not a box relation")
    g = a.grid
    n = g.dim
    if noise.dim != n:
        raise SpecError("noise", f"{noise.dim}-dimensional for a {n}-dimensional grid",
                        "give one noise bound per dimension")
    pairs = np.asarray(pairs, dtype=np.int64)
    cells, inputs = pairs // a.n_inputs, pairs % a.n_inputs
    M = len(pairs)
    first = fo.lo[pairs].astype(np.int64)
    ext = np.maximum(fo.hi[pairs].astype(np.int64) - first + 1, 0)
    empty = (ext == 0).any(axis=1)
    ext[empty] = 0
    los, his = [], []
    d_lo = [float(v) for v in noise.box[0]]
    for d in range(n):
        c_lo = a.phi_lo[cells, inputs, d].astype(float)
        c_hi = a.phi_hi[cells, inputs, d].astype(float)
        E = max(int(ext[:, d].max()) if M else 0, 1)
        k = np.arange(E)
        f = first[:, d]
        if g.periodic[d]:   # the box's first index, in the unwrapped copy S1 lies in
            span = float(g.hi[d] - g.lo[d])
            line_f = g.line_bounds(d, f)[0]
            t = np.round((c_lo + d_lo[d] - line_f) / span).astype(np.int64)
            f = f + t * g.n[d]
        idx = f[:, None] + k[None, :]
        a_b = g.line_bounds(d, idx)
        b_b = g.line_bounds(d, idx + 1)
        eta = g.eta[d]
        w_lo, w_hi = fraction_bounds(eta)
        best = noise.best_window(d, (w_lo, w_hi))
        lo, hi = window_bounds(noise, d, a_b, b_b, c_lo[:, None], c_hi[:, None], best)
        valid = k[None, :] < ext[:, d][:, None]
        if g.periodic[d]:   # a box around the whole circle: the trivial bounds
            full = ext[:, d] >= g.n[d]
            lo[full], hi[full] = 0.0, 1.0
        los.append(np.where(valid, lo, 0.0))
        his.append(np.where(valid, hi, 0.0))
    out_lo, out_hi = region_bounds(g, noise, a.phi_lo[cells, inputs], a.phi_hi[cells, inputs],
                                   fo.sink[pairs])
    return TransitionBounds(g, pairs, first % np.array(g.n)[None, :], ext, los, his,
                            out_lo, out_hi)


def region_bounds(g: Grid, noise: NoiseModel, phi_lo: np.ndarray, phi_hi: np.ndarray,
                  sink: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pair (Φ ``(M, n)``) bounds of the mass leaving the working box (the module
    docstring), 0 where φ ∉ Fo (``sink``); through the window of the whole region per
    non-periodic dimension. A partition's cells share it (:mod:`.partition_probability`)."""
    in_lo, in_hi = [], []
    M = len(sink)
    for d in range(g.dim):
        if g.periodic[d]:
            in_lo.append(np.ones(M))
            in_hi.append(np.ones(M))
            continue
        c_lo, c_hi = phi_lo[:, d].astype(float), phi_hi[:, d].astype(float)
        r = (np.array(g.line_bounds(d, np.array([0]))),
             np.array(g.line_bounds(d, np.array([g.n[d]]))))
        best_r = noise.best_window(d, (float(_down(r[1][0][0] - r[0][1][0])),
                                       float(_up(r[1][1][0] - r[0][0][0]))))
        lo_r, hi_r = window_bounds(noise, d, (r[0][0], r[0][1]), (r[1][0], r[1][1]),
                                    c_lo, c_hi, best_r)
        in_lo.append(lo_r)
        in_hi.append(hi_r)
    out_lo = np.where(sink, np.maximum(_down(1.0 - prod_up(in_hi)), 0.0), 0.0)
    out_hi = np.where(sink, np.minimum(_up(1.0 - prod_down(in_lo)), 1.0), 0.0)
    return out_lo, out_hi


def explicit_edges(a: Abstraction, pairs: np.ndarray):
    """For a finite abstraction with :class:`ExplicitBounds`: ``(row, cell, p_lo, p_hi)`` of the
    given pairs' Fo edges, and the sink bounds per row."""
    b = a.probabilities
    fo = a.f_over
    if b is None or not isinstance(fo, ListRelation):
        raise SpecError("--probability", "the finite abstraction gives no transition "
                        "probabilities", "add p_lo and p_hi to every [[transitions]] entry "
                        "(docs/spec-format.md)")
    pairs = np.asarray(pairs, dtype=np.int64)
    sz = fo.sizes()[pairs]
    starts = fo.indptr[pairs]
    offs = np.repeat(starts - (np.cumsum(sz) - sz), sz) + np.arange(int(sz.sum()))
    rows = np.repeat(np.arange(len(pairs)), sz)
    return (rows, fo.indices[offs].astype(np.int64), b.p_lo[offs], b.p_hi[offs],
            b.out_lo[pairs], b.out_hi[pairs])


def pair_edges(a: Abstraction, pairs: np.ndarray, noise: NoiseModel | None):
    """The Fo edges of ``pairs`` with their probability bounds (SPEC §9): chunks
    ``(row, cell, p_lo, p_hi)`` (row: index into ``pairs``) and the per-row bounds of the
    mass that leaves the working box (``out_lo``, ``out_hi``)."""
    if a.grid is not None:
        if noise is None:
            raise SpecError("noise", "no noise density for a grid abstraction",
                            "give the system's noise model")
        tb = transition_bounds(a, noise, pairs)
        return tb.edges(), tb.out_lo, tb.out_hi
    row, cell, lo, hi, out_lo, out_hi = explicit_edges(a, pairs)
    return [(row, cell, lo, hi)], out_lo, out_hi
