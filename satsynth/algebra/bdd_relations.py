"""Relations of the BDD backend: ``F(x, u, x′)`` of an abstraction as a BDD (docs/bdd-backend.md).

A box relation is built from its per-pair tables (:class:`~satsynth.algebra.box_tables.BoxTables`,
shared with the SAT backend), never from an edge list: each bit of ``lo_d``, ``hi_d mod n_d``,
the wrap flag, "non-empty" and "reaches φ" becomes a BDD over the (x, u) bits (built level by
level from its truth table), and the relation is

    F = (nonempty ∧ ∧_d [lo_d ≤ x'_d ≤ hi_d] ∧ x'_d < n_d ∧ ¬sp)  ∨  (sink ∧ x' = φ)

with the interval a comparator chain over the primed bits (on a periodic dimension a wrapped box
is ``x'_d ≥ lo_d ∨ x'_d ≤ hi_d − n_d``). A :class:`~satsynth.abstraction.relation.ListRelation`
(a finite abstraction given directly) is built from its successor lists.
"""
from __future__ import annotations

import numpy as np

from ..abstraction.relation import BoxRelation
from .bdd_manager import BddManager
from .box_tables import BoxTables, PairCodes


def geq_bits(mgr, ys, bits):
    """x' ≥ A over LSB-first primed variables ys and LSB-first bit functions (BDDs or bools)."""
    g = mgr.true
    for y, a in zip(ys, bits):
        yv = mgr.var(y)
        a = _const(mgr, a)
        g = mgr.bdd.ite(yv, mgr.bdd.ite(a, g, mgr.true), mgr.bdd.ite(a, mgr.false, g))
    return g


def leq_bits(mgr, ys, bits):
    """x' ≤ B."""
    g = mgr.true
    for y, b in zip(ys, bits):
        yv = mgr.var(y)
        b = _const(mgr, b)
        g = mgr.bdd.ite(yv, b & g, b | g)
    return g


def _const(mgr, a):
    if isinstance(a, (bool, np.bool_)):
        return mgr.true if a else mgr.false
    return a


def relation_bdd(mgr: BddManager, codes: PairCodes, rel):
    """``F(x, u, x′)`` of a box or list relation over the current index, input and primed bits
    (module docstring); ``codes`` is the (x, u) code space of ``mgr``'s encoding."""
    enc = mgr.enc
    xu = enc.state_vars[:enc.n_index_bits] + list(enc.input_vars)
    sink = mgr.from_table(codes.sparse(rel.sink[codes.valid], codes.valid), xu)
    if not isinstance(rel, BoxRelation):
        return _list_relation(mgr, rel, sink)
    tables = BoxTables(codes, rel)
    live = tables.live
    body = mgr.from_table(codes.sparse(True, live), xu) & ~mgr.var("sp")

    def bit_bdds(values):       # bound bits over (x, u): their values on the live pairs
        return [mgr.from_table(codes.sparse(v, live), xu) for v in values]
    for d in range(enc.dim):
        n_d, b_d = enc.n[d], enc.bits[d]
        b = tables.live_bounds(d)
        ys = [enc.bit_name(d, k, True) for k in range(b_d)]
        interval = box_interval(mgr, ys, b.lo, b.hi, b.wrap, bit_bdds)
        in_range = leq_bits(mgr, ys, [bool(((n_d - 1) >> k) & 1) for k in range(b_d)])
        body = body & interval & in_range
    return body | (sink & sink_code_next(mgr))


def box_interval(mgr: BddManager, ys, lo, hi, wrap, tables):
    """``lo(x, u) ≤ ys ≤ hi(x, u)`` over the primed bits ``ys`` (least significant first), or
    ``≥ lo ∨ ≤ hi`` where ``wrap`` (a periodic box across the seam): ``lo``, ``hi``, ``wrap``
    given on the live pairs, their bits the BDDs over (x, u) that ``tables`` makes of a list
    of value arrays there (false on the other pairs), compared by
    :func:`geq_bits`/:func:`leq_bits`."""
    w = len(ys)
    bits = tables([(lo >> k) & 1 for k in range(w)] + [(hi >> k) & 1 for k in range(w)]
                  + ([wrap] if wrap.any() else []))
    ge, le = geq_bits(mgr, ys, bits[:w]), leq_bits(mgr, ys, bits[w:2 * w])
    if wrap.any():
        return mgr.bdd.ite(bits[-1], ge | le, ge & le)
    return ge & le


def sink_code_next(mgr: BddManager):
    """x′ = φ: the primed sink bit set, the primed index bits 0."""
    enc = mgr.enc
    lits = {v: False for v in enc.next_vars[:enc.n_index_bits]}
    lits["sp"] = True
    return mgr.cube(lits)


def _list_relation(mgr, rel, sink):
    enc = mgr.enc
    n_inputs = enc.n_inputs
    out = sink & sink_code_next(mgr)
    sizes = rel.sizes()
    next_index_vars = enc.next_vars[:enc.n_index_bits]
    for p in np.flatnonzero(sizes).tolist():
        cell, u = divmod(p, n_inputs)
        if not enc.valid[cell]:
            continue
        cur = mgr.lits(enc.cell_cube(cell)) | mgr.lits(enc.input_cube(u))
        cur.pop("s", None)
        succ = np.zeros(enc.n_cells, dtype=bool)
        succ[rel.members(p)] = True
        t = np.zeros(enc.code_space, dtype=bool)
        t[enc.code_of_cells(np.flatnonzero(succ))] = True
        nxt = mgr.from_table(t, next_index_vars) & ~mgr.var("sp")
        out = out | (mgr.cube(cur) & nxt)
    return out
