"""Cross-checking backends: one abstraction, every backend, every set and the controllers compared.

The backends must agree exactly — on every set of SPEC §4 and on the canonical controller of
SPEC §5 (not merely on validity). :func:`crosscheck` runs them and :func:`compare` names the
first differing cells; ``satsynth crosscheck`` (:mod:`satsynth.cli.crosscheck`) prints the
report and exits 1 on any disagreement or failing backend.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field

import numpy as np

from ..abstraction.core import Abstraction
from ..algebra.protocol import backend_names
from ..errors import SpecError
from .controller import NO_INPUT
from .pipeline import SET_NAMES, synthesize, synthesize_omega

SHOW_CELLS = 5


@dataclass
class Disagreement:
    """One set (or the controller) on which two backends differ, with the first cells."""

    what: str                   # a set name or "controller"
    reference: str              # backend names
    other: str
    cells: np.ndarray           # the first differing cell ids
    n_cells: int                # how many differ in all
    detail: list = field(default_factory=list)   # per shown cell: text


@dataclass
class Report:
    """What :func:`crosscheck` found: per backend its result, failure or reason to skip, its
    wall time, and every disagreement."""

    abstraction: Abstraction
    abstraction_seconds: float
    backends: list
    results: dict = field(default_factory=dict)      # name -> RunResult
    failures: dict = field(default_factory=dict)     # name -> error text
    skipped: dict = field(default_factory=dict)      # name -> reason
    wall: dict = field(default_factory=dict)         # name -> seconds
    disagreements: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.disagreements and not self.failures and len(self.results) >= 1


def describe_cell(a, cell: int) -> str:
    """A cell for a message: its name, or its id, grid index and centre."""
    if a.cell_names:
        return f"{a.cell_names[cell]} (id {cell})"
    if a.grid is not None:
        idx = a.grid.unflat(cell).tolist()
        c = a.grid.cell_center(np.array([cell]))[0]
        return f"id {cell} index {idx} centre ({', '.join(f'{v:.4g}' for v in c)})"
    return f"id {cell}"


def _input_name(a, k: int) -> str:
    if k < 0:
        return "none"
    if a.inputs is not None and k < len(a.inputs):
        return f"{k} {a.inputs[k]}"
    return str(k)


def compare(a, results: dict) -> list[Disagreement]:
    """Every set and the controller of each result against the first one."""
    names = list(results)
    out: list[Disagreement] = []
    if len(names) < 2:
        return out
    ref = names[0]
    r0 = results[ref]
    for other in names[1:]:
        r1 = results[other]
        for k in sorted(set(r0.sets) | set(r1.sets), key=lambda s: (s not in SET_NAMES, s)):
            if k not in r0.sets or k not in r1.sets:
                out.append(Disagreement(k, ref, other, np.zeros(0, np.int64), 0,
                                        [f"only {ref if k in r0.sets else other} computed it"]))
                continue
            diff = np.flatnonzero(r0.sets[k] != r1.sets[k])
            if len(diff):
                det = [f"{describe_cell(a, c)}: in {ref if r0.sets[k][c] else other}, "
                       f"not in {other if r0.sets[k][c] else ref}" for c in diff[:SHOW_CELLS]]
                out.append(Disagreement(k, ref, other, diff[:SHOW_CELLS], len(diff), det))
        t0, t1 = r0.controller.table, r1.controller.table
        diff = np.flatnonzero(t0 != t1)
        if len(diff):
            det = [f"{describe_cell(a, c)}: {ref} gives input {_input_name(a, int(t0[c]))}, "
                   f"{other} gives {_input_name(a, int(t1[c]))}" for c in diff[:SHOW_CELLS]]
            out.append(Disagreement("controller", ref, other, diff[:SHOW_CELLS], len(diff), det))
        out += _compare_product(a, ref, r0, other, r1)
    return out


def product_arrays(r) -> list[tuple[str, np.ndarray]]:
    """A product run's product sets and its controller's ``input_product``, each ``(|Q|,
    cells)``, by name (SPEC §11): what :func:`compare` compares beyond the cell sets. Empty
    for a run without an automaton."""
    if r.automaton is None:
        return []
    out = [(k, r.product_sets[k]) for k in sorted(r.product_sets)]
    if r.controller.input_product is not None:
        out.append(("input_product", r.controller.input_product))
    return out


def product_state_count(name: str, m: np.ndarray) -> int:
    """The product states (x, q) in a product set, or given an input by ``input_product``."""
    return int(np.count_nonzero(m != NO_INPUT if name == "input_product" else m))


def compared(rep: Report) -> list[str]:
    """What :func:`compare` compared, by name (none with fewer than two results): the cell
    sets of the first result, the controller, the product arrays."""
    names = list(rep.results)
    if len(names) < 2:
        return []
    r0 = rep.results[names[0]]
    return ([k for k in SET_NAMES if k in r0.sets] + ["controller"]
            + [k for k, _ in product_arrays(r0)])


def _compare_product(a, ref: str, r0, other: str, r1) -> list[Disagreement]:
    """A product run's product sets and controller with memory (SPEC §11), naming the first
    differing product states (cell and automaton state)."""
    out: list[Disagreement] = []
    if r0.automaton is None:
        return out
    names = r0.automaton.names
    theirs = dict(product_arrays(r1))
    for k, m0 in product_arrays(r0):
        m1 = theirs.get(k)
        if m1 is None or m1.shape != m0.shape:
            out.append(Disagreement(k, ref, other, np.zeros(0, np.int64), 0,
                                    [f"{other} has no {k} of shape {m0.shape}"]))
            continue
        qs, xs = np.nonzero(m0 != m1)
        if len(xs):
            det = [f"{describe_cell(a, int(x))}, automaton state {names[q]}: {ref} "
                   f"{_input_name(a, int(m0[q, x])) if k == 'input_product' else bool(m0[q, x])}"
                   f", {other} "
                   f"{_input_name(a, int(m1[q, x])) if k == 'input_product' else bool(m1[q, x])}"
                   for q, x in list(zip(qs, xs))[:SHOW_CELLS]]
            out.append(Disagreement(k, ref, other, xs[:SHOW_CELLS], len(xs), det))
    return out


def crosscheck(abstraction, backends, abstraction_seconds: float = 0.0, warm_start: bool = True,
               extras: bool = True, name: str = "system", log=None, progress=None,
               omega=None) -> Report:
    """Run every registered backend of ``backends`` on ``abstraction`` and compare;
    ``progress(name, outer, inner, size)`` reports each fixed point (as in ``synthesize``).
    With ``omega`` (a spec's OmegaSpec) every backend runs the product of SPEC §11 and the
    product sets and ``input_product`` are compared too (on the labels of
    :func:`~.product_run.labels_of`: a refined run's partition cells too)."""
    registered = backend_names()
    rep = Report(abstraction, abstraction_seconds, list(backends))
    for b in backends:
        if b not in registered:
            rep.skipped[b] = f"not registered (registered backends: {', '.join(registered)})"
            if log:
                log(f"crosscheck: skipping backend {b!r}: {rep.skipped[b]}")
            continue
        if log:
            log(f"crosscheck: running backend {b!r} ...")
        t0 = time.perf_counter()
        tagged = None
        if progress is not None:
            def tagged(n, o, i, z, b=b):
                progress(f"{b}: {n}", o, i, z)
        try:
            rep.results[b] = (
                synthesize(abstraction, backend=b, warm_start=warm_start, name=name,
                           extras=extras, progress=tagged) if omega is None else
                synthesize_omega(abstraction, omega, backend=b, warm_start=warm_start,
                                 name=name))
        except SpecError:
            raise
        except Exception as exc:  # a failing backend is a finding, not a crash of the check
            rep.failures[b] = f"{type(exc).__name__}: {exc}"
            if log:
                log(traceback.format_exc())
        rep.wall[b] = time.perf_counter() - t0
    rep.disagreements = compare(abstraction, rep.results)
    return rep
