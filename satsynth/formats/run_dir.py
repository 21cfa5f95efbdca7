"""A run directory read back as the :class:`~satsynth.synthesis.pipeline.RunResult` that wrote
it: ``satsynth.load_run(DIR)`` (docs/file-formats.md).

Read through the manifest (:func:`.manifest.open_run`): ``summary.json``, ``sets.npz``,
``controller.npz``, ``geometry.json``, ``automaton.hoa`` (a product run, SPEC §11: the
automaton, the product sets and ``input_product`` come back), ``probability.npz`` and
``abstraction.npz`` when present, every file checked against its sha256 first. Without ``abstraction.npz`` the result
carries the cells (grid, valid cells, targets) but not the successor relations: asking for them
says so and how to get them (``satsynth run --save-abstraction``).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.finite import load as load_spec
from ..abstraction.relation import Relation
from ..errors import SpecError
from ..model.geometry import Geometry
from ..model.system import System
from ..synthesis.pipeline import RunResult
from .manifest import open_run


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


def load_run(path, spec=None) -> RunResult:
    """The :class:`RunResult` of a ``satsynth run`` directory: the same sets, controller,
    times, iteration counts and geometry (``summary()`` equal to ``summary.json`` but for
    ``peak_memory_mb``, which is this process's). The directory is opened through its manifest
    (:func:`.manifest.open_run`: every file's sha256 checked); with ``spec`` (a system or the
    path of its TOML) a run of another system is refused."""
    if isinstance(spec, (str, Path)):
        spec = load_spec(spec)
    if spec is not None and not isinstance(spec, (System, Abstraction)):
        raise SpecError("spec", f"a {type(spec).__name__} is not a spec",
                        "give a System, an Abstraction, or the path of a TOML spec")
    run = open_run(path, spec, field_=str(path))
    d = run.path
    if not run.has("summary.json"):
        raise SpecError(str(d), "holds no summary.json (a run written by scots-import holds "
                        "only sets and a controller)", "read it with satsynth.formats.manifest."
                        "open_run, or give a directory written by `satsynth run`")
    s = run.summary()
    sets = run.sets()
    ctrl = run.controller()
    geo = run.geometry()
    n_cells = len(ctrl.table)
    try:
        if run.has("abstraction.npz"):
            a = run.abstraction()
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
                            NotSaved(n_cells, U, int(st.get("fo_successor_cells", 0)), "Fo",
                                     str(d)),
                            NotSaved(n_cells, U, int(st.get("fu_successor_cells", 0)), "Fu",
                                     str(d)),
                            grid=ctrl.grid, inputs=ctrl.inputs,
                            cell_names=list(geo.cell_names) if geo is not None and
                            geo.cell_names else None,
                            info={"eta_effective": s.get("eta"), "grid_n": s.get("grid_n"),
                                  **({"faces": st["faces"]} if "faces" in st else {})})
        if geo is None:
            geo = Geometry.of_cells(s["name"], a.grid, a.valid, a.inputs, a.cell_names)
        result = RunResult(s["name"], s["backend"], a, sets, ctrl, dict(s.get("times", {})),
                           dict(s.get("backend_stats", {})), dict(s.get("iterations", {})),
                           dict(s.get("cpu_times", {})), geometry=geo)
    except SpecError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise SpecError(run.where("summary.json"), f"lacks or mistypes a field ({exc!r})",
                        "rerun `satsynth run`") from None
    aut = run.automaton()
    if aut is not None:     # a product run (SPEC §11)
        result.automaton = aut
        result.product_sets = run.product_sets()
        result.spec_origin = str(s.get("spec", {}).get("origin", ""))
    if run.has("probability.npz"):
        result.probability = run.probability()
        ctrl.reach_table = result.probability.table
    result.system = run.system
    return result
