"""What identifies a run computed from an abstraction given directly (a finite spec, an
abstraction JSON file): :func:`abstraction_digest`, recorded in the run's manifest
(:mod:`.manifest`); a finite ``[spec]`` (SPEC §11) is part of it.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import BoxRelation, ListRelation
from .npz import grid_to_json


def abstraction_digest(a: Abstraction) -> str:
    """``"sha256:<hex>"`` of an abstraction's content (cells, targets, both relations, grid,
    inputs): the identity of a run computed from an abstraction given directly (a finite spec,
    an abstraction JSON file)."""
    h = hashlib.sha256(b"satsynth-abstraction-digest-1\0")
    head = {"n_cells": int(a.n_cells), "n_inputs": int(a.n_inputs), "grid": grid_to_json(a.grid),
            "inputs": a.inputs, "cell_names": a.cell_names,
            "relations": [type(r).__name__ for r in (a.f_over, a.f_under)]}
    h.update(json.dumps(head, sort_keys=True, default=str).encode())
    arrays = [a.valid, a.b_under, a.b_over]
    for r in (a.f_over, a.f_under):
        arrays.append(r.sink)
        if isinstance(r, BoxRelation):
            arrays += [r.lo, r.hi]
        elif isinstance(r, ListRelation):
            arrays += [r.indptr, r.indices]
    for arr in arrays:
        arr = np.ascontiguousarray(arr)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    if a.omega is not None:     # a finite [spec] (SPEC §11); absent: the digest it always was
        aut = a.omega.automaton
        h.update(json.dumps({"aps": list(aut.aps), "init": aut.init,
                             "delta": aut.delta.tolist(), "priority": aut.priority.tolist(),
                             "labels": [[p, list(c)] for p, c in a.omega.labels]}).encode())
    return "sha256:" + h.hexdigest()


__all__ = ["abstraction_digest"]
