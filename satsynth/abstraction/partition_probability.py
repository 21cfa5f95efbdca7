"""Transition-probability bounds on a dyadic partition (issue 21; SPEC §9 per partition cell):
the interval MDP of a refined run, as :class:`~.relation.ExplicitBounds` on its Fo lists.

The argument is :mod:`.probability`'s, cell by cell: a successor J of ``Fo(x̂, u)`` is a box
(an aligned cube of the finest grid), so every point of x̂ moves into J with probability
``Π_d m_{J,d}(f_d(x))``, ``m_{J,d}(c) = P(w_d ∈ [a_{J,d} − c, b_{J,d} − c])`` with J's own
lines ``a, b`` (exact, enclosed as floats) — whatever J's size — and ``f_d(x) ∈ Φ(x̂, u)``, the
Φ of x̂ on its own level's grid. Per dimension the smallest and largest masses over Φ's range
are :func:`~.probability.window_bounds`'s (the heaviest window of J's width); products are
rounded outward. On a periodic dimension J's copies one period apart are disjoint, so their
masses add: the copies nearest Φ and one period either side are summed — no other copy is met
while ``Φ ⊕ D`` is shorter than the period; where it is not, the trivial bounds ``[0, 1]``. The mass leaving the working box is bounded
through the region's window (:func:`~.probability.region_bounds`), as on a uniform grid.
Removed cells are successors like any other (value 0).
"""
from __future__ import annotations

import numpy as np

from ..errors import InternalError, SpecError
from ..model.interval import fraction_bounds
from ..model.noise import NoiseModel
from ..model.partition import Partition
from .core import Abstraction
from .probability import window_bounds, prod_down, prod_up, region_bounds
from .refine import LevelCache, level_system, partition_abstraction
from .relation import ExplicitBounds, ListRelation


#: Fo edges per batch of :func:`partition_bounds` (its per-edge temporaries, a dozen arrays
#: of 8 bytes an edge and dimension, stay small: Dubins refined holds 17 M edges)
_EDGES = 1 << 20


def partition_bounds(a: Abstraction, partition: Partition, noise: NoiseModel,
                     phi_lo: np.ndarray, phi_hi: np.ndarray) -> ExplicitBounds:
    """The bounds of every Fo edge of ``a`` (the abstraction on ``partition``; ``phi_lo``,
    ``phi_hi``: Φ per pair, ``(N·U, n)``), and per pair those of the sink — computed in
    batches of whole pairs of at most :data:`_EDGES` edges, written into the two per-edge
    arrays (the batching changes no value: each edge's bounds are its own)."""
    fo = a.f_over
    if not isinstance(fo, ListRelation):
        raise SpecError("--probability", "the refined abstraction's Fo is not a list",
                        "rerun with --refine")
    g = partition.grid()
    P = a.n_cells * a.n_inputs
    indptr = fo.indptr       # a ListRelation's own CSR
    sz = np.diff(indptr)
    p_lo, p_hi = np.empty(int(indptr[-1])), np.empty(int(indptr[-1]))
    best: dict = {}          # (dimension, width in fine cells) → the heaviest window
    cuts = np.searchsorted(indptr, np.arange(0, int(indptr[-1]), _EDGES), side="right") - 1
    cuts = np.unique(np.r_[0, cuts, P])
    for a0, a1 in zip(cuts[:-1].tolist(), cuts[1:].tolist()):
        e0, e1 = int(indptr[a0]), int(indptr[a1])
        rows = np.repeat(np.arange(a0, a1, dtype=np.int64), sz[a0:a1])
        p_lo[e0:e1], p_hi[e0:e1] = _edge_bounds(g, partition, noise, best,
                                                 fo.indices[e0:e1].astype(np.int64),
                                                 phi_lo[rows], phi_hi[rows])
    out_lo, out_hi = region_bounds(g, noise, phi_lo, phi_hi, fo.sink)
    return ExplicitBounds(p_lo, p_hi, out_lo, out_hi)


def _edge_bounds(g, partition: Partition, noise: NoiseModel, best: dict, succ: np.ndarray,
                 phi_lo: np.ndarray, phi_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(p_lo, p_hi)`` of edges into the partition cells ``succ`` from sources whose Φ is
    ``phi_lo``, ``phi_hi`` (one row per edge): the module docstring's product of per-dimension
    window bounds, rounded outward."""
    n = g.dim
    first, last = partition.fine_range(succ)
    lo_f, hi_f = [], []
    d_lo = [float(v) for v in noise.box[0]]
    d_hi = [float(v) for v in noise.box[1]]
    for d in range(n):
        c_lo, c_hi = phi_lo[:, d].astype(float), phi_hi[:, d].astype(float)
        width = last[:, d] - first[:, d] + 1
        lo_d = np.zeros(len(succ))
        hi_d = np.zeros(len(succ))
        span = float(g.hi[d] - g.lo[d])
        shifts = [0]
        t0 = np.zeros(len(succ), dtype=np.int64)
        if g.periodic[d]:
            if not d_hi[d] - d_lo[d] < span:
                raise SpecError("noise", "the noise box is not shorter than the period",
                                "give a noise box inside one period")
            t0 = np.round((c_lo + d_lo[d] - g.line_bounds(d, first[:, d])[0]) / span
                          ).astype(np.int64)
            shifts = [-1, 0, 1]
        for w in np.unique(width).tolist():
            sel = np.flatnonzero(width == w)
            if (d, w) not in best:
                best[d, w] = noise.best_window(d, fraction_bounds(g.eta[d] * int(w)))
            for s in shifts:
                off = (t0[sel] + s) * g.n[d]
                a_b = g.line_bounds(d, first[sel, d] + off)
                b_b = g.line_bounds(d, last[sel, d] + 1 + off)
                lo, hi = window_bounds(noise, d, a_b, b_b, c_lo[sel], c_hi[sel], best[d, w])
                if len(shifts) == 1:
                    lo_d[sel], hi_d[sel] = lo, hi
                else:        # the copies' masses add, rounded outward
                    lo_d[sel] = np.maximum(np.nextafter(lo_d[sel] + lo, -np.inf), 0.0)
                    hi_d[sel] = np.nextafter(hi_d[sel] + hi, np.inf)
        if g.periodic[d]:    # Φ ⊕ D as long as the period: copies beyond ±1 — trivial bounds
            wide = ~(c_hi - c_lo + (d_hi[d] - d_lo[d]) < span)
            lo_d[wide], hi_d[wide] = 0.0, 1.0
        lo_f.append(lo_d)
        hi_f.append(np.minimum(hi_d, 1.0))
    return prod_down(lo_f), prod_up(hi_f)


def partition_phi(system, partition: Partition, cache: LevelCache) -> tuple[np.ndarray, np.ndarray]:
    """Φ of every pair of the partition's cells, ``(N·U, n)`` each, from ``cache`` (a
    :class:`~.refine.LevelCache`: each cell's Φ on its own level's grid, computed once)."""
    N, U, n = partition.size, len(system.inputs), partition.base.dim
    lo, hi = np.empty((N, U, n)), np.empty((N, U, n))
    for lv in np.unique(partition.level):
        sel = np.flatnonzero(partition.level == lv)
        ids = level_system(system, partition, int(lv)).grid.flat(partition.index[sel])
        got = cache.get(partition, int(lv), ids)
        lo[sel], hi[sel] = got["phi_lo"], got["phi_hi"]
    return lo.reshape(N * U, n), hi.reshape(N * U, n)


def attach_bounds(a: Abstraction, partition: Partition, noise: NoiseModel) -> Abstraction:
    """``a.probabilities`` (:func:`partition_bounds`) from the Φ ``a`` kept (built with
    ``keep_phi``; its Fo a list): step two's interval MDP on the partition, SPEC §9 per cell.
    Returns ``a``."""
    if a.phi_lo is None or a.phi_hi is None:
        raise InternalError("attach_bounds: the partition abstraction kept no Φ (keep_phi)")
    n = partition.base.dim
    a.probabilities = partition_bounds(a, partition, noise, a.phi_lo.reshape(-1, n),
                                       a.phi_hi.reshape(-1, n))
    return a


def partition_imdp(system, partition: Partition,
                   cache: LevelCache | None = None) -> Abstraction:
    """The abstraction of ``system`` on ``partition`` rebuilt as lists, with step two's bounds
    (:func:`attach_bounds`): what ``check --storm``, ``export --what imdp`` and ``check``'s V
    rows read of a refined run (``cache`` as
    :func:`~satsynth.abstraction.refine.partition_abstraction`'s)."""
    a = partition_abstraction(system, partition, cache, lists=True, keep_phi=True)
    return attach_bounds(a, partition, system.noise_model)
