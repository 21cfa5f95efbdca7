"""Starts of trajectories given on the command line (``--x0``, of ``simulate``, ``plot`` and
``simulate --probability``): exact decimals, checked against the working region and the
obstacles (exit 2 on ``--x0``), each moved to the double in its own grid cell.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from ..errors import SpecError
from ..model.literals import exact_decimal, show_number


def parse_x0(args, spec) -> np.ndarray | None:
    """The ``--x0`` states (None when none is given), each ``dim`` numbers read exactly
    (:func:`~satsynth.model.literals.exact_decimal`: NaN, ±inf, a literal beyond the double
    range are exit 2) and simulated from the nearest double *in the cell of the point given*
    (:func:`_double_in_cell`): Q(x0) (SPEC §2) is the cell of x0 as written, even when x0 is a
    grid line that is no double (``--x0 0.3`` on η = 0.1 starts in [0.3, 0.4))."""
    if not args.x0:
        return None
    rows = [s.split(",") for s in args.x0]
    for row in rows:
        if len(row) != spec.dim:
            raise SpecError("--x0", f"{len(row)} coordinates for a {spec.dim}-dimensional state",
                            f"give {spec.dim} numbers, e.g. --x0 " + ",".join(["0"] * spec.dim))
    grid = getattr(spec, "grid", None)
    points = [[exact_decimal(v, "--x0") for v in row] for row in rows]
    if grid is not None:
        for text, point in zip(args.x0, points):
            _check_start(spec, grid, text, point)
    return np.array([[_double_in_cell(grid, d, q) for d, q in enumerate(point)]
                     for point in points])


def _check_start(spec, grid, text: str, point: list[Fraction]) -> None:
    """Refuse (exit 2 on ``--x0``) a start outside the region (where it does not wrap) or in
    an obstacle (periodic coordinates taken into [lo, hi) first): no trajectory starts there."""
    for d, q in enumerate(point):
        if not grid.periodic[d] and not 0 <= _cell_index(grid, d, q) < grid.n[d]:
            bounds = " × ".join(f"[{show_number(lo)}, {show_number(hi)}]"
                                for lo, hi in zip(grid.lo, grid.hi))
            raise SpecError("--x0", f"{text} is outside the working region {bounds}",
                            "give a start inside it")
    low = [Fraction(v) for v in grid.lo]
    span = [Fraction(b) - a for a, b in zip(low, grid.hi)]
    point = [low[d] + (q - low[d]) % span[d] if grid.periodic[d] else q   # (into [lo, hi))
             for d, q in enumerate(point)]
    for i, (lo, hi) in enumerate(getattr(spec, "obstacles", ())):
        if all(a <= q <= b for a, b, q in zip(lo, hi, point)):
            raise SpecError("--x0", f"{text} is in obstacles[{i}]",
                            "give a start outside every obstacle")


def _double_in_cell(grid, d: int, q: Fraction) -> float:
    """The double nearest to ``q`` that lies in the same cell of dimension d as ``q`` (or on
    the same side of the working box): ``float(q)``, moved by an ulp at a time towards q while
    their cells differ (:func:`_cell_index`)."""
    f = float(q)
    if grid is None:
        return f
    want = _cell_index(grid, d, q)
    while _cell_index(grid, d, Fraction(f)) != want:
        f = math.nextafter(f, math.inf if q > f else -math.inf)
    return f


def _cell_index(grid, d: int, x: Fraction) -> int:
    """The cell of dimension d holding the rational ``x``, exactly: ``[line(i), line(i+1))``
    with ``line(k) = (A + k·B)/D`` (:meth:`Grid.line_parts`), unwrapped on a periodic
    dimension; otherwise the last cell closed at hi (SPEC §2), −1 below and n above."""
    A, B, D = grid.line_parts(d)
    i = math.floor((x * D - A) / B)
    if grid.periodic[d]:
        return i
    n = grid.n[d]
    return n - 1 if x == grid.hi[d] else min(max(i, -1), n)
