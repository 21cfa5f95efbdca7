"""Ranks for a controller that comes without them (docs/checking.md, "Controllers without ranks"):
a single-player attractor on the controlled abstraction, written here and nowhere else.

The controller is fixed — only its allowed inputs A(x) remain, and the checker must assume it
may pick any of them — so there is no game to solve, only a least fixed point:
``Z_0 = B̲ ∩ W``, ``Z_k = Z_{k−1} ∪ {x ∈ W | ∀u ∈ A(x): Fu(x,u) ∩ Z_{k−1} ≠ ∅ ∨ (φ ∉ Fo(x,u) ⊆
Z_{k−1})}``, and ``r(x)`` is the first k with x ∈ Z_k. Cells that never enter get the rank
``R + 1`` (R the last level): exactly they then fail progress, each for an input that makes no
progress, which is what the checker reports. It is computed by a worklist over the reverse
edges of the used pairs: a pair's Fu "hit" flag and its count of Fo successors outside Z are
updated as the cells of each new level arrive.
"""
from __future__ import annotations

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import Relation


def _reverse(rel: Relation, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(indptr over cells, positions into ``pairs`` per cell, successor count per pair)."""
    src, dst = [], []
    for p, cells in rel.edges(pairs):
        src.append(np.searchsorted(pairs, np.asarray(p, dtype=np.int64)))
        dst.append(np.asarray(cells, dtype=np.int64))
    s = np.concatenate(src) if src else np.zeros(0, np.int64)
    c = np.concatenate(dst) if dst else np.zeros(0, np.int64)
    order = np.argsort(c, kind="stable")
    indptr = np.zeros(rel.n_cells + 1, dtype=np.int64)
    np.cumsum(np.bincount(c, minlength=rel.n_cells), out=indptr[1:])
    return indptr, s[order], np.bincount(s, minlength=len(pairs))


def _gather(indptr: np.ndarray, vals: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """The concatenated CSR rows of ``cells``."""
    starts, ends = indptr[cells], indptr[cells + 1]
    lens = ends - starts
    if lens.sum() == 0:
        return np.zeros(0, dtype=vals.dtype)
    offs = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
    return vals[offs]


def attractor_ranks(a: Abstraction, w: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """The ranks of the module docstring (int32 per cell; −1 outside W and where no input is
    allowed — a domain failure)."""
    N, U = a.n_cells, a.n_inputs
    w = np.asarray(w, dtype=bool) & np.asarray(a.valid, dtype=bool)
    A = np.asarray(allowed, dtype=bool) & w[:, None]
    rank = np.full(N, -1, dtype=np.int32)
    pairs = np.flatnonzero(A.reshape(-1)).astype(np.int64)
    cell_of = pairs // U
    fo_ptr, fo_pairs, fo_out = _reverse(a.f_over, pairs)
    fu_ptr, fu_pairs, _ = _reverse(a.f_under, pairs)
    fo_out = fo_out.astype(np.int64)
    fo_ok = ~a.f_over.sink[pairs]
    fu_hit = np.zeros(len(pairs), dtype=bool)
    waiting = np.bincount(cell_of, minlength=N)       # allowed pairs per cell not yet good
    good = np.zeros(len(pairs), dtype=bool)
    new = np.flatnonzero(w & np.asarray(a.b_under, dtype=bool) & A.any(axis=1))
    k = 0
    while len(new):
        rank[new] = k
        k += 1
        np.subtract.at(fo_out, _gather(fo_ptr, fo_pairs, new), 1)
        fu_hit[_gather(fu_ptr, fu_pairs, new)] = True
        now = ~good & (fu_hit | (fo_ok & (fo_out == 0)))
        good |= now
        np.subtract.at(waiting, cell_of[now], 1)
        cand = np.unique(cell_of[now])
        new = cand[(waiting[cand] == 0) & (rank[cand] < 0)]
    rank[w & A.any(axis=1) & (rank < 0)] = max(k, 1)
    return rank
