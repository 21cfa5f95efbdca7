"""A run directory read back as the :class:`~satsynth.synthesis.pipeline.RunResult` that wrote
it: ``satsynth.load_run(DIR)`` (docs/file-formats.md).

Built on the readers of :mod:`.runs` (``summary.json``, ``sets.npz``, ``controller.npz``,
``abstraction.npz`` when saved) and ``geometry.json``. Without ``abstraction.npz`` the result
carries the cells (grid, valid cells, targets) but not the successor relations: asking for them
says so and how to get them (``satsynth run --save-abstraction``).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import Relation
from ..errors import SpecError
from ..model.geometry import Geometry
from ..synthesis.pipeline import RunResult
from . import runs
from .geometry_file import NAME as GEOMETRY, read_geometry


class NotSaved(Relation):
    """A relation the run directory does not hold: its size is known (from ``summary.json``),
    every question about its members is a :class:`SpecError` naming the fix."""

    def __init__(self, n_cells: int, n_inputs: int, n_edges: int, what: str, where: str):
        self.n_cells, self.n_inputs = n_cells, n_inputs
        self.sink = np.zeros(n_cells * n_inputs, dtype=bool)
        self._n_edges, self._what, self._where = n_edges, what, where

    def n_edges(self) -> int:
        return self._n_edges

    def _missing(self, *args, **kw):
        raise SpecError(self._where, f"holds no abstraction.npz, so {self._what} is not known",
                        "rerun `satsynth run ... --save-abstraction`")

    sizes = count_in = members = edges = reverse = _missing


def load_run(path) -> RunResult:
    """The :class:`RunResult` of a ``satsynth run`` directory: the same sets, controller,
    times, iteration counts and geometry (``summary()`` equal to ``summary.json`` but for
    ``peak_memory_mb``, which is this process's)."""
    d = Path(path)
    if not d.is_dir():
        raise SpecError(str(d), "is not a directory", "give a directory written by `satsynth run`")
    sp = d / "summary.json"
    if not sp.exists():
        raise SpecError(str(d), "has no summary.json", "give a directory written by `satsynth run`")
    try:
        s = json.loads(sp.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SpecError(str(sp), f"is not JSON ({exc})", "rerun `satsynth run`") from None
    sets, grid = runs.load_sets(d / "sets.npz")
    ctrl = runs.load_controller(d / "controller.npz")
    geo = read_geometry(d / GEOMETRY) if (d / GEOMETRY).exists() else None
    n_cells = len(ctrl.table)
    if (d / "abstraction.npz").exists():
        a = runs.load_abstraction(d / "abstraction.npz")
    else:
        if geo is not None:
            valid = geo.valid
        elif int(s.get("cells", -1)) == n_cells:
            valid = np.ones(n_cells, dtype=bool)
        else:
            raise SpecError(str(d), "has neither geometry.json nor abstraction.npz, and not "
                            "every cell is a state", "rerun `satsynth run` with this version")
        st = s.get("abstraction", {})
        U = int(s["inputs"])
        a = Abstraction(n_cells, U, valid, sets["b_under"], sets["b_over"],
                        NotSaved(n_cells, U, int(st.get("fo_successor_cells", 0)), "Fo", str(d)),
                        NotSaved(n_cells, U, int(st.get("fu_successor_cells", 0)), "Fu", str(d)),
                        grid=grid, inputs=ctrl.inputs,
                        cell_names=list(geo.cell_names) if geo is not None and geo.cell_names
                        else None,
                        info={"eta_effective": s.get("eta"), "grid_n": s.get("grid_n"),
                              **({"faces": st["faces"]} if "faces" in st else {})})
    if geo is None:
        geo = Geometry.of_cells(s["name"], a.grid, a.valid, a.inputs, a.cell_names)
    return RunResult(s["name"], s["backend"], a, sets, ctrl, dict(s.get("times", {})),
                     dict(s.get("backend_stats", {})), dict(s.get("iterations", {})),
                     dict(s.get("cpu_times", {})), geometry=geo)
