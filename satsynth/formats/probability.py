"""``probability.npz``: the method's second step (SPEC §9) as a file (docs/file-formats.md).

Arrays ``v_lower`` (float64 per grid cell, the flat cell order of ``sets.npz``: a sound lower
bound on ``P(◇W̲)``, 1 on W̲, 0 where nothing is promised) and ``controller`` (int32 per cell:
step two's input outside W̲, −1 on W̲ — whose input is ``controller.npz``'s — and where V = 0),
with a JSON ``meta`` entry: format ``"satsynth-probability"``, version 1, the density and σ,
the tolerance, iteration cap, iterations, residual, and the grid as in ``sets.npz``. A product
run (step two on the product, SPEC §9 with §11) adds ``v_product`` (float64 ``(|Q|, cells)``)
and ``controller_product`` (int32 ``(|Q|, cells)``, −1 on W̲ and where V = 0), with meta
``automaton_states``; ``v_lower`` is then the bound from the start. The reader checks all of
it and raises :class:`SpecError` naming the file.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..synthesis.value import ProbabilityResult
from .npz import Source, grid_from_json, grid_to_json, open_npz, savez, source_name, typed_array
from .partition_npz import cells_of, partition_entries, read_meta, read_partition

FORMAT = "satsynth-probability"
VERSION = 1


def save_probability(p: ProbabilityResult, grid: Grid | None, path, cell_names=None,
                     partition=None) -> None:
    """Write ``probability.npz`` for the step-two result ``p`` on ``grid`` (over the cells of
    ``partition``, version 2, for a refined run: :mod:`.partition_npz`)."""
    head, part = partition_entries(partition)
    meta = {"format": FORMAT, "version": VERSION, "grid": grid_to_json(grid),
            "n_cells": int(len(p.v_lower)), "cell_names": cell_names,
            "density": None if p.noise is None else p.noise["density"],
            "sigma": None if p.noise is None else p.noise["sigma"],
            "noise": p.noise, "tolerance": p.tolerance, "max_iterations": p.max_iterations,
            "iterations": p.iterations, "residual": p.residual, "converged": p.converged,
            "method": p.method, "no_input": -1,
            "meaning": "v_lower[i] <= P(reach W_under) from every point of cell i under the "
                       "controller (controller.npz inside W_under, this table outside)", **head}
    arrays: dict = dict(part)
    if p.v_product is not None:     # step two on the product (SPEC §9 with §11)
        meta["automaton_states"] = int(p.v_product.shape[0])
        meta["meaning_product"] = ("v_product[q, i] <= P(reach W_under_product) from (i, q) "
                                   "under the controller with memory; v_lower[i] = the "
                                   "minimum over the first states (i, delta(q_init, v)), "
                                   "v in Labels(i): a lower bound on P(spec) from cell i")
        arrays.update({"v_product": np.asarray(p.v_product, np.float64),
                       "controller_product": np.asarray(p.table_product, np.int32)})
    savez(path, meta=json.dumps(meta), v_lower=np.asarray(p.v_lower, np.float64),
          controller=np.asarray(p.table, np.int32), **arrays)


def _values_and_inputs(arch, v_name: str, c_name: str, shape: tuple[int, ...], where: str,
                       state: str) -> tuple[np.ndarray, np.ndarray]:
    """The value array ``v_name`` (float64, a probability in every ``state``) and the input
    table ``c_name`` (int32) of ``shape``, else exit 2 naming ``where``."""
    v = typed_array(arch, v_name, where, "f", shape)
    c = typed_array(arch, c_name, where, "i", shape)
    if v.dtype != np.float64 or c.dtype != np.int32:
        raise SpecError(where, f"{v_name} / {c_name} are not float64 / int32",
                        "give a file written by satsynth")
    if not (np.isfinite(v).all() and (v >= 0).all() and (v <= 1).all()):
        raise SpecError(where, f"{v_name} is not a probability in every {state}",
                        "give a file written by satsynth")
    return v, c


def load_probability(path: Source, where: str | None = None
                     ) -> tuple[ProbabilityResult, Grid | None]:
    """Read ``probability.npz`` (a path, or a run directory's checked bytes with ``where``
    naming it; checked: format, version, shapes, dtypes, ranges)."""
    where = source_name(path, where)
    if isinstance(path, (str, Path)) and not Path(path).exists():
        raise SpecError(where, "no such file", "run `satsynth run SPEC --probability` first")
    arch = open_npz(path, where)
    meta = read_meta(arch, FORMAT, where)
    n = meta.get("n_cells")
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise SpecError(where, f"meta n_cells {n!r} is not a cell count",
                        "give a file written by satsynth")
    v, c = _values_and_inputs(arch, "v_lower", "controller", (n,), where, "cell")
    if (c < -1).any() or ((c >= 0) & (v <= 0)).any():
        raise SpecError(where, "the controller has an input where V = 0 or a negative index",
                        "give a file written by satsynth")
    vp = cp = None
    if "v_product" in arch.files or "controller_product" in arch.files:   # SPEC §9 with §11
        Q = meta.get("automaton_states")
        if isinstance(Q, bool) or not isinstance(Q, int) or Q < 1:
            raise SpecError(where, f"meta automaton_states {Q!r} is not a state count",
                            "give a file written by satsynth")
        vp, cp = _values_and_inputs(arch, "v_product", "controller_product", (Q, n), where,
                                    "product state")
        if (cp < -1).any() or ((cp >= 0) & (vp <= 0)).any() or ((cp >= 0) & (vp >= 1)).any():
            raise SpecError(where, "controller_product has an input where V is 0 or 1, or a "
                            "negative index", "give a file written by satsynth")
        if (v > vp.max(axis=0)).any():
            raise SpecError(where, "v_lower exceeds every product state's v_product in a cell "
                            "(it is a minimum over the cell's first states)",
                            "give a file written by satsynth")
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    expected = cells_of(grid, read_partition(arch, meta, grid, where))
    if expected not in (None, n):
        raise SpecError(where, f"{n} cells on a grid (or partition) of {expected}",
                        "give a file written by satsynth")
    try:
        res = ProbabilityResult(v, c, float(meta["tolerance"]), int(meta["max_iterations"]),
                                int(meta["iterations"]), float(meta["residual"]),
                                meta.get("noise"), str(meta.get("method", "sort")),
                                v_product=vp, table_product=cp)
    except (KeyError, TypeError, ValueError) as exc:
        raise SpecError(where, f"has an incomplete or inconsistent meta entry ({exc})",
                        "give a file written by satsynth") from None
    return res, grid


def check_product_probability(res: ProbabilityResult, product_sets: dict, n_inputs: int,
                              where: str) -> None:
    """A run's ``probability.npz`` against its product sets (SPEC §9 with §11; ``{}``: a
    Büchi run, which must hold no product arrays): |Q| agrees, V = 1 and no step-two input on
    ``w_under_product``, inputs exist."""
    fix = "rerun `satsynth run SPEC --probability`"
    wp = product_sets.get("w_under_product")
    if wp is None:
        if res.v_product is not None:
            raise SpecError(where, "holds product values but the run is not a product run", fix)
        return
    if res.v_product is None or res.table_product is None:
        raise SpecError(where, "holds no product values (v_product) for a product run", fix)
    if res.v_product.shape != wp.shape:
        raise SpecError(where, f"v_product is {res.v_product.shape}, the product sets "
                        f"{wp.shape}", fix)
    if (res.v_product[wp] != 1).any() or (res.table_product[wp] != -1).any():
        raise SpecError(where, "on W_under_product V must be 1 and the step-two input -1", fix)
    if res.table_product.size and int(res.table_product.max()) >= n_inputs:
        raise SpecError(where, f"controller_product holds input {int(res.table_product.max())},"
                        f" the run has {n_inputs} inputs", fix)

