"""The uniform grid: cell count, cell ids, cell bounds, point location, overlaps (SPEC §2).

Cell ids are flat integers with **dimension 0 varying fastest** (SCOTS's convention):
``id = i_0 + n_0·(i_1 + n_1·(i_2 + ...))``. Sets of cells are boolean masks over ids.

Grid lines are exact rationals ``lo_d + k·(hi_d - lo_d)/n_d``. Every question "which cells does
this real interval overlap with positive volume" is answered exactly: a float estimate, and an
exact rational check wherever the estimate is within rounding distance of a grid line.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

import numpy as np

from ..errors import SpecError
from .interval import fraction_bounds, iv_add, iv_mul, Interval

_EPS_REL = 1e-9
_ERR_REL = 16 * 2.0 ** -53


@functools.lru_cache(maxsize=64)
def _line_table(lo: Fraction, span: Fraction, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The doubles just below and just above (equal when exact) the grid lines
    ``lo + k·span/n`` for k in [-(4n+8), 4n+8] (index k + 4n + 8)."""
    big = 4 * n + 8
    # line(k) = (A + k·B) / D exactly; int / int is correctly rounded, the sign of
    # f·D - (A + k·B) says on which side of the line the double f lies (fraction_bounds)
    A, B, D = lo.numerator * span.denominator * n, span.numerator * lo.denominator, \
        lo.denominator * span.denominator * n
    b = np.empty((2 * big + 1, 2))
    for i, k in enumerate(range(-big, big + 1)):
        num = A + k * B
        f = num / D
        fn, fd = f.as_integer_ratio()
        c = fn * D - num * fd
        b[i] = (f, f) if c == 0 else (f, math.nextafter(f, math.inf)) if c < 0 else \
            (math.nextafter(f, -math.inf), f)
    b.setflags(write=False)
    return b[:, 0], b[:, 1]


@dataclass(frozen=True)
class Grid:
    """A uniform grid over the box ``[lo, hi]``; ``periodic[d]`` makes dimension d wrap."""

    lo: tuple[Fraction, ...]
    hi: tuple[Fraction, ...]
    n: tuple[int, ...]
    periodic: tuple[bool, ...]

    @staticmethod
    def from_eta(lo: Sequence[Fraction], hi: Sequence[Fraction], eta: Sequence[Fraction],
                 periodic: Sequence[bool]) -> "Grid":
        """``n_d = ceil((hi_d - lo_d)/η_d - 1e-9)`` cells; the effective size is never larger."""
        n = []
        for d, (a, b, e) in enumerate(zip(lo, hi, eta)):
            if e <= 0:
                raise SpecError(f"grid.eta[{d}]", f"η = {float(e)} is not positive",
                                "give a positive cell size")
            if b <= a:
                raise SpecError(f"region.hi[{d}]", f"hi = {float(b)} is not above lo = {float(a)}",
                                "give lo < hi in every dimension")
            n.append(max(1, math.ceil((b - a) / e - Fraction(1, 10 ** 9))))
        return Grid(tuple(lo), tuple(hi), tuple(n), tuple(bool(p) for p in periodic))

    # -- sizes and ids ---------------------------------------------------------------------
    @property
    def dim(self) -> int:
        return len(self.n)

    @property
    def size(self) -> int:
        return int(np.prod(self.n))

    @property
    def eta(self) -> tuple[Fraction, ...]:
        """The effective cell size per dimension (exact)."""
        return tuple((b - a) / k for a, b, k in zip(self.lo, self.hi, self.n))

    @property
    def strides(self) -> np.ndarray:
        return np.concatenate([[1], np.cumprod(self.n[:-1])]).astype(np.int64)

    @property
    def shape(self) -> tuple[int, ...]:
        """numpy shape of a mask reshaped to the grid (``order='F'``: dim 0 fastest)."""
        return tuple(self.n)

    @property
    def cell_volume(self) -> float:
        return float(np.prod([float(e) for e in self.eta]))

    def flat(self, idx: np.ndarray) -> np.ndarray:
        """Multi-indices ``(..., dim)`` → flat ids."""
        return np.asarray(idx, dtype=np.int64) @ self.strides

    def unflat(self, ids) -> np.ndarray:
        """Flat ids → multi-indices ``(..., dim)``."""
        ids = np.asarray(ids, dtype=np.int64)
        out = np.empty(ids.shape + (self.dim,), dtype=np.int64)
        rem = ids
        for d, k in enumerate(self.n):
            out[..., d] = rem % k
            rem = rem // k
        return out

    def to_grid(self, mask: np.ndarray) -> np.ndarray:
        return np.asarray(mask).reshape(self.shape, order="F")

    def from_grid(self, arr: np.ndarray) -> np.ndarray:
        return np.asarray(arr).reshape(-1, order="F")

    # -- geometry --------------------------------------------------------------------------
    def line(self, d: int, k) -> Fraction:
        """The exact k-th grid line of dimension d."""
        return self.lo[d] + Fraction(k) * (self.hi[d] - self.lo[d]) / self.n[d]

    def cell_box(self, ids) -> tuple[np.ndarray, np.ndarray]:
        """Float bounds enclosing the closures of the cells (lower rounded down, upper up)."""
        idx = self.unflat(ids)
        lo = np.empty(idx.shape, dtype=float)
        hi = np.empty(idx.shape, dtype=float)
        for d in range(self.dim):
            lo[..., d], hi[..., d] = self.line_bounds(d, idx[..., d])
            hi[..., d] = self.line_bounds(d, idx[..., d] + 1)[1]
        return lo, hi

    def line_bounds(self, d: int, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure of the grid lines lo + k·(hi-lo)/n as floats."""
        a = Interval(*fraction_bounds(self.lo[d]))
        step = Interval(*fraction_bounds((self.hi[d] - self.lo[d]) / self.n[d]))
        iv = iv_add(a, iv_mul(Interval(np.asarray(k, dtype=float)), step))
        return iv.lo, iv.hi

    def cell_center(self, ids) -> np.ndarray:
        lo, hi = self.cell_box(ids)
        return (lo + hi) / 2

    def box_volume(self) -> float:
        return float(np.prod([float(b - a) for a, b in zip(self.lo, self.hi)]))

    # -- exact floors ----------------------------------------------------------------------
    def _floor_ratio(self, a: np.ndarray, d: int, ceil: bool = False) -> np.ndarray:
        """floor (or ceil) of (a - lo_d)/η_d, exactly, for float arrays a (inf clamped).

        A float estimate t decides wherever it is farther from an integer k than both 1e-9
        relative and a bound on its own rounding error; the rest is decided exactly: t ≥ k iff
        a ≥ line(k), and since a is a double, a ≥ line(k) iff a ≥ the smallest double ≥ line(k)
        (a table of the exact grid lines, :func:`_line_table`).
        """
        a = np.asarray(a, dtype=float)
        lo, span, n = self.lo[d], self.hi[d] - self.lo[d], self.n[d]
        big = 4 * n + 8
        lo_f, q = float(lo), n / float(span)
        with np.errstate(invalid="ignore", over="ignore"):
            t = (a - lo_f) * q
        t = np.clip(np.nan_to_num(t, nan=0.0, posinf=big, neginf=-big), -big, big)
        r = np.ceil(t) if ceil else np.floor(t)
        k = np.round(t)
        at = np.abs(t)
        # |t - exact| <= (|a - lo|·q + |lo|·q)·4u(1 + O(u)): 16u·(|t| + |lo|·q + 1) covers it
        win = np.maximum(_EPS_REL * (1.0 + at), _ERR_REL * (at + abs(lo_f) * q + 1.0))
        near = np.abs(t - k) <= win
        near &= np.isfinite(a) & (at < big)
        if near.any():
            flat_r = r.reshape(-1)
            flat_a = a.reshape(-1)
            idx = np.flatnonzero(near.reshape(-1))
            kk = k.reshape(-1)[idx].astype(np.int64)
            wide = win.reshape(-1)[idx] >= 0.25     # cannot happen on a sane grid: be exact
            for i in idx[wide]:
                an, ad = float(flat_a[i]).as_integer_ratio()
                ln, ld = lo.numerator, lo.denominator
                sn, sd = span.numerator, span.denominator
                num = (an * ld - ln * ad) * n * sd
                den = ad * ld * sn
                flat_r[i] = -((-num) // den) if ceil else num // den
            idx, kk = idx[~wide], kk[~wide]
            l_lo, l_hi = _line_table(lo, span, n)
            av = flat_a[idx]
            if ceil:     # t ≤ k iff a ≤ line(k) iff a ≤ the largest double ≤ line(k)
                flat_r[idx] = np.where(av <= l_lo[kk + big], kk, kk + 1)
            else:        # t ≥ k iff a ≥ line(k) iff a ≥ the smallest double ≥ line(k)
                flat_r[idx] = np.where(av >= l_hi[kk + big], kk, kk - 1)
            r = flat_r.reshape(r.shape)
        return r.astype(np.int64)

    def index_range(self, a: np.ndarray, b: np.ndarray, d: int):
        """Unclamped, unwrapped index range of dimension d for the bounds ``a``, ``b``, exactly:
        ``first`` is the smallest i with line(i+1) > a, ``last`` the largest i with
        line(i) < b (int64 arrays; ``last < first`` when no cell qualifies). For a < b these are
        the cells overlapping (a, b) with positive length; for a >= b (SPEC §3's per-point Fu
        rule) at most one cell, the one with line(i) < b <= a < line(i+1)."""
        return self._floor_ratio(a, d), self._floor_ratio(b, d, ceil=True) - 1

    def clamp_range(self, first: np.ndarray, last: np.ndarray, d: int):
        """An :meth:`index_range` as successor indices: wrapped on a periodic dimension
        (``0 <= first < n``, ``last < first + n``; a range of n or more cells is the whole
        circle), clamped to ``[0, n-1]`` otherwise. Returns ``(first, last, outside)``:
        ``outside`` says the range reaches beyond the working box (never on a periodic
        dimension); the caller decides what an empty range means."""
        n = self.n[d]
        if self.periodic[d]:
            full = (last - first + 1) >= n
            shift = np.floor_divide(first, n) * n
            first, last = first - shift, last - shift
            first = np.where(full, 0, first)
            last = np.where(full, n - 1, last)
            outside = np.zeros(np.shape(first), dtype=bool)
        else:
            outside = (first < 0) | (last > n - 1)
            first = np.maximum(first, 0)
            last = np.minimum(last, n - 1)
        return first, last, outside

    def line_parts(self, d: int) -> tuple[int, int, int]:
        """Integers ``(A, B, D)`` with ``line(d, k) = (A + k·B) / D`` exactly, D > 0: the grid
        lines of dimension d for vectorised exact comparisons (SPEC §3, faces)."""
        lo, span, n = self.lo[d], self.hi[d] - self.lo[d], self.n[d]
        return (lo.numerator * span.denominator * n, span.numerator * lo.denominator,
                lo.denominator * span.denominator * n)

    def overlap(self, a: np.ndarray, b: np.ndarray, d: int):
        """Cells of dimension d overlapping ``(a, b)`` with positive length, as an index range.

        Returns ``(first, last, outside)``: indices unwrapped on periodic dimensions (the caller
        wraps), clamped to ``[0, n-1]`` otherwise, ``last < first`` when nothing overlaps;
        ``outside`` says the interval has positive length beyond the working box (never on a
        periodic dimension). ``a >= b`` means an empty interval.
        """
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        empty = ~(a < b)
        first, last = self.index_range(a, b, d)
        first, last, outside = self.clamp_range(first, last, d)
        outside &= ~empty
        first = np.where(empty, 0, first)
        last = np.where(empty, -1, last)
        return first, last, outside

    def overlap_exact(self, a: Fraction, b: Fraction, d: int) -> tuple[int, int, bool]:
        """:meth:`overlap` for one exact interval (obstacles, targets)."""
        n, span = self.n[d], self.hi[d] - self.lo[d]
        if a >= b:
            return 0, -1, False
        first = math.floor((a - self.lo[d]) * n / span)
        last = math.ceil((b - self.lo[d]) * n / span) - 1
        if self.periodic[d]:
            if last - first + 1 >= n:
                return 0, n - 1, False
            shift = (first // n) * n
            return first - shift, last - shift, False
        outside = first < 0 or last > n - 1
        return max(first, 0), min(last, n - 1), outside

    def inside_exact(self, a: Fraction, b: Fraction, d: int) -> tuple[int, int]:
        """Cells of dimension d whose closure lies inside [a, b] (for B̲)."""
        n, span = self.n[d], self.hi[d] - self.lo[d]
        first = math.ceil((a - self.lo[d]) * n / span)         # line(first) >= a
        last = math.floor((b - self.lo[d]) * n / span) - 1     # line(last+1) <= b
        return max(first, 0), min(last, n - 1)

    def meet_closed_exact(self, a: Fraction, b: Fraction, d: int) -> tuple[int, int]:
        """Cells of dimension d whose closure meets the closed interval [a, b] (for B̄)."""
        n, span = self.n[d], self.hi[d] - self.lo[d]
        first = math.ceil((a - self.lo[d]) * n / span) - 1     # line(first+1) >= a
        last = math.floor((b - self.lo[d]) * n / span)          # line(last) <= b
        return max(first, 0), min(last, n - 1)

    def box_mask(self, ranges: Sequence[tuple[int, int]]) -> np.ndarray:
        """Mask of the cells in an index box given per dimension as inclusive (first, last)."""
        g = np.zeros(self.shape, dtype=bool)
        sl = []
        for (f, l) in ranges:
            if l < f:
                return self.from_grid(g)
            sl.append(slice(f, l + 1))
        g[tuple(sl)] = True
        return self.from_grid(g)

    # -- locating points (the quantizer Q of Sec. 4.4) --------------------------------------
    def wrap(self, points: np.ndarray) -> np.ndarray:
        """Wrap periodic coordinates into [lo, hi)."""
        p = np.array(points, dtype=float, copy=True)
        for d in range(self.dim):
            if self.periodic[d]:
                lo, span = float(self.lo[d]), float(self.hi[d] - self.lo[d])
                x = p[..., d]
                with np.errstate(invalid="ignore"):   # ±inf, NaN (a stopped state) stay so
                    p[..., d] = np.where(np.isfinite(x), lo + np.mod(x - lo, span), x)
        return p

    def cell_of(self, points) -> np.ndarray:
        """Flat id of the cell containing each point, −1 outside the working box.

        Cells are half-open ``[line(i), line(i+1))`` except the last, which is closed (SPEC §2).
        """
        p = self.wrap(np.atleast_2d(np.asarray(points, dtype=float)))
        idx = np.empty(p.shape, dtype=np.int64)
        outside = np.zeros(p.shape[:-1], dtype=bool)
        for d in range(self.dim):
            i = self._floor_ratio(p[..., d], d)
            at_hi = p[..., d] == float(self.hi[d])
            exact_hi = np.array([Fraction(float(v)) == self.hi[d] for v in p[..., d][at_hi]], dtype=bool)
            if at_hi.any():
                tmp = i[at_hi]
                tmp[exact_hi] = self.n[d] - 1
                i[at_hi] = tmp
            outside |= (i < 0) | (i >= self.n[d]) | ~np.isfinite(p[..., d])
            idx[..., d] = np.clip(i, 0, self.n[d] - 1)
        ids = self.flat(idx)
        return np.where(outside, -1, ids)
