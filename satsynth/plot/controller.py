"""``satsynth plot --controller``: the input the controller chooses per cell, as a categorical
map with a legend of the input vectors (SPEC §5), optionally arrows for 2-D inputs.

On W̲ the map is the almost-sure controller ``Controller.table``. A controller that also carries
a step-two table (``reach_table``, outside W̲) is drawn there in a lighter tint of the same
colours. When other dimensions are summarised, a column shows its most frequent input (ties:
the lowest index) with the colour's strength the fraction of the column's cells that have one.
"""
from __future__ import annotations

import numpy as np

from ..errors import SpecError
from ..model.geometry import Geometry
from . import figure as F
from .view import View

NO_INPUT = -1
STEP_TWO_TINT = 0.45      # colour strength of step-two inputs (outside W̲)


def input_colours(n: int) -> list[F.RGB]:
    """``n`` distinct RGB colours (tab10, then tab20, then evenly spaced hues)."""
    from matplotlib import colormaps
    if n <= 10:
        arr = colormaps["tab10"](np.arange(n))
    elif n <= 20:
        arr = colormaps["tab20"](np.arange(n))
    else:
        arr = colormaps["hsv"](np.linspace(0, 1, n, endpoint=False))
    return [F.rgb(c) for c in arr]


def input_label(k: int, u) -> str:
    """``u3 = (0, -0.2)`` for an input vector, ``u0`` for an autonomous system."""
    if isinstance(u, (list, tuple)) and len(u) > 0 and all(isinstance(v, (int, float)) for v in u):
        return f"u{k} = (" + ", ".join(f"{float(v):.4g}" for v in u) + ")"
    if isinstance(u, (list, tuple)) and len(u) == 0:
        return f"u{k} (the only input)"
    return f"u{k} = {u}"


def column_choice(cols: np.ndarray, n_inputs: int) -> tuple[np.ndarray, np.ndarray]:
    """Per column ``[n_a, n_b, m]`` of input indices: the most frequent input (ties: lowest)
    and the fraction of the column's cells with an input."""
    counts = np.stack([(cols == u).sum(axis=-1) for u in range(n_inputs)], axis=-1)
    best = counts.argmax(axis=-1)
    has = counts.sum(axis=-1)
    best = np.where(has > 0, best, NO_INPUT)
    return best, has / cols.shape[-1]


def draw_controller(ax, geo: Geometry, controller, view: View, backend: str | None = None,
                    arrows: bool = False, states=None, status=None):
    """Draw the controller's input per cell on ``ax``; returns the image artist."""
    from matplotlib.patches import Patch
    inputs = list(controller.inputs or [])
    n_in = max(len(inputs), 1)
    colours = input_colours(n_in)
    table = np.asarray(controller.table)
    best, frac = column_choice(view.columns(geo, table), n_in)
    reach = getattr(controller, "reach_table", None)
    img_parts = []
    for u in range(n_in):
        img_parts.append((np.where(best == u, frac, 0.0), colours[u]))
    if reach is not None:
        outside = np.where(table == NO_INPUT, np.asarray(reach), NO_INPUT)
        best2, frac2 = column_choice(view.columns(geo, outside), n_in)
        free = 1.0 - frac
        for u in range(n_in):
            img_parts.append((np.where(best2 == u, np.minimum(frac2, free) * STEP_TWO_TINT, 0.0),
                              colours[u]))
    removed = view.columns(geo, geo.removed).mean(axis=-1)
    img_parts.append((removed, F.REMOVED))
    im = ax.imshow(F.blend(img_parts), origin="lower", extent=F.extent(geo, view), aspect="auto",
                   interpolation="nearest", resample=False, zorder=1)
    used = sorted({int(u) for u in np.unique(table) if u != NO_INPUT} |
                  ({int(u) for u in np.unique(reach) if u != NO_INPUT} if reach is not None
                   else set()))
    handles: list = [Patch(facecolor=colours[u], edgecolor="none",
                           label=input_label(u, inputs[u] if u < len(inputs) else u))
                     for u in used]
    if reach is not None:
        handles.append(Patch(facecolor=tint(colours[used[0]] if used else F.W_UNDER),
                             edgecolor="none",
                             label="lighter: step-two input (outside $\\underline{W}$)"))
    handles.append(Patch(facecolor="white", edgecolor="0.6",
                         label="no input (outside $\\underline{W}$)"))
    if removed.any():
        handles.append(Patch(facecolor=F.REMOVED, edgecolor="none", label="removed cells"))
    if arrows:
        _arrows(ax, geo, view, best, inputs)
    F.draw_target(ax, geo, view, handles)
    F.draw_trajectories(ax, geo, view, states, status, handles)
    F.setup_axes(ax, geo, view)
    what = f"controller: input per cell, {int((table != NO_INPUT).sum())} cells of W_under"
    F.title(ax, geo, view, backend, what)
    over = ", ".join(geo.state_names[d] for d in view.projected)
    F.legend_outside(ax, handles, title=None if not view.projected else
                     f"colour = the column's most frequent input\n(over {over}); strength = "
                     "share of\nthe column's cells with an input")
    return im


def tint(colour) -> F.RGB:
    """A colour blended toward white as step-two inputs are drawn."""
    return F.rgb([1.0 + STEP_TWO_TINT * (float(c) - 1.0) for c in colour])


def _arrows(ax, geo: Geometry, view: View, best: np.ndarray, inputs: list) -> None:
    """An arrow per drawn cell along its input vector (2-D inputs only; at most ~40 per axis)."""
    if not inputs or any(not isinstance(u, (list, tuple)) or len(u) != 2 for u in inputs):
        raise SpecError("--arrows", "arrows need 2-dimensional input vectors",
                        "drop --arrows (the colours name the inputs)")
    g = geo.require_grid()
    a, b = view.dims
    step_a = max(1, g.n[a] // 40)
    step_b = max(1, g.n[b] // 40)
    ra, rb = np.arange(0, g.n[a], step_a), np.arange(0, g.n[b], step_b)
    ia = np.repeat(ra[:, None], len(rb), axis=1)
    ib = np.repeat(rb[None, :], len(ra), axis=0)
    k = best[ia, ib]
    ok = k != NO_INPUT
    if not ok.any():
        return
    vec = np.array([[float(v) for v in u] for u in inputs])
    x = float(g.lo[a]) + (ia[ok] + 0.5) * float(g.eta[a])
    y = float(g.lo[b]) + (ib[ok] + 0.5) * float(g.eta[b])
    uv = vec[k[ok]]
    norm = np.hypot(uv[:, 0], uv[:, 1])
    scale = 0.8 * min(float(g.eta[a]) * step_a, float(g.eta[b]) * step_b)
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(norm > 0, uv[:, 0] / norm, 0.0) * scale
        v = np.where(norm > 0, uv[:, 1] / norm, 0.0) * scale
    moving = norm > 0
    ax.quiver(x[moving], y[moving], u[moving], v[moving], angles="xy", scale_units="xy",
              scale=1, width=0.002, color="black", zorder=3)
    ax.plot(x[~moving], y[~moving], ".", color="black", ms=2, zorder=3)
