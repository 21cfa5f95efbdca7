"""The run of an ω-regular specification (SPEC §11): labels → the product with the parity
automaton over the chosen backend → W̄ (warm-started from ``Upre(full, full)``,
:func:`~.parity.w_over_start`), W̲ (from ``W̄ ∩ Cpre_Fo(W̄)``, :func:`~.parity.w_under_start`),
the controller with memory, L̄ and the worst-case parity region, each timed like the Büchi run
of :mod:`.pipeline`.

:func:`synthesize_product` returns the same :class:`~.pipeline.RunResult` as a Büchi run, with
the cell-level sets of SPEC §11 "Cells" under the usual names (``w_under``, ``w_over``,
``l_over``, ``worst_case``), the product sets ``(|Q|, cells)`` in ``product_sets``, the
automaton in ``automaton`` and the controller's ``input_product``. :func:`w_over_tight` is the
§11 W̄ of a ``[target]`` spec (the GF-target automaton), reported beside eq. 5's.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.labels import Labels, labels_of_spec
from ..algebra.product import ProductAlgebra
from ..algebra.protocol import make_backend
from ..errors import InternalError
from ..model.automata.parity import ParityAutomaton
from ..model.system import OmegaSpec
from .controller import NO_INPUT, Controller
from .parity import (cells_over, cells_under, l_over_parity, priority_classes, w_over_parity,
                     w_over_start, w_under_parity, w_under_start, worst_case_parity)
from .parity_controller import parity_controller

#: the product sets a product run keeps, shaped (|Q|, cells)
PRODUCT_SETS = ("w_under_product", "w_over_product", "l_over_product", "worst_case_product")


def labels_of(abstraction: Abstraction, omega: OmegaSpec) -> Labels:
    """``Labels(x)`` of every cell (SPEC §11 "Labels"): exact from the boxes on a grid or on
    the cells of the dyadic partition the abstraction carries (a refined run's,
    :attr:`~satsynth.abstraction.core.Abstraction.partition`), the named cells of a finite
    abstraction (:func:`~satsynth.abstraction.labels.labels_of_spec`)."""
    return labels_of_spec(abstraction, omega.label_map(), abstraction.partition)


def gf_target_automaton() -> ParityAutomaton:
    """``GF target`` as a state-based max-even automaton (SPEC §11: Büchi is ``{1, 2}``)."""
    return ParityAutomaton(("target",), 0, np.array([[0, 1], [0, 1]]), np.array([1, 2]),
                           ("other", "target"))


def first_states(automaton: ParityAutomaton, masks: np.ndarray) -> np.ndarray:
    """Per cell the automaton state ``δ(q_init, v)`` for the lowest ``v ∈ Labels(x)`` (−1 on
    removed cells): where a trajectory starting in x begins when its label is that v."""
    has = masks.any(axis=0)
    v0 = np.argmax(masks, axis=0)
    q0 = np.asarray(automaton.delta[automaton.init], dtype=np.int64)[v0]
    return np.where(has, q0, -1)


@dataclass
class ProductParts:
    """What :func:`synthesize_product` computed (SPEC §11): the cell-level ``sets``, the
    ``product`` masks ``(|Q|, cells)``, the controller (``input_product`` set), per-phase wall
    and CPU times, iteration counts and backend statistics."""

    sets: dict[str, np.ndarray]
    product: dict[str, np.ndarray]
    controller: Controller
    times: dict[str, float]
    cpu_times: dict[str, float]
    iterations: dict
    stats: dict


def synthesize_product(abstraction: Abstraction, omega: OmegaSpec, backend: str = "explicit",
                       warm_start: bool = True, backend_options: dict | None = None
                       ) -> ProductParts:
    """Every set of SPEC §11 and the controller with memory on one backend (module doc), on
    the cells' ``Labels(x)`` of :func:`labels_of`."""
    a = abstraction
    aut = omega.automaton
    times: dict[str, float] = {}
    cpu: dict[str, float] = {}
    iters: dict = {}

    def clock(key: str, fn: Callable, *args, **kw):
        t, c = time.perf_counter(), time.process_time()
        r = fn(*args, **kw)
        times[key] = time.perf_counter() - t
        cpu[key] = time.process_time() - c
        if hasattr(r, "outer"):
            iters[key] = {"outer": r.outer, "inner": r.inner}
        return r

    base = clock("backend_setup", make_backend, backend, a, **(backend_options or {}))
    masks = clock("labels", labels_of, a, omega).valuation_masks(aut.aps)
    alg = clock("product_setup", ProductAlgebra, base, aut, masks)
    C = priority_classes(alg)
    wo = clock("w_over", lambda: w_over_parity(alg, C, start=w_over_start(alg)))
    wu = clock("w_under", lambda: w_under_parity(
        alg, C, start=w_under_start(alg, wo.set) if warm_start else None))
    ctrl = clock("controller", parity_controller, alg, C, wu.set)
    lo = clock("l_over", l_over_parity, alg, wu.set)
    wc = clock("worst_case", worst_case_parity, alg, C)
    product = {"w_under_product": wu.set, "w_over_product": wo.set,
               "l_over_product": lo.set, "worst_case_product": wc.set}
    pmasks = {k: alg.to_mask(v).copy() for k, v in product.items()}
    valid = np.asarray(a.valid, dtype=bool)
    cells = {"w_under": base.to_mask(cells_under(alg, wu.set)) & valid,
             "w_over": base.to_mask(cells_over(alg, wo.set)) & valid,
             "l_over": base.to_mask(alg.all_set(lo.set, aut.init)) & valid,
             "worst_case": base.to_mask(cells_under(alg, wc.set)) & valid}
    sets = {"b_under": np.asarray(a.b_under, bool).copy(),
            "b_over": np.asarray(a.b_over, bool).copy(), **cells}
    table = np.full(a.n_cells, NO_INPUT, dtype=np.int32)
    q0 = first_states(aut, masks)
    ids = np.flatnonzero(cells["w_under"])
    table[ids] = ctrl.input_product[q0[ids], ids]
    controller = Controller(a.grid, list(a.inputs or []), table)
    controller.input_product = ctrl.input_product.astype(np.int32)
    check_product(a, aut, masks, pmasks, cells, controller)
    return ProductParts(sets, pmasks, controller, times, cpu, iters, alg.stats())


def check_product(a: Abstraction, aut: ParityAutomaton, masks: np.ndarray, product: dict,
                  cells: dict, controller: Controller) -> None:
    """The invariants of a product run, checked on the arrays (InternalError naming the first
    offending state): W̲ ⊆ W̄ (product and cells), L̄ ∩ W̲ = ∅, the controller has an input
    exactly on W̲, and ``Fo(x, C(x,q))`` with every resolution stays in W̲ (SPEC §11)."""
    wu, wo = product["w_under_product"], product["w_over_product"]
    for what, low, high in (("product", wu, wo), ("cells", cells["w_under"], cells["w_over"])):
        bad = np.argwhere(low & ~high)
        if len(bad):
            raise InternalError(f"W̲ ⊄ W̄ ({what}) at {bad[:5].tolist()}")
    bad = np.argwhere(wu & product["l_over_product"])
    if len(bad):
        raise InternalError(f"L̄ ∩ W̲ ≠ ∅ at (q, cell) {bad[:5].tolist()}")
    inp = controller.input_product
    if inp is None or not np.array_equal(inp != NO_INPUT, wu):
        raise InternalError("the product controller's domain is not W̲")
    fo = a.f_over
    succ = np.asarray(aut.delta, dtype=np.int64)
    for q in range(aut.n_states):
        ids = np.flatnonzero(wu[q])
        if not len(ids):
            continue
        pairs = ids * a.n_inputs + inp[q, ids]
        ok = ~fo.sink[pairs]
        for v in range(aut.n_valuations):   # the cells x' whose resolution v from q is in W̲
            target = wu[succ[q, v]] | ~masks[v]
            ok &= fo.count_in(target, pairs) == fo.sizes()[pairs]
        if not ok.all():
            raise InternalError(f"Fo(x, C(x, q)) ⊄ W̲ at q = {q}, cells {ids[~ok][:10]}")


def w_over_tight(abstraction: Abstraction, base) -> tuple[np.ndarray, float]:
    """SPEC §11's W̄ of a ``[target]`` spec: :func:`~.parity.w_over_parity` on the product with
    the GF-target automaton (labels: may-true = B̄, may-false = ¬B̲), projected to cells by
    "some resolution" — contained in eq. 5's W̄, and it can be smaller. Returns (mask, seconds)."""
    t = time.perf_counter()
    aut = gf_target_automaton()
    masks = Labels.from_target(abstraction).valuation_masks(aut.aps)
    alg = ProductAlgebra(base, aut, masks)
    wo = w_over_parity(alg, priority_classes(alg), start=w_over_start(alg))
    out = base.to_mask(cells_over(alg, wo.set)) & np.asarray(abstraction.valid, bool)
    return out.copy(), time.perf_counter() - t


__all__ = ["PRODUCT_SETS", "ProductParts", "check_product", "first_states", "gf_target_automaton", "labels_of",
           "synthesize_product", "w_over_tight"]
