"""One synthesis run: abstraction → W̄ → W̲ (warm-started) → controller → L̄, timed per phase.

This is what ``satsynth run`` does and what ``crosscheck`` repeats per backend; the result is
data (:class:`RunResult`): masks over cell ids, the controller table, times, statistics. A spec
with an automaton (SPEC §11) runs the product instead (:mod:`.product_run`); a ``[target]``
spec also gets §11's W̄ as ``w_over_tight`` beside eq. 5's ``w_over``.
"""
from __future__ import annotations

import logging
import resource
import time
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any, Callable

import numpy as np

from . import fixpoints as fp
from . import views
from .certificate import Certificate, LevelRanks, from_levels
from ..abstraction.core import Abstraction, abstract
from ..abstraction.faces import FaceDecider
from ..algebra.protocol import make_backend
from .controller import Controller
from .memory_controller import MemoryController
from .product_run import labels_of, synthesize_product, w_over_tight
from .product_value import product_reach_probability
from .value import DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE, ProbabilityResult, \
    check_bounds_available, check_options, reach_probability
from ..errors import InternalError, SpecError
from ..model.geometry import Geometry
from ..model.noise import NoiseModel
from ..model.system import System

#: ``(input index, cell ids, cell lo, cell hi) -> (Φ_lo, Φ_hi)``, arrays ``(M, n)``
PhiOverride = Callable[[int, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]

log = logging.getLogger(__package__)   # one logger per package: satsynth.synthesis

SET_NAMES = ("b_under", "b_over", "w_under", "w_over", "w_over_tight", "l_over", "worst_case",
             "almost_sure_reach", "worst_case_reach")


def peak_memory_mb() -> float:
    """This process's peak resident memory (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


@dataclass
class RunResult:
    """What one run computed: the abstraction, every set as a cell mask, the controller, the
    time of each phase (wall and CPU), iteration counts and backend statistics; ``geometry``
    says what the cells are (boxes, names; :class:`~satsynth.model.geometry.Geometry`);
    ``system`` is the system it came from (what a run directory's manifest identifies it by).

    In a notebook: ``grid_sets()``, ``to_json()``, ``plot(ax, kind, slice)`` and an HTML
    summary (:mod:`satsynth.synthesis.views`)."""

    name: str
    backend: str
    abstraction: Abstraction
    sets: dict[str, np.ndarray]
    controller: Controller
    times: dict[str, float]
    stats: dict = field(default_factory=dict)
    iterations: dict = field(default_factory=dict)
    cpu_times: dict[str, float] = field(default_factory=dict)
    geometry: Geometry | None = None
    probability: ProbabilityResult | None = None     # step two (SPEC §9), when asked
    #: (W̲, C, r) of SPEC §10, written as certificate.npz by ``formats.runs.save_run``
    certificate: Certificate | None = None
    system: System | None = None    # the system the abstraction came from (None: given directly)
    #: a product run (SPEC §11): the parity automaton, the product masks (|Q|, cells) by name
    #: (:data:`~.product_run.PRODUCT_SETS`) and how the automaton was given
    automaton: Any = None
    product_sets: dict[str, np.ndarray] = field(default_factory=dict)
    spec_origin: str = ""

    def memory_controller(self, spec: System | None = None) -> MemoryController:
        """The controller with memory on the system of a product run (SPEC §11 "Controller"):
        ``input_product`` and the automaton, q updated with the label boxes of ``spec`` (default
        the run's system) at every point; outside W̲ step two's ``table_product`` (SPEC §9)
        when the run has it. A Büchi run, or no system: SpecError."""
        if self.automaton is None:
            raise SpecError("run", "is not a product run (a [target] spec has no automaton)",
                            "use RunResult.controller")
        system = spec if spec is not None else self.system
        if system is None or system.omega is None:
            raise SpecError("spec", "no system with [labels] to label the points",
                            "pass the System the run was made from")
        reach = None if self.probability is None else self.probability.table_product
        return MemoryController.of(self.controller, self.automaton, system.omega.label_map(),
                                   reach)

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
            **({"ratio_tight": (count["w_under"] / count["w_over_tight"])
                if count["w_over_tight"] else None} if "w_over_tight" in count else {}),
            "volume": {k: count[k] * vol for k in ("w_under", "w_over", "worst_case")},
            "worst_case_empty": count["worst_case"] == 0,
            "times": {k: round(v, 4) for k, v in self.times.items()},
            "cpu_times": {k: round(v, 4) for k, v in self.cpu_times.items()},
            "peak_memory_mb": round(peak_memory_mb(), 1),
            "iterations": self.iterations,
            "abstraction": a.stats(),
            "backend_stats": self.stats,
        }
        if self.automaton is not None:
            out["spec"] = self.spec_summary()
        if self.probability is not None:
            p = out["probability"] = self.probability.summary(
                self.sets["w_under"], self.sets["l_over"], a.valid, vol)
            box = (self.probability.noise or {}).get("box")
            if box is not None and a.grid is not None:   # how wide D is in cells (SPEC §9)
                p["noise_width_in_cells"] = [round(float(Fraction(h) - Fraction(l)) / float(e), 3)
                                             for l, h, e in zip(box[0], box[1], a.grid.eta)]
        return out

    def spec_summary(self) -> dict:
        """A product run's ``spec`` entry (SPEC §11): |Q|, the priorities, how the automaton
        was given, the product state counts and the cell-level ones."""
        aut = self.automaton
        valid = int(self.abstraction.valid.sum())
        return {"automaton_states": int(aut.n_states), "init": int(aut.init),
                "priorities": [int(p) for p in aut.priority], "aps": list(aut.aps),
                "origin": self.spec_origin,
                "product_states": int(aut.n_states) * valid,
                "product": {k.removesuffix("_product"): int(np.count_nonzero(v))
                            for k, v in self.product_sets.items()},
                "cells": {k: int(np.count_nonzero(self.sets[k]))
                          for k in ("w_under", "w_over", "l_over", "worst_case")
                          if k in self.sets}}

    # -- a notebook's view (satsynth.synthesis.views) --------------------------------------
    def grid_sets(self) -> views.GridSets:
        """Every set as a boolean array shaped like the grid, with the cells' coordinates."""
        return views.grid_sets(self)

    def to_json(self, indent: int | None = 1) -> str:
        """The summary as one JSON document (what ``satsynth run --json`` prints)."""
        return views.to_json(self, indent)

    def plot(self, ax=None, kind: str = "sets", slice: str | None = None, **kw):
        """Draw the run on a matplotlib axis: ``kind`` ``"sets"`` (W̲, W̄∖W̲, target),
        ``"controller"`` (the input per cell) or ``"probability"`` (the lower bound V);
        ``slice`` as ``satsynth plot --slice`` (e.g. ``"x3=0.5"``). Returns the axis."""
        return views.plot(self, ax=ax, kind=kind, slice=slice, **kw)

    def _repr_html_(self) -> str:
        return views.repr_html(self)


def build_abstraction(spec: System | Abstraction, progress=None,
                      phi_override: PhiOverride | None = None,
                      face_decider: FaceDecider | None = None) -> tuple[Abstraction, float]:
    """The abstraction of a system (SPEC §3) and its wall time; a given abstraction as is.

    ``phi_override(k, ids, lo, hi) -> (Φ_lo, Φ_hi)`` replaces the interval Φ, e.g. by the
    z3-tightened boxes of :func:`satsynth.verify.tighten.tightened_phi`; ``face_decider``
    decides the faces exact evaluation cannot (:mod:`satsynth.abstraction.faces`), e.g.
    :func:`satsynth.verify.faces.z3_face_decider` (the caller builds both: this floor never
    imports the verification floor above it).
    """
    t0 = time.perf_counter()
    if isinstance(spec, Abstraction):
        return spec, 0.0
    a = abstract(spec, progress=progress, phi_override=phi_override, face_decider=face_decider)
    return a, time.perf_counter() - t0


def synthesize_omega(abstraction: Abstraction, omega, backend: str = "explicit",
                     warm_start: bool = True, name: str = "system",
                     backend_options: dict | None = None) -> RunResult:
    """Every set of SPEC §11 and the controller with memory on one backend, as a
    :class:`RunResult` (``omega``: the spec's :class:`~satsynth.model.system.OmegaSpec`)."""
    p = synthesize_product(abstraction, omega, backend, warm_start, backend_options)
    geo = Geometry.of_cells(name, abstraction.grid, abstraction.valid, abstraction.inputs,
                            abstraction.cell_names)
    return RunResult(name, backend, abstraction, p.sets, p.controller, p.times, p.stats,
                     p.iterations, p.cpu_times, geometry=geo, certificate=None,
                     automaton=omega.automaton, product_sets=p.product,
                     spec_origin=omega.origin)


def synthesize(abstraction: Abstraction, backend: str = "explicit", warm_start: bool = True,
               name: str = "system", progress: Callable | None = None,
               extras: bool = True, backend_options: dict | None = None,
               tight: bool = True) -> RunResult:
    """Every set of SPEC §4 and the controller of SPEC §5 on one backend; also (``tight``)
    SPEC §11's W̄ of the GF-target automaton as ``w_over_tight``."""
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

    wo = timed("w_over", lambda alg_, b, **kw: fp.w_over(   # warm: from the body at full
        alg_, b, start=fp.w_over_start(alg_, b) if warm_start else None, **kw), bo,
        progress=progress)
    wu = timed("w_under", lambda alg_, b, **kw: fp.w_under(   # warm: from W̄ ∩ Cpre_Fo(W̄)
        alg_, b, start=fp.w_under_start(alg_, wo.set) if warm_start else None, **kw), bu,
        progress=progress)
    t, c = time.perf_counter(), time.process_time()
    levels = LevelRanks(abstraction.n_cells, alg.to_mask)   # the ranks, not a mask per level
    per_input = fp.controller(alg, bu, wu.set, levels=levels, masks=True)
    times["controller"] = time.perf_counter() - t
    cpu["controller"] = time.process_time() - c
    lo = timed("l_over", fp.l_over, wu.set)
    wc = timed("worst_case", fp.worst_case_buchi, bu, progress=progress)
    sets = {"b_under": bu, "b_over": bo, "w_under": wu.set, "w_over": wo.set,
            "l_over": lo.set, "worst_case": wc.set}
    t, c = time.perf_counter(), time.process_time()
    tight_mask = w_over_tight(abstraction, alg)[0] if tight else None
    times["w_over_tight"] = time.perf_counter() - t
    cpu["w_over_tight"] = time.process_time() - c
    if extras:
        sets["almost_sure_reach"] = timed("almost_sure_reach", fp.almost_sure_reach, bu,
                                          progress=progress).set
        sets["worst_case_reach"] = timed("worst_case_reach", fp.worst_case_reach, bu).set
    masks = {k: alg.to_mask(v).copy() for k, v in sets.items()}
    if tight_mask is not None:
        masks["w_over_tight"] = tight_mask
    ctrl = Controller.from_sets(per_input, abstraction.grid, abstraction.inputs)
    _check_invariants(abstraction, masks, ctrl)
    geo = Geometry.of_cells(name, abstraction.grid, abstraction.valid, abstraction.inputs,
                            abstraction.cell_names)
    cert = from_levels(masks["w_under"], masks["b_under"], ctrl.table, levels,
                       {"name": name, "backend": backend,
                        "phi_methods": abstraction.info.get("phi_methods"),
                        "phi_override": False})
    return RunResult(name, backend, abstraction, masks, ctrl, times, alg.stats(), iters, cpu,
                     geometry=geo, certificate=cert)


def _check_invariants(a: Abstraction, sets: dict, ctrl: Controller):
    """Cheap checks that print the offending data: W̲ ⊆ W̄, L̄ ∩ W̲ = ∅, C keeps W̲."""
    wu, wo = sets["w_under"], sets["w_over"]
    bad = np.flatnonzero(wu & ~wo)
    if len(bad):
        raise InternalError(f"W̲ ⊄ W̄: cells {bad[:10]}")
    bad = np.flatnonzero(wu & ~sets.get("w_over_tight", wu))
    if len(bad):
        raise InternalError(f"W̲ ⊄ W̄ (SPEC §11's): cells {bad[:10]}")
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


def step_two(result: RunResult, noise: NoiseModel | None, tolerance: float = DEFAULT_TOLERANCE,
             max_iterations: int = DEFAULT_MAX_ITERATIONS, method: str = "sort",
             progress: Callable[[int, float], None] | None = None,
             omega=None) -> ProbabilityResult:
    """The method's second step on a finished run (SPEC §9): the lower bound on ``P(◇W̲)``
    outside W̲ and its controller; sets ``result.probability`` and the controller's
    ``reach_table``, and times it as the phase ``probability``. ``noise`` is the system's
    density (``System.noise_model``); ``None`` for a finite abstraction with given bounds.
    On a product run (SPEC §11; ``omega`` its spec's, else the run's system's) the bound is
    computed on the product interval MDP (:mod:`.product_value`): per product state, and from
    the start per cell, on the cells' ``Labels(x)`` (:func:`~.product_run.labels_of`: a
    refined run's partition cells too)."""
    t, c = time.perf_counter(), time.process_time()
    if result.automaton is not None:   # on the product (SPEC §9 with §11)
        if omega is None:
            omega = getattr(result.system, "omega", None)
        if omega is None:
            raise SpecError("--probability", "a product run without its spec's [spec]",
                            "give the spec the run was made from")
        masks = labels_of(result.abstraction, omega).valuation_masks(result.automaton.aps)
        pr = product_reach_probability(result.abstraction, result.automaton, masks,
                                       result.product_sets["w_under_product"],
                                       result.product_sets["l_over_product"], noise,
                                       tolerance, max_iterations, method, progress)
    else:
        pr = reach_probability(result.abstraction, result.sets["w_under"], result.sets["l_over"],
                               noise, tolerance, max_iterations, method, progress)
    result.times["probability"] = time.perf_counter() - t
    result.cpu_times["probability"] = time.process_time() - c
    result.probability = pr
    result.controller.reach_table = pr.table
    return pr


def run(spec: System | Abstraction, backend: str = "explicit", warm_start: bool = True,
        progress=None, abstraction_progress=None, phi_override: PhiOverride | None = None,
        extras: bool = True, backend_options: dict | None = None, probability: bool = False,
        tolerance: float = DEFAULT_TOLERANCE, max_iterations: int = DEFAULT_MAX_ITERATIONS,
        vi_method: str = "sort", face_decider: FaceDecider | None = None) -> RunResult:
    """One whole run (what ``satsynth run`` does): the abstraction, then :func:`synthesize`;
    with ``probability``, then :func:`step_two` (SPEC §9). ``RunResult.times`` and
    ``cpu_times`` hold every phase."""
    if probability:   # bad options stop before the long part
        check_options(tolerance, max_iterations, vi_method)
        if isinstance(spec, Abstraction):
            check_bounds_available(spec)
    c_abs = time.process_time()
    a, t_abs = build_abstraction(spec, abstraction_progress, phi_override, face_decider)
    c_abs = time.process_time() - c_abs
    name = spec.name if isinstance(spec, System) else a.info.get("name", "finite")
    omega = spec.omega
    if omega is not None:
        r = synthesize_omega(a, omega, backend, warm_start, name=name,
                             backend_options=backend_options)
    else:
        r = synthesize(a, backend, warm_start, name=name, progress=progress, extras=extras,
                       backend_options=backend_options)
    if isinstance(spec, System):
        r.geometry = Geometry.of_system(spec, a.valid)
    if phi_override is not None and r.certificate is not None:
        r.certificate.info["phi_override"] = True   # Φ came from elsewhere (e.g. --tighten)
    r.system = spec if isinstance(spec, System) else None
    r.times = {"abstraction": t_abs, **r.times}
    r.cpu_times = {"abstraction": c_abs, **r.cpu_times}
    if probability:
        step_two(r, spec.noise_model if isinstance(spec, System) else None, tolerance,
                 max_iterations, vi_method, omega=spec.omega)
    return r
