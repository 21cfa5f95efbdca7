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

from ..errors import SpecError
from ..model.grid import Grid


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


def _num(v: Fraction) -> str:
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
    fix = (f"use region.lo = [{', '.join(_num(v) for v in lo)}], region.hi = "
           f"[{', '.join(_num(v) for v in hi)}] with grid.eta = "
           f"[{', '.join(_num(v) for v in g.eta)}] ({' × '.join(map(str, n))} cells; each bound "
           "moved by at most half a cell), e.g. examples/robot-scots.toml; see "
           "docs/scots-interop.md")
    raise SpecError(where, "SCOTS v0.2 cannot read this grid back: its reader puts grid points "
                    "at integer multiples of eta (src/UniformGrid.hh), and the cell centres are "
                    "not — " + why, fix)
