"""The paper's Fig. 3 as a PNG: W̲, W̄∖W̲, target, obstacles, trajectories on top.

For a state of more than two dimensions the sets are projected onto the two chosen dimensions
(a cell column is drawn as W̲ when any cell of it is in W̲, as W̄∖W̲ when any is in W̄).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np


def plot_run(system, sets, states, dims, out: Path):
    """Draw W̲, W̄∖W̲, the target, obstacles and trajectories on the dimensions ``dims`` and write
    the PNG ``out`` (the paper's Fig. 3)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Rectangle

    g = system.grid
    a, b = dims
    other = tuple(d for d in range(g.dim) if d not in dims)

    def project(mask):
        arr = g.to_grid(mask)
        if other:
            arr = arr.any(axis=other)
        return arr if a < b else arr.T

    wu, wo = project(sets["w_under"]), project(sets["w_over"])
    img = np.zeros(wu.shape, dtype=int)
    img[wo & ~wu] = 1
    img[wu] = 2
    fig, ax = plt.subplots(figsize=(7, 6), dpi=120)
    extent = (float(g.lo[a]), float(g.hi[a]), float(g.lo[b]), float(g.hi[b]))
    ax.imshow(img.T, origin="lower", extent=extent, aspect="auto", interpolation="nearest",
              cmap=ListedColormap(["white", "#7fa7e6", "#9a9a9a"]), vmin=0, vmax=2)
    for lo, hi in system.obstacles:
        ax.add_patch(Rectangle((float(lo[a]), float(lo[b])), float(hi[a] - lo[a]),
                               float(hi[b] - lo[b]), color="black", alpha=0.85, label="obstacle"))
    tlo, thi = system.target
    ax.add_patch(Rectangle((float(tlo[a]), float(tlo[b])), float(thi[a] - tlo[a]),
                           float(thi[b] - tlo[b]), fill=False, edgecolor="green", lw=2,
                           label="target B"))
    if states is not None:
        for k in range(states.shape[1]):
            s = states[:, k]
            s = s[~np.isnan(s[:, 0])]
            ax.plot(s[:, a], s[:, b], "-", color="red", lw=0.8, alpha=0.8)
            ax.plot(s[:1, a], s[:1, b], "o", color="red", ms=4)
    from matplotlib.patches import Patch
    handles = [Patch(color="#9a9a9a", label="W_under"), Patch(color="#7fa7e6", label="W_over \\ W_under"),
               Patch(facecolor="none", edgecolor="green", label="target B")]
    if system.obstacles:
        handles.append(Patch(color="black", label="obstacle"))
    ax.legend(handles=handles, loc="upper right", fontsize=8)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel(f"x{a + 1}")
    ax.set_ylabel(f"x{b + 1}")
    n_wu, n_wo = int(sets["w_under"].sum()), int(sets["w_over"].sum())
    ratio = f"{100 * n_wu / n_wo:.1f}%" if n_wo else "n/a"
    ax.set_title(f"{system.name}: |W_under| = {n_wu}, |W_over| = {n_wo}, ratio {ratio}"
                 + (" (projection)" if other else ""), fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
