"""A run seen from a notebook: sets shaped like the grid, the summary as JSON and as an HTML
table, and a figure (README "A notebook API"; :class:`~satsynth.synthesis.pipeline.RunResult`'s
``grid_sets``, ``to_json``, ``_repr_html_`` and ``plot`` call these).

The figure is drawn by the plot floor, which sits above this one: it installs its drawing
function here with :func:`install_plotter` when it is imported (``import satsynth`` does), so
this floor never imports the one above it.
"""
from __future__ import annotations

import html
import json
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable

import numpy as np

from ..errors import SpecError

#: one line per set of the summary: what it is (SPEC §4; paper eq. 4, 5, Sec. 4.5)
MEANING = {
    "b_under": "cells whose closure lies inside the target B",
    "b_over": "cells whose closure meets the target B",
    "w_over": "over-approximation of the almost-sure winning region (eq. 5): outside it no "
              "controller wins almost surely",
    "w_under": "under-approximation (eq. 4): the controller wins almost surely from every cell",
    "l_over": "over-approximation of the cells from which W_under is reached with probability "
              "0 (Sec. 4.5; every cell when W_under is empty); from all other cells W_under is "
              "reached with positive probability",
    "worst_case": "worst-case Büchi winning region (noise treated as an adversary)",
    "almost_sure_reach": "almost-sure reach set of B_under",
    "worst_case_reach": "worst-case reach set of B_under",
}

_PLOTTER: list[Callable[..., Any]] = []


def install_plotter(fn: Callable[..., Any]) -> None:
    """Called once by :mod:`satsynth.plot`: ``fn(result, ax, kind, slice, **kw) -> ax``."""
    _PLOTTER[:] = [fn]


def plot(result, ax=None, kind: str = "sets", slice: str | None = None, **kw):
    """Draw a run on a matplotlib axis (see :func:`satsynth.plot.plot_result`)."""
    if not _PLOTTER:
        raise SpecError("plot", "the plot floor is not loaded", "import satsynth.plot")
    return _PLOTTER[0](result, ax=ax, kind=kind, slice=slice, **kw)


@dataclass
class GridSets:
    """Every set of a run as a boolean array shaped like the grid (``arr[i1, i2, ...]``, axis d
    is dimension d), with the cell-centre coordinates of each axis; ``controller`` holds the
    input index per cell (−1: none), ``valid`` the cells that are states."""

    names: tuple[str, ...]
    coords: tuple[np.ndarray, ...]
    sets: dict[str, np.ndarray]
    valid: np.ndarray
    controller: np.ndarray
    inputs: list = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.sets[name]

    def __iter__(self):
        return iter(self.sets)


def grid_sets(result) -> GridSets:
    """The sets of ``result`` shaped like its grid, with coordinate vectors (cell centres)."""
    a = result.abstraction
    g = a.grid
    if g is None:
        raise SpecError("grid_sets", "a finite abstraction has no grid",
                        "use result.sets (one mask over the named cells)")
    coords = tuple(np.array([float(g.lo[d] + (Fraction(i) + Fraction(1, 2)) * g.eta[d])
                             for i in range(g.n[d])]) for d in range(g.dim))
    geo = getattr(result, "geometry", None)
    names = tuple(geo.state_names) if geo is not None and geo.state_names else \
        tuple(f"x{d + 1}" for d in range(g.dim))
    return GridSets(names, coords, {k: g.to_grid(v) for k, v in result.sets.items()},
                    g.to_grid(a.valid), g.to_grid(result.controller.table),
                    list(result.controller.inputs or []))


def json_default(o):
    """``json.dumps`` for numpy scalars and arrays and exact fractions."""
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Fraction):
        return str(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def to_json(result, indent: int | None = 1) -> str:
    """The run's summary (``summary.json``'s keys, docs/file-formats.md) as one JSON document —
    what ``satsynth run --json`` prints."""
    return json.dumps(result.summary(), indent=indent, default=json_default)


def repr_html(result) -> str:
    """The summary as an HTML table for Jupyter: every set with its size and meaning, the
    ratio and the time of each phase."""
    s = result.summary()
    cells = s["cells"]
    grid = f", grid {s['grid_n']}, η {_fmt_eta(s.get('eta'))}" if s.get("grid_n") else ""
    rows = []
    for k, meaning in MEANING.items():
        if k in s:
            pct = f"{100 * s[k] / cells:.1f}%" if cells else "–"
            rows.append(f"<tr><td><code>{k}</code></td><td style='text-align:right'>{s[k]}</td>"
                        f"<td style='text-align:right'>{pct}</td><td style='text-align:left'>"
                        f"{html.escape(meaning)}</td></tr>")
    ratio = "n/a (W_over is empty)" if s["ratio"] is None else f"{100 * s['ratio']:.1f}%"
    times = ", ".join(f"{k} {v:.2f}s" for k, v in s["times"].items())
    return (f"<div><b>{html.escape(str(s['name']))}</b>: {cells} cells{html.escape(grid)}, "
            f"{s['inputs']} inputs, backend <code>{html.escape(str(s['backend']))}</code>"
            "<table><thead><tr><th>set</th><th>cells</th><th>of all</th><th>meaning</th></tr>"
            f"</thead><tbody>{''.join(rows)}</tbody></table>"
            f"λ(W_under)/λ(W_over) = {ratio}<br>times (wall): {html.escape(times)}</div>")


def _fmt_eta(eta) -> str:
    if not eta:
        return "–"
    vals = [f"{float(v):.4g}" for v in eta]
    return vals[0] if len(set(vals)) == 1 else "(" + ", ".join(vals) + ")"
