"""The partition of a refined run's npz files (issue 21; docs/file-formats.md, "Refined runs"):
``sets.npz``, ``controller.npz`` and ``certificate.npz`` of version 2.

A version-2 file is a version-1 file whose cells are the cells of a dyadic partition
(:class:`~satsynth.model.partition.Partition`) of the base grid its meta ``grid`` names: meta
``partition`` = ``{"dims": [bool per dimension], "cells": N}`` and two arrays,
``partition_level`` (int8[N], each cell's level) and ``partition_index`` (int64[N, dim], its
multi-index on its level's grid, the base grid halved ``level`` times along the ``dims``); every
per-cell array then has N entries, in the partition's id order (by the lowest corner's flat id
on the finest grid). A uniform run still writes version 1 — byte for byte what it wrote before —
and version-1 files are read as before; a reader older than version 2 refuses a refined file
("newer than 1") instead of reading partition cells as grid cells.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..model.partition import Partition
from ..synthesis.resources import available_memory, fmt_bytes
from .npz import VERSION as UNIFORM_VERSION
from .npz import npz_meta, typed_array

#: the version of a file whose cells are a partition's
VERSION = 2


def partition_entries(p: Partition | None) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The meta entries (``version``, ``partition``) and the arrays of a file over the cells of
    ``p``; a uniform file's version alone when ``p`` is None."""
    if p is None:
        return {"version": UNIFORM_VERSION}, {}
    return ({"version": VERSION, "partition": {"dims": [bool(d) for d in p.dims],
                                               "cells": int(p.size)}},
            {"partition_level": p.level.astype(np.int8),
             "partition_index": p.index.astype(np.int64)})


def read_meta(arch, fmt: str, where: str) -> dict:
    """The checked meta entry of a file that may be of either version (:func:`npz_meta`)."""
    return npz_meta(arch, fmt, where, newest=VERSION)


def read_partition(arch, meta: dict, grid: Grid | None, where: str) -> Partition | None:
    """The partition of a version-2 file, every field checked (levels and indices in range, the
    cells a partition of the region); None for a version-1 file."""
    if meta.get("version", 0) < VERSION:
        return None
    fix = "give a file written by satsynth run --refine"
    d = meta.get("partition")
    if grid is None or not isinstance(d, dict):
        raise SpecError(where, "a version-2 file without a grid and a meta 'partition'", fix)
    dims, n = d.get("dims"), d.get("cells")
    if not isinstance(dims, list) or len(dims) != grid.dim or not all(
            isinstance(v, bool) for v in dims):
        raise SpecError(f"{where}:meta.partition.dims", "is not one flag per dimension", fix)
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise SpecError(f"{where}:meta.partition.cells", f"{n!r} is not a cell count", fix)
    level = typed_array(arch, "partition_level", where, "i", (n,)).astype(np.int64)
    index = typed_array(arch, "partition_index", where, "i", (n, grid.dim)).astype(np.int64)
    if level.min() < 0 or level.max() > 60 or index.min() < 0:
        raise SpecError(f"{where}:partition_level", "a level outside 0..60 or a negative index",
                        fix)
    mask = np.asarray(dims, dtype=np.int64)
    top = np.asarray(grid.n, dtype=np.int64)[None, :] << (level[:, None] * mask[None, :])
    if (index >= top).any():
        raise SpecError(f"{where}:partition_index", "an index outside its level's grid", fix)
    r = int(mask.sum())
    fine = float(grid.size) * 2.0 ** (r * int(level.max()))
    if fine > 2.0 ** 40:
        raise SpecError(f"{where}:partition_level", f"a finest grid of {fine:.3g} cells", fix)
    budget = available_memory()      # the readers hold arrays over the finest grid
    if budget is not None and fine * FINE_CELL_BYTES > budget:
        raise SpecError(f"{where}:partition_level", f"a finest grid of {fine:,.0f} cells (levels "
                        f"0..{int(level.max())}) needs about {fmt_bytes(fine * FINE_CELL_BYTES)} "
                        f"to read, more than the {fmt_bytes(budget)} available",
                        "read it where more memory is free (a run within its budget on this "
                        "machine fits)")
    # the cells tile the region exactly: volumes add up and no fine cell has two owners
    depth = int(level.max())
    if int((np.int64(1) << ((depth - level) * r)).sum()) != grid.size << (depth * r):
        raise SpecError(where, "its cells are not a partition of the region (volumes)", fix)
    p = Partition(grid, tuple(dims), level.astype(np.int8), index)
    if not np.array_equal(np.argsort(p.corner_keys(), kind="stable"), np.arange(n)):
        raise SpecError(where, "its cells are not in the partition's id order", fix)
    try:
        p.owner()
    except SpecError:
        raise SpecError(where, "its cells are not a partition of the region (a gap)",
                        fix) from None
    return p


#: bytes a reader of a refined run holds per fine cell: the fine cell → partition cell map
#: (int64) and one per-fine-cell array beside it (``simulate``'s and ``plot``'s views); the
#: refinement loop budgets 48 per fine cell (``synthesis.refine.PER_FINE_CELL``), so a run
#: made within its budget on a machine is read on it
FINE_CELL_BYTES = 16


def cells_of(grid: Grid | None, partition: Partition | None) -> int | None:
    """The number of cells a per-cell array of the file has: the partition's, else the grid's."""
    if partition is not None:
        return partition.size
    return None if grid is None else grid.size


def same_partition(a: Partition | None, b: Partition | None, where: str) -> None:
    """A file of a run must have the run's cells: the same partition as its ``sets.npz``
    (both None for a uniform run)."""
    same = (a is None) == (b is None) and (a is None or b is None or (
        a.dims == b.dims and np.array_equal(a.level, b.level)
        and np.array_equal(a.index, b.index)))
    if not same:
        raise SpecError(where, "its cells are not those of the run's sets.npz (a file from "
                        "another run)", "rerun `satsynth run`")


def refuse_refined(partition: Partition | None, path, field_: str) -> None:
    """A reader that does not read refined runs says so (exit 2), naming what does."""
    if partition is not None:
        raise SpecError(field_, f"{path} is a refined run (run --refine, issue 21, "
                        f"{partition.size} cells of levels 0..{partition.depth}): this command "
                        "does not read refined runs (check, check --storm, export --run, "
                        "simulate (--probability too), plot and crosscheck --run do; SCOTS "
                        "has no cells of mixed sizes)",
                        "rerun without --refine for this command")
