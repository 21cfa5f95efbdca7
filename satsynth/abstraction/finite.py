"""Finite abstractions given directly (SPEC §6.1), and :func:`load`, which reads either kind of spec.

A finite abstraction lists its cells, inputs and the successor sets of Fo and Fu by name (the
paper's two-cell example). :func:`from_spec` checks a :class:`~satsynth.model.spec.FiniteSpec`
document and builds the :class:`~satsynth.abstraction.core.Abstraction`; :func:`finite` does it
from plain Python lists.
"""
from __future__ import annotations

from fractions import Fraction
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import SpecError
from ..model import spec as S
from ..model.interval import fraction_bounds
from ..model.system import System
from .core import Abstraction, check_fu_in_fo
from .relation import ExplicitBounds, ListRelation


def load(path: str | Path) -> System | Abstraction:
    """Read a spec file: a :class:`System`, or an :class:`Abstraction` for ``kind = "finite"``
    (docs/spec-format.md)."""
    doc = S.read(path)
    return from_spec(doc) if isinstance(doc, S.FiniteSpec) else doc


def from_spec(doc: S.FiniteSpec) -> Abstraction:
    """The abstraction of a finite document, checked (names, Fu ⊆ Fo, B̲ ⊆ B̄)."""
    a = finite(doc.cells, doc.inputs, doc.f_over, doc.f_under, doc.target, doc.target_over,
               doc.removed, doc.p_lo or None, doc.p_hi or None)
    a.info["name"] = doc.name
    a.omega = doc.omega
    return a


def finite(cells: list[str], inputs: list[str], f_over: dict, f_under: dict,
           target_under: list[str], target_over: list[str] | None = None,
           removed: Sequence[str] = (), p_lo: dict | None = None,
           p_hi: dict | None = None) -> Abstraction:
    """An abstraction from explicit successor lists: ``f_over[(cell, input)] = [names]``,
    where the name ``"sink"`` (or ``"phi"``) stands for φ. Missing pairs mean the empty set
    for Fu and ``{φ}`` for Fo (a pair with no declared successor leaves the working region);
    an explicitly empty Fo is refused (the system always moves somewhere).

    ``p_lo[(cell, input)]``, ``p_hi[...]`` (optional, both or neither) bound the probability of
    each successor of ``f_over``, in its order (SPEC §9): checked ``0 ≤ p_lo ≤ p_hi ≤ 1``,
    ``Σ p_lo ≤ 1 ≤ Σ p_hi``, and ``p_lo > 0`` on Fu (which promises a positive probability).
    """
    index = {c: i for i, c in enumerate(cells)}
    if len(index) != len(cells):
        raise SpecError("abstraction.cells", "a cell name is listed twice", "name each cell once")
    for reserved in ("sink", "phi"):
        if reserved in index:
            raise SpecError("abstraction.cells", f"{reserved!r} is reserved for the sink φ",
                            "rename that cell")
    N, U = len(cells), len(inputs)

    def build(spec: dict, default_sink: bool, what: str) -> ListRelation:
        succ: list[list[int]] = [[] for _ in range(N * U)]
        sink = [default_sink] * (N * U)
        for (c, u), targets in spec.items():
            if c not in index:
                raise SpecError(f"abstraction.{what}", f"unknown cell {c!r}",
                                f"use one of {cells}")
            if u not in inputs:
                raise SpecError(f"abstraction.{what}", f"unknown input {u!r}",
                                f"use one of {inputs}")
            p = index[c] * U + inputs.index(u)
            if what == "f_over" and not targets:
                # S1 has positive volume: the system always goes somewhere (a cell or φ). An
                # empty Fo would make Cpre_Fo(∅) hold vacuously, so W̲ ⊄ W̄.
                raise SpecError("abstraction.f_over", f"Fo({c}, {u}) is empty",
                                "list its successor cells, or 'sink' if it leaves the region")
            sink[p] = False
            for t in targets:
                if t in ("sink", "phi"):
                    sink[p] = True
                elif t in index:
                    succ[p].append(index[t])
                else:
                    raise SpecError(f"abstraction.{what}", f"unknown successor {t!r} of {c!r}",
                                    f"use one of {cells} or 'sink'")
        return ListRelation.from_lists(N, U, succ, sink)

    fo = build(f_over, True, "f_over")
    fu = build(f_under, False, "f_under")
    check_fu_in_fo(fo, fu, np.ones(N, dtype=bool), "abstraction.f_under", cells, inputs)

    def mask(names, what):
        m = np.zeros(N, dtype=bool)
        for c in names:
            if c not in index:
                raise SpecError(f"abstraction.{what}", f"unknown cell {c!r}", f"use one of {cells}")
            m[index[c]] = True
        return m

    valid = ~mask(removed, "removed")
    if not valid.all():   # a removed cell is φ (SPEC §2): flag it, as abstract() does
        fo.sink |= fo.count_in(~valid) > 0
        fu.sink |= fu.count_in(~valid) > 0
    bu = mask(target_under, "target") & valid
    bo = (mask(target_over, "target_over") if target_over is not None else bu.copy()) & valid
    if not (bu <= bo).all():
        raise SpecError("abstraction.target_over", "does not contain the target",
                        "B̲ ⊆ B̄ must hold")
    probs = None
    if p_lo is not None or p_hi is not None:
        probs = _bounds(fo, index, list(inputs), f_over, f_under, p_lo or {}, p_hi or {})
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=None, inputs=list(inputs),
                       cell_names=list(cells), info={"kind": "finite"}, probabilities=probs)


def _bounds(fo: ListRelation, index: dict, inputs: list, f_over: dict, f_under: dict,
            p_lo: dict, p_hi: dict) -> ExplicitBounds:
    """The checked :class:`ExplicitBounds` of a finite abstraction, aligned with Fo's lists."""
    U = len(inputs)
    lo = np.zeros(len(fo.indices))
    hi = np.zeros(len(fo.indices))
    out_lo = np.zeros(fo.n_pairs)
    out_hi = np.zeros(fo.n_pairs)
    seen = np.zeros(fo.n_pairs, dtype=bool)
    for key, targets in f_over.items():
        c, u = key
        where = f"abstraction.transitions[{c}, {u}]"
        if key not in p_lo or key not in p_hi:
            raise SpecError(f"{where}.p_lo", "missing while other transitions give probabilities",
                            "give p_lo and p_hi for every transition, or for none")
        ls, hs = p_lo[key], p_hi[key]
        for j, (a_, b_) in enumerate(zip(ls, hs)):
            if not 0 <= a_ <= b_ <= 1:
                raise SpecError(f"{where}.p_lo[{j}]", f"[{float(a_)}, {float(b_)}] is not an "
                                "interval inside [0, 1]", "give 0 <= p_lo <= p_hi <= 1")
            if targets[j] in f_under.get(key, []) and a_ == 0:
                raise SpecError(f"{where}.p_lo[{j}]", f"is 0 for {targets[j]!r}, which f_under "
                                "lists (a positive probability)", "give p_lo > 0, or drop it "
                                "from f_under")
        if sum(ls) > 1 or sum(hs) < 1:
            raise SpecError(f"{where}.p_lo", f"Σ p_lo = {float(sum(ls))}, Σ p_hi = "
                            f"{float(sum(hs))}: no distribution fits", "Σ p_lo <= 1 <= Σ p_hi")
        p = index[c] * U + inputs.index(u)
        seen[p] = True
        members = list(fo.indices[fo.indptr[p]:fo.indptr[p + 1]])
        acc: dict = {}
        for t, a_, b_ in zip(targets, ls, hs):    # a name listed twice: its bounds add up
            s = acc.setdefault(t, [Fraction(0), Fraction(0)])
            s[0] += a_
            s[1] += b_
        for t, (a_, b_) in acc.items():
            b_ = min(b_, Fraction(1))
            if t in ("sink", "phi"):
                out_lo[p], out_hi[p] = fraction_bounds(a_)[0], fraction_bounds(b_)[1]
            else:
                e = int(fo.indptr[p]) + members.index(index[t])
                lo[e], hi[e] = fraction_bounds(a_)[0], fraction_bounds(b_)[1]
    out_lo[~seen] = out_hi[~seen] = 1.0      # no transition given: Fo = {φ}
    return ExplicitBounds(lo, hi, out_lo, out_hi)
