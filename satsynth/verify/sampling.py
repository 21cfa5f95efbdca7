"""Which boxes to check, their Φ, and sampled values of f (docs/z3-verification.md).

A *pair* is a (cell, input) box: one Φ(x̂, u) of the abstraction (SPEC §3). The proofs take
Φ from :func:`satsynth.abstraction.phi` exactly as the abstraction computes it
(:func:`phi_for`). Sampled values of f (:func:`sample_range`) are **not sound**: they are only an
estimate of the true range — the start of a tightening bisection, the slack hint that picks a
Taylor degree, the face a mutation check moves, and (benchmarks/_hull.py) an unsound ceiling.
"""
from __future__ import annotations

import warnings
from typing import Callable, Sequence

import numpy as np

from ..abstraction.phi import METHODS, phi
from ..model.system import System

#: ``phi_fn(k, ids, lo, hi) -> (Φ_lo, Φ_hi)`` for input k and cells ``ids`` with float boxes
#: ``lo, hi`` (arrays ``(M, n)``): the signature of the abstraction's ``phi_override``
PhiFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

#: f is evaluated on at most this many sample points at a time (cells × points per cell; times
#: n doubles each, 32 MB for n = 2): bounds the memory on a large grid
SAMPLE_CHUNK_POINTS = 2_000_000


def select_pairs(system: System, sample: int | None = None, seed: int = 0,
                 cells: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
    """(cell, input) pairs, an int array ``(P, 2)`` sorted by cell then input: every valid
    cell × input, a seeded sample of ``sample`` of them, or the given ``cells`` × every
    input."""
    U = len(system.inputs)
    if cells is not None:
        ids = np.asarray(cells, dtype=np.int64)
        pairs = np.stack([np.repeat(ids, U), np.tile(np.arange(U), len(ids))], axis=1)
    else:
        ids = np.flatnonzero(system.valid_mask())
        pairs = np.stack([np.repeat(ids, U), np.tile(np.arange(U), len(ids))], axis=1)
        if sample is not None and sample < len(pairs):
            rng = np.random.default_rng(seed)
            pick = np.sort(rng.choice(len(pairs), size=sample, replace=False))
            pairs = pairs[pick]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def sample_range(system: System, k: int, ids: Sequence[int] | np.ndarray, per_dim: int = 3,
                 random: int = 8, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Float min/max ``(s_lo, s_hi)``, arrays ``(len(ids), n)``, of f(·, u_k) over sample
    points of each cell: a grid of ``per_dim`` points per dimension (corners included) plus
    ``random`` seeded random points. **Not sound** (see the module docstring)."""
    ids = np.asarray(ids, dtype=np.int64)
    lo, hi = system.grid.cell_box(ids)
    n = system.dim
    g = np.linspace(0.0, 1.0, per_dim)
    mesh = np.stack(np.meshgrid(*([g] * n), indexing="ij"), axis=-1).reshape(-1, n)
    rng = np.random.default_rng(seed)
    t = np.concatenate([mesh, rng.random((random, n))]) if random else mesh
    s_lo = np.full((len(ids), n), np.inf)
    s_hi = np.full((len(ids), n), -np.inf)
    step = max(1, SAMPLE_CHUNK_POINTS // max(1, len(t)))
    for a in range(0, len(ids), step):
        L, H = lo[a:a + step, None, :], hi[a:a + step, None, :]
        pts = L + (H - L) * t[None, :, :]
        with np.errstate(all="ignore"), warnings.catch_warnings():
            # f undefined at every sample of a cell (NaN): no estimate there (the proofs
            # refute such a box: it is no business of the samples to warn about it)
            warnings.simplefilter("ignore", RuntimeWarning)
            v = system.f_float(k, pts)
            s_lo[a:a + step] = np.nanmin(v, axis=1)
            s_hi[a:a + step] = np.nanmax(v, axis=1)
    return s_lo, s_hi


def phi_for(system: System, pairs: np.ndarray, methods: Sequence[str] | None = None,
            phi_fn: PhiFn | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Φ ``(P_lo, P_hi)`` (float arrays ``(P, n)``) of the pairs: the abstraction's
    (:func:`satsynth.abstraction.phi` with ``methods``, default all — SPEC §3), or
    ``phi_fn``'s; computed per input in vectorised chunks."""
    n = system.dim
    P_lo = np.empty((len(pairs), n))
    P_hi = np.empty((len(pairs), n))
    for k in np.unique(pairs[:, 1]):
        sel = np.flatnonzero(pairs[:, 1] == k)
        ids = pairs[sel, 0]
        lo, hi = system.grid.cell_box(ids)
        if phi_fn is not None:
            a, b = phi_fn(int(k), ids, lo, hi)
        else:
            a, b = phi(system, int(k), lo, hi, methods or METHODS)
        P_lo[sel], P_hi[sel] = a, b
    return P_lo, P_hi


def samples_for(system: System, pairs: np.ndarray, per_dim: int = 3, random: int = 8,
                seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sample_range` ``(S_lo, S_hi)`` of the pairs (arrays ``(P, n)``), per input."""
    n = system.dim
    S_lo = np.empty((len(pairs), n))
    S_hi = np.empty((len(pairs), n))
    for k in np.unique(pairs[:, 1]):
        sel = np.flatnonzero(pairs[:, 1] == k)
        S_lo[sel], S_hi[sel] = sample_range(system, int(k), pairs[sel, 0], per_dim=per_dim,
                                            random=random, seed=seed)
    return S_lo, S_hi
