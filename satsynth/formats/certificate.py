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
from ..model.partition import Partition
from ..synthesis.certificate import NO_RANK, Certificate
from ..synthesis.controller import NO_INPUT
from .npz import (Source, grid_from_json, grid_to_json, npz_array, open_npz, source_name,
                  typed_array)
from .partition_npz import cells_of, partition_entries, read_meta, read_partition

FORMAT = "satsynth-certificate"
VERSION = 1
FILE_NAME = "certificate.npz"


def save(cert: Certificate, grid: Grid | None, inputs: list | None, path,
         partition: Partition | None = None) -> Path:
    """Write a certificate (``inputs``: the input vectors, as in controller.npz); over the cells
    of ``partition`` (a refined run, issue 21: version 2, ``grid`` its base grid) if given."""
    head, part = partition_entries(partition)
    meta = {"format": FORMAT, "version": VERSION, "grid": grid_to_json(grid),
            "inputs": inputs, "no_input": NO_INPUT, "no_rank": NO_RANK,
            "rank": "per cell of W̲ the μ-level at which it enters Z in the last outer "
                    "iteration of W̲'s ν-loop; 0 exactly on B̲ ∩ W̲",
            "info": cert.info, **head}
    arrays: dict[str, Any] = {**part, "w_under": np.asarray(cert.w_under, dtype=bool),
                              "table": np.asarray(cert.table, dtype=np.int32),
                              "rank": np.asarray(cert.rank, dtype=np.int32)}
    if cert.allowed is not None:
        arrays["allowed"] = np.asarray(cert.allowed, dtype=bool)
    p = Path(path)
    np.savez_compressed(p, meta=json.dumps(meta), **arrays)
    return p


def load(path: Source, where: str | None = None) -> tuple[Certificate, Grid | None, list | None]:
    """Read ``certificate.npz`` (a path, or the checked bytes of a run directory's file with
    ``where`` naming it): (certificate, grid, input vectors), every field checked. A refined
    run's certificate (version 2) is over its partition's cells: :func:`load_partition`."""
    cert, grid, inputs, _ = load_with_partition(path, where)
    return cert, grid, inputs


def load_with_partition(path: Source, where: str | None = None
                        ) -> tuple[Certificate, Grid | None, list | None, Partition | None]:
    """:func:`load` and the partition of a version-2 file (None for version 1)."""
    where = source_name(path, where)
    arch = open_npz(path, where)
    meta = read_meta(arch, FORMAT, where)
    grid = grid_from_json(meta.get("grid"), f"{where}:meta.grid")
    part = read_partition(arch, meta, grid, where)
    N = cells_of(grid, part)
    # (the grid's size checked on the header, before the array is decompressed: issue 19 E6)
    w = npz_array(arch, "w_under", where, None if N is None else (N,))
    if w.ndim != 1 or w.dtype.kind != "b":
        raise SpecError(f"{where}:w_under", f"has dtype {w.dtype} and shape {w.shape}",
                        "give a 1-D bool array, one entry per grid cell")
    n = len(w)
    table = typed_array(arch, "table", where, "i", (n,))
    rank = typed_array(arch, "rank", where, "i", (n,))
    for key, v, hint in (("table", table, "an input index, -1 for none"),
                         ("rank", rank, "a rank >= 0 on W_under, -1 outside")):
        if n and (int(v.min()) < -1 or int(v.max()) > np.iinfo(np.int32).max):
            bad = int(v.min()) if int(v.min()) < -1 else int(v.max())
            raise SpecError(f"{where}:{key}", f"holds {bad}", f"give {hint}")   # before int32
    inputs = meta.get("inputs")
    if inputs is not None and not isinstance(inputs, list):
        raise SpecError(f"{where}:meta.inputs", "is not a list of input vectors",
                        "write the inputs as in controller.npz")
    allowed = None
    if "allowed" in arch.files:
        allowed = npz_array(arch, "allowed", where)
        if allowed.ndim != 2 or allowed.shape[0] != n or allowed.dtype.kind != "b" or (
                inputs is not None and allowed.shape[1] != len(inputs)):
            raise SpecError(f"{where}:allowed", f"has dtype {allowed.dtype} and shape "
                            f"{allowed.shape}", f"give a bool array of shape ({n}, inputs)")
    if N is not None and N != n:
        raise SpecError(f"{where}:w_under", f"has {n} cells but the grid has {N}",
                        "give one entry per grid cell")
    info = meta.get("info") or {}
    if not isinstance(info, dict):
        raise SpecError(f"{where}:meta.info", "is not an object", "write info as a JSON object")
    cert = Certificate(w.astype(bool), table.astype(np.int32), rank.astype(np.int32), allowed,
                       dict(info))
    return cert, grid, inputs, part
