"""The abstraction on a dyadic partition (issue 21; SPEC §3 per partition cell, unchanged).

Every source cell is computed on the grid of its own level (:func:`level_results`): Φ on its
closed box, the index boxes of Fo and Fu with the faces decided exactly on that level's lines
(:func:`~.core.pair_successors`, the one rule), the sink flags of the region's faces. Those
results never change once computed (a cell's box is fixed), so they are kept across rounds
(:class:`LevelCache`): a round computes Φ only for the cells it has not seen.

The successors are then expressed on the **finest grid** reached (:func:`partition_abstraction`)
and mapped to partition cells (docs/method.md, "Mixed cell sizes", has the argument):

* ``Fo_fine`` = the fine cells of the float rule on Φ (rounded outward) ∩ the face-decided
  level box refined to fine cells — both contain every fine cell that S1's exact image meets
  with positive volume; ``Fo(x, u)`` = the partition cells meeting ``Fo_fine``;
* ``Fu(x, u)`` = the partition cells J that contain a fine cell of the per-point rule on Φ
  (rounded inward) on the finest grid, or, when J is no finer than the source, a cell of the
  source level's face-decided Fu box: either way J contains a cell that every point's noise box
  meets with positive volume, so J is met too (a superset);
* φ: the region-face sinks of the source level; Fo or Fu meeting a removed partition cell.

A partition whose cells all have one level gives exactly the uniform abstraction of that level.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InternalError
from ..model.partition import Partition
from ..model.system import System
from .core import Abstraction, abstract, check_fu_in_fo, pair_successors
from .domain import check as check_domain
from .faces import FaceDecider, FaceRecord, FaceStats
from .phi import METHODS, jacobian, phi_vars
from .relation import BoxRelation, ListRelation
from .successors import NoiseBounds, successors


def level_system(system: System, partition: Partition, level: int) -> System:
    """The system on the uniform grid of ``level`` (its grid lines exact: η / 2^level)."""
    g = partition.grid(level)
    if level == 0:
        return system
    eta = tuple(e for e in g.eta)
    new = replace(system, eta=eta)
    new.__dict__.pop("grid", None)
    if new.grid.n != g.n:
        raise InternalError(f"level {level}: grid {new.grid.n} is not {g.n}")
    return new


@dataclass
class LevelCache:
    """Per level, the cells computed so far (sorted level ids) and their results: Φ
    ``(M, U, n)``, the level's face-decided boxes ``(M, U, n)`` of Fo and Fu, the region-face
    sink flags ``(M, U)``."""

    system: System
    methods: tuple = METHODS
    face_decider: FaceDecider | None = None
    stats: FaceStats = field(default_factory=FaceStats)
    record: FaceRecord = field(default_factory=FaceRecord)
    levels: dict = field(default_factory=dict)
    computed: int = 0     # source cells whose Φ was computed (over every round)
    domain_checked: bool = False
    base_abstraction: Abstraction | None = None

    def base(self) -> Abstraction:
        """The uniform abstraction of the base grid (:func:`~.core.abstract`, the slab loop),
        kept; its Φ and boxes seed level 0. Its sinks include the removed cells' — exact for
        every partition, since removed cells are never split (:func:`partition_abstraction`)."""
        if self.base_abstraction is None:
            a = abstract(self.system, self.methods, keep_phi=True,
                         face_decider=self.face_decider)
            self.domain_checked = True
            N, U, n = a.n_cells, a.n_inputs, a.grid.dim if a.grid is not None else 0
            fo, fu = a.f_over, a.f_under
            if not isinstance(fo, BoxRelation) or not isinstance(fu, BoxRelation) \
                    or a.phi_lo is None or a.phi_hi is None:
                raise InternalError("abstract() did not give boxes and Φ")
            self.levels[0] = {"ids": np.arange(N, dtype=np.int64), "phi_lo": a.phi_lo,
                              "phi_hi": a.phi_hi,
                              "fo_lo": fo.lo.reshape(N, U, n), "fo_hi": fo.hi.reshape(N, U, n),
                              "fu_lo": fu.lo.reshape(N, U, n), "fu_hi": fu.hi.reshape(N, U, n),
                              "fo_sink": fo.sink.reshape(N, U), "fu_sink": fu.sink.reshape(N, U)}
            self.computed += int(a.valid.sum())
            self.base_abstraction = a
        return self.base_abstraction

    def get(self, partition: Partition, level: int, ids: np.ndarray) -> dict:
        """The results of the level-``level`` cells ``ids`` (level flat ids), computing those
        not seen before."""
        have: dict | None = self.levels.get(level)
        if have is not None:
            pos = np.searchsorted(have["ids"], ids)
            known = (pos < len(have["ids"])) & (have["ids"][np.minimum(pos, len(have["ids"]) - 1)]
                                                == ids)
        else:
            known = np.zeros(len(ids), dtype=bool)
        new_ids = ids[~known]
        if len(new_ids):
            got = level_results(level_system(self.system, partition, level), new_ids,
                                self.methods, self.face_decider, self.stats, self.record)
            self.computed += len(new_ids)
            if have is not None:
                merged = {k: np.concatenate([have[k], got[k]]) for k in have}
                order = np.argsort(merged["ids"], kind="stable")
                have = {k: v[order] for k, v in merged.items()}
            else:
                have = got
            self.levels[level] = have
        if have is None:
            raise InternalError(f"level {level}: nothing computed")
        pos = np.searchsorted(have["ids"], ids)
        return {k: v[pos] for k, v in have.items()}


def level_results(system: System, ids: np.ndarray, methods=METHODS,
                  face_decider: FaceDecider | None = None, stats: FaceStats | None = None,
                  record: FaceRecord | None = None) -> dict:
    """Φ and the successor boxes of the cells ``ids`` of ``system.grid`` (SPEC §3), faces
    decided exactly on that grid's lines; sinks only for the region's faces (removed cells are
    the partition's business: ``boxes=[]``)."""
    g = system.grid
    U, n, M = len(system.inputs), g.dim, len(ids)
    out = {"ids": np.asarray(ids, dtype=np.int64),
           "phi_lo": np.empty((M, U, n)), "phi_hi": np.empty((M, U, n))}
    for key in ("fo_lo", "fo_hi", "fu_lo", "fu_hi"):
        out[key] = np.empty((M, U, n), dtype=np.int32)
    out["fo_sink"], out["fu_sink"] = np.empty((M, U), dtype=bool), np.empty((M, U), dtype=bool)
    if M == 0:
        return out
    clo, chi = g.cell_box(ids)
    names = system.state_names
    for k in range(U):
        jac = jacobian(system.dynamics[k], names) if ("centred" in methods or
                                                       "monotone" in methods) else None
        extremes: dict = {}
        p_lo, p_hi = phi_vars(system.dynamics[k], names, [clo[:, j] for j in range(n)],
                              [chi[:, j] for j in range(n)], methods, jac, extremes=extremes)
        P_lo = np.stack([np.broadcast_to(v, (M,)) for v in p_lo], axis=1).astype(float)
        P_hi = np.stack([np.broadcast_to(v, (M,)) for v in p_hi], axis=1).astype(float)
        r = pair_successors(system, k, ids, P_lo, P_hi, methods, face_decider,
                            extremes=extremes, jac=jac, boxes=[], stats=stats, record=record,
                            cell_box=(clo, chi))
        out["phi_lo"][:, k], out["phi_hi"][:, k] = P_lo, P_hi
        out["fo_lo"][:, k], out["fo_hi"][:, k], out["fo_sink"][:, k] = r[:3]
        out["fu_lo"][:, k], out["fu_hi"][:, k], out["fu_sink"][:, k] = r[3:]
    return out


def _expand(lo: np.ndarray, hi: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Level index boxes as fine index boxes (``s`` halvings per dimension); empty stays empty."""
    lo = lo.astype(np.int64)
    hi = hi.astype(np.int64)
    return lo << s, ((hi + 1) << s) - 1


def _intersect(a_lo, a_hi, b_lo, b_hi, n, periodic) -> tuple[np.ndarray, np.ndarray]:
    """Per pair the intersection of two index boxes, both containing the exact successor set;
    on a periodic dimension where the arcs meet twice, the second box (a superset of the
    intersection, still sound). Empty as 0/−1 in every dimension."""
    lo, hi = np.empty_like(a_lo), np.empty_like(a_hi)
    for d, (k, per) in enumerate(zip(n, periodic)):
        al, ah, bl, bh = a_lo[:, d], a_hi[:, d], b_lo[:, d], b_hi[:, d]
        if not per:
            lo[:, d], hi[:, d] = np.maximum(al, bl), np.minimum(ah, bh)
            continue
        full_a, full_b = ah - al + 1 >= k, bh - bl + 1 >= k
        s = bl + np.mod(al - bl, k)                 # a shifted to start in [bl, bl + k)
        e = s + (ah - al)
        one = s <= bh                               # [s, min(e, bh)]
        two = e - k >= bl                           # [bl, min(e - k, bh)]
        l_ = np.where(one, s, bl)
        h_ = np.where(one, np.minimum(e, bh), np.minimum(e - k, bh))
        both = one & two
        l_, h_ = np.where(both, bl, l_), np.where(both, bh, h_)
        none = ~one & ~two
        h_ = np.where(none, l_ - 1, h_)
        l_, h_ = np.where(full_b, al, l_), np.where(full_b, ah, h_)
        l_, h_ = np.where(full_a, bl, l_), np.where(full_a, bh, h_)
        wrap = np.floor_divide(l_, k) * k           # lo back into [0, k)
        lo[:, d], hi[:, d] = l_ - wrap, h_ - wrap
    empty = (hi < lo).any(axis=1)
    lo[empty], hi[empty] = 0, -1
    return lo, hi


def _count_in(g, mask: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per box (unwrapped index boxes ``(P, n)`` on ``g``) how many cells of ``mask`` it
    holds: a summed-area table, tiled twice along periodic dimensions (O(2^n) per box)."""
    t = g.to_grid(mask).astype(np.int64)
    for d, per in enumerate(g.periodic):
        if per:
            t = np.concatenate([t, t], axis=d)
    pad = np.zeros(tuple(k + 1 for k in t.shape), dtype=np.int64)
    pad[tuple(slice(1, None) for _ in t.shape)] = t
    for d in range(t.ndim):
        np.cumsum(pad, axis=d, out=pad)
    empty = np.asarray((hi < lo).any(axis=1))
    lo_c, hi_c = np.where(empty[:, None], 0, lo), np.where(empty[:, None], -1, hi) + 1
    lo_c, hi_c = np.maximum(lo_c, 0), np.maximum(hi_c, 0)
    total = np.zeros(len(lo), dtype=np.int64)
    for corner in itertools.product((0, 1), repeat=g.dim):
        idx = tuple(hi_c[:, d] if c else lo_c[:, d] for d, c in enumerate(corner))
        total += (-1) ** (g.dim - sum(corner)) * pad[idx]
    total[empty] = 0
    return total


def _box_cells(g, lo: np.ndarray, hi: np.ndarray, sel: np.ndarray, chunk: int = 1 << 20):
    """Chunks of (pair, cell id of ``g``) for every cell of the boxes of the pairs ``sel``
    (wrapped on periodic dimensions)."""
    ext = np.maximum(hi[sel] - lo[sel] + 1, 0)
    size = ext.prod(axis=1)
    start = 0
    while start < len(sel):
        stop = start + max(1, int(np.searchsorted(np.cumsum(size[start:]), chunk)))
        part = slice(start, min(stop, len(sel)))
        sz = size[part]
        rows = np.repeat(np.arange(part.start, part.stop), sz)
        off = np.arange(int(sz.sum())) - np.repeat(np.cumsum(sz) - sz, sz)
        ids = np.zeros(len(rows), dtype=np.int64)
        for d in range(g.dim):
            e = ext[rows, d]
            coord = lo[sel[rows], d] + off % e
            off = off // e
            if g.periodic[d]:
                coord = coord % g.n[d]
            ids += coord * int(g.strides[d])
        yield sel[rows], ids
        start = part.stop


def _map_boxes(partition: Partition, tables: dict, U: int, lo: np.ndarray, hi: np.ndarray,
               pair_ok_level=None) -> list:
    """Edges (pair, partition cell), chunks sorted by pair, from fine index boxes ``(P, n)``: per level m, the
    partition cells of level m meeting the box (its level-m index box, by the level's table).
    ``pair_ok_level(m)`` restricts the pairs (a mask) for level m."""
    out: list = []
    for m, table in tables.items():
        s = partition.shift(np.int64(m))
        g = partition.grid(m)
        lo_m, hi_m = lo >> s, hi >> s
        for d, per in enumerate(g.periodic):
            if per:
                hi_m[:, d] = np.minimum(hi_m[:, d], lo_m[:, d] + g.n[d] - 1)
        cand = _count_in(g, table >= 0, lo_m, hi_m) > 0
        if pair_ok_level is not None:
            cand &= pair_ok_level(m)
        sel = np.flatnonzero(cand)
        if not len(sel):
            continue
        for p, c in _box_cells(g, lo_m, hi_m, sel):
            pid = table[c]
            keep = pid >= 0
            out.append((p[keep].astype(np.int64), pid[keep]))
    return out


def _csr(P: int, N: int, chunks: list, unique: bool) -> tuple[np.ndarray, np.ndarray]:
    """CSR (indptr, indices) from chunks of edges (pair, cell), each chunk sorted by pair.
    Without ``unique`` the edges must be distinct (Fo: a cell has one level, a box lists a
    cell once) and are scattered in O(E); with it duplicates are dropped (a sort)."""
    if unique:
        p = np.concatenate([c[0] for c in chunks]) if chunks else np.zeros(0, np.int64)
        c = np.concatenate([c[1] for c in chunks]) if chunks else np.zeros(0, np.int64)
        key = np.unique(p * N + c)
        chunks = [(key // N, key % N)]
    counts = np.zeros(P, dtype=np.int64)
    for p, _ in chunks:
        counts += np.bincount(p, minlength=P)
    indptr = np.zeros(P + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    out = np.empty(int(indptr[-1]), dtype=np.int64)
    fill = indptr[:-1].copy()
    for p, c in chunks:
        if not len(p):
            continue
        starts = np.flatnonzero(np.r_[True, p[1:] != p[:-1]])
        runs = np.diff(np.r_[starts, len(p)])
        first = p[starts]
        pos = np.repeat(fill[first] - starts, runs) + np.arange(len(p))
        out[pos] = c
        fill[first] += runs
    return indptr, out


def partition_abstraction(system: System, partition: Partition,
                          cache: LevelCache | None = None, lists: bool = False) -> Abstraction:
    """The abstraction of ``system`` on ``partition`` (SPEC §3 per partition cell; the module
    docstring), as :class:`ListRelation` Fo and Fu over the partition's cell ids; ``grid`` is
    None (the cells are the partition's, ``info["partition"]`` says so). The base partition
    itself is the uniform abstraction (boxes, the grid), unless ``lists``.

    Removed cells (SPEC §2) are never split: a partition's removed cells are the base grid's.
    """
    cache = cache if cache is not None else LevelCache(system)
    if partition.depth == 0 and not lists:
        return cache.base()
    removed_base = ~system.valid_mask()
    if removed_base.any():
        first = partition.fine_range()[0] >> (partition.depth
                                              * np.asarray(partition.dims, dtype=np.int64))
        if (removed_base[partition.base.flat(first)] & (partition.level > 0)).any():
            raise InternalError("a removed cell was split")
    if not cache.domain_checked:   # f defined on the region (SPEC §3): every sub-cell too
        check_domain(system, system.valid_mask())
        cache.domain_checked = True
    N, U, n, L = partition.size, len(system.inputs), partition.base.dim, partition.depth
    fine = partition.grid()
    levels = sorted(int(v) for v in np.unique(partition.level))
    removed = np.zeros(N, dtype=bool)
    res: dict[str, np.ndarray] = {}
    for_keys = ["phi_lo", "phi_hi", "fo_lo", "fo_hi", "fu_lo", "fu_hi", "fo_sink", "fu_sink"]
    src_level = partition.level.astype(np.int64)
    parts: dict = {}
    for lv in levels:
        sel = np.flatnonzero(partition.level == lv)
        sys_l = level_system(system, partition, lv)
        ids_l = sys_l.grid.flat(partition.index[sel])
        removed[sel] = sys_l.removed_mask()[ids_l] if sys_l.obstacles else False
        parts[lv] = (sel, cache.get(partition, lv, ids_l))
    for key in for_keys:
        shape = parts[levels[0]][1][key].shape[1:]
        arr = np.empty((N,) + shape, dtype=parts[levels[0]][1][key].dtype)
        for sel, got in parts.values():
            arr[sel] = got[key]
        res[key] = arr
    P = N * U
    noise = NoiseBounds(system.noise, system.noise_under)
    plo, phi = res["phi_lo"].reshape(P, n), res["phi_hi"].reshape(P, n)
    r = successors(fine, noise, [plo[:, d] for d in range(n)], [phi[:, d] for d in range(n)])
    fl_fo_lo = np.stack([np.broadcast_to(v, (P,)) for v in r[0]], axis=1).astype(np.int64)
    fl_fo_hi = np.stack([np.broadcast_to(v, (P,)) for v in r[1]], axis=1).astype(np.int64)
    fl_fu_lo = np.stack([np.broadcast_to(v, (P,)) for v in r[3]], axis=1).astype(np.int64)
    fl_fu_hi = np.stack([np.broadcast_to(v, (P,)) for v in r[4]], axis=1).astype(np.int64)
    s_pair = np.repeat(partition.shift(src_level), U, axis=0)
    lv_fo = _expand(res["fo_lo"].reshape(P, n), res["fo_hi"].reshape(P, n), s_pair)
    lv_fu = _expand(res["fu_lo"].reshape(P, n), res["fu_hi"].reshape(P, n), s_pair)
    fo_lo, fo_hi = _intersect(fl_fo_lo, fl_fo_hi, lv_fo[0], lv_fo[1], fine.n, fine.periodic)
    src_removed = np.repeat(removed, U)
    fo_lo[src_removed], fo_hi[src_removed] = 0, -1
    fl_fu_lo[src_removed], fl_fu_hi[src_removed] = 0, -1
    lv_fu[0][src_removed], lv_fu[1][src_removed] = 0, -1
    tables = {m: partition.level_table(m) for m in levels}
    pair_level = np.repeat(src_level, U)
    fo_e = _map_boxes(partition, tables, U, fo_lo, fo_hi)
    fu_e1 = _map_boxes(partition, tables, U, fl_fu_lo, fl_fu_hi)
    fu_e2 = _map_boxes(partition, tables, U, lv_fu[0], lv_fu[1],
                       pair_ok_level=lambda m: pair_level >= m)
    f_over = ListRelation(N, U, *_csr(P, N, fo_e, False), res["fo_sink"].reshape(P).copy())
    f_under = ListRelation(N, U, *_csr(P, N, fu_e1 + fu_e2, True),
                           res["fu_sink"].reshape(P).copy())
    for rel in (f_over, f_under):
        if removed.any():    # meeting a removed partition cell reaches φ
            rel.sink |= rel.count_in(removed) > 0
    f_over.sink[src_removed], f_under.sink[src_removed] = True, False
    valid = ~removed
    check_fu_in_fo(f_over, f_under, valid, "refined abstraction")
    sys_f = level_system(system, partition, L)
    bu_f, bo_f = sys_f.target_masks()
    own = partition.owner()
    size = np.bincount(own, minlength=N)
    b_under = (np.bincount(own, weights=bu_f, minlength=N) == size) & valid
    b_over = (np.bincount(own, weights=bo_f, minlength=N) > 0) & valid
    info = {"phi_methods": list(cache.methods), "partition": partition.counts(),
            "eta_effective": [float(e) for e in partition.base.eta],
            "grid_n": list(partition.base.n), "faces": cache.stats.as_dict(),
            "face_decider": cache.face_decider is not None}
    return Abstraction(N, U, valid, b_under, b_over, f_over, f_under, grid=None,
                       inputs=[[float(v) for v in u] for u in system.inputs], info=info,
                       faces=cache.record)
