"""UNSOUND ceilings for the benchmarks: Φ as the hull of f over sample points of each cell.

No sound Φ can be tighter than f's true image, and the hull of dense samples lies inside that
image, so an abstraction built on it bounds what any sound tightening could buy
(benchmarks/tighten_gain.py, benchmarks/phi_gap.py). It is **not** sound — a sampled hull
misses f's extremes between the points — and so it is not part of satsynth: never use it for
synthesis.

Two versions:

* :func:`hull_phi` — the hull of *float* samples (:func:`satsynth.verify.sample_range`), as
  before issue 11. Its bounds are floats: a corner extreme that lies exactly on a grid line is
  rounded to a neighbouring double, so this ceiling carries the very rounding that issue 11
  removes from the abstraction, and it was wrong in exactly the same places.
* :class:`ExactHull` — **tie-exact**: the sample points form a lattice of exact rationals per
  cell (``per_dim`` points per dimension, corners included), and the successors are decided on
  the hull's *exact* extremes: f evaluated in exact rationals at the lattice points
  (:mod:`satsynth.model.exact`; sin, cos, exp as enclosures 2^-119 wide). The float hull gives
  the index ranges away from the lines; at every face near a line (the abstraction's own
  candidates, SPEC §3) the exact hull value decides, through the same rule
  (:func:`satsynth.abstraction.core.pair_successors` with the hull as its ``extremes``). So a
  corner extreme lands exactly on its line, and the reference abstraction is the
  positive-volume / per-point rule applied to the exact sampled hull.
"""
from __future__ import annotations

from fractions import Fraction

import numpy as np

from satsynth.model import expr as E
from satsynth.model.exact import ExactOps, QArray, QInterval, q_le
from satsynth.model.system import System
from satsynth.verify.sampling import PhiFn, sample_range

#: a lattice point whose float value is this close (relative) to the float extreme may be the
#: exact extreme (float evaluation errs by a few ulps): those are evaluated exactly
_CLOSE = 2.0 ** -36


def hull_phi(system: System, per_dim: int = 9, random: int = 0, seed: int = 0) -> PhiFn:
    """A ``phi_override`` (``(k, ids, lo, hi) -> (Φ_lo, Φ_hi)``) whose boxes are the hull of f
    over a grid of ``per_dim`` points per dimension of each cell plus ``random`` seeded random
    points, in floats. UNSOUND (the module docstring), and not tie-exact."""
    def override(k: int, ids: np.ndarray, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        return sample_range(system, k, ids, per_dim=per_dim, random=random, seed=seed)
    return override


class ExactHull:
    """The tie-exact sampled hull (the module docstring): call it as a ``phi_override``; it
    returns ``(Φ_lo, Φ_hi, extremes)`` with the float hull and, per output and side, the exact
    hull extreme of the cells asked for."""

    def __init__(self, system: System, per_dim: int = 9):
        self.system, self.m = system, per_dim
        n = system.dim
        axes = np.arange(per_dim)
        self.lattice = np.stack(np.meshgrid(*[axes] * n, indexing="ij"), -1).reshape(-1, n)

    def _points_float(self, ids):
        g = self.system.grid
        lo, hi = g.cell_box(ids)
        t = self.lattice / (self.m - 1)
        return lo[:, None, :] + (hi - lo)[:, None, :] * t[None]

    def float_hull(self, k: int, ids: np.ndarray):
        """Float min/max of f over the lattice of each cell, and the values themselves."""
        with np.errstate(all="ignore"):
            v = self.system.f_float(k, self._points_float(ids))     # (M, P, n)
        return np.nanmin(v, axis=1), np.nanmax(v, axis=1), v

    def exact_extreme(self, k: int, cells: np.ndarray, d: int, side: str):
        """``(known, QInterval)``: the exact hull extreme of f_d over each cell's lattice —
        the lattice points whose float value is within :data:`_CLOSE` of the float extreme,
        evaluated exactly, and the extreme of those."""
        s, g = self.system, self.system.grid
        cells = np.asarray(cells, dtype=np.int64)
        _, _, v = self.float_hull(k, cells)
        vd = v[:, :, d]
        ext = np.nanmax(vd, axis=1) if side == "hi" else np.nanmin(vd, axis=1)
        close = np.abs(vd - ext[:, None]) <= _CLOSE * (1.0 + np.abs(ext[:, None]))
        which, pt = np.nonzero(close)
        mi = g.unflat(cells)[which]                                  # (Q, n) cell indices
        m1 = self.m - 1
        env = {}
        for j, x in enumerate(s.state_names):
            A, B, D = g.line_parts(j)
            num = ((A + mi[:, j].astype(object) * B) * m1
                   + self.lattice[pt, j].astype(object) * B)
            env[x] = QInterval(QArray(num, D * m1))
        val = E.evaluate(s.dynamics[k][d], env, ExactOps)
        M = len(cells)
        lo = val.lo.fractions(len(which))
        hi = val.hi.fractions(len(which))
        best_lo: list = [None] * M
        best_hi: list = [None] * M
        for w, a, b in zip(which.tolist(), lo, hi):
            if side == "hi":       # the max of the values lies in [max lo, max hi]
                best_lo[w] = a if best_lo[w] is None else max(best_lo[w], a)
                best_hi[w] = b if best_hi[w] is None else max(best_hi[w], b)
            else:
                best_lo[w] = a if best_lo[w] is None else min(best_lo[w], a)
                best_hi[w] = b if best_hi[w] is None else min(best_hi[w], b)
        known = np.array([x is not None for x in best_lo], dtype=bool)
        z = Fraction(0)
        qlo = _qarray([x if x is not None else z for x in best_lo])
        qhi = _qarray([x if x is not None else z for x in best_hi])
        if not np.all(q_le(qlo, qhi)):
            raise RuntimeError("inverted enclosure")
        return known, QInterval(qlo, qhi, ~known)

    def __call__(self, k: int, ids: np.ndarray, lo: np.ndarray, hi: np.ndarray):
        s_lo, s_hi, _ = self.float_hull(k, ids)
        # widened past the float error of the samples (so never inside the exact hull), and
        # still well inside the face window: every face near a line is asked of the exact hull
        s_lo = s_lo - _CLOSE * (1.0 + np.abs(s_lo))
        s_hi = s_hi + _CLOSE * (1.0 + np.abs(s_hi))
        extremes = {(d, side): (lambda cells, d=d, side=side: self.exact_extreme(k, cells, d,
                                                                                  side))
                    for d in range(self.system.dim) for side in ("lo", "hi")}
        return s_lo, s_hi, extremes


def _qarray(xs: list[Fraction]) -> QArray:
    return QArray(np.array([x.numerator for x in xs], dtype=object),
                  np.array([x.denominator for x in xs], dtype=object))
