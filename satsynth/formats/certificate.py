"""``certificate.npz``: the certificate ``(W̲, C, r)`` of a run's almost-sure claim (SPEC §10;
docs/file-formats.md, "certificate.npz"), written by ``satsynth run`` next to the controller and
read by ``satsynth check``.

A numpy archive with a JSON ``meta`` entry (format ``"satsynth-certificate"``, version 1, the
grid as in sets.npz, the input vectors, the conventions) and the arrays ``w_under`` (bool[N]),
``table`` (int32[N], −1 outside W̲), ``rank`` (int32[N], −1 outside W̲) and, optionally,
``allowed`` (bool[N, U]: every input the controller may use). Another tool writes one with numpy
alone; :func:`load` checks every field and raises :class:`~satsynth.errors.SpecError` naming it.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import SpecError
from ..model.grid import Grid
from ..synthesis.certificate import NO_RANK, Certificate
from ..synthesis.controller import NO_INPUT
from .runs import grid_from_json, grid_to_json

FORMAT = "satsynth-certificate"
VERSION = 1
FILE_NAME = "certificate.npz"


def save(cert: Certificate, grid: Grid | None, inputs: list | None, path) -> Path:
    """Write a certificate (``inputs``: the input vectors, as in controller.npz)."""
    meta = {"format": FORMAT, "version": VERSION, "grid": grid_to_json(grid),
            "inputs": inputs, "no_input": NO_INPUT, "no_rank": NO_RANK,
            "rank": "per cell of W̲ the μ-level at which it enters Z in the last outer "
                    "iteration of W̲'s ν-loop; 0 exactly on B̲ ∩ W̲",
            "info": cert.info}
    arrays: dict[str, Any] = {"w_under": np.asarray(cert.w_under, dtype=bool),
                              "table": np.asarray(cert.table, dtype=np.int32),
                              "rank": np.asarray(cert.rank, dtype=np.int32)}
    if cert.allowed is not None:
        arrays["allowed"] = np.asarray(cert.allowed, dtype=bool)
    p = Path(path)
    np.savez_compressed(p, meta=json.dumps(meta), **arrays)
    return p


def load(path) -> tuple[Certificate, Grid | None, list | None]:
    """Read ``certificate.npz``: (certificate, grid, input vectors), every field checked."""
    p = Path(path)
    if not p.exists():
        raise SpecError(str(path), "no such file", "check the path")
    try:
        arch = np.load(p, allow_pickle=False)
        meta = json.loads(str(arch["meta"]))
    except Exception as exc:   # corrupt archive or meta: bad input
        raise SpecError(str(path), f"cannot be read as a satsynth certificate ({exc})",
                        "give a certificate.npz written by `satsynth run` or by the format "
                        "of docs/file-formats.md") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        got = meta.get("format") if isinstance(meta, dict) else None
        raise SpecError(str(path), f"is a {got!r} file, expected {FORMAT!r}",
                        "give a certificate.npz")
    if int(meta.get("version", 0)) > VERSION:
        raise SpecError(str(path), f"format version {meta['version']} is newer than {VERSION}",
                        "upgrade satsynth")
    arrays = {}
    for key, kind in (("w_under", "b"), ("table", "i"), ("rank", "i")):
        if key not in arch:
            raise SpecError(f"{path}:{key}", "missing", "a certificate has w_under, table, rank")
        v = arch[key]
        if v.ndim != 1 or v.dtype.kind not in (kind, "b" if kind == "b" else "u"):
            raise SpecError(f"{path}:{key}", f"has dtype {v.dtype} and shape {v.shape}",
                            "give a 1-D " + ("bool" if kind == "b" else "integer") + " array")
        arrays[key] = v
    n = len(arrays["w_under"])
    for key in ("table", "rank"):
        if len(arrays[key]) != n:
            raise SpecError(f"{path}:{key}", f"has {len(arrays[key])} entries for {n} cells",
                            "give one entry per grid cell")
    allowed = None
    if "allowed" in arch:
        allowed = arch["allowed"]
        if allowed.ndim != 2 or allowed.shape[0] != n or allowed.dtype.kind != "b":
            raise SpecError(f"{path}:allowed", f"has dtype {allowed.dtype} and shape "
                            f"{allowed.shape}", f"give a bool array of shape ({n}, inputs)")
    try:
        grid = grid_from_json(meta.get("grid"))
    except (KeyError, TypeError, ValueError, ZeroDivisionError) as exc:
        raise SpecError(f"{path}:meta.grid", f"is not a grid ({exc})",
                        "write it as in sets.npz") from None
    if grid is not None and grid.size != n:
        raise SpecError(f"{path}:w_under", f"has {n} cells but the grid has {grid.size}",
                        "give one entry per grid cell")
    cert = Certificate(arrays["w_under"].astype(bool), arrays["table"].astype(np.int32),
                       arrays["rank"].astype(np.int32), allowed,
                       dict(meta.get("info") or {}))
    return cert, grid, meta.get("inputs")
