# %% [markdown]
# # satsynth in a notebook
#
# Plain Python with `# %%` cells: open it in Jupyter (jupytext), VS Code or Spyder, or run it
# with `python examples/notebook.py` (figures go to `notebook-figures/`). tests/test_notebook.py
# runs it as a test.

# %%
from pathlib import Path

import matplotlib

if __name__ == "__main__":          # run as a script: draw into files, not on a screen
    matplotlib.use("Agg")
import matplotlib.pyplot as plt

import satsynth
from satsynth.formats import runs

OUT = Path("notebook-figures")
OUT.mkdir(exist_ok=True)

# %% [markdown]
# ## One run: the robot of SPEC §6.4
# `run` computes the abstraction, W̄, W̲, the controller and L̄. In Jupyter the result shows
# itself as a table (`_repr_html_`).

# %%
robot = satsynth.run(satsynth.load("examples/robot.toml"))
robot                                                    # the HTML summary in Jupyter
summary = robot.summary()
print(f"W_under {summary['w_under']} of {summary['cells']} cells, "
      f"ratio {100 * summary['ratio']:.1f}%")
print("u at (0.3, 0.3):", robot.controller([0.3, 0.3]))

# %% [markdown]
# ## The sets as arrays shaped like the grid
# `grid_sets()` gives one boolean array per set, `arr[i1, i2]` with axis d the dimension d,
# and the cell centres of each axis.

# %%
g = robot.grid_sets()
x1, x2 = g.coords
print(g.names, g["w_under"].shape, x1[:3])
print("cells of W_over not in W_under:", int((g["w_over"] & ~g["w_under"]).sum()))

# %% [markdown]
# ## Figures on your own axes

# %%
fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.5), layout="constrained")
robot.plot(ax=left)                                      # W̲, W̄∖W̲, obstacle, target
robot.plot(ax=right, kind="controller")                  # the input per cell
fig.savefig(OUT / "robot.png")

# %% [markdown]
# ## A 3-D system: a projection, and one exact layer
# A projection shades each (x1, x2) column by the fraction of its headings in each set; a
# slice draws one layer of cells exactly.

# %%
dubins = satsynth.run(satsynth.load("examples/dubins.toml"), extras=False)
fig, (left, right) = plt.subplots(1, 2, figsize=(14, 5.5), layout="constrained")
dubins.plot(ax=left)                                     # summarised over x3
dubins.plot(ax=right, slice="x3=0.3")                    # the layer of cells holding x3 = 0.3
fig.savefig(OUT / "dubins.png")

# %% [markdown]
# ## A run directory, read back
# `satsynth run --out DIR` (or `runs.save_run`) writes a directory; `load_run` reads it back as
# the same object.

# %%
runs.save_run(robot, OUT / "robot-run", force=True)   # (rerunnable: replaces its own run)
again = satsynth.load_run(OUT / "robot-run")
print("same W_under:", bool((again.sets["w_under"] == robot.sets["w_under"]).all()))
print(again.to_json()[:60], "...")
plt.close("all")
