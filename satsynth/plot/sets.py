"""The paper's Fig. 3: W̲ (grey), W̄∖W̲ (blue), removed cells, the target B and trajectories.

Each drawn cell — or, when other dimensions are summarised, each drawn *column* of cells — is
coloured by the fraction of its cells in W̲ and in W̄∖W̲: white blended with grey, blue and black
in proportion to the fractions of the column in W̲, W̄∖W̲ and removed. So a projection never draws
a column as W̲ because one of its cells is, and the grey area of the figure is exactly
``|W̲| / N`` of the region (N the grid's cells). With ``--slice`` every fraction is 0 or 1.
"""
from __future__ import annotations

import numpy as np

from ..model.geometry import Geometry
from . import figure as F
from .view import View


def set_fractions(geo: Geometry, sets: dict, view: View) -> dict[str, np.ndarray]:
    """Per drawn column ``[n_a, n_b]`` the fraction of its cells in W̲, in W̄∖W̲ and removed."""
    wu = np.asarray(sets["w_under"], dtype=bool)
    wo = np.asarray(sets["w_over"], dtype=bool)
    return {"w_under": view.columns(geo, wu).mean(axis=-1),
            "w_band": view.columns(geo, wo & ~wu).mean(axis=-1),
            "removed": view.columns(geo, geo.removed).mean(axis=-1)}


def draw_sets(ax, geo: Geometry, sets: dict, view: View, backend: str | None = None,
              states=None, status=None):
    """Draw the sets of a run (and trajectories) on ``ax``; returns the image artist."""
    from matplotlib.patches import Patch
    fr = set_fractions(geo, sets, view)
    img = F.blend([(fr["w_under"], F.W_UNDER), (fr["w_band"], F.W_BAND),
                   (fr["removed"], F.REMOVED)])
    im = ax.imshow(img, origin="lower", extent=F.extent(geo, view), aspect="auto",
                   interpolation="nearest", resample=False, zorder=1)
    handles: list = [
        Patch(facecolor=F.W_UNDER, edgecolor="none",
              label=r"$\underline{W}$: almost-sure winning (under-approx.)"),
        Patch(facecolor=F.W_BAND, edgecolor="none",
              label=r"$\overline{W}\setminus\underline{W}$: undecided"),
        Patch(facecolor="white", edgecolor="0.6",
              label=r"outside $\overline{W}$: no a.s. winning controller")]
    if fr["removed"].any():
        handles.append(Patch(facecolor=F.REMOVED, edgecolor="none",
                             label="removed cells (obstacles)"))
    F.draw_target(ax, geo, view, handles)
    F.draw_trajectories(ax, geo, view, states, status, handles)
    F.setup_axes(ax, geo, view)
    n_wu = int(np.count_nonzero(sets["w_under"]))
    n_wo = int(np.count_nonzero(sets["w_over"]))
    ratio = f"{100 * n_wu / n_wo:.1f}%" if n_wo else "n/a"
    what = (f"W_under {n_wu}, W_over {n_wo} of {int(geo.valid.sum())} cells "
            f"(λ(W_under)/λ(W_over) = {ratio})")
    if n_wu == 0:
        what += " — W_under is EMPTY"
    F.title(ax, geo, view, backend, what)
    F.legend_outside(ax, handles, title=shade_title(geo, view))
    return im


def shade_title(geo: Geometry, view: View) -> str | None:
    """How to read a projection's colours (the legend's title), None without projection."""
    if not view.projected:
        return None
    over = ", ".join(geo.state_names[d] for d in view.projected)
    return f"shade = fraction of the cells of each\ncolumn (over {over}) in each set"
