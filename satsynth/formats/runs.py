"""A run directory, written as one thing (docs/file-formats.md): the top of the formats floor,
composing the per-file formats beneath it.

A run directory holds ``summary.json``, ``sets.npz``, ``controller.npz`` (:mod:`.run_arrays`),
``certificate.npz`` (:mod:`.certificate`), ``geometry.json`` (:mod:`.geometry_file`),
``automaton.hoa`` for a spec with an automaton (SPEC §11; the HOA of the converted automaton),
``probability.npz`` with ``--probability`` (:mod:`.probability`), ``abstraction.npz`` with
``--save-abstraction``, and ``manifest.json``; :func:`save_run` writes it atomically through
:class:`.manifest.RunWriter` and :func:`satsynth.formats.manifest.open_run` reads it.

This module is also the public face of the file formats: the readers and writers of the run's
arrays (:func:`load_sets`, :func:`load_controller`, :func:`load_abstraction`, …) and the checked
npz helpers (:func:`open_npz`, :func:`npz_meta`, :func:`typed_array`, …) are importable from
here, where they have always been documented.
"""
from __future__ import annotations

import json
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from ..model.grid import Grid
from ..synthesis.controller import Controller
from . import certificate, manifest
from .automaton_file import NAME as AUTOMATON, write_automaton
from .geometry_file import write_geometry
from .npz import (CELL_ORDER, VERSION, check_box_relation, grid_from_json, grid_to_json,
                  npz_array, npz_meta, open_npz, savez, typed_array)
from .probability import save_probability
from .run_arrays import (load_abstraction, load_allowed, load_controller, load_partition,
                         load_sets, save_abstraction, save_controller, save_sets)


def save_run(result, out_dir, save_abstraction_file: bool = False, force: bool = False,
             field_: str | None = None, partition=None, summary: dict | None = None) -> Path:
    """A run directory, written atomically with its manifest (:class:`.manifest.RunWriter`):
    ``summary.json``, ``sets.npz``, ``controller.npz``, ``certificate.npz``, ``geometry.json``,
    ``probability.npz`` when the run did step two, and ``abstraction.npz`` if asked. An
    existing run is replaced only with ``force``; anything else there is never touched.

    A refined run (issue 21) gives its ``partition`` (and its own ``summary``): the grid of the
    manifest and the files is the partition's base grid, and ``sets.npz``, ``controller.npz``
    and ``certificate.npz`` are version 2, over the partition's cells (:mod:`.partition_npz`)."""
    spec = result.system if getattr(result, "system", None) is not None else result.abstraction
    a = result.abstraction
    grid = a.grid if partition is None else partition.base
    meta = manifest.manifest_meta(spec, grid)
    out = Path(out_dir)
    with manifest.RunWriter(out, meta, force=force, field_=field_) as tmp:
        summary = result.summary() if summary is None else summary
        (tmp / "summary.json").write_text(json.dumps(summary, indent=2, default=_json_default))
        save_sets(result.sets, grid, tmp / "sets.npz", a.cell_names,
                  getattr(result, "product_sets", None) or None, partition)
        save_controller(result.controller, tmp / "controller.npz")
        if getattr(result, "automaton", None) is not None:   # the automaton used (SPEC §11)
            write_automaton(result.automaton, tmp / AUTOMATON, result.name)
        if getattr(result, "certificate", None) is not None:   # (W̲, C, r), SPEC §10
            certificate.save(result.certificate, grid, result.controller.inputs,
                             tmp / certificate.FILE_NAME, partition)
        write_geometry(result, tmp)
        if getattr(result, "probability", None) is not None:   # step two (SPEC §9)
            save_probability(result.probability, grid, tmp / "probability.npz",
                             partition=partition)
        if save_abstraction_file:
            save_abstraction(a, tmp / "abstraction.npz")
    return out


def save_files(out_dir, meta: dict[str, Any], sets: dict[str, np.ndarray], grid: Grid | None,
               controller: Controller | None = None, force: bool = False,
               field_: str | None = None, allowed: np.ndarray | None = None) -> Path:
    """A run directory of sets (and a controller, with ``allowed`` every input it may use per
    cell) only — what ``scots-import`` writes — atomically with its manifest (``meta``:
    :func:`.manifest.manifest_meta`)."""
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
           "load_abstraction", "load_allowed", "load_controller", "load_partition",
           "load_sets", "npz_array",
           "npz_meta", "open_npz", "savez", "typed_array", "save_abstraction",
           "save_controller", "save_files", "save_run", "save_sets"]
