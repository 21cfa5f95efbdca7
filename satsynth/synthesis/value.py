"""The method's second step (paper §4.5, SPEC §9): a sound lower bound on ``P(◇W̲)`` outside W̲.

On the interval MDP of :mod:`satsynth.abstraction.probability` the value
``V(x) = max_u min_{p ∈ P(x,u)} Σ_j p_j V(j)`` (``P(x,u)`` = the bounds ``p_lo ≤ p ≤ p_hi`` with
``Σ p = 1``; ``V = 1`` on W̲, ``0`` on φ, removed cells and L̄) is iterated from ``V₀ = 1_{W̲}``.

**Every iterate is a sound lower bound, in floating point.** The adversary's minimum over the
polytope is, by LP duality, ``max_λ g(λ)`` with
``g(λ) = λ + Σ_j p_lo,j (V_j − λ)⁺ − Σ_j p_hi,j (λ − V_j)⁺``; *any* λ gives a lower bound
(weak duality: ``Σ p_j V_j = λ + Σ p_j (V_j − λ) ≥ g(λ)`` for every feasible p, the true
kernel of every point of the cell included). λ is taken at the successor where the standard
ordering (successors by value, the low ones at their upper bounds) runs out of mass — which
makes ``g(λ)`` the exact minimum — and ``g`` is evaluated in floats minus a bound on its rounding
error (:func:`_error_bound`). So an ordering found from slightly stale values, or rounding,
can only make the bound lower, never unsound.

**The controller is certified by the update rule.** A cell's value and input change only when
the new value is strictly higher (the lowest-index maximiser then). With ``T_u`` the exact
operator of input u, every iterate then satisfies ``V ≤ T_σ V`` (by induction: an updated cell
has ``V_{k+1} = g ≤ T_σ V_k ≤ T_σ V_{k+1}``, the others keep both), and every cell with
``V > 0`` is in the attractor of W̲ under σ (a cell whose value M is largest among those that
are not would need, at its last raise, a successor that had value M earlier — and so on, a
chain that cannot end). With both, ``V(Q(s_t))`` stopped at W̲ is a bounded submartingale under
``C(s) = σ(Q(s))`` that tends to 0 off ``◇W̲``: ``P_s(◇W̲) ≥ V(Q(s))`` (docs/method.md §6).
Taking the maximiser of the last iteration regardless (SPEC §9's wording) could pick, on a tie,
an input that loops: the rule above is the SPEC's choice wherever the value rose last.

Per iteration one pass over the Fo edges of the cells outside W̲ ∪ L̄ whose successor is such a
cell (successors in W̲ and those of value 0 are summed once into two pseudo-successors). The
ordering is kept per pair and re-sorted only where values changed it (``method="sort"``), or
found per iteration by bucketing the values (``method="bucket"``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.probability import pair_edges
from ..errors import InternalError, SpecError
from ..model.noise import NoiseModel
from .controller import NO_INPUT

METHODS = ("sort", "bucket")
DEFAULT_TOLERANCE = 1e-6
DEFAULT_MAX_ITERATIONS = 10_000
_U = 2.0 ** -53
_BUCKETS = 32


def _down(x):
    return np.nextafter(x, -np.inf)


def _up(x):
    return np.nextafter(x, np.inf)


def check_options(tolerance: float, max_iterations: int, method: str = "sort") -> None:
    """Refuse a tolerance outside (0, 1), a cap below 1 or an unknown method (exit 2)."""
    if not isinstance(tolerance, (int, float)) or not 0 < tolerance < 1:
        raise SpecError("--tolerance", f"{tolerance!r} is not in (0, 1)",
                        f"give a residual bound such as {DEFAULT_TOLERANCE}")
    if isinstance(max_iterations, bool) or not isinstance(max_iterations, int) or max_iterations < 1:
        raise SpecError("--max-iterations", f"{max_iterations!r} is not a positive integer",
                        f"give a cap such as {DEFAULT_MAX_ITERATIONS}")
    if method not in METHODS:
        raise SpecError("--vi-method", f"unknown method {method!r}", f"use one of {METHODS}")


def check_bounds_available(a: Abstraction) -> None:
    """Refuse step two on a finite abstraction that gives no probability bounds (exit 2)."""
    if a.grid is None and a.probabilities is None:
        raise SpecError("--probability", "the finite abstraction gives no transition "
                        "probabilities", "add p_lo and p_hi to every [[transitions]] entry "
                        "(docs/spec-format.md), or drop --probability")


@dataclass
class ProbabilityResult:
    """What step two computed (SPEC §9): the lower bound ``v_lower`` per cell (1 on W̲), the
    step-two input per cell (``NO_INPUT`` on W̲ and where V = 0), and how it was iterated."""

    v_lower: np.ndarray
    table: np.ndarray
    tolerance: float
    max_iterations: int
    iterations: int
    residual: float
    noise: dict | None          # the density (NoiseModel.describe()); None: given bounds
    method: str = "sort"
    cpu_times: dict[str, float] = field(default_factory=dict)
    stats: dict = field(default_factory=dict)
    #: step two on the product (SPEC §9 with §11, :mod:`.product_value`): V per product
    #: state ``(|Q|, cells)`` (``v_lower`` is then the bound from the start) and the step-two
    #: input per product state (``NO_INPUT`` on W̲ and where V = 0); None on a Büchi run
    v_product: np.ndarray | None = None
    table_product: np.ndarray | None = None

    @property
    def converged(self) -> bool:
        """The last residual is below the tolerance (else the iteration cap stopped it; the
        bound is sound either way)."""
        return self.residual < self.tolerance

    def summary(self, w_under: np.ndarray, l_over: np.ndarray, valid: np.ndarray,
                cell_volume: float | np.ndarray) -> dict:
        """The ``probability`` entry of ``summary.json``: iteration figures and the bound's
        distribution outside W̲ (the band outside W̲ ∪ L̄, where it is computed).
        ``cell_volume``: one cell's volume on a grid, or every cell's (a refined run's
        partition cells, whose sizes differ)."""
        def volume(mask: np.ndarray) -> float:
            if np.ndim(cell_volume) == 0:
                return float(np.count_nonzero(mask) * cell_volume)
            return float(np.asarray(cell_volume, dtype=float)[mask].sum())

        out = ~w_under & valid
        band = out & ~l_over
        v = self.v_lower[band]
        qs = {f"q{int(q * 100):02d}": float(np.quantile(v, q)) if len(v) else None
              for q in (0.1, 0.25, 0.5, 0.75, 0.9)}
        positive = int(np.count_nonzero(self.v_lower[out] > 0))
        info = {
            "density": self.noise, "method": self.method, "tolerance": self.tolerance,
            "max_iterations": self.max_iterations, "iterations": self.iterations,
            "residual": self.residual, "converged": self.converged,
            "cells_outside_w_under": int(out.sum()), "band_cells": int(band.sum()),
            "quantiles_band": qs,
            "mean_band": float(v.mean()) if len(v) else None,
            "median_outside_w_under": float(np.median(self.v_lower[out])) if out.any() else None,
            "cells_v_positive": positive,
            "volume_v_ge_0.5": volume(out & (self.v_lower >= 0.5)),
            "volume_v_ge_0.9": volume(out & (self.v_lower >= 0.9)),
            "volume_v_positive": volume(out & (self.v_lower > 0)),
            "cpu_times": {k: round(t, 4) for k, t in self.cpu_times.items()},
            **self.stats,
        }
        med = qs["q50"]
        info["informative"] = med is not None and med >= 0.01
        return info

    def grid_array(self, grid) -> np.ndarray:
        """``v_lower`` shaped like the grid (axis d = dimension d), ready to draw."""
        return grid.to_grid(self.v_lower)


def _error_bound(m: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """A bound on the rounding error of ``g(λ)`` evaluated in floats for a pair with ``m``
    variable successors and ``mass = Σ p_hi`` over its successors and pseudo-successors: each
    term is at most its weight (values in [0, 1]); m + 4 roundings of at most ``u`` relative
    each (γ_{m+4}), doubled for safety."""
    return (m + 6) * (2 * _U) * (2.0 + mass)


class _Imdp:
    """The reduced interval MDP of the cells outside W̲ ∪ L̄: per pair its variable edges
    (successors of that kind, as compact indices), the two pseudo-successors (value 1: W̲;
    value 0: φ, removed cells, L̄) and the per-pair constants of the dual evaluation."""

    def __init__(self, R: int, row, succ, lo, hi, one_lo, zero_lo, zero_hi, n_edges):
        self.R = R
        self.row, self.succ, self.lo, self.hi = row, succ, lo, hi
        counts = np.bincount(row, minlength=R)
        self.start = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
        self.end = self.start + counts
        self.one_lo, self.zero_hi = one_lo, zero_hi
        sum_lo = np.bincount(row, weights=lo, minlength=R)
        sum_hi = np.bincount(row, weights=hi, minlength=R)
        self.err = _error_bound(counts, sum_hi + one_lo + zero_hi)
        # the ordering: mass left after the lower bounds, first filled by φ's share
        self.need = (1.0 - (sum_lo + one_lo + zero_lo)) - (zero_hi - zero_lo)
        self.delta = hi - lo
        self.same = np.zeros(len(row), dtype=bool)
        self.same[1:] = row[1:] == row[:-1]
        self.n_edges = n_edges
        self.crit = np.full(R, -1, dtype=np.int64)
        self.fresh = True
        self.resorted = 0

    def _critical_from_order(self):
        """Per pair the edge (in the current order) where the cumulative Δ reaches ``need``:
        −1 → λ = 0 (φ's share suffices), −2 → λ = 1 (only W̲'s share is left)."""
        cum = np.concatenate([[0.0], np.cumsum(self.delta)])
        j = np.searchsorted(cum[1:], cum[self.start] + self.need, side="left")
        self.crit = np.where(self.need <= 0, -1, np.where(j < self.end, j, -2))

    def lam_sort(self, ve: np.ndarray) -> np.ndarray:
        """λ from the kept ordering, re-sorting the pairs whose order the new values broke."""
        bad = np.flatnonzero(self.same[1:] & (ve[1:] < ve[:-1]))
        if len(bad) or self.fresh:
            self.fresh = False
            if len(bad):
                mask = np.zeros(self.R, dtype=bool)
                mask[self.row[bad + 1]] = True
                rows = np.flatnonzero(mask)
                idx = np.flatnonzero(mask[self.row])
                order = idx[np.lexsort((ve[idx], self.row[idx]))]
                for arr in (self.succ, self.lo, self.hi, self.delta, ve):
                    arr[idx] = arr[order]
                self.resorted += len(rows)
            self._critical_from_order()
        return self._lam(ve, self.crit)

    def lam_bucket(self, ve: np.ndarray, v: np.ndarray) -> np.ndarray:
        """λ without a kept order: the Δ-mass of each pair per value bucket (cells ranked by
        value, :data:`_BUCKETS` buckets), the bucket where ``need`` is reached, and an exact
        ordering of that bucket's edges only."""
        R, B = self.R, _BUCKETS
        rank = np.empty(len(v), dtype=np.int64)
        rank[np.argsort(v, kind="stable")] = np.arange(len(v))
        cb = (rank * B // max(len(v), 1)).astype(np.int64)
        be = cb[self.succ]
        hist = np.bincount(self.row * B + be, weights=self.delta, minlength=R * B).reshape(R, B)
        cum = np.cumsum(hist, axis=1)
        reach = cum >= self.need[:, None]
        b = np.where(reach.any(axis=1), reach.argmax(axis=1), B)
        before = np.where(b > 0, cum[np.arange(R), np.maximum(b - 1, 0)], 0.0)
        before = np.where(b > 0, before, 0.0)
        cand = np.flatnonzero(be == b[self.row])
        crit = np.where(self.need <= 0, -1, -2).astype(np.int64)
        if len(cand):
            cr = self.row[cand]
            order = cand[np.lexsort((ve[cand], cr))]
            cr = self.row[order]
            c = np.concatenate([[0.0], np.cumsum(self.delta[order])])
            counts = np.bincount(cr, minlength=R)
            cstart = np.concatenate([[0], np.cumsum(counts)[:-1]])
            j = np.searchsorted(c[1:], c[cstart] + self.need - before, side="left")
            ok = (self.need > 0) & (b < B) & (j < cstart + counts)
            crit[ok] = order[j[ok]]
        return self._lam(ve, crit)

    def best(self, v: np.ndarray, method: str, n_inputs: int) -> tuple[np.ndarray, np.ndarray]:
        """One robust Bellman step (SPEC §9) from the values ``v`` of the compact cells: per
        source the best input's sound lower bound and its lowest-index maximiser."""
        ve = v[self.succ]
        lam = self.lam_sort(ve) if method == "sort" else self.lam_bucket(ve, v)
        w = self.values(ve, lam).reshape(-1, n_inputs)
        return w.max(axis=1), w.argmax(axis=1).astype(np.int32)

    @staticmethod
    def _lam(ve, crit):
        lam = np.where(crit == -1, 0.0, 1.0)
        k = crit >= 0
        lam[k] = ve[crit[k]]
        return lam

    def values(self, ve: np.ndarray, lam: np.ndarray) -> np.ndarray:
        """``g(λ) − error``, clipped at 0: a sound lower bound of each pair's minimum."""
        d = ve - lam[self.row]
        w = np.where(d > 0, self.lo, self.hi)
        s = np.bincount(self.row, weights=w * d, minlength=self.R)
        g = lam + s + self.one_lo * (1.0 - lam) - self.zero_hi * lam
        return np.maximum(g - self.err, 0.0)


def _sum_bounds(row, x, R):
    """Lower and upper bounds of the per-row sums of non-negative ``x``."""
    s = np.bincount(row, weights=x, minlength=R)
    c = np.bincount(row, minlength=R)
    e = s * (c + 1) * (2 * _U)
    return np.maximum(_down(s - e), 0.0), _up(s + e)


def assemble_imdp(R: int, chunks, out_lo: np.ndarray, out_hi: np.ndarray, pos: np.ndarray,
                  one: np.ndarray) -> _Imdp:
    """The reduced interval MDP of ``R`` pairs from their edges: a successor ``j`` with
    ``pos[j] ≥ 0`` is variable (its value is ``values[pos[j]]`` in the iteration), one with
    ``one[j]`` has value 1, any other value 0 (φ's mass, ``out_lo``/``out_hi``, too)."""
    rows, succs, los, his = [], [], [], []
    one_parts: list = [[], [], []]
    zero_parts: list = [[], [], []]
    n_edges = 0
    for row, cell, lo, hi in chunks:
        n_edges += len(row)
        p = pos[cell]
        var = p >= 0
        is_one = ~var & one[cell]
        zero = ~var & ~is_one
        rows.append(row[var])
        succs.append(p[var])
        los.append(lo[var])
        his.append(hi[var])
        for parts, m in ((one_parts, is_one), (zero_parts, zero)):
            parts[0].append(row[m])
            parts[1].append(lo[m])
            parts[2].append(hi[m])
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
    one_lo, _ = _sum_bounds(cat(one_parts[0], np.int64), cat(one_parts[1], float), R)
    z_row = np.concatenate([cat(zero_parts[0], np.int64), np.arange(R)])
    zero_lo, _ = _sum_bounds(z_row, np.concatenate([cat(zero_parts[1], float), out_lo]), R)
    _, zero_hi = _sum_bounds(z_row, np.concatenate([cat(zero_parts[2], float), out_hi]), R)
    zero_hi = np.minimum(zero_hi, 1.0)
    return _Imdp(R, cat(rows, np.int64), cat(succs, np.int64), cat(los, float),
                 cat(his, float), one_lo, zero_lo, zero_hi, n_edges)


def build_imdp(a: Abstraction, mid: np.ndarray, w_under: np.ndarray,
               noise: NoiseModel | None) -> tuple[_Imdp, np.ndarray]:
    """The reduced interval MDP of the cells ``mid`` (outside W̲ ∪ L̄), and those cells' ids."""
    U = a.n_inputs
    mid_ids = np.flatnonzero(mid)
    pos = np.full(a.n_cells, -1, dtype=np.int64)
    pos[mid_ids] = np.arange(len(mid_ids))
    pairs = (mid_ids[:, None] * U + np.arange(U)[None, :]).reshape(-1)
    chunks, out_lo, out_hi = pair_edges(a, pairs, noise)
    return assemble_imdp(len(pairs), chunks, out_lo, out_hi, pos, w_under), mid_ids


def reach_probability(a: Abstraction, w_under: np.ndarray, l_over: np.ndarray,
                      noise: NoiseModel | None, tolerance: float = DEFAULT_TOLERANCE,
                      max_iterations: int = DEFAULT_MAX_ITERATIONS, method: str = "sort",
                      progress: Callable[[int, float], None] | None = None) -> ProbabilityResult:
    """Step two (SPEC §9): the interval-MDP value iteration from ``1_{W̲}`` with its controller.

    ``noise`` is the system's density (a grid abstraction); a finite abstraction brings its own
    bounds (``a.probabilities``). Stops when the largest raise of an iteration is below
    ``tolerance`` or after ``max_iterations``; both are reported with the residual.
    """
    check_options(tolerance, max_iterations, method)
    c0 = time.process_time()
    mid = a.valid & ~w_under & ~l_over
    check_bounds_available(a)
    imdp, mid_ids = build_imdp(a, mid, w_under, noise)
    c1 = time.process_time()
    U = a.n_inputs
    n_mid = len(mid_ids)
    v = np.zeros(n_mid)
    sigma = np.full(n_mid, NO_INPUT, dtype=np.int32)
    residual, it = 0.0, 0
    for it in range(1, max_iterations + 1):
        best, arg = imdp.best(v, method, U)
        up = best > v
        residual = float((best[up] - v[up]).max()) if up.any() else 0.0
        v[up] = best[up]
        sigma[up] = arg[up]
        if progress is not None:
            progress(it, residual)
        if residual < tolerance:
            break
    c2 = time.process_time()
    if (v > 1).any() or (v < 0).any():
        raise InternalError("value iteration left [0, 1]")
    v_lower = np.zeros(a.n_cells)
    v_lower[w_under] = 1.0
    v_lower[mid_ids] = v
    table = np.full(a.n_cells, NO_INPUT, dtype=np.int32)
    pos = v > 0
    table[mid_ids[pos]] = sigma[pos]
    stats = {"band_pairs": int(imdp.R), "band_fo_successors": int(imdp.n_edges),
             "variable_edges": int(len(imdp.row)), "rows_resorted": int(imdp.resorted),
             "cpu_per_iteration": (c2 - c1) / max(it, 1)}
    return ProbabilityResult(v_lower, table, float(tolerance), int(max_iterations), it,
                             residual, None if noise is None or a.grid is None
                             else noise.describe(), method,
                             {"bounds": c1 - c0, "iterate": c2 - c1}, stats)
