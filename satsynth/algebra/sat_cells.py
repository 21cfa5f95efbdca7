"""The SAT backend's operators as cell masks (docs/sat-backend.md "Operators as cell masks"):
``Cpre_{F,u}(T)`` and ``Apre_u(T, S)`` on the cells of a given mask, for the questions whose
answer is only ever decoded — the parity controller's per-input tests (SPEC §11 "Controller",
:mod:`satsynth.synthesis.parity_controller`), whose table is an array.

With box relations the structural engine's query for one input is a formula over x alone
(∃x′ eliminated in the circuit: a box meets the cell-exact cube cover of the target, SPEC §3),
and ``cpre``/``apre`` cover it by SAT. Here the same formula is evaluated on every cell code
instead, as ``to_mask`` decodes every set: that is exactly what ``to_mask`` of the proved
cover gives, so the mask is the same, without the cover, its two SAT checks and the Tseitin
encoding of the query. Other relations go through the operators themselves.

Bound as methods of :class:`~.sat.SatAlgebra` (``alg`` is the backend).
"""
from __future__ import annotations

import numpy as np

from .aig import FALSE, neg


def stays(alg, rel: str, u: int, t) -> int:
    """``F_rel(x, u) ⊆ t`` over x for the structural engine (the SAT backend's Cpre, Apre,
    Upre and the mask operators here): no sink and no successor cell outside t — the box
    meets no cube of t's complement cover (:meth:`Covers.bad
    <satsynth.algebra.sat_covers.Covers.bad>`)."""
    c = alg.c
    return alg.aig.AND(neg(c.fix_u(c.sink[rel], u)), neg(c.hits(rel, u, alg.covers.bad(t))))


def _cells(alg, q: int, within: np.ndarray) -> np.ndarray:
    """The cells of ``within`` where the formula ``q`` over x holds (decoded as every set)."""
    return alg.to_mask(q) & within


def cpre_cells(alg, rel: str, t, u: int, within: np.ndarray) -> np.ndarray:
    """The cells of the mask ``within`` in ``Cpre_{rel,u}(t)`` (module doc)."""
    if not (alg.structural and rel in ("fo", "fu")):
        return alg.to_mask(alg.cpre(rel, t, u=u, within=alg.from_mask(within))) & within
    return _cells(alg, stays(alg, rel, u, t), within)


def apre_cells(alg, t, s, u: int, within: np.ndarray) -> np.ndarray:
    """The cells of the mask ``within`` in ``Apre_u(t, s)``: ``Fo(x,u) ⊆ t`` (no sink) and
    ``Fu(x,u) ∩ s ≠ ∅`` (module doc)."""
    if not alg.structural:
        return alg.to_mask(alg.apre(t, s, u=u, within=alg.from_mask(within))) & within
    cov = alg.covers.cover(s)
    hit = alg.c.hits("fu", u, cov) if cov else FALSE
    return _cells(alg, alg.aig.AND(hit, stays(alg, "fo", u, t)), within)


__all__ = ["apre_cells", "cpre_cells", "stays"]
