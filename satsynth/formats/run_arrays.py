"""The arrays of a run: ``sets.npz``, ``controller.npz`` and ``abstraction.npz``
(docs/file-formats.md), each written with its meta entry and read with every array checked —
the archive, the meta entry's shape, every array's dtype and shape, the grid, ids and indices
in range (:mod:`.npz`). :func:`satsynth.formats.runs.save_run` writes them into a run
directory; :func:`satsynth.formats.manifest.open_run` reads them back.
"""
from __future__ import annotations

import json
from typing import Any

import numpy as np

from ..abstraction.core import Abstraction, check_fu_in_fo
from ..abstraction.relation import BoxRelation, ListRelation, Relation
from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..synthesis.controller import NO_INPUT, Controller
from ..model.partition import Partition
from .npz import (VERSION, Source, check_box_relation, grid_from_json, grid_to_json, npz_array,
                  npz_meta, open_npz, savez, source_name, typed_array)
from .partition_npz import cells_of, partition_entries, read_meta, read_partition


def _int(meta: dict, key: str, where: str, lo: int = 1) -> int:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise SpecError(where, f"meta {key!r} = {v!r} is not an integer >= {lo}",
                        "give a file written by satsynth")
    return v


def _relation(arch, key: str, kind: Any, grid: Grid | None, N: int, U: int,
              where: str) -> Relation:
    sink = typed_array(arch, f"{key}_sink", where, "b", (N * U,)).copy()
    if kind == "box":
        if grid is None:
            raise SpecError(where, "box relations without a grid", "give a satsynth file")
        lo = npz_array(arch, f"{key}_lo", where)
        hi = npz_array(arch, f"{key}_hi", where)
        if lo.dtype.kind not in "iu" or hi.dtype.kind not in "iu":
            raise SpecError(where, f"{key}_lo/{key}_hi are not integer arrays", "give a satsynth file")
        check_box_relation(grid, N * U, lo, hi, f"{where}:{key}")
        return BoxRelation(grid, U, lo.astype(np.int32), hi.astype(np.int32), sink)
    if kind != "list":
        raise SpecError(where, f"relation {key!r} of unknown kind {kind!r}", "give a satsynth file")
    indptr = npz_array(arch, f"{key}_indptr", where)
    indices = npz_array(arch, f"{key}_indices", where)
    if indptr.dtype.kind not in "iu" or indices.dtype.kind not in "iu" or indptr.ndim != 1 \
            or indices.ndim != 1 or len(indptr) != N * U + 1:
        raise SpecError(where, f"{key}_indptr/{key}_indices are not CSR arrays of {N * U} pairs",
                        "give a satsynth file")
    if indptr[0] != 0 or indptr[-1] != len(indices) or (np.diff(indptr) < 0).any():
        raise SpecError(where, f"{key}_indptr is not a non-decreasing offset array",
                        "give a satsynth file")
    if len(indices) and (indices.min() < 0 or indices.max() >= N):
        raise SpecError(where, f"{key}_indices has a cell outside 0..{N - 1}", "give a satsynth file")
    return ListRelation(N, U, indptr.astype(np.int64), indices.astype(np.int64), sink)


# -- abstraction ----------------------------------------------------------------------------
def save_abstraction(a: Abstraction, path) -> None:
    """``abstraction.npz``: validity, targets, both relations (boxes or lists), Φ if kept."""
    arrays: dict[str, Any] = {"valid": a.valid, "b_under": a.b_under, "b_over": a.b_over}
    kinds = {}
    for key, rel in (("fo", a.f_over), ("fu", a.f_under)):
        arrays[f"{key}_sink"] = rel.sink
        if isinstance(rel, BoxRelation):
            kinds[key] = "box"
            arrays[f"{key}_lo"], arrays[f"{key}_hi"] = rel.lo, rel.hi
        elif isinstance(rel, ListRelation):
            kinds[key] = "list"
            arrays[f"{key}_indptr"], arrays[f"{key}_indices"] = rel.indptr, rel.indices
        else:
            raise InternalError(f"save_abstraction: unknown relation type {type(rel).__name__}")
    if a.phi_lo is not None:
        arrays["phi_lo"], arrays["phi_hi"] = a.phi_lo, a.phi_hi
    meta = {"format": "satsynth-abstraction", "version": VERSION, "n_cells": a.n_cells,
            "n_inputs": a.n_inputs, "relations": kinds, "grid": grid_to_json(a.grid),
            "inputs": a.inputs, "cell_names": a.cell_names, "info": a.info,
            "pair_order": "pair id = cell * n_inputs + input",
            "box_convention": "per pair and dimension an inclusive index range [lo, hi], "
                              "unwrapped on periodic dimensions; hi < lo in a dimension: empty"}
    savez(path, meta=json.dumps(meta), **arrays)


def load_abstraction(path: Source, where: str | None = None) -> Abstraction:
    """Read ``abstraction.npz`` (checked: the format, every array, and Fu ⊆ Fo)."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = npz_meta(arch, "satsynth-abstraction", where)
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    N, U = _int(meta, "n_cells", where), _int(meta, "n_inputs", where)
    if grid is not None and grid.size != N:
        raise SpecError(where, f"n_cells = {N} but the grid has {grid.size} cells",
                        "give a file written by satsynth")
    rel_kinds = meta.get("relations")
    if not isinstance(rel_kinds, dict):
        raise SpecError(where, "meta 'relations' is not an object", "give a satsynth file")
    valid = typed_array(arch, "valid", where, "b", (N,))
    b_under = typed_array(arch, "b_under", where, "b", (N,))
    b_over = typed_array(arch, "b_over", where, "b", (N,))
    rels = {key: _relation(arch, key, rel_kinds.get(key), grid, N, U, where)
            for key in ("fo", "fu")}
    phi_lo = phi_hi = None
    if "phi_lo" in arch.files:
        n = grid.dim if grid is not None else 0
        phi_lo = typed_array(arch, "phi_lo", where, "f", (N, U, n))
        phi_hi = typed_array(arch, "phi_hi", where, "f", (N, U, n))
    names = meta.get("cell_names")
    if names is not None and not (isinstance(names, list) and len(names) == N):
        raise SpecError(where, "meta 'cell_names' is not a list of one name per cell",
                        "give a satsynth file")
    info = meta.get("info")
    check_fu_in_fo(rels["fo"], rels["fu"], valid, f"{where}:fu")
    return Abstraction(N, U, valid, b_under, b_over, rels["fo"], rels["fu"], grid=grid,
                       inputs=_inputs(meta, U, where), cell_names=names, phi_lo=phi_lo,
                       phi_hi=phi_hi, info=info if isinstance(info, dict) else {})


def _inputs(meta: dict, U: int | None, where: str) -> list:
    inputs = meta.get("inputs")
    if not isinstance(inputs, list) or (U is not None and len(inputs) != U) or not inputs:
        raise SpecError(where, "meta 'inputs' is not a list of the inputs", "give a satsynth file")
    for u in inputs:
        if not (isinstance(u, str) or isinstance(u, list) and all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in u)):
            raise SpecError(where, f"meta 'inputs' holds {u!r}: not an input vector or name",
                            "give a satsynth file")
    return inputs


# -- sets and controller --------------------------------------------------------------------
def save_sets(sets: dict[str, np.ndarray], grid, path, cell_names=None,
              product: dict[str, np.ndarray] | None = None,
              partition: Partition | None = None) -> None:
    """``sets.npz``: one boolean cell mask per set name, with the grid; a product run (SPEC
    §11) adds its product sets, bool ``(|Q|, cells)`` (meta ``product_sets``,
    ``automaton_states``); a refined run (issue 21) is version 2, its masks over the cells of
    ``partition`` (:mod:`.partition_npz`; ``grid`` its base grid)."""
    head, part = partition_entries(partition)
    meta: dict[str, Any] = {"format": "satsynth-sets", "version": VERSION,
                            "grid": grid_to_json(grid), "sets": sorted(sets),
                            "cell_names": cell_names, **head}
    arrays: dict[str, Any] = {k: np.asarray(v, bool) for k, v in sets.items()}
    arrays.update(part)
    if product:
        clash = sorted(set(product) & set(sets))
        if clash:
            raise InternalError(f"save_sets: {clash} named as a cell set and a product set")
        meta["product_sets"] = sorted(product)
        meta["automaton_states"] = int(next(iter(product.values())).shape[0])
        arrays.update({k: np.asarray(v, bool) for k, v in product.items()})
    savez(path, meta=json.dumps(meta), **arrays)


def load_sets(path: Source, where: str | None = None) -> tuple[dict[str, np.ndarray], Grid | None]:
    """Read ``sets.npz``: (name → cell mask, grid); every mask boolean, one per cell (per
    partition cell of a refined run's version-2 file: :func:`load_partition`)."""
    sets, grid, _ = _load_sets(path, where)
    return sets, grid


def load_partition(path: Source, fmt: str = "satsynth-sets",
                   where: str | None = None) -> Partition | None:
    """The partition of a refined run's version-2 ``sets.npz`` (or of ``fmt``: the controller
    and the certificate), checked; None for a uniform run's file."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, fmt, where)
    return read_partition(arch, meta, grid_from_json(meta.get("grid"), f"{where}:grid"), where)


def _load_sets(path: Source, where: str | None):
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, "satsynth-sets", where)
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    part = read_partition(arch, meta, grid, where)
    names = meta.get("sets")
    if not isinstance(names, list) or not all(isinstance(k, str) and k != "meta" for k in names):
        raise SpecError(where, "meta 'sets' is not a list of set names", "give a satsynth file")
    cells = meta.get("cell_names")
    N = cells_of(grid, part)
    if N is None and isinstance(cells, list):
        N = len(cells)
    out = {}
    for k in names:
        if N is None:
            N = int(np.size(npz_array(arch, k, where)))
        out[k] = typed_array(arch, k, where, "b", (N,))
    return out, grid, part


def load_product_sets(path: Source, where: str | None = None) -> dict[str, np.ndarray]:
    """The product sets of ``sets.npz`` (SPEC §11): name → bool ``(|Q|, cells)``; ``{}`` for a
    Büchi run. Checked: the names, |Q| ≥ 1, every array's dtype and shape."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, "satsynth-sets", where)
    names = meta.get("product_sets")
    if names is None:
        return {}
    if not isinstance(names, list) or not all(isinstance(k, str) and k != "meta"
                                              for k in names):
        raise SpecError(where, "meta 'product_sets' is not a list of set names",
                        "give a satsynth file")
    Q = _int(meta, "automaton_states", where)
    cells, _ = load_sets(path, where)
    N = len(next(iter(cells.values()))) if cells else None
    out = {}
    for k in names:
        if N is None:
            N = int(np.shape(npz_array(arch, k, where))[-1])
        out[k] = typed_array(arch, k, where, "b", (Q, N))
    return out

def save_controller(c: Controller, path, allowed: np.ndarray | None = None) -> None:
    """``controller.npz``: the input index per cell (−1 outside W̲), the grid and the input
    vectors; with ``allowed`` (bool ``[N, U]``) also every input the controller may use per
    cell (a SCOTS controller may allow several; ``table`` then holds the lowest). A refined
    run's controller (``c.partition`` set, issue 21) is version 2 (:mod:`.partition_npz`)."""
    head, part = partition_entries(c.partition)
    meta: dict[str, Any] = {"format": "satsynth-controller", "version": VERSION,
                            "grid": grid_to_json(c.grid), "inputs": c.inputs,
                            "no_input": NO_INPUT, **head}
    arrays: dict[str, Any] = {"table": c.table, **part}
    if c.input_product is not None:       # the controller with memory (SPEC §11)
        arrays["input_product"] = np.asarray(c.input_product, dtype=np.int32)
        meta["automaton_states"] = int(c.input_product.shape[0])
    if allowed is not None:
        arrays["allowed"] = np.asarray(allowed, dtype=bool)
    savez(path, meta=json.dumps(meta), **arrays)


def load_controller(path: Source, where: str | None = None) -> Controller:
    """Read ``controller.npz`` as a :class:`~satsynth.synthesis.controller.Controller`: one
    input index per cell, each −1 (no input) or an index into the inputs."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, "satsynth-controller", where)
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    part = read_partition(arch, meta, grid, where)
    N = cells_of(grid, part)
    inputs = _inputs(meta, None, where)
    table = npz_array(arch, "table", where, None if N is None else (N,))
    if table.dtype.kind not in "iu" or table.ndim != 1:
        raise SpecError(where, f"'table' has dtype {table.dtype} and shape {table.shape}, "
                        "expected one integer per cell", "give a satsynth file")
    if N is not None and len(table) != N:
        raise SpecError(where, f"'table' has {len(table)} entries for a "
                        f"{'partition' if part is not None else 'grid'} of {N} "
                        "cells (too short or too long)", "give the controller of this grid")
    if len(table) and (table.min() < NO_INPUT or table.max() >= len(inputs)):
        raise SpecError(where, f"'table' holds input index {int(table.max())} or "
                        f"{int(table.min())}, outside -1..{len(inputs) - 1}",
                        "give a satsynth file")
    ctrl = Controller(grid, inputs, table.astype(np.int32), partition=part)
    if "input_product" in arch.files:      # a product run's controller (SPEC §11)
        Q = _int(meta, "automaton_states", where)
        ip = typed_array(arch, "input_product", where, "i", (Q, len(table)))
        if ip.size and (ip.min() < NO_INPUT or ip.max() >= len(inputs)):
            raise SpecError(where, f"'input_product' holds an input index outside "
                            f"-1..{len(inputs) - 1}", "give a satsynth file")
        ctrl.input_product = ip.astype(np.int32)
    return ctrl


def load_allowed(path: Source, where: str | None = None) -> np.ndarray | None:
    """The ``allowed`` array of ``controller.npz`` (bool ``[N, U]``), or None when the file
    has only the table (one input per cell); checked against the table and the inputs."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, "satsynth-controller", where)
    if "allowed" not in arch.files:
        return None
    n = len(npz_array(arch, "table", where))
    a = typed_array(arch, "allowed", where, "b", (n, len(_inputs(meta, None, where))))
    return a


__all__ = ["load_abstraction", "load_allowed", "load_controller", "load_partition",
           "load_product_sets", "load_sets",
           "save_abstraction", "save_controller", "save_sets"]
