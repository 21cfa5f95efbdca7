"""The refinement loop for a spec with a parity automaton (issue 21 item 4; SPEC §11 per
partition cell): the loop of :mod:`.refine`, solving the product on each round's partition.

Per round: the labels of the partition cells (:func:`~.product_run.labels_of` on the round's
abstraction, which carries its partition: SPEC §11's closure rules on each cell's own box,
:func:`~satsynth.abstraction.labels.partition_labels`), the product of the round's abstraction with
the automaton over the chosen backend (:class:`~satsynth.algebra.product.ProductAlgebra`, which is
generic over the base algebra and so over the partition's relations), W̄ and W̲ of SPEC §11
(W̲ warm-started from W̄), and the cells to split:

    U = ⋃_q ( E_q(W̄) ∖ A_q(W̲) )

with ``E_q(T)`` (``A_q(T)``) the cells x' where some (every) resolution ``q' ∈ R(q, x')`` has
``(x', q') ∈ T``. A cell is in U iff, entered from some automaton state q, the abstraction
cannot say whether the product state entered wins: some resolution is in W̄ and some is outside
W̲. For q = q_init this is the cell-level ``W̄ ∖ W̲`` of SPEC §11 "Cells"; U also holds every
cell x with an undecided product state ``(x, q')`` that occurs (q' ∈ R(q, x) for some q), and
every cell that straddles a label boundary between a state that may win and one that surely
loses. docs/method.md ("Parity specs on a partition") says why any such choice is sound.

The last round is the whole product run (:func:`~.pipeline.synthesize_omega`): the cell-level
sets, the product sets and the controller with memory ``C(J, q)`` per partition cell.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..algebra.product import ProductAlgebra
from ..algebra.protocol import make_backend
from ..errors import SpecError
from ..model.partition import Partition
from ..model.system import OmegaSpec, System
from .parity import cells_over, cells_under, priority_classes, w_over_parity, w_under_parity
from .pipeline import RunResult, synthesize_omega
from .product_run import labels_of
from .refine import RefinedRun, Solver, refine_run


def _omega(system: System) -> OmegaSpec:
    if system.omega is None:
        raise SpecError("spec", "has no [spec] automaton", "use satsynth.synthesis.refine")
    return system.omega


def undecided_cells(alg: ProductAlgebra, w_under, w_over) -> np.ndarray:
    """The cells to split (the module docstring): ``⋃_q E_q(W̄) ∖ A_q(W̲)``, a cell mask."""
    base = alg.base
    out = np.zeros(alg.n_cells, dtype=bool)
    for q in range(alg.automaton.n_states):
        some = base.to_mask(alg.some_set(w_over, q))
        every = base.to_mask(alg.all_set(w_under, q))
        out |= np.asarray(some, bool) & ~np.asarray(every, bool)
    return out


@dataclass
class ProductSolver(Solver):
    """The product of SPEC §11 on each round's partition (the module docstring)."""

    def bounds(self, a, partition: Partition) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The cell masks W̲ and W̄ of SPEC §11 "Cells" and the undecided cells U."""
        omega = _omega(self.system)
        aut = omega.automaton
        base = make_backend(self.backend, a, **(self.backend_options or {}))
        masks = labels_of(a, omega).valuation_masks(aut.aps)
        alg = ProductAlgebra(base, aut, masks)
        C = priority_classes(alg)
        wo = w_over_parity(alg, C)
        wu = w_under_parity(alg, C, start=wo.set)
        valid = np.asarray(a.valid, dtype=bool)
        cu = np.asarray(base.to_mask(cells_under(alg, wu.set)), bool) & valid
        co = np.asarray(base.to_mask(cells_over(alg, wo.set)), bool) & valid
        return cu.copy(), co.copy(), undecided_cells(alg, wu.set, wo.set) & valid

    def whole(self, a, partition: Partition) -> RunResult:
        """Every set of SPEC §11 and the controller with memory, per partition cell."""
        omega = _omega(self.system)
        return synthesize_omega(a, omega, self.backend, True, name=self.system.name,
                                backend_options=self.backend_options)


def refine_product_run(system: System, rounds: int, backend: str = "explicit", band: int = 0,
                       until: float | None = None, dims: Sequence[str] | None = None,
                       **kw) -> RefinedRun:
    """:func:`~.refine.refine_run` on a spec with ``[spec]`` (SPEC §11): the same options and
    rounds, the product solved per round (:class:`ProductSolver`). The result's
    :class:`~.pipeline.RunResult` is a product run's (``automaton``, ``product_sets``, the
    controller's ``input_product``), over the partition's cells."""
    _omega(system)
    solver = ProductSolver(system, backend, kw.get("backend_options"))
    return refine_run(system, rounds, backend, band, until, dims, solver=solver, **kw)


__all__ = ["ProductSolver", "refine_product_run", "undecided_cells"]
