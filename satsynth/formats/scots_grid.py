"""Which satsynth grids SCOTS v0.2 reads back as the same cells (docs/scots-interop.md).

SCOTS's ``read_from_file(UniformGrid&)`` (src/InputOutput.hh) reads ETA, LOWER_LEFT and
UPPER_RIGHT, widens them by η/4 and calls the constructor ``UniformGrid(dim, lb, ub, eta)``
(src/UniformGrid.hh), which places grid points at **integer multiples of η** ("the origin is a
grid point"): with ``δ = η/1e10``,

    no_l = llround(|lb|/η + sign(lb)·(0.5 − δ)),  first = sign(lb)·no_l·η,
    no_u = llround(|ub|/η − sign(ub)·(0.5 − δ)),  n = sign(ub)·no_u − sign(lb)·no_l + 1.

satsynth writes a grid's cell centres ``lo_d + (i + ½)·η_d`` as grid points, so SCOTS gets our
n cells back exactly iff every centre is a multiple of η, i.e. iff ``lo_d/η_d + ½`` is an
integer in every dimension (decided here in exact rationals). Robot's [0, 2] at η = 0.1 is not:
SCOTS reads 19 points from 0.1 instead of 20 from 0.05, and every cell id after the first
would name another cell. :func:`scots_problems` says which dimensions fail, what SCOTS would
read, and :func:`nearest_region` the closest region that works (each bound moved by at most
half a cell). Importing has no such problem: a SCOTS grid's points become our cell centres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid

_ALIGN_TOL = 1e-6     # (upper_right − lower_left)/eta may miss an integer by this (file decimals)


@dataclass(frozen=True)
class AxisProblem:
    """One dimension SCOTS would misread: ours (n cells, first centre) and SCOTS's reading."""

    dim: int
    n: int
    first_centre: float
    scots_n: int
    scots_first: float


def _llround(x: float) -> int:
    """C's llround: to the nearest integer, halves away from zero."""
    r = math.floor(abs(x))
    if abs(x) - r >= 0.5:
        r += 1
    return int(math.copysign(r, x)) if r else 0


def scots_reading(eta: float, lower_left: float, upper_right: float) -> tuple[float, int]:
    """(first grid point, number of points) SCOTS v0.2 builds from one dimension of a file
    (src/InputOutput.hh widens by η/4, then src/UniformGrid.hh's constructor), in doubles."""
    lb, ub = lower_left - eta / 4.0, upper_right + eta / 4.0
    delta = eta / 1e10
    sl = (lb > 0) - (lb < 0)
    su = (ub > 0) - (ub < 0)
    no_l = max(0, _llround(abs(lb) / eta + sl * (0.5 - delta)))    # std::size_t in SCOTS
    no_u = max(0, _llround(abs(ub) / eta - su * (0.5 - delta)))
    return float(sl) * float(no_l) * eta, su * no_u - sl * no_l + 1


def aligned_axis(lo: Fraction, eta: Fraction) -> bool:
    """Are the centres ``lo + (i + ½)·η`` integer multiples of η? (exact)"""
    return (lo / eta + Fraction(1, 2)).denominator == 1


def scots_problems(g: Grid) -> list[AxisProblem]:
    """The dimensions of ``g`` that SCOTS would read back differently (empty: representable)."""
    out = []
    for d in range(g.dim):
        eta = g.eta[d]
        if aligned_axis(g.lo[d], eta):
            continue
        ll = g.lo[d] + eta / 2
        ur = g.lo[d] + (g.n[d] - Fraction(1, 2)) * eta
        first, n = scots_reading(float(eta), float(ll), float(ur))
        out.append(AxisProblem(d, g.n[d], float(ll), n, first))
    return out


def _nearest_half(x: Fraction, up: bool) -> Fraction:
    """The nearest value (k + ½) to ``x`` (in units of η), ties away from the region's inside."""
    k = x - Fraction(1, 2)
    fl = math.floor(k)
    frac = k - fl
    if frac == Fraction(1, 2):
        return fl + (1 if up else 0) + Fraction(1, 2)
    return (fl + (1 if frac > Fraction(1, 2) else 0)) + Fraction(1, 2)


def nearest_region(g: Grid) -> tuple[tuple[Fraction, ...], tuple[Fraction, ...], tuple[int, ...]]:
    """(lo, hi, n) of the nearest grid with the same η that SCOTS reads back exactly: each bound
    moved to the nearest ``(k + ½)·η`` (by at most half a cell; a tie moves outward)."""
    lo, hi, n = [], [], []
    for d in range(g.dim):
        eta = g.eta[d]
        if aligned_axis(g.lo[d], eta):
            lo.append(g.lo[d])
            hi.append(g.hi[d])
            n.append(g.n[d])
            continue
        a = _nearest_half(g.lo[d] / eta, up=False) * eta
        b = _nearest_half(g.hi[d] / eta, up=True) * eta
        lo.append(a)
        hi.append(b)
        n.append(int((b - a) / eta))
    return tuple(lo), tuple(hi), tuple(n)


def _text(v: Fraction) -> str:
    f = float(v)
    return f"{f:.10g}"


def require_representable(g: Grid, where: str, names=None) -> None:
    """A SpecError (exit 2) unless SCOTS reads ``g`` back as the same cells, saying why and
    giving the nearest representable region."""
    bad = scots_problems(g)
    if not bad:
        return
    names = names or [f"x{d + 1}" for d in range(g.dim)]
    why = "; ".join(f"{names[p.dim]}: our {p.n} cells have centres {p.first_centre:.6g} + k·"
                    f"{float(g.eta[p.dim]):.6g}, SCOTS would read {p.scots_n} points from "
                    f"{p.scots_first:.6g}" for p in bad)
    lo, hi, n = nearest_region(g)
    fix = (f"use region.lo = [{', '.join(_text(v) for v in lo)}], region.hi = "
           f"[{', '.join(_text(v) for v in hi)}] with grid.eta = "
           f"[{', '.join(_text(v) for v in g.eta)}] ({' × '.join(map(str, n))} cells; each bound "
           "moved by at most half a cell), e.g. examples/robot-scots.toml; see "
           "docs/scots-interop.md")
    raise SpecError(where, "SCOTS v0.2 cannot read this grid back: its reader puts grid points "
                    "at integer multiples of eta (src/UniformGrid.hh), and the cell centres are "
                    "not — " + why, fix)


# -- the SCOTS UniformGrid record and input grids -------------------------------------------
def num_text(x) -> str:
    """A double as SCOTS writes it (``std::setprecision(max_digits10)``: 17 significant digits)."""
    return f"{float(x):.17g}"


@dataclass
class ScotsGrid:
    """A SCOTS UniformGrid: grid points ``first + k·eta`` for ``k < n`` per dimension.

    Values are kept as exact :class:`Fraction` of the decimal text of the file.
    """

    eta: tuple[Fraction, ...]
    lower_left: tuple[Fraction, ...]
    upper_right: tuple[Fraction, ...]

    @property
    def dim(self) -> int:
        return len(self.eta)

    @property
    def n(self) -> tuple[int, ...]:
        out = []
        for e, a, b in zip(self.eta, self.lower_left, self.upper_right):
            k = (b - a) / e
            r = round(k)
            if abs(k - r) > _ALIGN_TOL:
                raise SpecError("UPPER_RIGHT", f"{float(b)} is not a grid point: "
                                f"(upper_right - lower_left)/eta = {float(k)} is not an integer",
                                "write UPPER_RIGHT = LOWER_LEFT + (n - 1)·ETA")
            if r < 0:
                raise SpecError("UPPER_RIGHT", "lies below LOWER_LEFT", "swap them")
            out.append(int(r) + 1)
        return tuple(out)

    @property
    def size(self) -> int:
        return math.prod(self.n)   # (exact: np.prod would wrap around on a huge corrupt grid)

    def points(self, ids) -> np.ndarray:
        """Grid points of the given ids (dimension 0 fastest), as floats ``(len, dim)``."""
        ids = np.asarray(ids, dtype=np.int64)
        out = np.empty(ids.shape + (self.dim,))
        rem = ids.copy()
        for d, k in enumerate(self.n):
            out[..., d] = float(self.lower_left[d]) + (rem % k) * float(self.eta[d])
            rem //= k
        return out

    def to_grid(self, periodic=None) -> Grid:
        """The satsynth grid whose cell centres are these grid points."""
        lo = tuple(a - e / 2 for a, e in zip(self.lower_left, self.eta))
        hi = tuple(b + e / 2 for b, e in zip(self.upper_right, self.eta))
        per = tuple(bool(p) for p in periodic) if periodic is not None else (False,) * self.dim
        return Grid(lo, hi, self.n, per)

    @staticmethod
    def from_grid(g: Grid) -> "ScotsGrid":
        eta = g.eta
        ll = tuple(a + e / 2 for a, e in zip(g.lo, eta))
        ur = tuple(a + (k - Fraction(1, 2)) * e for a, e, k in zip(g.lo, eta, g.n))
        return ScotsGrid(tuple(eta), ll, ur)

    def lines(self) -> list[str]:
        out = ["#TYPE:UNIFORMGRID", "#MEMBER:DIM", str(self.dim)]
        for key, vec in (("ETA", self.eta), ("LOWER_LEFT", self.lower_left),
                         ("UPPER_RIGHT", self.upper_right)):
            out += [f"#VECTOR:{key}", f"#BEGIN:{len(vec)}", *(num_text(v) for v in vec), "#END"]
        return out


def scots_aligned(g: Grid) -> bool:
    """True when every cell centre is an integer multiple of η (exact), the grids SCOTS's
    ``read_from_file(UniformGrid&)`` rebuilds unchanged (:mod:`.scots_grid`)."""
    return not scots_problems(g)


def same_grid(a: Grid, b: Grid, rel: float = 1e-9) -> bool:
    """Equal cell counts and bounds equal up to ``rel`` of a cell (file values are doubles)."""
    if a.n != b.n:
        return False
    for d in range(a.dim):
        tol = rel * float(a.eta[d])
        if abs(float(a.lo[d] - b.lo[d])) > tol or abs(float(a.hi[d] - b.hi[d])) > tol:
            return False
    return True


#: input grid points per dimension at most (SCOTS allocates a state × input table)
MAX_INPUT_POINTS = 1024


def _uniform_step(vals: np.ndarray, d: int) -> Fraction:
    """The step of the input grid of coordinate d: the greatest common divisor of its values
    (the exact decimals of their shortest repr), so every value — the first included — is an
    integer multiple of it and SCOTS's reader, which puts grid points at multiples of η, gets
    the same points back."""
    fr = [Fraction(repr(float(v))) for v in vals]
    den = math.lcm(*(v.denominator for v in fr))
    step = Fraction(math.gcd(*(int(v * den) for v in fr)), den)
    if step == 0 or (fr[-1] - fr[0]) / step + 1 > MAX_INPUT_POINTS:
        raise SpecError("inputs", f"the values of input coordinate {d} ({vals.tolist()}) "
                        f"lie on no uniform grid through 0 of at most {MAX_INPUT_POINTS} points",
                        "SCOTS needs inputs on a grid")
    return step


def input_grid(inputs) -> tuple[ScotsGrid, np.ndarray]:
    """The smallest uniform grid holding every input vector, and each input's grid-point id.

    An autonomous system (one input of dimension 0) gets the one-point grid {0}.
    """
    vecs = [[float(v) for v in u] for u in (inputs or [[]])]
    m = len(vecs[0])
    if any(len(v) != m for v in vecs):
        raise SpecError("inputs", "input vectors of different lengths", "give every input m numbers")
    if m == 0:
        return ScotsGrid((Fraction(1),), (Fraction(0),), (Fraction(0),)), np.zeros(len(vecs), np.int64)
    arr = np.array(vecs)
    eta, ll, ur, idx = [], [], [], np.zeros(arr.shape, dtype=np.int64)
    for d in range(m):
        vals = np.unique(arr[:, d])
        v0 = Fraction(repr(float(vals[0])))
        step = _uniform_step(vals, d) if vals.any() else Fraction(1)
        q = [int((Fraction(repr(float(v))) - v0) / step) for v in arr[:, d]]
        idx[:, d] = q
        # the step and the end points as exact decimals (of the values' shortest repr)
        eta.append(step)
        ll.append(v0)
        ur.append(Fraction(repr(float(vals[-1]))))
    g = ScotsGrid(tuple(eta), tuple(ll), tuple(ur))
    n = g.n
    strides = np.concatenate([[1], np.cumprod(n[:-1])]).astype(np.int64)
    return g, idx @ strides
