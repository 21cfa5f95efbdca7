"""The conditions of a certificate (SPEC §10) evaluated plainly with numpy: the cross-check of
the SAT verdicts of :mod:`.check_sat` (docs/checking.md, "Two evaluations").

For an abstraction (rebuilt from the spec), W̲ (a mask), the allowed inputs A (bool ``[N, U]``;
a synthesised controller allows one input per cell) and the ranks r:

* **domain** — every cell of W̲ is a state (not removed), has an allowed input and a rank ≥ 0;
* **closure** — for every x ∈ W̲ and allowed u: ``φ ∉ Fo(x, u)`` and ``Fo(x, u) ⊆ W̲``;
* **rank** — ``r(x) = 0`` iff ``x ∈ B̲``, for x ∈ W̲;
* **progress** — for x ∈ W̲ with ``r(x) = k > 0`` and every allowed u: ``Fu(x, u)`` meets
  ``{r < k}`` (an Apre step) or ``φ ∉ Fo(x, u) ⊆ {r < k}`` (a Cpre step).

Successor sets are read edge by edge from the relations (:meth:`Relation.edges`), a path that
shares nothing with the SAT circuits; per pair the lowest rank in Fu and the highest in Fo are
reduced from the edges. The failing cells of each condition, sorted, and a one-line reason for
any of them (:meth:`Evaluation.explain`) are the result.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import Relation
from ..errors import InternalError

#: the conditions of SPEC §10 checked on the abstraction, in the order they are reported
CONDITIONS = ("domain", "closure", "rank", "progress")
#: a successor that is the sink φ
SINK = -2
#: the rank of a successor that is not a ranked cell of W̲ (outside W̲, removed, unranked)
OUTSIDE = np.iinfo(np.int64).max


def pair_reduce(rel: Relation, pairs: np.ndarray, value: np.ndarray, op: str) -> np.ndarray:
    """Per pair of ``pairs`` (sorted, distinct), the minimum (``op="min"``) or maximum of
    ``value[cell]`` over its successor cells; :data:`OUTSIDE` (min) or −1 (max) for an empty
    successor set."""
    fill = OUTSIDE if op == "min" else -1
    out = np.full(len(pairs), fill, dtype=np.int64)
    if len(pairs) == 0:
        return out
    ufunc = np.minimum if op == "min" else np.maximum
    for p, cells in rel.edges(pairs):
        if len(p) == 0:
            continue
        v = value[cells]
        p = np.asarray(p, dtype=np.int64)
        starts = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
        red = ufunc.reduceat(v, starts)
        pos = np.searchsorted(pairs, p[starts])
        ufunc.at(out, pos, red)
    return out


@dataclass
class Evaluation:
    """The numpy verdicts: per condition the failing cells (sorted), and what is needed to
    explain one of them."""

    abstraction: Abstraction
    w: np.ndarray            # W̲ ∩ states
    allowed: np.ndarray      # bool [N, U], restricted to W̲ ∩ states
    rank: np.ndarray         # int64 [N]
    succ_rank: np.ndarray    # per cell the rank a successor has: r on ranked W̲, else OUTSIDE
    failing: dict[str, np.ndarray]

    def explain(self, condition: str, cell: int) -> tuple[int | None, int | None, str]:
        """``(input, breaking successor, reason)`` for a failing cell (successor a cell id,
        :data:`SINK` for φ, or None)."""
        a = self.abstraction
        U = a.n_inputs
        if condition == "domain":
            if not a.valid[cell]:
                return None, None, "the cell is not a state (removed by an obstacle)"
            if not self.allowed[cell].any():
                return None, None, "the controller allows no input there"
            return None, None, f"no rank (r = {int(self.rank[cell])})"
        if condition == "rank":
            r, inb = int(self.rank[cell]), bool(a.b_under[cell])
            return None, None, (f"r = {r} but the cell is in B̲ (r must be 0 exactly on B̲)"
                                if inb else f"r = 0 but the cell is not in B̲")
        k = int(self.rank[cell])
        for u in np.flatnonzero(self.allowed[cell]):
            p = int(cell) * U + int(u)
            fo_cells = np.asarray(a.f_over.members(p), dtype=np.int64)
            fo_sink = bool(a.f_over.sink[p])
            if condition == "closure":
                out = fo_cells[~self.w[fo_cells]]
                if fo_sink:
                    return int(u), SINK, "Fo(x, u) contains the sink φ"
                if len(out):
                    return int(u), int(out[0]), "Fo(x, u) leaves W̲"
                continue
            fu_cells = np.asarray(a.f_under.members(p), dtype=np.int64)
            fu_min = int(self.succ_rank[fu_cells].min()) if len(fu_cells) else OUTSIDE
            if fu_min < k:
                continue
            hi = fo_cells[self.succ_rank[fo_cells] >= k]
            if not fo_sink and not len(hi):
                continue
            lowest = "no cell" if fu_min == OUTSIDE else f"lowest rank {fu_min}"
            why = (f"Fu(x, u) has no cell of rank < {k} ({lowest} in Fu) and Fo(x, u) ⊄ "
                   f"{{r < {k}}}")
            return int(u), SINK if fo_sink else int(hi[0]), why
        raise InternalError(f"check: cell {cell} fails {condition} in numpy but no input "
                            "explains it")


def evaluate(a: Abstraction, w_under: np.ndarray, allowed: np.ndarray,
             rank: np.ndarray) -> Evaluation:
    """Every condition of SPEC §10 on the abstraction, by numpy (module docstring)."""
    N, U = a.n_cells, a.n_inputs
    valid = np.asarray(a.valid, dtype=bool)
    w_all = np.asarray(w_under, dtype=bool)
    rank = np.asarray(rank, dtype=np.int64)
    A_all = np.asarray(allowed, dtype=bool)
    if w_all.shape != (N,) or rank.shape != (N,) or A_all.shape != (N, U):
        raise InternalError(f"check: arrays of shapes {w_all.shape}, {rank.shape}, "
                            f"{A_all.shape} for {N} cells and {U} inputs")
    w = w_all & valid
    A = A_all & w[:, None]
    failing: dict[str, np.ndarray] = {}
    failing["domain"] = np.flatnonzero(w_all & (~valid | ~A_all.any(axis=1) | (rank < 0)))
    ranked = w & (rank >= 0)
    failing["rank"] = np.flatnonzero(w & ((rank == 0) != np.asarray(a.b_under, dtype=bool)))
    succ_rank = np.where(ranked, rank, OUTSIDE)
    pairs = np.flatnonzero(A.reshape(-1)).astype(np.int64)
    cells = pairs // U
    # closure: no sink, every Fo successor in W̲ (a successor outside W̲ counts 1, inside 0)
    outside = pair_reduce(a.f_over, pairs, (~w).astype(np.int64), "max") > 0
    bad = outside | a.f_over.sink[pairs]
    failing["closure"] = np.unique(cells[bad])
    # progress: min rank in Fu below k, or no sink and max rank in Fo below k
    k = rank[cells]
    need = k > 0
    pp, kk = pairs[need], k[need]
    fu_min = pair_reduce(a.f_under, pp, succ_rank, "min")
    fo_max = pair_reduce(a.f_over, pp, succ_rank, "max")
    ok = (fu_min < kk) | (~a.f_over.sink[pp] & (fo_max < kk))
    failing["progress"] = np.unique(cells[need][~ok])
    return Evaluation(a, w, A, rank, succ_rank, failing)
