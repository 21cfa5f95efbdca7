"""satsynth's own file formats (docs/file-formats.md): abstraction, sets, controller, summary,
and the run directory that holds them.

All are numpy ``.npz`` archives with a JSON ``meta`` entry (format name and version, the grid
with exact rational bounds as ``"p/q"`` strings, cell-id convention) plus plain arrays, so any
tool can read them with numpy alone. A run directory holds ``summary.json``, ``sets.npz``,
``controller.npz``, ``certificate.npz`` (:mod:`.certificate`), ``geometry.json``,
``probability.npz`` with ``--probability``, ``abstraction.npz`` with ``--save-abstraction``, and
``manifest.json``; :func:`save_run` writes it atomically and
:func:`satsynth.formats.manifest.open_run` reads it (:mod:`.manifest`). The other readers of
this floor (certificate, probability, geometry) use the same checked helpers
(:func:`open_npz`, :func:`npz_meta`, :func:`typed_array`).

Every reader checks what it reads — the archive, the meta entry's shape, every array's dtype
and shape, the grid, ids and indices in range — and raises a
:class:`~satsynth.errors.SpecError` naming the file and what is wrong (exit 2): a truncated,
corrupt or foreign file is bad input, never an internal error or a silently wrong answer.
"""
from __future__ import annotations

import json
import zipfile
import zlib
from fractions import Fraction
from pathlib import Path
from typing import IO, Any

import numpy as np

from ..abstraction.core import Abstraction, check_fu_in_fo
from ..synthesis.controller import NO_INPUT, Controller
from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..abstraction.relation import BoxRelation, ListRelation, Relation
from .geometry_file import write_geometry

VERSION = 1
CELL_ORDER = "flat id = i0 + n0*(i1 + n1*(i2 + ...)): dimension 0 varies fastest"
#: a grid read from a file may have at most this many cells (a corrupt size is refused before
#: anything of that size is allocated)
MAX_GRID_CELLS = 1 << 40

Source = str | Path | IO[bytes]


def grid_to_json(g: Grid | None):
    """A grid as JSON: exact rational bounds as ``"p/q"`` strings, cell counts, periodic flags, the
    cell-id convention."""
    if g is None:
        return None
    return {"lo": [str(v) for v in g.lo], "hi": [str(v) for v in g.hi], "n": list(g.n),
            "periodic": list(g.periodic), "cell_order": CELL_ORDER}


def grid_from_json(d, where: str = "grid") -> Grid | None:
    """The grid of :func:`grid_to_json` (None stays None: a finite abstraction), every field
    checked (``where`` names it in a message)."""
    if d is None:
        return None
    fix = "give a file written by satsynth"
    if not isinstance(d, dict):
        raise SpecError(where, f"expected an object, got {type(d).__name__}", fix)
    try:
        lo = [Fraction(v) for v in d["lo"]]
        hi = [Fraction(v) for v in d["hi"]]
        n = d["n"]
        per = d["periodic"]
    except KeyError as exc:
        raise SpecError(where, f"has no {exc.args[0]!r}", fix) from None
    except (TypeError, ValueError, ZeroDivisionError):
        raise SpecError(where, "lo/hi are not lists of rationals", fix) from None
    if not (isinstance(n, list) and isinstance(per, list)):
        raise SpecError(where, "n and periodic are not lists", fix)
    if not (len(lo) == len(hi) == len(n) == len(per) >= 1):
        raise SpecError(where, "lo, hi, n and periodic have different lengths", fix)
    if any(isinstance(k, bool) or not isinstance(k, int) or k < 1 for k in n):
        raise SpecError(where, f"cell counts {n} are not positive integers", fix)
    if any(not isinstance(p, bool) for p in per):
        raise SpecError(where, "periodic is not a list of booleans", fix)
    if any(b <= a for a, b in zip(lo, hi)):
        raise SpecError(where, "a dimension has hi <= lo", fix)
    if int(np.prod([float(k) for k in n])) > MAX_GRID_CELLS:
        raise SpecError(where, f"{n} cells is not a plausible grid", fix)
    return Grid(tuple(lo), tuple(hi), tuple(n), tuple(per))


def source_name(path: Source, where: str | None) -> str:
    """How a message names a file read from ``path`` (``where`` if given)."""
    return where or str(getattr(path, "name", path))


def open_npz(path: Source, where: str | None = None):
    """An npz archive (a path or a file object), or a SpecError saying why not."""
    name = source_name(path, where)
    if isinstance(path, (str, Path)):
        p = Path(path)
        if not p.exists():
            raise SpecError(name, "no such file", "check the path")
        if p.is_dir():
            raise SpecError(name, "is a directory, expected a .npz file", "give the file")
    try:
        return np.load(path, allow_pickle=False)
    except Exception as exc:  # corrupt, truncated, not a zip: bad input
        raise SpecError(name, f"cannot be read as .npz ({type(exc).__name__}: {exc})",
                        "give a file written by satsynth (it may be truncated or corrupt)") from None


def npz_array(arch, key: str, where: str) -> np.ndarray:
    """One array of an archive (decompressed here: a corrupt member is bad input)."""
    if key not in arch.files:
        raise SpecError(where, f"has no array {key!r}", "give a complete file written by satsynth")
    try:
        return arch[key]
    except (zipfile.BadZipFile, zlib.error, ValueError, EOFError, OSError, KeyError) as exc:
        raise SpecError(where, f"array {key!r} is corrupt ({type(exc).__name__}: {exc})",
                        "give a file written by satsynth (it may be truncated)") from None


def typed_array(arch, key: str, where: str, kind: str, shape: tuple) -> np.ndarray:
    """An array of dtype kind (``"b"`` bool, ``"i"`` integer, ``"f"`` float) and ``shape``."""
    a = npz_array(arch, key, where)
    ok = a.dtype.kind in ("iu" if kind == "i" else kind)
    if not ok:
        raise SpecError(where, f"array {key!r} has dtype {a.dtype}, expected "
                        f"{ {'b': 'bool', 'i': 'an integer type', 'f': 'float'}[kind] }",
                        "give a file written by satsynth")
    if a.shape != shape:
        raise SpecError(where, f"array {key!r} has shape {a.shape}, expected {shape}",
                        "give a file written by satsynth (of this run's grid)")
    return a


def npz_meta(arch, fmt: str, where: str) -> dict:
    """The checked JSON ``meta`` entry of an archive of format ``fmt`` (version ≤ ours)."""
    if "meta" not in arch.files:
        raise SpecError(where, "is not a satsynth file (no meta entry)",
                        "give a file written by satsynth")
    raw = npz_array(arch, "meta", where)
    try:
        meta = json.loads(str(raw[()]) if raw.shape == () else "")
    except ValueError:
        raise SpecError(where, "its meta entry is not JSON", "give a file written by satsynth") from None
    if not isinstance(meta, dict):
        raise SpecError(where, "its meta entry is not a JSON object", "give a file written by satsynth")
    if meta.get("format") != fmt:
        raise SpecError(where, f"is a {meta.get('format')!r} file, expected {fmt!r}",
                        "give the right file")
    v = meta.get("version", 0)
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(where, f"format version {v!r} is not an integer", "give a satsynth file")
    if v > VERSION:
        raise SpecError(where, f"format version {v} is newer than {VERSION}", "upgrade satsynth")
    return meta


def _int(meta: dict, key: str, where: str, lo: int = 1) -> int:
    v = meta.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise SpecError(where, f"meta {key!r} = {v!r} is not an integer >= {lo}",
                        "give a file written by satsynth")
    return v


def savez(path, **arrays) -> None:
    """``np.savez_compressed`` to exactly ``path`` (numpy would append ``.npz`` to a name
    without it)."""
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


# -- relations -------------------------------------------------------------------------------
def check_box_relation(grid: Grid, n_pairs: int, lo: np.ndarray, hi: np.ndarray,
                       where: str) -> None:
    """Index boxes ``(P, dim)`` inside the grid by the box convention (docs/file-formats.md):
    ``lo`` in ``[0, n)``; ``hi - lo < n``; ``hi < n`` on a non-periodic dimension."""
    if lo.shape != (n_pairs, grid.dim) or hi.shape != (n_pairs, grid.dim):
        raise SpecError(where, f"boxes of shape {lo.shape}/{hi.shape}, expected "
                        f"{(n_pairs, grid.dim)}", "one box per pair and dimension")
    n = np.array(grid.n)
    ne = (hi >= lo).all(axis=1)
    bad = ne & ((lo < 0).any(axis=1) | (lo >= n).any(axis=1) | (hi - lo >= n).any(axis=1)
                | ((hi >= n) & ~np.array(grid.periodic)).any(axis=1))
    if bad.any():
        p = int(np.flatnonzero(bad)[0])
        raise SpecError(where, f"pair {p}: box {lo[p].tolist()}..{hi[p].tolist()} is outside "
                        f"the grid {grid.n}", "see the box convention")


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
def save_sets(sets: dict[str, np.ndarray], grid, path, cell_names=None) -> None:
    """``sets.npz``: one boolean cell mask per set name, with the grid."""
    meta = {"format": "satsynth-sets", "version": VERSION, "grid": grid_to_json(grid),
            "sets": sorted(sets), "cell_names": cell_names}
    arrays: dict[str, Any] = {k: np.asarray(v, bool) for k, v in sets.items()}
    savez(path, meta=json.dumps(meta), **arrays)


def load_sets(path: Source, where: str | None = None) -> tuple[dict[str, np.ndarray], Grid | None]:
    """Read ``sets.npz``: (name → cell mask, grid); every mask boolean, one per cell."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = npz_meta(arch, "satsynth-sets", where)
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    names = meta.get("sets")
    if not isinstance(names, list) or not all(isinstance(k, str) and k != "meta" for k in names):
        raise SpecError(where, "meta 'sets' is not a list of set names", "give a satsynth file")
    cells = meta.get("cell_names")
    N = grid.size if grid is not None else len(cells) if isinstance(cells, list) else None
    out = {}
    for k in names:
        if N is None:
            N = int(np.size(npz_array(arch, k, where)))
        out[k] = typed_array(arch, k, where, "b", (N,))
    return out, grid


def save_controller(c: Controller, path, allowed: np.ndarray | None = None) -> None:
    """``controller.npz``: the input index per cell (−1 outside W̲), the grid and the input
    vectors; with ``allowed`` (bool ``[N, U]``) also every input the controller may use per
    cell (a SCOTS controller may allow several; ``table`` then holds the lowest)."""
    meta = {"format": "satsynth-controller", "version": VERSION, "grid": grid_to_json(c.grid),
            "inputs": c.inputs, "no_input": NO_INPUT}
    arrays: dict[str, Any] = {"table": c.table}
    if allowed is not None:
        arrays["allowed"] = np.asarray(allowed, dtype=bool)
    savez(path, meta=json.dumps(meta), **arrays)


def load_controller(path: Source, where: str | None = None) -> Controller:
    """Read ``controller.npz`` as a :class:`~satsynth.synthesis.controller.Controller`: one
    input index per cell, each −1 (no input) or an index into the inputs."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = npz_meta(arch, "satsynth-controller", where)
    grid = grid_from_json(meta.get("grid"), f"{where}:grid")
    inputs = _inputs(meta, None, where)
    table = npz_array(arch, "table", where)
    if table.dtype.kind not in "iu" or table.ndim != 1:
        raise SpecError(where, f"'table' has dtype {table.dtype} and shape {table.shape}, "
                        "expected one integer per cell", "give a satsynth file")
    if grid is not None and len(table) != grid.size:
        raise SpecError(where, f"'table' has {len(table)} entries for a grid of {grid.size} "
                        "cells (too short or too long)", "give the controller of this grid")
    if len(table) and (table.min() < NO_INPUT or table.max() >= len(inputs)):
        raise SpecError(where, f"'table' holds input index {int(table.max())} or "
                        f"{int(table.min())}, outside -1..{len(inputs) - 1}",
                        "give a satsynth file")
    return Controller(grid, inputs, table.astype(np.int32))


def load_allowed(path: Source, where: str | None = None) -> np.ndarray | None:
    """The ``allowed`` array of ``controller.npz`` (bool ``[N, U]``), or None when the file
    has only the table (one input per cell); checked against the table and the inputs."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = npz_meta(arch, "satsynth-controller", where)
    if "allowed" not in arch.files:
        return None
    n = len(npz_array(arch, "table", where))
    a = typed_array(arch, "allowed", where, "b", (n, len(_inputs(meta, None, where))))
    return a


def save_run(result, out_dir, save_abstraction_file: bool = False, force: bool = False,
             field_: str | None = None) -> Path:
    """A run directory, written atomically with its manifest (:class:`.manifest.RunWriter`):
    ``summary.json``, ``sets.npz``, ``controller.npz``, ``certificate.npz``, ``geometry.json``,
    ``probability.npz`` when the run did step two, and ``abstraction.npz`` if asked. An
    existing run is replaced only with ``force``; anything else there is never touched."""
    from . import manifest
    spec = result.system if getattr(result, "system", None) is not None else result.abstraction
    meta = manifest.manifest_meta(spec, result.abstraction.grid)
    out = Path(out_dir)
    from .probability import save_probability   # (it imports this module's grid_to_json)
    from . import certificate
    a = result.abstraction
    with manifest.RunWriter(out, meta, force=force, field_=field_) as tmp:
        summary = result.summary()
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
        save_sets(result.sets, a.grid, tmp / "sets.npz", a.cell_names)
        save_controller(result.controller, tmp / "controller.npz")
        if getattr(result, "certificate", None) is not None:   # (W̲, C, r), SPEC §10
            certificate.save(result.certificate, a.grid, result.controller.inputs,
                             tmp / certificate.FILE_NAME)
        write_geometry(result, tmp)
        if getattr(result, "probability", None) is not None:   # step two (SPEC §9)
            save_probability(result.probability, a.grid, tmp / "probability.npz")
        if save_abstraction_file:
            save_abstraction(a, tmp / "abstraction.npz")
    return out


def save_files(out_dir, meta: dict[str, Any], sets: dict[str, np.ndarray], grid: Grid | None,
               controller: Controller | None = None, force: bool = False,
               field_: str | None = None, allowed: np.ndarray | None = None) -> Path:
    """A run directory of sets (and a controller, with ``allowed`` every input it may use per
    cell) only — what ``scots-import`` writes — atomically with its manifest (``meta``:
    :func:`.manifest.manifest_meta`)."""
    from . import manifest
    out = Path(out_dir)
    with manifest.RunWriter(out, meta, force=force, field_=field_) as tmp:
        save_sets(sets, grid, tmp / "sets.npz")
        if controller is not None:
            save_controller(controller, tmp / "controller.npz", allowed)
    return out


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Fraction):
        return str(o)
    raise TypeError(type(o).__name__)


__all__ = ["CELL_ORDER", "VERSION", "check_box_relation", "grid_from_json", "grid_to_json",
           "load_abstraction", "load_allowed", "load_controller", "load_sets", "npz_array",
           "npz_meta", "open_npz", "savez", "typed_array", "save_abstraction",
           "save_controller", "save_files", "save_run", "save_sets"]
