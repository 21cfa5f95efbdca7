"""satsynth's own file formats (docs/file-formats.md): abstraction, sets, controller, summary.

All are numpy ``.npz`` archives with a JSON ``meta`` entry (format name and version, the grid
with exact rational bounds as ``"p/q"`` strings, cell-id convention) plus plain arrays, so any
tool can read them with numpy alone. A run directory holds ``summary.json``, ``sets.npz``,
``controller.npz``, ``certificate.npz`` (:mod:`.certificate`), ``geometry.json``, and
``probability.npz`` with ``--probability`` and ``abstraction.npz`` with ``--save-abstraction``.
"""
from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..abstraction.core import Abstraction, check_fu_in_fo
from ..synthesis.controller import Controller
from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..abstraction.relation import BoxRelation, ListRelation, Relation
from .geometry_file import write_geometry

VERSION = 1
CELL_ORDER = "flat id = i0 + n0*(i1 + n1*(i2 + ...)): dimension 0 varies fastest"


def grid_to_json(g: Grid | None):
    """A grid as JSON: exact rational bounds as ``"p/q"`` strings, cell counts, periodic flags, the
    cell-id convention."""
    if g is None:
        return None
    return {"lo": [str(v) for v in g.lo], "hi": [str(v) for v in g.hi], "n": list(g.n),
            "periodic": list(g.periodic), "cell_order": CELL_ORDER}


def grid_from_json(d) -> Grid | None:
    """The grid of :func:`grid_to_json` (None stays None: a finite abstraction)."""
    if d is None:
        return None
    return Grid(tuple(Fraction(v) for v in d["lo"]), tuple(Fraction(v) for v in d["hi"]),
                tuple(int(v) for v in d["n"]), tuple(bool(v) for v in d["periodic"]))


def _meta(arch, fmt: str, path) -> dict:
    if "meta" not in arch:
        raise SpecError(str(path), "is not a satsynth file (no meta entry)",
                        "give a file written by satsynth")
    meta = json.loads(str(arch["meta"]))
    if meta.get("format") != fmt:
        raise SpecError(str(path), f"is a {meta.get('format')!r} file, expected {fmt!r}",
                        "give the right file")
    if meta.get("version", 0) > VERSION:
        raise SpecError(str(path), f"format version {meta['version']} is newer than {VERSION}",
                        "upgrade satsynth")
    return meta


def _open(path):
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "check the path")
    try:
        return np.load(p, allow_pickle=False)
    except Exception as exc:  # corrupt archive: bad input
        raise SpecError(str(path), f"cannot be read as .npz ({exc})", "give a satsynth file") from None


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
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)


def load_abstraction(path) -> Abstraction:
    """Read ``abstraction.npz`` (checked: the format, and Fu ⊆ Fo)."""
    arch = _open(path)
    meta = _meta(arch, "satsynth-abstraction", path)
    grid = grid_from_json(meta["grid"])
    N, U = meta["n_cells"], meta["n_inputs"]
    rels: dict[str, Relation] = {}
    for key in ("fo", "fu"):
        if meta["relations"][key] == "box":
            if grid is None:
                raise SpecError(str(path), "box relations without a grid", "give a satsynth file")
            rels[key] = BoxRelation(grid, U, arch[f"{key}_lo"], arch[f"{key}_hi"],
                                    arch[f"{key}_sink"].copy())
        else:
            rels[key] = ListRelation(N, U, arch[f"{key}_indptr"], arch[f"{key}_indices"],
                                     arch[f"{key}_sink"].copy())
    check_fu_in_fo(rels["fo"], rels["fu"], arch["valid"], f"{path}:fu")
    return Abstraction(N, U, arch["valid"], arch["b_under"], arch["b_over"], rels["fo"],
                       rels["fu"], grid=grid, inputs=meta["inputs"],
                       cell_names=meta["cell_names"],
                       phi_lo=arch["phi_lo"] if "phi_lo" in arch else None,
                       phi_hi=arch["phi_hi"] if "phi_hi" in arch else None, info=meta["info"])


# -- sets and controller --------------------------------------------------------------------
def save_sets(sets: dict[str, np.ndarray], grid, path, cell_names=None) -> None:
    """``sets.npz``: one boolean cell mask per set name, with the grid."""
    meta = {"format": "satsynth-sets", "version": VERSION, "grid": grid_to_json(grid),
            "sets": sorted(sets), "cell_names": cell_names}
    arrays: dict[str, Any] = {k: np.asarray(v, bool) for k, v in sets.items()}
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)


def load_sets(path) -> tuple[dict[str, np.ndarray], Grid | None]:
    """Read ``sets.npz``: (name → cell mask, grid)."""
    arch = _open(path)
    meta = _meta(arch, "satsynth-sets", path)
    return {k: arch[k] for k in meta["sets"]}, grid_from_json(meta["grid"])


def save_controller(c: Controller, path, allowed: np.ndarray | None = None) -> None:
    """``controller.npz``: the input index per cell (−1 outside W̲), the grid and the input
    vectors; with ``allowed`` (bool ``[N, U]``) also every input the controller may use per
    cell (a SCOTS controller may allow several; ``table`` then holds the lowest)."""
    meta = {"format": "satsynth-controller", "version": VERSION, "grid": grid_to_json(c.grid),
            "inputs": c.inputs, "no_input": -1}
    arrays: dict[str, Any] = {"table": c.table}
    if allowed is not None:
        arrays["allowed"] = np.asarray(allowed, dtype=bool)
    np.savez_compressed(path, meta=json.dumps(meta), **arrays)


def load_controller(path) -> Controller:
    """Read ``controller.npz`` as a :class:`~satsynth.synthesis.controller.Controller`."""
    arch = _open(path)
    meta = _meta(arch, "satsynth-controller", path)
    return Controller(grid_from_json(meta["grid"]), meta["inputs"], arch["table"])


def load_allowed(path) -> np.ndarray | None:
    """The ``allowed`` array of ``controller.npz`` (bool ``[N, U]``), or None when the file
    has only the table (one input per cell)."""
    arch = _open(path)
    _meta(arch, "satsynth-controller", path)
    if "allowed" not in arch:
        return None
    a = arch["allowed"]
    if a.ndim != 2 or a.dtype.kind != "b" or a.shape[0] != len(arch["table"]):
        raise SpecError(f"{path}:allowed", f"has dtype {a.dtype} and shape {a.shape}",
                        "give a bool array of shape (cells, inputs)")
    return a


def save_run(result, out_dir, save_abstraction_file: bool = False) -> Path:
    """A run directory: ``summary.json``, ``sets.npz``, ``controller.npz`` (and ``abstraction.npz``
    if asked; ``probability.npz`` when the run did step two)."""
    from .probability import save_probability   # (it imports this module's grid_to_json)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = result.summary()
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
    save_sets(result.sets, result.abstraction.grid, out / "sets.npz",
              result.abstraction.cell_names)
    save_controller(result.controller, out / "controller.npz")
    if getattr(result, "certificate", None) is not None:   # (W̲, C, r), SPEC §10
        from . import certificate
        certificate.save(result.certificate, result.abstraction.grid, result.controller.inputs,
                         out / certificate.FILE_NAME)
    if save_abstraction_file:
        save_abstraction(result.abstraction, out / "abstraction.npz")
    write_geometry(result, out)
    if getattr(result, "probability", None) is not None:   # step two (SPEC §9)
        save_probability(result.probability, result.abstraction.grid, out / "probability.npz")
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
