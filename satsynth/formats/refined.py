"""``refined.npz`` and ``summary.json`` of a refined run (issue 21): the partition (base grid,
refined dimensions, each cell's level and multi-index on its level's grid), every set as a
mask over the partition's cells, the controller table. Read back with every array checked.

A refined run is its own directory kind for now: ``sets.npz``/``controller.npz`` of a uniform
run are unchanged, and the commands that read run directories (simulate, plot, check, export)
do not open a refined one yet.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.partition import Partition
from .atomic import atomic_files
from .npz import grid_from_json, grid_to_json, npz_meta, open_npz, savez, typed_array

FORMAT = "satsynth-refined"


def save_refined(run, out: Path) -> list[str]:
    """Write ``refined.npz`` and ``summary.json`` of a
    :class:`~satsynth.synthesis.refine.RefinedRun` into ``out`` (together or not at all);
    returns the names written."""
    p = run.partition
    meta = {"format": FORMAT, "version": 1, "grid": grid_to_json(p.base),
            "dims": list(p.dims), "inputs": run.result.abstraction.inputs}
    sets = {f"set_{k}": np.asarray(v, dtype=bool) for k, v in run.result.sets.items()}
    with atomic_files([out / "refined.npz", out / "summary.json"]) as (t_npz, t_sum):
        savez(t_npz, meta=np.array(json.dumps(meta)), level=p.level.astype(np.int8),
              index=p.index.astype(np.int64),
              controller=run.result.controller.table.astype(np.int32), **sets)
        t_sum.write_text(json.dumps(run.summary(), indent=2, default=float) + "\n")
    return ["refined.npz", "summary.json"]


def load_refined(path: Path | str) -> tuple[Partition, dict[str, np.ndarray], np.ndarray]:
    """The partition, the sets and the controller table of a ``refined.npz``, checked."""
    where = str(path)
    with open_npz(path, where) as arch:
        meta = npz_meta(arch, FORMAT, where)
        grid = grid_from_json(meta.get("grid"), f"{where}: meta.grid")
        if grid is None:
            raise SpecError(where, "has no grid", "give a refined.npz written by satsynth")
        dims = meta.get("dims")
        if not isinstance(dims, list) or len(dims) != grid.dim:
            raise SpecError(where, "meta.dims is not one flag per dimension",
                            "give a refined.npz written by satsynth")
        n = int(arch["level"].shape[0]) if "level" in arch.files else -1
        level = typed_array(arch, "level", where, "i", (n,))
        index = typed_array(arch, "index", where, "i", (n, grid.dim))
        table = typed_array(arch, "controller", where, "i", (n,))
        sets = {k[4:]: typed_array(arch, k, where, "b", (n,)) for k in arch.files
                if k.startswith("set_")}
    if n and (level.min() < 0 or index.min() < 0):
        raise SpecError(where, "a negative level or index", "give a file written by satsynth")
    p = Partition(grid, tuple(bool(d) for d in dims), level.astype(np.int8),
                  index.astype(np.int64))
    try:
        p.owner()
    except (IndexError, ValueError):
        raise SpecError(where, "its cells are not a partition of the region",
                        "give a file written by satsynth") from None
    return p, sets, table
