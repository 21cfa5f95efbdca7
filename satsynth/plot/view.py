"""Which two dimensions a figure draws, and what happens to the others (``--slice``).

``--slice`` names state variables by their spec names (``x1`` … ``xn``), comma-separated:

* ``x3=0.5`` fixes x3 at the one layer of cells containing 0.5 (drawn exactly);
* ``x3`` alone summarises x3: each drawn column is shaded by the *fraction* of its cells in a
  set (never "any cell", which would draw a column as W̲ when one heading of it is);
* the dimensions neither fixed nor summarised are drawn — exactly two must remain. Without
  ``--slice`` the first two dimensions are drawn and every other one is summarised.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from ..errors import SpecError
from ..model.geometry import Geometry


@dataclass(frozen=True)
class View:
    """Drawn dimensions ``dims = (a, b)`` (a horizontal), ``fixed`` dimension → layer index,
    and the ``projected`` dimensions, summarised per drawn column."""

    dims: tuple[int, int]
    fixed: dict[int, int] = field(default_factory=dict)
    projected: tuple[int, ...] = ()

    def columns(self, geo: Geometry, values: np.ndarray) -> np.ndarray:
        """Per-cell values (flat, cell-id order, or shaped like the grid) as an array
        ``[n_a, n_b, m]``: each drawn column's m cells (m = 1 without projection)."""
        g = geo.require_grid()
        arr = np.asarray(values)
        if arr.shape == (g.size,):
            arr = g.to_grid(arr)
        if arr.shape != g.shape:
            raise SpecError("plot", f"an array of shape {arr.shape} for a grid of shape "
                            f"{g.shape}", "give one value per cell")
        index: list = [slice(None)] * g.dim
        for d, k in self.fixed.items():
            index[d] = k
        arr = arr[tuple(index)]
        kept = [d for d in range(g.dim) if d not in self.fixed]
        order = [kept.index(self.dims[0]), kept.index(self.dims[1])] + \
            [kept.index(d) for d in self.projected]
        arr = np.transpose(arr, order)
        return arr.reshape(arr.shape[0], arr.shape[1], -1)

    def describe(self, geo: Geometry) -> str:
        """The view in words, for the title: the slice layers and the summarised dimensions."""
        g = geo.require_grid()
        parts = []
        for d, k in sorted(self.fixed.items()):
            parts.append(f"slice {geo.state_names[d]} ∈ [{float(g.line(d, k)):.4g}, "
                         f"{float(g.line(d, k + 1)):.4g}]")
        if self.projected:
            parts.append("projection over " + ", ".join(geo.state_names[d] for d in self.projected))
        return "; ".join(parts)

    def meets(self, geo: Geometry, box) -> bool:
        """Does a box (spec coordinates) meet the fixed layers? (its outline is drawn if so)"""
        g = geo.require_grid()
        for d, k in self.fixed.items():
            if not (box[0][d] < g.line(d, k + 1) and box[1][d] > g.line(d, k)):
                return False
        return True


def parse_view(geo: Geometry, slice_text: str | None = None, dims_text: str | None = None,
               field_name: str = "--slice") -> View:
    """The view of ``--slice`` (and the older ``--dims``, two names or 0-based indices)."""
    g = geo.require_grid()
    if g.dim < 2:
        raise SpecError("plot", "a 1-dimensional state has no plane to draw",
                        "use `satsynth simulate` (or summary.json and sets.npz) for a 1-D system")
    fixed: dict[int, int] = {}
    projected: list[int] = []
    for tok in [t.strip() for t in (slice_text or "").split(",") if t.strip()]:
        name, eq, value = tok.partition("=")
        d = geo.dim_index(name.strip(), field_name)
        if d in fixed or d in projected:
            raise SpecError(field_name, f"{name.strip()} is named twice", "name it once")
        if eq:
            fixed[d] = _layer(geo, d, value.strip(), field_name)
        else:
            projected.append(d)
    chosen: list[int] | None = None
    if dims_text:
        chosen = []
        for t in [t.strip() for t in dims_text.split(",")]:
            if t.isdigit() and int(t) < g.dim:
                chosen.append(int(t))
            elif t in geo.state_names:
                chosen.append(geo.state_names.index(t))
            else:
                raise SpecError("--dims", f"{dims_text!r} is not two distinct dimensions",
                                f"e.g. --dims x1,x2 (names {list(geo.state_names)} or 0-based)")
        if len(chosen) != 2 or chosen[0] == chosen[1]:
            raise SpecError("--dims", f"{dims_text!r} is not two distinct dimensions",
                            f"e.g. --dims x1,x2 (names {list(geo.state_names)} or 0-based)")
        clash = [geo.state_names[d] for d in chosen if d in fixed or d in projected]
        if clash:
            raise SpecError("--dims", f"{clash} are drawn and named in {field_name} too",
                            "name each dimension once")
    free = [d for d in range(g.dim) if d not in fixed and d not in projected]
    if chosen is None:
        if len(free) < 2:
            raise SpecError(field_name, f"{slice_text!r} leaves {len(free)} dimension(s) to draw",
                            "a figure draws two: fix or summarise at most "
                            f"{g.dim - 2} of {list(geo.state_names)}")
        chosen = free[:2]
    projected += [d for d in free if d not in chosen]
    return View((chosen[0], chosen[1]), fixed, tuple(projected))


def _layer(geo: Geometry, d: int, text: str, field_name: str) -> int:
    """The index, along dimension d, of the cell layer containing the value ``text``."""
    g = geo.require_grid()
    try:
        v = float(Fraction(text))
    except (ValueError, ZeroDivisionError):
        raise SpecError(field_name, f"{geo.state_names[d]}={text!r}: not a number",
                        f"e.g. {geo.state_names[d]}=0.5") from None
    except OverflowError:   # 1e400: no float holds it (issue 19 D6)
        raise SpecError(field_name, f"{geo.state_names[d]}={text[:40]!r}: beyond the "
                        "floating-point range", "give a value inside the working region") from None
    point = g.cell_center(np.array([0]))[0].copy()
    point[d] = v
    cell = int(g.cell_of(point[None, :])[0])
    if cell < 0:
        raise SpecError(field_name, f"{geo.state_names[d]} = {v} lies outside the working "
                        f"region [{float(g.lo[d]):.6g}, {float(g.hi[d]):.6g}]",
                        "give a value inside it")
    return int(g.unflat(cell)[d])
