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
import json
from pathlib import Path

import numpy as np

from ..abstraction.core import Abstraction, check_fu_in_fo
from ..errors import SpecError
from .runs import CELL_ORDER, grid_from_json, grid_to_json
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


def _ids(d, key, n, path) -> np.ndarray:
    ids = np.asarray(d.get(key, []), dtype=np.int64)
    if ids.ndim != 1 or (len(ids) and (ids.min() < 0 or ids.max() >= n)):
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
        lo = np.asarray(r["lo"], dtype=np.int32).reshape(N * U, grid.dim)
        hi = np.asarray(r["hi"], dtype=np.int32).reshape(N * U, grid.dim)
        n = np.array(grid.n)
        ne = (hi >= lo).all(axis=1)
        bad = ne & ((lo < 0).any(axis=1) | (lo >= n).any(axis=1) | (hi - lo >= n).any(axis=1)
                    | ((hi >= n) & ~np.array(grid.periodic)).any(axis=1))
        if bad.any():
            p = int(np.flatnonzero(bad)[0])
            raise SpecError(f"{path}:{key}", f"pair {p}: box {lo[p].tolist()}..{hi[p].tolist()} "
                            f"is outside the grid {grid.n}", "see the box convention")
        return BoxRelation(grid, U, lo, hi, sink)
    succ = r["successors"]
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
    if d.get("format") != FORMAT:
        raise SpecError(path, f"is a {d.get('format')!r} document, expected {FORMAT!r}",
                        "give a file written by `satsynth abstraction-export`")
    if d.get("version", 0) > VERSION:
        raise SpecError(path, f"version {d['version']} is newer than {VERSION}", "upgrade satsynth")
    N, U = int(d["n_cells"]), int(d["n_inputs"])
    grid = grid_from_json(d.get("grid"))
    if grid is not None and grid.size != N:
        raise SpecError(f"{path}:grid", f"{grid.size} cells but n_cells = {N}", "make them agree")
    valid = ~_ids(d, "removed", N, path)
    bu = _ids(d, "b_under", N, path) & valid
    bo = _ids(d, "b_over", N, path) & valid
    fo = _rel_from_json(d, "f_over", grid, N, U, path)
    fu = _rel_from_json(d, "f_under", grid, N, U, path)
    check_fu_in_fo(fo, fu, valid, f"{path}:f_under")
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=grid, inputs=d.get("inputs"),
                       cell_names=d.get("cell_names"), info=dict(d.get("info") or {}))


def save(a: Abstraction, path) -> Path:
    """Write the abstraction as JSON (gzip-compressed for a ``.gz`` path)."""
    p = Path(path)
    text = json.dumps(to_json(a), separators=(",", ":"))
    if p.suffix == ".gz":
        with gzip.open(p, "wt") as fh:
            fh.write(text)
    else:
        p.write_text(text)
    return p


def load(path) -> Abstraction:
    """Read an abstraction JSON file (``.json`` or ``.json.gz``), checked as :func:`from_json`
    does."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "check the path")
    try:
        if p.suffix == ".gz":
            with gzip.open(p, "rt") as fh:
                d = json.load(fh)
        else:
            d = json.loads(p.read_text())
    except (ValueError, OSError) as exc:
        raise SpecError(str(path), f"is not JSON ({exc})", "give an abstraction JSON file") from None
    return from_json(d, str(path))
