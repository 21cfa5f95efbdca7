"""The abstraction as one JSON document, so any tool can recompute the fixed points (docs/scots-interop.md).

Format ``satsynth-abstraction-json``, version 1 (a ``.json.gz`` path is gzip-compressed)::

    {"format": "satsynth-abstraction-json", "version": 1,
     "n_cells": N, "n_inputs": M,
     "grid": {"lo": ["p/q", ...], "hi": [...], "n": [...], "periodic": [...],
              "cell_order": "..."} | null,
     "inputs": [[...], ...] | ["a", ...], "cell_names": [...] | null,
     "pair_order": "pair id = cell * n_inputs + input",
     "removed": [cell ids that are not states (obstacles): they belong to the sink],
     "b_under": [cell ids], "b_over": [cell ids],
     "f_over":  RELATION, "f_under": RELATION,
     "info": {...}}

    RELATION = {"kind": "box", "lo": [[i_0, ..., i_{n-1}] per pair], "hi": [...],
                "sink": [pair ids whose successor set contains the sink]}
             | {"kind": "list", "successors": [[cell ids] per pair], "sink": [pair ids]}

A box is inclusive per dimension, unwrapped on periodic dimensions (``lo`` in ``[0, n)``, ``hi``
may exceed ``n - 1`` and wraps modulo n); ``hi < lo`` in some dimension is the empty box. Pairs of
removed cells are present (every pair has an entry) but never used. Cell ids: dimension 0 varies
fastest. ``satsynth abstraction-export`` writes it, ``satsynth abstraction-run`` reads it and
computes every set and the controller on any backend (:mod:`satsynth.cli.interop`).
"""
from __future__ import annotations

import gzip
import io
import json
import zlib
from pathlib import Path

import numpy as np

from ..abstraction.core import Abstraction, check_fu_in_fo
from ..errors import SpecError
from ..model.input_files import read_input
from ..synthesis.resources import available_memory, fmt_bytes
from .atomic import atomic_file
from .npz import CELL_ORDER, check_box_relation, grid_from_json, grid_to_json
from ..abstraction.relation import BoxRelation, ListRelation

FORMAT = "satsynth-abstraction-json"
VERSION = 1


def _rel_to_json(rel) -> dict:
    sink = np.flatnonzero(rel.sink).tolist()
    if isinstance(rel, BoxRelation):
        return {"kind": "box", "lo": rel.lo.tolist(), "hi": rel.hi.tolist(), "sink": sink}
    succ = [rel.indices[a:b].tolist() for a, b in zip(rel.indptr[:-1], rel.indptr[1:])]
    return {"kind": "list", "successors": succ, "sink": sink}


def to_json(a: Abstraction) -> dict:
    """The abstraction as the JSON document of this module's format (a dict)."""
    return {
        "format": FORMAT, "version": VERSION, "n_cells": int(a.n_cells), "n_inputs": int(a.n_inputs),
        "grid": grid_to_json(a.grid), "inputs": a.inputs, "cell_names": a.cell_names,
        "pair_order": "pair id = cell * n_inputs + input", "cell_order": CELL_ORDER,
        "removed": np.flatnonzero(~a.valid).tolist(),
        "b_under": np.flatnonzero(a.b_under).tolist(), "b_over": np.flatnonzero(a.b_over).tolist(),
        "f_over": _rel_to_json(a.f_over), "f_under": _rel_to_json(a.f_under),
        "info": {k: v for k, v in a.info.items() if _jsonable(v)},
    }


def _jsonable(v) -> bool:
    try:
        json.dumps(v)
        return True
    except TypeError:
        return False


def _int_array(v, where: str, ndim: int) -> np.ndarray:
    """A JSON list (of lists) of integers as an int64 array of ``ndim`` dimensions."""
    ok = isinstance(v, list) and all(isinstance(x, int) and not isinstance(x, bool) for x in
                                     (v if ndim == 1 else (y for r in v if isinstance(r, list)
                                                           for y in r)))
    if ndim == 2:
        ok = ok and all(isinstance(r, list) for r in v)
    try:
        arr = np.asarray(v, dtype=np.int64) if ok else None
    except (ValueError, OverflowError):
        arr = None
    if arr is None or arr.ndim != ndim and not (ndim == 2 and arr.size == 0):
        raise SpecError(where, f"expected a list{' of lists' if ndim == 2 else ''} of integers",
                        "see the format (docs/scots-interop.md)")
    return arr


def _ids(d, key, n, path) -> np.ndarray:
    ids = _int_array(d.get(key, []), f"{path}:{key}", 1)
    if len(ids) and (ids.min() < 0 or ids.max() >= n):
        raise SpecError(f"{path}:{key}", f"ids outside 0..{n - 1}", "give valid ids")
    m = np.zeros(n, dtype=bool)
    m[ids] = True
    return m


def _rel_from_json(d, key, grid, N, U, path):
    r = d.get(key)
    if not isinstance(r, dict) or r.get("kind") not in ("box", "list"):
        raise SpecError(f"{path}:{key}", "missing or without kind 'box'/'list'", "see the format")
    sink = _ids(r, "sink", N * U, f"{path}:{key}")
    if r["kind"] == "box":
        if grid is None:
            raise SpecError(f"{path}:{key}", "box relations need a grid", "give grid or use kind 'list'")
        lo = _int_array(r.get("lo"), f"{path}:{key}.lo", 2).reshape(-1, grid.dim) \
            if isinstance(r.get("lo"), list) and len(r["lo"]) == N * U else None
        hi = _int_array(r.get("hi"), f"{path}:{key}.hi", 2).reshape(-1, grid.dim) \
            if isinstance(r.get("hi"), list) and len(r["hi"]) == N * U else None
        if lo is None or hi is None or lo.shape != (N * U, grid.dim) or hi.shape != lo.shape:
            raise SpecError(f"{path}:{key}", f"lo and hi must hold {N * U} boxes of "
                            f"{grid.dim} indices", "one box per pair")
        check_box_relation(grid, N * U, lo, hi, f"{path}:{key}")
        return BoxRelation(grid, U, lo.astype(np.int32), hi.astype(np.int32), sink)
    succ = r.get("successors")
    if not isinstance(succ, list) or not all(isinstance(x, list) for x in succ):
        raise SpecError(f"{path}:{key}", "successors is not a list of lists",
                        "one list of cell ids per pair")
    if len(succ) != N * U:
        raise SpecError(f"{path}:{key}", f"{len(succ)} successor lists for {N * U} pairs",
                        "one list per pair, pair id = cell * n_inputs + input")
    for s in succ:
        if any((not isinstance(c, int)) or c < 0 or c >= N for c in s):
            raise SpecError(f"{path}:{key}", f"a successor outside 0..{N - 1}", "give cell ids")
    return ListRelation.from_lists(N, U, succ, sink.tolist())


def from_json(d: dict, path: str = "<json>") -> Abstraction:
    """An abstraction from a JSON document, every field checked (ids in range, boxes inside the
    grid, Fu ⊆ Fo)."""
    if not isinstance(d, dict):
        raise SpecError(path, f"holds a JSON {type(d).__name__}, not an object",
                        "give a file written by `satsynth abstraction-export`")
    if d.get("format") != FORMAT:
        raise SpecError(path, f"is a {d.get('format')!r} document, expected {FORMAT!r}",
                        "give a file written by `satsynth abstraction-export`")
    v = d.get("version", 0)
    if isinstance(v, bool) or not isinstance(v, int):
        raise SpecError(f"{path}:version", f"{v!r} is not an integer", "see the format")
    if v > VERSION:
        raise SpecError(path, f"version {v} is newer than {VERSION}", "upgrade satsynth")
    for key in ("n_cells", "n_inputs"):
        x = d.get(key)
        if isinstance(x, bool) or not isinstance(x, int) or not 1 <= x <= 1 << 31:
            raise SpecError(f"{path}:{key}", f"{x!r} is not a positive integer", "see the format")
    N, U = int(d["n_cells"]), int(d["n_inputs"])
    grid = grid_from_json(d.get("grid"), f"{path}:grid")
    if grid is not None and grid.size != N:
        raise SpecError(f"{path}:grid", f"{grid.size} cells but n_cells = {N}", "make them agree")
    valid = ~_ids(d, "removed", N, path)
    bu = _ids(d, "b_under", N, path) & valid
    bo = _ids(d, "b_over", N, path) & valid
    fo = _rel_from_json(d, "f_over", grid, N, U, path)
    fu = _rel_from_json(d, "f_under", grid, N, U, path)
    check_fu_in_fo(fo, fu, valid, f"{path}:f_under")
    inputs = d.get("inputs")
    if inputs is not None and not (isinstance(inputs, list) and len(inputs) == U):
        raise SpecError(f"{path}:inputs", f"is not a list of {U} inputs", "see the format")
    names = d.get("cell_names")
    if names is not None and not (isinstance(names, list) and len(names) == N
                                  and all(isinstance(c, str) for c in names)):
        raise SpecError(f"{path}:cell_names", f"is not a list of {N} names", "see the format")
    info = d.get("info")
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=grid, inputs=inputs,
                       cell_names=names, info=dict(info) if isinstance(info, dict) else {})


def save(a: Abstraction, path) -> Path:
    """Write the abstraction as JSON (gzip-compressed for a ``.gz`` path)."""
    p = Path(path)
    text = json.dumps(to_json(a), separators=(",", ":"))
    with atomic_file(p) as tmp:
        if p.suffix == ".gz":
            with gzip.open(tmp, "wt") as fh:
                fh.write(text)
        else:
            tmp.write_text(text)
    return p


#: bytes of parsed Python objects per byte of JSON text (lists of small integers: measured
#: ≈ 10 with ``tracemalloc``; rounded up for the arrays built from them)
JSON_OBJECT_FACTOR = 16
_CHUNK = 1 << 20


def _json_text(p: Path, where: str) -> bytes:
    """The JSON text of ``p`` — read through :func:`~satsynth.model.input_files.read_input`
    (a stream that never ends is refused), decompressed chunk by chunk for a ``.gz`` — refused
    (SpecError naming the file and the limit) once it exceeds what its parsed objects could
    take of the memory available (:data:`JSON_OBJECT_FACTOR`): a few MB of gzip can hold GBs
    of text."""
    raw = read_input(p, where)
    budget = available_memory()
    limit = None if budget is None else budget // JSON_OBJECT_FACTOR

    def check(size: int) -> None:
        if limit is not None and size > limit:
            raise SpecError(where, f"holds more than {fmt_bytes(limit)} of JSON text, which "
                            f"would take more than the {fmt_bytes(budget or 0)} of memory "
                            "available once parsed", "give a smaller abstraction file (or "
                            "free some memory)")
    if p.suffix != ".gz":
        check(len(raw))
        return raw
    out = bytearray()
    with gzip.GzipFile(fileobj=io.BytesIO(raw)) as fh:
        while chunk := fh.read(_CHUNK):
            out += chunk
            check(len(out))
    return bytes(out)


def load(path) -> Abstraction:
    """Read an abstraction JSON file (``.json`` or ``.json.gz``), checked as :func:`from_json`
    does."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "check the path")
    if p.is_dir():
        raise SpecError(str(path), "is a directory, expected an abstraction JSON file",
                        "give the file")
    try:
        d = json.loads(_json_text(p, str(path)).decode("utf-8"))
    except (EOFError, zlib.error, gzip.BadGzipFile) as exc:
        raise SpecError(str(path), f"is not a complete gzip file ({type(exc).__name__}: {exc})",
                        "give an abstraction JSON file (it may be truncated)") from None
    except SpecError:    # (a stream that does not end, text too large: said as it is)
        raise
    except (ValueError, OSError, RecursionError) as exc:
        raise SpecError(str(path), f"is not JSON ({type(exc).__name__}: {exc})",
                        "give an abstraction JSON file") from None
    return from_json(d, str(path))
