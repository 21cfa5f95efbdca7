"""One synthesis run: abstraction → W̄ → W̲ (warm-started) → controller → L̄, timed per phase.

This is what ``satsynth run`` does and what ``crosscheck`` repeats per backend; the result is
data (:class:`RunResult`): masks over cell ids, the controller table, times, statistics.
"""
from __future__ import annotations

import logging
import resource
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import fixpoints as fp
from ..abstraction.core import Abstraction, abstract
from ..algebra.protocol import make_backend
from .controller import Controller
from ..errors import InternalError
from ..model.system import System

#: ``(input index, cell ids, cell lo, cell hi) -> (Φ_lo, Φ_hi)``, arrays ``(M, n)``
PhiOverride = Callable[[int, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

log = logging.getLogger(__name__)

SET_NAMES = ("b_under", "b_over", "w_under", "w_over", "l_over", "worst_case",
             "almost_sure_reach", "worst_case_reach")


def peak_memory_mb() -> float:
    """This process's peak resident memory (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class RunResult:
    """What one run computed: the abstraction, every set as a cell mask, the controller, the
    time of each phase (wall and CPU), iteration counts and backend statistics, and the
    system it came from (what a run directory's manifest identifies it by)."""

    name: str
    backend: str
    abstraction: Abstraction
    sets: dict[str, np.ndarray]
    controller: Controller
    times: dict[str, float]
    stats: dict = field(default_factory=dict)
    iterations: dict = field(default_factory=dict)
    cpu_times: dict[str, float] = field(default_factory=dict)
    system: System | None = None    # the system the abstraction came from (None: given directly)

    def summary(self) -> dict:
        """The ``summary.json`` contents (keys documented in docs/file-formats.md)."""
        a = self.abstraction
        count = {k: int(np.count_nonzero(v)) for k, v in self.sets.items()}
        vol = a.grid.cell_volume if a.grid is not None else 1.0
        out = {
            "name": self.name,
            "backend": self.backend,
            "cells": int(a.valid.sum()),
            "grid_cells": int(a.n_cells),
            "inputs": int(a.n_inputs),
            "eta": a.info.get("eta_effective"),
            "grid_n": a.info.get("grid_n"),
            **{k: count[k] for k in SET_NAMES if k in count},
            "ratio": (count["w_under"] / count["w_over"]) if count["w_over"] else None,
            "volume": {k: count[k] * vol for k in ("w_under", "w_over", "worst_case")},
            "worst_case_empty": count["worst_case"] == 0,
            "times": {k: round(v, 4) for k, v in self.times.items()},
            "cpu_times": {k: round(v, 4) for k, v in self.cpu_times.items()},
            "peak_memory_mb": round(peak_memory_mb(), 1),
            "iterations": self.iterations,
            "abstraction": a.stats(),
            "backend_stats": self.stats,
        }
        return out


def build_abstraction(spec: System | Abstraction, progress=None,
                      phi_override: PhiOverride | None = None) -> tuple[Abstraction, float]:
    """The abstraction of a system (SPEC §3) and its wall time; a given abstraction as is.

    ``phi_override(k, ids, lo, hi) -> (Φ_lo, Φ_hi)`` replaces the interval Φ, e.g. by the
    z3-tightened boxes of :func:`satsynth.verify.tighten.tightened_phi` (the caller builds it:
    this floor never imports the verification floor above it).
    """
    t0 = time.perf_counter()
    if isinstance(spec, Abstraction):
        return spec, 0.0
    a = abstract(spec, progress=progress, phi_override=phi_override)
    return a, time.perf_counter() - t0


def synthesize(abstraction: Abstraction, backend: str = "explicit", warm_start: bool = True,
               name: str = "system", progress: Callable | None = None,
               extras: bool = True, backend_options: dict | None = None) -> RunResult:
    """Every set of SPEC §4 and the controller of SPEC §5 on one backend."""
    times: dict[str, float] = {}
    cpu: dict[str, float] = {}
    t0, c0 = time.perf_counter(), time.process_time()
    alg = make_backend(backend, abstraction, **(backend_options or {}))
    times["backend_setup"] = time.perf_counter() - t0
    cpu["backend_setup"] = time.process_time() - c0
    bu = alg.from_mask(abstraction.b_under)
    bo = alg.from_mask(abstraction.b_over)
    iters = {}

    def timed(key, fn, *args, **kw):
        t, c = time.perf_counter(), time.process_time()
        r = fn(alg, *args, **kw)
        times[key] = time.perf_counter() - t
        cpu[key] = time.process_time() - c
        iters[key] = {"outer": r.outer, "inner": r.inner}
        return r

    wo = timed("w_over", fp.w_over, bo, progress=progress)
    wu = timed("w_under", fp.w_under, bu, start=wo.set if warm_start else None, progress=progress)
    t, c = time.perf_counter(), time.process_time()
    per_input = fp.controller(alg, bu, wu.set)
    times["controller"] = time.perf_counter() - t
    cpu["controller"] = time.process_time() - c
    lo = timed("l_over", fp.l_over, wu.set)
    wc = timed("worst_case", fp.worst_case_buchi, bu, progress=progress)
    sets = {"b_under": bu, "b_over": bo, "w_under": wu.set, "w_over": wo.set,
            "l_over": lo.set, "worst_case": wc.set}
    if extras:
        sets["almost_sure_reach"] = timed("almost_sure_reach", fp.almost_sure_reach, bu,
                                          progress=progress).set
        sets["worst_case_reach"] = timed("worst_case_reach", fp.worst_case_reach, bu).set
    masks = {k: alg.to_mask(v).copy() for k, v in sets.items()}
    ctrl = Controller.from_sets([alg.to_mask(s) for s in per_input], abstraction.grid,
                                abstraction.inputs)
    _check_invariants(abstraction, masks, ctrl)
    return RunResult(name, backend, abstraction, masks, ctrl, times, alg.stats(), iters, cpu)


def _check_invariants(a: Abstraction, sets: dict, ctrl: Controller):
    """Cheap checks that print the offending data: W̲ ⊆ W̄, L̄ ∩ W̲ = ∅, C keeps W̲."""
    wu, wo = sets["w_under"], sets["w_over"]
    bad = np.flatnonzero(wu & ~wo)
    if len(bad):
        raise InternalError(f"W̲ ⊄ W̄: cells {bad[:10]}")
    bad = np.flatnonzero(wu & sets["l_over"])
    if len(bad):
        raise InternalError(f"L̄ ∩ W̲ ≠ ∅: cells {bad[:10]}")
    if not np.array_equal(ctrl.domain, wu):
        raise InternalError("the controller's domain is not W̲")
    ids = np.flatnonzero(wu)
    if len(ids):
        pairs = ids * a.n_inputs + ctrl.table[ids]
        fo = a.f_over
        inside = fo.count_in(wu, pairs) == fo.sizes()[pairs]
        ok = inside & ~fo.sink[pairs]
        bad = ids[~ok]
        if len(bad):
            raise InternalError(f"Fo(x, C(x)) ⊄ W̲ at cells {bad[:10]}")


def run(spec: System | Abstraction, backend: str = "explicit", warm_start: bool = True,
        progress=None, abstraction_progress=None, phi_override: PhiOverride | None = None,
        extras: bool = True, backend_options: dict | None = None) -> RunResult:
    """One whole run (what ``satsynth run`` does): the abstraction, then :func:`synthesize`;
    ``RunResult.times`` and ``cpu_times`` hold every phase."""
    c_abs = time.process_time()
    a, t_abs = build_abstraction(spec, abstraction_progress, phi_override)
    c_abs = time.process_time() - c_abs
    name = spec.name if isinstance(spec, System) else a.info.get("name", "finite")
    r = synthesize(a, backend, warm_start, name=name, progress=progress, extras=extras,
                   backend_options=backend_options)
    r.system = spec if isinstance(spec, System) else None
    r.times = {"abstraction": t_abs, **r.times}
    r.cpu_times = {"abstraction": c_abs, **r.cpu_times}
    return r
