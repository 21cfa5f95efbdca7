"""The figures of a run (README "Figures"; ``satsynth plot``; ``RunResult.plot``).

Three kinds, each drawn on one matplotlib axis from a run's
:class:`~satsynth.model.geometry.Geometry` and a :class:`~satsynth.plot.view.View` (which two
dimensions are drawn; ``--slice`` fixes or summarises the others):

* ``"sets"`` — the paper's Fig. 3: W̲, W̄∖W̲, removed cells, the target, trajectories
  (:mod:`.sets`; columns of a projection shaded by the fraction of their cells);
* ``"controller"`` — the input per cell as a categorical map (:mod:`.controller`);
* ``"probability"`` — the lower bound V of SPEC §9 as a heat map (:mod:`.probability`).

:func:`write_figure` writes one as PNG, SVG or PDF (by the suffix) at 1296 × 792 px;
:func:`plot_result` draws a :class:`~satsynth.synthesis.pipeline.RunResult` (it is what
``RunResult.plot`` calls: this module installs it on import, so the synthesis floor never
imports this one).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.geometry import Geometry
from ..synthesis import views
from . import figure
from .controller import draw_controller
from .probability import draw_probability
from .sets import draw_sets
from .view import View, parse_view

KINDS = ("sets", "controller", "probability")

__all__ = ["KINDS", "View", "parse_view", "draw", "write_figure", "plot_result", "draw_sets",
           "draw_controller", "draw_probability", "probability_values"]


def draw(ax, kind: str, geo: Geometry, view: View, sets: dict | None = None, controller=None,
         probability=None, backend: str | None = None, states=None, status=None,
         arrows: bool = False, edges=None):
    """Draw one kind of figure on ``ax``; returns the main image artist. ``edges`` (the cell of
    every grid cell) adds the cells' edges (:func:`.figure.cell_edges`)."""
    art = _draw(ax, kind, geo, view, sets, controller, probability, backend, states, status,
                arrows)
    if edges is not None:
        figure.cell_edges(ax, geo, view, edges)
    return art


def _draw(ax, kind, geo, view, sets, controller, probability, backend, states, status, arrows):
    if kind == "sets":
        return draw_sets(ax, geo, sets or {}, view, backend, states, status)
    if kind == "controller":
        if controller is None:
            raise SpecError("--controller", "no controller to draw", "give --run DIR or a spec")
        return draw_controller(ax, geo, controller, view, backend, arrows, states, status)
    if kind == "probability":
        if probability is None:
            raise SpecError("--probability", "this run has no probability bound V",
                            "compute it first (SPEC §9: probability.npz in the run directory)")
        w = (sets or {}).get("w_under", np.zeros(geo.n_cells, dtype=bool))
        return draw_probability(ax, geo, probability, w, view, backend, states, status)
    raise SpecError("kind", f"unknown figure kind {kind!r}", f"choose one of {list(KINDS)}")


def write_figure(path, kind: str, geo: Geometry, view: View, dpi: float | None = None,
                 fmt: str | None = None, **kw) -> Path:
    """Draw one figure (see :func:`draw`) on a new standard-size figure and write it; the
    format follows the suffix (.png, .svg or .pdf; anything else is refused) unless ``fmt``
    names it (a stream: ``/dev/null``, a FIFO)."""
    if fmt is None:
        figure.check_output(path)
    elif fmt not in ("png", "svg", "pdf"):
        raise SpecError("-o", f"unknown figure format {fmt!r}", "give png, svg or pdf")
    fig = figure.new_figure()
    ax = fig.add_subplot()
    draw(ax, kind, geo, view, **kw)
    return figure.save(fig, path, dpi, fmt)


def probability_values(result) -> np.ndarray | None:
    """V of a run, flat over cell ids, or None when the run has none (``result.probability``
    is an array, or an object or dict with ``v_lower``)."""
    p = getattr(result, "probability", None)
    if p is None:
        return None
    if isinstance(p, dict):
        p = p.get("v_lower")
    else:
        p = getattr(p, "v_lower", p)
    return None if p is None else np.asarray(p, dtype=float)


def plot_result(result, ax=None, kind: str = "sets", slice: str | None = None,
                dims: str | None = None, states=None, status=None, arrows: bool = False):
    """Draw a run (``RunResult.plot``): on ``ax``, or on a new pyplot axis; returns the axis."""
    geo = getattr(result, "geometry", None)
    if geo is None:
        a = result.abstraction
        geo = Geometry.of_cells(result.name, a.grid, a.valid, a.inputs, a.cell_names)
    view = parse_view(geo, slice, dims, field_name="slice")
    ax = figure.axes(ax)
    draw(ax, kind, geo, view, sets=result.sets, controller=result.controller,
         probability=probability_values(result) if kind == "probability" else None,
         backend=result.backend, states=states, status=status, arrows=arrows)
    return ax


views.install_plotter(plot_result)
