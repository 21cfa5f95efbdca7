"""``satsynth check`` on a product run (SPEC §11, "Independent check"; docs/checking.md,
"Product runs: the end-component check"), and the same check of a Büchi controller beside the
rank check (``--method end-components``).

Given the abstraction rebuilt from the spec (never read from the run), the spec's parity
automaton, the valuation masks of ``Labels(x)``
(:func:`~satsynth.abstraction.labels.labels_of_spec`) and the claim — ``input_product[q, x]``
and W̲_product — :func:`check_product` decides, in order:

* ``automaton``: the run's ``automaton.hoa`` is the spec's automaton (same propositions, start,
  transitions and priorities), so that the claim is about the spec, not an edited automaton;
* ``cells``: the cell-level claim of ``sets.npz``/``controller.npz`` follows from the product
  claim (SPEC §11 "Cells": x ∈ W̲ iff ``(x, δ(q_init, v)) ∈ W̲_product`` for every
  ``v ∈ Labels(x)``; the cell's input is the product controller's there);
* ``domain``, ``closure``, ``end component``: :func:`~.end_components.check_product_controller`
  on the claimed states — W̲_product together with every state the controller gives an input
  (an input on a state outside W̲ is a claim too: simulate would use it);
* ``boxes``: the z3 proofs of Φ and of the faces Φ does not imply (:func:`~.check.prove_boxes`)
  for every pair ``(x, C(x, q))`` the product controller uses — the soundness of the abstraction
  the end-component check read. A finite abstraction has nothing to prove (skipped);
* ``claim``: an empty W̲_product certifies nothing (unless ``allow_empty``).

Nothing here calls the fixed-point code (:mod:`satsynth.synthesis.parity` and friends).
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..abstraction.core import Abstraction, abstract
from ..abstraction.partition_probability import partition_imdp
from ..abstraction.refine import LevelCache, partition_abstraction
from ..abstraction.labels import labels_of_spec
from ..errors import SpecError
from ..model.automata.parity import ParityAutomaton, same_automaton
from ..model.partition import Partition
from ..model.system import System
from ..synthesis.explicit_product import first_states, resolution_table
from .check import (FAILS, HOLDS, NOT_CERTIFIED, SKIPPED, CheckReport, Runner, Verdict,
                    claim_arrays, inline_runner, prove_boxes, value_pairs, value_rows)
from .check_partition import partition_cell_info, prove_partition_boxes
from .check_value import ValueClaim
from .end_components import (CONDITIONS as EC_CONDITIONS, SINK, ProductVerdict, buchi_automaton,
                             check_buchi_by_end_components, check_product_controller)
from .prove import DEFAULT_TIMEOUT


@dataclass
class ProductClaim:
    """What a product run (or a bare product controller) claims (SPEC §11): the controller
    ``input_product[q, x]`` (−1: none), W̲_product (``claimed``; None: the states with an
    input, ``check --controller``), and optionally the cell-level ``w_under`` and ``table`` of
    the run and the run's own automaton (``automaton.hoa``)."""

    input_product: np.ndarray
    claimed: np.ndarray | None = None
    w_under: np.ndarray | None = None
    table: np.ndarray | None = None
    automaton: ParityAutomaton | None = None
    partition: Partition | None = None     # the cells of a refined run (issue 21), else None


def state_info(a: Abstraction, automaton: ParityAutomaton, x: int, q: int | None,
               partition: Partition | None = None) -> dict:
    """A product state for a report: the cell (id; grid index, centre and box, a partition
    cell's level, index and centre, or the finite cell's name) and the automaton state (index
    and name)."""
    out: dict[str, Any] = {"cell": int(x)}
    g = a.grid
    if partition is not None:
        out.update(partition_cell_info(partition, x))
    elif g is not None:
        ids = np.array([x])
        out["index"] = [int(v) for v in g.unflat(ids)[0]]
        out["centre"] = [round(float(v), 12) for v in g.cell_center(ids)[0]]
        lo, hi = g.cell_box(ids)
        out["box"] = [[float(lo[0][d]), float(hi[0][d])] for d in range(g.dim)]
    elif a.cell_names:
        out["name"] = a.cell_names[x]
    if q is not None and q >= 0:
        out["automaton_state"] = int(q)
        out["automaton_state_name"] = automaton.names[q] if automaton.names else str(q)
    return out


def _state_text(a: Abstraction, automaton: ParityAutomaton, s: tuple[int, int],
                part: Partition | None = None) -> str:
    x, q = s
    if x == SINK:
        return "φ (the sink)"
    i = state_info(a, automaton, x, q, part)
    where = f"centre {i['centre']}" if "centre" in i else i.get("name", "")
    return f"(cell {x}{' ' + where if where else ''}, q {i.get('automaton_state_name', q)})"


def _input_fields(a: Abstraction, u: int | None) -> dict:
    """``input`` (None for −1) and, when known, ``input_vector`` of a failure."""
    out: dict[str, Any] = {"input": u if u is not None and u >= 0 else None}
    if u is not None and u >= 0 and a.inputs is not None and u < len(a.inputs):
        vec = a.inputs[u]            # a vector (a system) or a name (a finite file)
        out["input_vector"] = vec if isinstance(vec, str) else [float(c) for c in vec]
    return out


def _ec_rows(a: Abstraction, automaton: ParityAutomaton, pv: ProductVerdict,
             inp: np.ndarray, part: Partition | None = None) -> list[Verdict]:
    """The verdicts ``domain``, ``closure``, ``end component`` of one ProductVerdict
    (``inp[q, x]``: the controller checked, for the failing state's input)."""
    counts = pv.counts
    rows = []
    reached = True
    for cond in EC_CONDITIONS:
        if not reached:
            rows.append(Verdict(cond, SKIPPED, "not decided (an earlier condition fails)"))
            continue
        v = Verdict(cond, HOLDS, {"domain": "every claimed state is a state cell with an input",
                                  "closure": "Fo of every used pair, with every resolution "
                                  "of q, inside the claim; φ never in Fo"}.get(cond, ""))
        if cond == "end component":
            v.seconds = pv.seconds
            if counts:
                ecs = ", ".join(f"p = {p}: {c['bad']} bad of {c['mecs']} MECs"
                                for p, c in sorted(counts.get("ecs", {}).items()))
                ecs = ecs or "no claimed state of odd priority"
                v.detail = (f"{counts.get('states', 0)} product states, {counts.get('nodes', 0)} "
                            f"nodes, {counts.get('edges', 0)} edges; {ecs}; {pv.seconds:.2f} s")
        if pv.condition == cond:
            reached = False
            x, q = pv.state or (0, 0)
            fl = state_info(a, automaton, x, q, part)
            fl["condition"] = cond
            fl.update(_input_fields(a, int(inp[q, x])))
            fl["reason"] = pv.reason.partition(": ")[2] or pv.reason
            fl["successor"] = None if pv.successor is None else _state_text(a, automaton,
                                                                           pv.successor, part)
            if cond == "end component":
                fl["ec_priority"] = pv.ec_priority
                fl["end_component"] = [state_info(a, automaton, x2, q2, part)
                                       for x2, q2 in pv.end_component]
                fl["path"] = [state_info(a, automaton, x2, q2, part) for x2, q2 in pv.path]
                fl["losing"] = pv.losing
                v.count = pv.losing
                v.detail += f"; {pv.losing} claimed state(s) lose"
            else:
                v.count = 1
                v.detail = "fails (the first failing state below)"
            v.status = FAILS
            v.failure = fl
        rows.append(v)
    return rows


def _cells_row(a: Abstraction, automaton: ParityAutomaton, masks: np.ndarray,
               claim: ProductClaim, claimed: np.ndarray) -> Verdict:
    part = claim.partition
    """The cell-level claim against the product claim (SPEC §11 "Cells")."""
    w = np.asarray(claim.w_under, dtype=bool)
    N = a.n_cells
    if w.shape != (N,):
        raise SpecError("sets.npz:w_under", f"has shape {w.shape}, the spec has {N} cells",
                        "check it against the spec (and --eta) it was made for")
    delta = np.asarray(automaton.delta, dtype=np.int64)
    start = delta[automaton.init]                       # v → δ(q_init, v)
    ok = ~(first_states(automaton, masks) & ~claimed).any(axis=0) & masks.any(axis=0)
    bad = np.flatnonzero(w & ~ok)
    v = Verdict("cells", HOLDS, f"{int(w.sum())} cells: every start state (x, δ(q_init, v)), "
                "v ∈ Labels(x), in W_under_product")
    if len(bad):
        x = int(bad[0])
        vs = [int(t) for t in np.flatnonzero(masks[:, x])]
        q = next((int(start[t]) for t in vs if not claimed[start[t], x]), None)
        v.status, v.count = FAILS, len(bad)
        v.failure = {**state_info(a, automaton, x, q, part), "condition": "cells",
                     "reason": "the cell is in sets.npz's W_under but its start state is not "
                     "in W_under_product"}
        v.detail += f"; {len(bad)} failing cell(s)"
        return v
    if claim.table is not None:
        t = np.asarray(claim.table, dtype=np.int64)
        v0 = np.argmax(masks, axis=0)
        q0 = start[v0]
        ids = np.flatnonzero(w)
        want = np.asarray(claim.input_product, dtype=np.int64)[q0[ids], ids]
        diff = ids[t[ids] != want]
        if len(diff):
            x = int(diff[0])
            v.status, v.count = FAILS, len(diff)
            v.failure = {**state_info(a, automaton, x, int(q0[x]), part), "condition": "cells",
                         "input": int(t[x]), "reason": f"controller.npz's table gives input "
                         f"{int(t[x])}, input_product {int(want[ids == x][0])} at the start "
                         "state"}
            v.detail += f"; {len(diff)} cell(s) with another input"
    return v


def _tail(system: System | None, a: Abstraction, pairs: np.ndarray, n_claimed: int, *, z3: bool,
          timeout: float, runner: Runner | None, progress, allow_empty: bool,
          stats: dict, partition: Partition | None = None,
          cache: LevelCache | None = None) -> list[Verdict]:
    """The ``boxes`` and ``claim`` verdicts (a refined run's boxes per partition cell, on its
    own box: :func:`~.check_partition.prove_partition_boxes`)."""
    rows = []
    if system is None:
        rows.append(Verdict("boxes", SKIPPED, "a finite abstraction: its relations are the spec, "
                            "nothing to prove by z3"))
    elif z3 and partition is not None and cache is not None:
        rows.append(prove_partition_boxes(system, partition, a, cache, pairs, timeout,
                                          runner or inline_runner, progress, stats))
    elif z3:
        rows.append(prove_boxes(system, a, pairs, timeout, runner or inline_runner, progress,
                                stats))
    else:
        rows.append(Verdict("boxes", SKIPPED, "z3 part not run (--no-z3)"))
    if n_claimed == 0 and not allow_empty:
        reason = ("W_under_product is empty: the run claims no product state, so it certifies "
                  "nothing (pass --allow-empty to accept an empty claim)")
        rows.append(Verdict("claim", NOT_CERTIFIED, "W_under_product is empty",
                            failure={"condition": "claim", "cell": None, "reason": reason}))
    return rows


def _abstraction(system: System | None, abstraction: Abstraction | None, face_decider,
                 stats: dict, partition: Partition | None = None,
                 cache: LevelCache | None = None, bounds: bool = False) -> Abstraction:
    """The abstraction rebuilt from the spec (SPEC §3): of the grid, or of a refined run's
    ``partition`` (per partition cell, :func:`~satsynth.abstraction.refine.partition_abstraction`
    with ``cache``, whose Φ the proofs reuse); never read from the run. ``bounds`` (a refined
    run's step two, SPEC §9 per cell): the partition's relations as lists with step two's
    transition bounds on them (:func:`~satsynth.abstraction.partition_probability.partition_imdp`,
    from the rebuild's own Φ)."""
    t0 = time.perf_counter()
    if abstraction is None:
        if system is None:
            raise SpecError("spec", "nothing to check against", "give a spec")
        if partition is not None:
            if system.grid != partition.base:
                raise SpecError("spec", "the partition's base grid is not the spec's grid",
                                "check the run with the spec (and --eta) it was made for")
            abstraction = (partition_imdp(system, partition, cache) if bounds
                           else partition_abstraction(system, partition, cache))
            stats["partition"] = {str(k): v for k, v in partition.counts().items()}
        else:
            abstraction = abstract(system, face_decider=face_decider)
    stats["abstraction_seconds"] = round(time.perf_counter() - t0, 3)
    return abstraction


def check_product(system: System | None, automaton: ParityAutomaton, label_map: Mapping,
                  claim: ProductClaim,
                  *, abstraction: Abstraction | None = None, z3: bool = True,
                  timeout: float = DEFAULT_TIMEOUT, runner: Runner | None = None, progress=None,
                  face_decider=None, allow_empty: bool = False, name: str = "",
                  value: ValueClaim | None = None) -> CheckReport:
    """Check a product controller against the spec (the module docstring; SPEC §11).

    ``system`` is the spec on the run's grid (None: a finite abstraction, then given as
    ``abstraction``); the abstraction is rebuilt from it with ``face_decider`` (SPEC §3, the
    decider the run used). ``label_map`` is the spec's ``[labels]``
    (:meth:`~satsynth.model.system.OmegaSpec.label_map`), from which the valuation masks of
    ``automaton.aps`` are computed exactly on the rebuilt abstraction. The caller exits 0 iff
    the report is ``certified``. ``value`` (step two on the product, SPEC §9 with §11: V, its
    controller and W̲_product; its resolution table is filled in here from the labels) adds the
    V rows (:func:`~.check.value_rows`) and its pairs to the z3 proofs."""
    stats: dict[str, Any] = {}
    t_all = time.perf_counter()
    part = claim.partition
    cache = None if system is None else LevelCache(system, face_decider=face_decider)
    a = _abstraction(system, abstraction, face_decider, stats, part, cache,
                     bounds=value is not None)
    N, U, Q = a.n_cells, a.n_inputs, automaton.n_states
    masks = labels_of_spec(a, label_map, part).valuation_masks(automaton.aps)
    inp = np.asarray(claim.input_product, dtype=np.int64)
    if inp.shape != (Q, N):
        raise SpecError("controller.npz:input_product", f"has shape {inp.shape}, the spec's "
                        f"product has {(Q, N)} (automaton states × cells)",
                        "check it against the spec (and --eta) it was made for")
    w = inp >= 0 if claim.claimed is None else np.asarray(claim.claimed, dtype=bool)
    if w.shape != (Q, N):
        raise SpecError("sets.npz:w_under_product", f"has shape {w.shape}, not {(Q, N)}",
                        "check it against the spec (and --eta) it was made for")
    claimed = w | (inp >= 0)
    stats["product"] = {"automaton_states": Q, "priorities": [int(p) for p in automaton.priority],
                        "w_under_product": int(w.sum()), "claimed": int(claimed.sum()),
                        "inputs_outside_w_under": int((claimed & ~w).sum())}
    rows: list[Verdict] = []
    if claim.automaton is not None:
        diff = same_automaton(claim.automaton, automaton)
        v = Verdict("automaton", HOLDS, f"automaton.hoa is the spec's ({Q} states, priorities "
                    f"{[int(p) for p in automaton.priority]})")
        if diff is not None:
            v.status, v.count, v.detail = FAILS, 1, "automaton.hoa is not the spec's automaton"
            v.failure = {"condition": "automaton", "cell": None,
                         "reason": f"automaton.hoa: {diff} (the controller is checked against "
                         "the spec's automaton)"}
        rows.append(v)
    if claim.w_under is not None:
        rows.append(_cells_row(a, automaton, masks, claim, claimed))
    pv = check_product_controller(a, automaton, masks, inp, claimed)
    stats["end_components"] = {**pv.counts, "seconds": round(pv.seconds, 3)}
    rows += _ec_rows(a, automaton, pv, inp, part)
    qs, xs = np.nonzero(claimed & (inp >= 0) & (inp < U) & np.asarray(a.valid, bool)[None, :])
    pairs = np.unique(xs.astype(np.int64) * U + inp[qs, xs])
    if value is not None:      # a refined run's bounds are on ``a`` (per partition cell)
        value.resolution = resolution_table(automaton, masks)
        value.first = first_states(automaton, masks)
        noise = system.noise_model if system is not None and part is None else None
        rows += value_rows(a, noise, value,
                           lambda x, q, u, why: {**state_info(a, automaton, x, q, part),
                                                 **_input_fields(a, u), "reason": why})
        pairs = np.union1d(pairs, value_pairs(a, value))
    rows += _tail(system, a, pairs, int(claimed.sum()), z3=z3, timeout=timeout, runner=runner,
                  progress=progress, allow_empty=allow_empty, stats=stats, partition=part,
                  cache=cache)
    stats["seconds"] = round(time.perf_counter() - t_all, 3)
    return CheckReport(name or (system.name if system is not None else "abstraction"),
                       int(claimed.sum()), len(pairs), rows, "none", stats,
                       method="end-components", product=True)


def check_buchi_end_components(system: System | None, w_under: np.ndarray, allowed: np.ndarray,
                               *, abstraction: Abstraction | None = None, z3: bool = True,
                               timeout: float = DEFAULT_TIMEOUT, runner: Runner | None = None,
                               progress=None, face_decider=None, allow_empty: bool = False,
                               name: str = "") -> CheckReport:
    """``check --method end-components`` on a Büchi certificate or controller: the claim
    (W̲, one input per cell) checked by :func:`~.end_components.check_buchi_by_end_components`
    (SPEC §11: GF target as the automaton ``{1, 2}``) instead of SPEC §10's ranks, then the
    same z3 proofs of the used boxes. A cell with several allowed inputs is refused (exit 2):
    the end-component check fixes one controller."""
    stats: dict[str, Any] = {}
    t_all = time.perf_counter()
    a = _abstraction(system, abstraction, face_decider, stats)
    U = a.n_inputs
    w, A = claim_arrays(a, w_under, allowed)
    several = np.flatnonzero(A.sum(axis=1) > 1)
    if len(several):
        raise SpecError("--method", f"cell {int(several[0])} has {int(A[several[0]].sum())} "
                        "allowed inputs; the end-component check takes one input per cell",
                        "use --method ranks (every allowed input is checked)")
    table = np.where(A.any(axis=1), np.argmax(A, axis=1), -1)
    pv = check_buchi_by_end_components(a, None, table, claimed_cells=w | (table >= 0))
    stats["end_components"] = {**pv.counts, "seconds": round(pv.seconds, 3)}
    rows = _ec_rows(a, buchi_automaton(), pv, np.stack([table, table]))
    cells = w | (table >= 0)
    ids = np.flatnonzero(cells & (table >= 0))
    pairs = ids.astype(np.int64) * U + table[ids]
    rows += _tail(system, a, pairs, int(cells.sum()), z3=z3, timeout=timeout, runner=runner,
                  progress=progress, allow_empty=allow_empty, stats=stats)
    stats["seconds"] = round(time.perf_counter() - t_all, 3)
    return CheckReport(name or (system.name if system is not None else "abstraction"),
                       int(cells.sum()), len(pairs), rows, "none", stats,
                       method="end-components")


__all__ = ["ProductClaim", "check_buchi_end_components", "check_product",
           "state_info"]
