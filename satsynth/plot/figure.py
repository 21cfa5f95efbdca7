"""What every figure shares: its size and fonts, the file types, the title, the legend outside
the axes, the target outline and the trajectories (README "Figures").

Figures are made with :class:`matplotlib.figure.Figure` directly (never pyplot's global state)
when written to a file, so the command line works without a display and leaves a notebook's
backend alone; in a notebook, :func:`axes` falls back to pyplot for a new axis.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.geometry import Geometry
from .view import View

#: figure size (inches) and resolution: 1296 × 792 px, legible on a slide
FIGSIZE = (10.8, 6.6)
DPI = 120
TITLE_PT = 11
LABEL_PT = 11
LEGEND_PT = 9
SUFFIXES = (".png", ".svg", ".pdf")

WHITE = (1.0, 1.0, 1.0)
W_UNDER = (0.55, 0.55, 0.55)       # grey, as in the paper's Fig. 3
W_BAND = (0.45, 0.62, 0.90)        # blue: W̄ ∖ W̲
REMOVED = (0.12, 0.12, 0.12)       # obstacle cells (not states)
RGB = tuple[float, float, float]
TARGET = "#1a9641"
TRAJ = "#d7191c"


def new_figure():
    """A figure of the standard size (no pyplot: nothing global is touched)."""
    from matplotlib.figure import Figure
    return Figure(figsize=FIGSIZE, dpi=DPI, layout="constrained")


def axes(ax=None):
    """``ax`` itself, or a new axis on a standard-size pyplot figure (notebooks)."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt
    _, ax = plt.subplots(figsize=FIGSIZE, dpi=DPI, layout="constrained")
    return ax


def check_output(path) -> Path:
    """The output path, refused (exit 2) unless it ends in .png, .svg or .pdf."""
    p = Path(path)
    if p.suffix.lower() not in SUFFIXES:
        raise SpecError("-o", f"{p.name!r}: unknown file type {p.suffix or '(none)'!r}",
                        "end the name in .png, .svg or .pdf")
    return p


def save(fig, path, dpi: float | None = None, fmt: str | None = None) -> Path:
    """Write the figure; the format follows the suffix (PNG, SVG or PDF), or is ``fmt`` (a
    stream such as ``/dev/null`` has no suffix); ``dpi`` scales a PNG (default: the figure's
    120, i.e. 1296 px wide)."""
    if fmt is None:
        p = check_output(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        fmt = p.suffix.lower()[1:]
        fig.savefig(p, format=fmt, dpi=dpi or "figure")
        return p
    p = Path(path)       # (a stream cannot seek: drawn in memory, then written in one go)
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi or "figure")
    with open(p, "wb") as fh:
        fh.write(buf.getbuffer())
    return p


def rgb(c) -> RGB:
    """A colour as an (r, g, b) tuple of floats."""
    return (float(c[0]), float(c[1]), float(c[2]))


def blend(fracs: list[tuple[np.ndarray, RGB]]) -> np.ndarray:
    """An RGB image ``[n_b, n_a, 3]`` from per-column fractions: white plus each colour in
    proportion to its fraction (the fractions of one column add up to at most 1)."""
    first = fracs[0][0]
    white = np.array(WHITE)
    img = np.broadcast_to(white, first.shape + (3,)).copy()
    for f, colour in fracs:
        img += f[..., None] * (np.array(colour) - white)
    return np.clip(img, 0.0, 1.0).transpose(1, 0, 2)


def extent(geo: Geometry, view: View) -> tuple[float, float, float, float]:
    """The drawn region (left, right, bottom, top) of the two drawn dimensions."""
    g = geo.require_grid()
    a, b = view.dims
    return float(g.lo[a]), float(g.hi[a]), float(g.lo[b]), float(g.hi[b])


def setup_axes(ax, geo: Geometry, view: View) -> None:
    """Limits and axis labels (the spec's state names)."""
    e = extent(geo, view)
    ax.set_xlim(e[0], e[1])
    ax.set_ylim(e[2], e[3])
    ax.set_xlabel(geo.state_names[view.dims[0]], fontsize=LABEL_PT)
    ax.set_ylabel(geo.state_names[view.dims[1]], fontsize=LABEL_PT)


def draw_target(ax, geo: Geometry, view: View, handles: list) -> None:
    """The target box B as a green outline (when the slice meets it)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle
    if geo.target is None or not view.meets(geo, geo.target):
        return
    a, b = view.dims
    lo, hi = geo.target
    ax.add_patch(Rectangle((float(lo[a]), float(lo[b])), float(hi[a] - lo[a]),
                           float(hi[b] - lo[b]), fill=False, edgecolor=TARGET, lw=2.2,
                           zorder=4, label="target B"))
    handles.append(Line2D([], [], color=TARGET, lw=2.2, label="target B"))


def eta_text(geo: Geometry) -> str:
    """η per dimension (one number when all are equal)."""
    vals = [f"{float(e):.4g}" for e in geo.require_grid().eta]
    return vals[0] if len(set(vals)) == 1 else "(" + ", ".join(vals) + ")"


def title(ax, geo: Geometry, view: View, backend: str | None, what: str) -> None:
    """``name — η = …, backend …`` and, below, what is drawn and the view, at 11 pt."""
    head = f"{geo.name} — η = {eta_text(geo)}" + (f", backend {backend}" if backend else "")
    lines = [head, what]
    v = view.describe(geo)
    if v:
        lines.append(v)
    ax.set_title("\n".join(lines), fontsize=TITLE_PT)


def legend_outside(ax, handles: list, below: bool = False, title: str | None = None) -> None:
    """The legend outside the axes — to the right, or ``below`` them (beside a colour bar) —
    never over the drawing; ``title`` says how to read the colours."""
    kw = dict(handles=handles, borderaxespad=0.0, fontsize=LEGEND_PT, frameon=False,
              title=title, title_fontsize=LEGEND_PT, alignment="left")
    if below:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=min(3, len(handles)), **kw)
    else:
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), **kw)


END_MARKERS = {"ok": ("s", "end of the run"),
               "no-input": ("X", "stopped: no input here (outside W_under)"),
               "left-region": ("^", "stopped: left the working region")}


def draw_trajectories(ax, geo: Geometry, view: View, states, status, handles: list) -> None:
    """Closed-loop trajectories ``states[T+1, K, n]`` with a start marker, an end marker per
    way of ending (``status[K]``) and one legend entry each."""
    from matplotlib.lines import Line2D
    if states is None or states.shape[1] == 0:
        return
    a, b = view.dims
    g = geo.require_grid()
    span = [float(g.hi[d] - g.lo[d]) for d in range(g.dim)]
    K = states.shape[1]
    seen: set[str] = set()
    for k in range(K):
        s = states[:, k]
        s = s[~np.isnan(s[:, 0])]
        if len(s) == 0:
            continue
        xy = s[:, [a, b]].copy()
        # a wrap on a periodic dimension is a jump, not a path across the figure
        jump = np.zeros(len(xy), dtype=bool)
        for j, d in enumerate((a, b)):
            if g.periodic[d]:
                jump[1:] |= np.abs(np.diff(xy[:, j])) > span[d] / 2
        if jump.any():
            xy = np.insert(xy, np.flatnonzero(jump), np.nan, axis=0)
        ax.plot(xy[:, 0], xy[:, 1], "-", color=TRAJ, lw=1.0, alpha=0.85, zorder=5)
        ax.plot(s[0, a], s[0, b], "o", color=TRAJ, ms=7, mec="white", zorder=6)
        st = str(status[k]) if status is not None else "ok"
        marker, _ = END_MARKERS.get(st, ("s", st))
        ax.plot(s[-1, a], s[-1, b], marker, color="black" if st == "ok" else TRAJ, ms=8,
                mec="white", zorder=6)
        seen.add(st)
    handles.append(Line2D([], [], color=TRAJ, lw=1.0,
                          label=f"closed-loop trajector{'y' if K == 1 else f'ies ({K})'}"))
    handles.append(Line2D([], [], marker="o", ls="", color=TRAJ, mec="white", ms=7,
                          label="start"))
    for st in ("ok", "no-input", "left-region"):
        if st in seen:
            marker, label = END_MARKERS[st]
            handles.append(Line2D([], [], marker=marker, ls="", mec="white", ms=8,
                                  color="black" if st == "ok" else TRAJ, label=label))


def outline(ax, mask, geo: Geometry, view: View, **style) -> None:
    """The boundary of a set of drawn cells (``mask[n_a, n_b]``) along the cells' own edges
    (never interpolated across a cell)."""
    from matplotlib.collections import LineCollection
    g = geo.require_grid()
    a, b = view.dims
    xe = float(g.lo[a]) + np.arange(g.n[a] + 1) * float(g.eta[a])
    ye = float(g.lo[b]) + np.arange(g.n[b] + 1) * float(g.eta[b])
    m = np.pad(np.asarray(mask, dtype=bool), 1)
    segs = []
    for i, j in np.argwhere(m[1:, 1:-1] != m[:-1, 1:-1]):      # vertical edge x = xe[i]
        segs.append([(xe[i], ye[j]), (xe[i], ye[j + 1])])
    for i, j in np.argwhere(m[1:-1, 1:] != m[1:-1, :-1]):      # horizontal edge y = ye[j]
        segs.append([(xe[i], ye[j]), (xe[i + 1], ye[j])])
    if segs:
        ax.add_collection(LineCollection(segs, zorder=3, **style))


def cell_edges(ax, geo: Geometry, view: View, owner, **style) -> None:
    """The edges of the cells (``plot --edges``): ``owner`` names the cell of every grid cell
    (flat ids; a refined run's partition seen on its finest grid, issue 21, or the grid's own
    ids), and an edge is drawn between two neighbouring drawn columns whose cells differ in any
    layer — a partition's mixed sizes as they are, a uniform grid's every line."""
    from matplotlib.collections import LineCollection
    g = geo.require_grid()
    a, b = view.dims
    cols = view.columns(geo, np.asarray(owner))
    xe = float(g.lo[a]) + np.arange(g.n[a] + 1) * float(g.eta[a])
    ye = float(g.lo[b]) + np.arange(g.n[b] + 1) * float(g.eta[b])
    segs = []
    for i, j in np.argwhere((cols[1:] != cols[:-1]).any(axis=2)):      # x = xe[i + 1]
        segs.append([(xe[i + 1], ye[j]), (xe[i + 1], ye[j + 1])])
    for i, j in np.argwhere((cols[:, 1:] != cols[:, :-1]).any(axis=2)):  # y = ye[j + 1]
        segs.append([(xe[i], ye[j + 1]), (xe[i + 1], ye[j + 1])])
    if segs:
        ax.add_collection(LineCollection(segs, zorder=2.5, colors="black",
                                         linewidths=style.pop("linewidths", 0.3), **style))
