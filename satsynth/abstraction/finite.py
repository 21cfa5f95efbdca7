"""Finite abstractions given directly (SPEC §6.1), and :func:`load`, which reads either kind of spec.

A finite abstraction lists its cells, inputs and the successor sets of Fo and Fu by name (the
paper's two-cell example). :func:`from_spec` checks a :class:`~satsynth.model.spec.FiniteSpec`
document and builds the :class:`~satsynth.abstraction.core.Abstraction`; :func:`finite` does it
from plain Python lists.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import SpecError
from ..model import spec as S
from ..model.system import System
from .core import Abstraction, check_fu_in_fo
from .relation import ListRelation


def load(path: str | Path) -> System | Abstraction:
    """Read a spec file: a :class:`System`, or an :class:`Abstraction` for ``kind = "finite"``
    (docs/spec-format.md)."""
    doc = S.read(path)
    return from_spec(doc) if isinstance(doc, S.FiniteSpec) else doc


def from_spec(doc: S.FiniteSpec) -> Abstraction:
    """The abstraction of a finite document, checked (names, Fu ⊆ Fo, B̲ ⊆ B̄)."""
    a = finite(doc.cells, doc.inputs, doc.f_over, doc.f_under, doc.target, doc.target_over,
               doc.removed)
    a.info["name"] = doc.name
    return a


def finite(cells: list[str], inputs: list[str], f_over: dict, f_under: dict,
           target_under: list[str], target_over: list[str] | None = None,
           removed: Sequence[str] = ()) -> Abstraction:
    """An abstraction from explicit successor lists: ``f_over[(cell, input)] = [names]``,
    where the name ``"sink"`` (or ``"phi"``) stands for φ. Missing pairs mean the empty set
    for Fu and ``{φ}`` for Fo (a pair with no declared successor leaves the working region);
    an explicitly empty Fo is refused (the system always moves somewhere).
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
    return Abstraction(N, U, valid, bu, bo, fo, fu, grid=None, inputs=list(inputs),
                       cell_names=list(cells), info={"kind": "finite"})
