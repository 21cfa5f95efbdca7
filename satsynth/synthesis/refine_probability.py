"""Step two on a refined run (issue 21; SPEC §9 per partition cell): the interval MDP of the
partition's abstraction (:mod:`satsynth.abstraction.partition_probability`) and the value
iteration of :mod:`.value`, unchanged — a finite abstraction with its own bounds to it.

A refined product run (a spec with ``[spec]``, SPEC §9 with §11) takes the same bounds into
the product value iteration of :mod:`.product_value`, unchanged: per product state
``(J, q)`` of the partition's product, with the resolutions ``R(q, J)`` of the partition cells'
own labels (:func:`.product_run.labels_of` on the partition's abstraction, the labels the
loop solved with). The bounds do not depend on q, and nothing in the product argument uses the
cells' sizes: a finite abstraction with bounds and labels is all it reads (docs/method.md,
"Step two on a refined product run")."""
from __future__ import annotations

from ..abstraction.faces import FaceDecider
from ..abstraction.partition_probability import attach_bounds, partition_bounds, \
    partition_phi
from ..abstraction.refine import LevelCache
from ..abstraction.relation import ListRelation
from .pipeline import step_two
from .value import DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE, ProbabilityResult


def refined_step_two(rr, tolerance: float = DEFAULT_TOLERANCE,
                     max_iterations: int = DEFAULT_MAX_ITERATIONS, method: str = "sort",
                     face_decider: FaceDecider | None = None, progress=None
                     ) -> ProbabilityResult:
    """Step two on the last round of a :class:`~.refine.RefinedRun` (sets ``probability`` and
    the controller's ``reach_table``, as :func:`.pipeline.step_two`). Φ is the one the loop
    computed, kept on the last abstraction (``refine_run(..., keep_phi=True)``, what ``run
    --refine --probability`` does); without it, Φ per cell from a fresh :class:`LevelCache`
    (every cell's Φ and faces computed again). A partition that split nothing
    is the uniform run's abstraction, with its own Φ and bounds. A product run (the result has
    an automaton) gets the product's V per (cell, q) and the bound from the start per cell."""
    system, a = rr.result.system, rr.result.abstraction
    if rr.partition.depth == 0:     # no split: the uniform abstraction
        return step_two(rr.result, system.noise_model, tolerance, max_iterations, method,
                        progress)
    if not isinstance(a.f_over, ListRelation):   # per-level boxes: the edges, in one order,
        a.f_over = a.f_over.as_list()             # for the bounds and the value iteration
    if a.phi_lo is not None and a.phi_hi is not None:     # the loop's own Φ
        attach_bounds(a, rr.partition, system.noise_model)
    else:
        lo, hi = partition_phi(system, rr.partition, LevelCache(system,
                                                                 face_decider=face_decider))
        a.probabilities = partition_bounds(a, rr.partition, system.noise_model, lo, hi)
    pr = step_two(rr.result, None, tolerance, max_iterations, method, progress)
    pr.noise = system.noise_model.describe()     # the bounds are the density's, not given
    return pr
