"""``probability.npz``: the method's second step (SPEC §9) as a file (docs/file-formats.md).

Arrays ``v_lower`` (float64 per grid cell, the flat cell order of ``sets.npz``: a sound lower
bound on ``P(◇W̲)``, 1 on W̲, 0 where nothing is promised) and ``controller`` (int32 per cell:
step two's input outside W̲, −1 on W̲ — whose input is ``controller.npz``'s — and where V = 0),
with a JSON ``meta`` entry: format ``"satsynth-probability"``, version 1, the density and σ,
the tolerance, iteration cap, iterations, residual, and the grid as in ``sets.npz``. The
reader checks all of it and raises :class:`SpecError` naming the file.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..synthesis.value import ProbabilityResult
from .runs import grid_from_json, grid_to_json

FORMAT = "satsynth-probability"
VERSION = 1


def save_probability(p: ProbabilityResult, grid: Grid | None, path, cell_names=None) -> None:
    """Write ``probability.npz`` for the step-two result ``p`` on ``grid``."""
    meta = {"format": FORMAT, "version": VERSION, "grid": grid_to_json(grid),
            "n_cells": int(len(p.v_lower)), "cell_names": cell_names,
            "density": None if p.noise is None else p.noise["density"],
            "sigma": None if p.noise is None else p.noise["sigma"],
            "noise": p.noise, "tolerance": p.tolerance, "max_iterations": p.max_iterations,
            "iterations": p.iterations, "residual": p.residual, "converged": p.converged,
            "method": p.method, "no_input": -1,
            "meaning": "v_lower[i] <= P(reach W_under) from every point of cell i under the "
                       "controller (controller.npz inside W_under, this table outside)"}
    np.savez_compressed(path, meta=json.dumps(meta), v_lower=np.asarray(p.v_lower, np.float64),
                        controller=np.asarray(p.table, np.int32))


def load_probability(path) -> tuple[ProbabilityResult, Grid | None]:
    """Read ``probability.npz`` (checked: format, version, shapes, dtypes, ranges)."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "run `satsynth run SPEC --probability` first")
    try:
        arch = np.load(p, allow_pickle=False)
        meta = json.loads(str(arch["meta"]))
        v, c = arch["v_lower"], arch["controller"]
    except Exception as exc:   # corrupt, or not a satsynth probability file
        raise SpecError(str(path), f"is not a readable probability.npz ({type(exc).__name__})",
                        "give a file written by `satsynth run --probability`") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise SpecError(str(path), f"is not a {FORMAT!r} file", "give probability.npz of a run")
    if not isinstance(meta.get("version"), int) or meta["version"] > VERSION:
        raise SpecError(str(path), f"format version {meta.get('version')!r} is not supported",
                        f"this satsynth reads version {VERSION}")
    n = meta.get("n_cells")
    if v.dtype != np.float64 or c.dtype != np.int32 or v.shape != (n,) or c.shape != (n,):
        raise SpecError(str(path), "v_lower / controller have the wrong type or length",
                        "give a file written by satsynth")
    if not (np.isfinite(v).all() and (v >= 0).all() and (v <= 1).all()):
        raise SpecError(str(path), "v_lower is not a probability in every cell",
                        "give a file written by satsynth")
    if (c < -1).any() or ((c >= 0) & (v <= 0)).any():
        raise SpecError(str(path), "the controller has an input where V = 0 or a negative index",
                        "give a file written by satsynth")
    try:
        grid = grid_from_json(meta.get("grid"))
        if grid is not None and grid.size != n:
            raise ValueError("grid size")
        res = ProbabilityResult(v, c, float(meta["tolerance"]), int(meta["max_iterations"]),
                                int(meta["iterations"]), float(meta["residual"]),
                                meta.get("noise"), str(meta.get("method", "sort")))
    except (KeyError, TypeError, ValueError) as exc:
        raise SpecError(str(path), f"has an incomplete or inconsistent meta entry ({exc})",
                        "give a file written by satsynth") from None
    return res, grid
