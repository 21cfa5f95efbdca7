"""``satsynth plot --probability``: the quantitative lower bound ``V(x) ≤ P_x(◇W̲)`` of SPEC §9
as a heat map with a colour bar, W̲ outlined and the target B on top.

``V`` comes as one value per cell (flat, cell-id order, or shaped like the grid). With other
dimensions summarised a column shows its **minimum**: a bound that holds for every cell of the
column (the mean would claim more than some cells have). Removed cells are drawn black.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpecError
from ..model.geometry import Geometry
from . import figure as F
from .view import View

CMAP = "viridis"


def column_minimum(geo: Geometry, v, view: View) -> np.ndarray:
    """Per drawn column ``[n_a, n_b]`` the least V over its states (NaN: no state)."""
    vals = np.asarray(v, dtype=float)
    g = geo.require_grid()
    if vals.shape == g.shape:
        vals = g.from_grid(vals)
    if vals.shape != (g.size,):
        raise SpecError("probability", f"V has shape {np.shape(v)}, the grid {g.shape}",
                        "give one value per cell")
    vals = np.where(geo.removed, np.nan, vals)
    cols = view.columns(geo, vals)
    with np.errstate(invalid="ignore"):
        empty = np.isnan(cols).all(axis=-1)
        out = np.where(empty, np.nan, np.nanmin(np.where(np.isnan(cols), np.inf, cols), axis=-1))
    return out


def draw_probability(ax, geo: Geometry, v, w_under, view: View, backend: str | None = None,
                     states=None, status=None):
    """Draw V on ``ax`` with a colour bar, W̲ outlined, B on top; returns the image artist."""
    from matplotlib import colormaps, patheffects
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch
    vmin = column_minimum(geo, v, view)
    finite = vmin[np.isfinite(vmin)]
    if len(finite) and (finite.min() < 0 or finite.max() > 1):
        raise SpecError("probability", f"V ranges over [{finite.min()}, {finite.max()}]",
                        "a probability bound lies in [0, 1]")
    cmap = colormaps[CMAP].with_extremes(bad=F.REMOVED)
    im = ax.imshow(np.ma.masked_invalid(vmin).T, origin="lower", extent=F.extent(geo, view),
                   aspect="auto", interpolation="nearest", resample=False, cmap=cmap,
                   vmin=0.0, vmax=1.0, zorder=1)
    label = "lower bound on P(reach W_under)" + (" (column minimum)" if view.projected else "")
    ax.figure.colorbar(im, ax=ax, label=label, fraction=0.05, pad=0.02)
    handles: list = []
    wu = view.columns(geo, np.asarray(w_under, dtype=bool)).all(axis=-1)
    if wu.any():
        halo = [patheffects.withStroke(linewidth=3.2, foreground="black")]
        F.outline(ax, wu, geo, view, colors="white", linewidths=1.6, path_effects=halo)
        handles.append(Line2D([], [], color="white", lw=1.6, path_effects=halo,
                              label=r"$\underline{W}$ (V = 1)" +
                              (": every cell of the column" if view.projected else "")))
    if geo.removed.any():
        handles.append(Patch(facecolor=F.REMOVED, edgecolor="none", label="removed cells"))
    F.draw_target(ax, geo, view, handles)
    F.draw_trajectories(ax, geo, view, states, status, handles)
    F.setup_axes(ax, geo, view)
    F.title(ax, geo, view, backend, "quantitative lower bound V ≤ P(◇W_under) (SPEC §9)")
    if handles:
        F.legend_outside(ax, handles, below=True)
    ax.set_facecolor("white")
    return im
