"""The abstraction on a dyadic partition (issue 21; SPEC §3 per partition cell, unchanged).

Every source cell is computed on the grid of its own level (:func:`level_results`): Φ on its
closed box, the index boxes of Fo and Fu with the faces decided exactly on that level's lines
(:func:`~.core.pair_successors`, the one rule), the sink flags of the region's faces. Those
results never change once computed (a cell's box is fixed), so they are kept across rounds
(:class:`LevelCache`): a round computes Φ only for the cells it has not seen.

The successors are then expressed on the **finest grid** reached (:func:`partition_abstraction`)
and kept, per level m of the partition, as one index box of the level-m grid per pair — the
level-m partition cells inside it are the successors of that level
(:class:`~.level_relation.LevelRelation`; docs/method.md, "Mixed cell sizes", has the argument):

* ``Fo_fine`` = the fine cells of the rule on Φ (rounded outward, the faces near a fine line
  decided exactly: :mod:`.fine_faces`) ∩ the face-decided level box refined to fine cells —
  both contain every fine cell that S1's exact image meets with positive volume;
  ``Fo(x, u)`` = the partition cells meeting ``Fo_fine`` (per level m, ``Fo_fine`` coarsened
  to level m);
* ``Fu(x, u)`` = the partition cells J that contain (a) a fine cell of the per-point rule on Φ
  (rounded inward, the faces near a fine line decided exactly) on the finest grid, or (b),
  when J is no finer than the source, a cell of
  the source level's face-decided Fu box: either way J contains a cell that every point's noise
  box meets with positive volume, so J is met too. Per level both are boxes; where neither holds
  the other (never seen: (b) holds (a) when both come from one Φ), (b) alone is kept, a subset
  (``info["fu_union_not_nested"]`` counts them); each box is cut to Fo's, so Fu ⊆ Fo box by box;
* φ: the region-face sinks of the source level; Fo or Fu meeting a removed partition cell.

A partition whose cells all have one level gives exactly the uniform abstraction of that level.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import InternalError
from ..model.partition import Partition
from ..model.system import System
from .core import Abstraction, abstract, check_fu_in_fo, pair_successors
from .domain import check as check_domain
from .faces import FaceDecider, FaceRecord, FaceStats
from .fine_faces import Remembered, fine_boxes
from .phi import METHODS, blocks_pay, cell_parts, cells_phi, jacobian
from .index_boxes import box_inside, meets_boxes, removed_boxes
from .level_relation import LevelRelation, level_boxes
from .relation import BoxRelation, Relation
from .successors import NoiseBounds

#: source cells per batch of :func:`level_results` (Φ's interval temporaries stay small)
_CELLS = 1 << 15
#: pairs per batch of the fine successor boxes (:func:`_level_box_arrays`)
_PAIRS = 1 << 16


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
    records: dict = field(default_factory=dict)   # level ≥ 1 → its FaceRecord
    #: the last partition's faces on its finest grid's lines (:mod:`.fine_faces`): counts, and
    #: per source level the proved claims (cell ids of that level, line indices of the finest)
    fine_stats: FaceStats = field(default_factory=FaceStats)
    fine_records: dict = field(default_factory=dict)
    answers: dict = field(default_factory=dict)   # level → {claim: the decider's answer}
    computed: int = 0     # source cells whose Φ was computed (over every round)
    domain_checked: bool = False
    base_abstraction: Abstraction | None = None

    def base(self) -> Abstraction:
        """The uniform abstraction of the base grid (:func:`~.core.abstract`, the slab loop),
        kept; its Φ and boxes seed level 0. Its sinks include the removed cells' — exact for
        every partition, since removed cells are never split (:func:`partition_abstraction`)."""
        if self.base_abstraction is None:
            a = abstract(self.system, self.methods, keep_phi=True,
                         face_decider=self.remembered(0, self.system))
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

    def decider(self, level: int, system: System) -> FaceDecider | None:
        """The face decider for claims about cells of ``level`` (ids of its grid): the given one
        at level 0; at a finer level the one it gives for that level's system
        (``for_system``, e.g. :meth:`satsynth.verify.faces.Z3FaceDecider.for_system`), else
        none — a claim left undecided keeps the float rule's answer, which is sound, while a
        decider asked about a level-l id would prove a claim about another cell."""
        if self.face_decider is None or level == 0:
            return self.face_decider
        at = getattr(self.face_decider, "for_system", None)
        return at(system) if callable(at) else None

    def remembered(self, level: int, system: System) -> FaceDecider | None:
        """:meth:`decider` with its answers kept per level (:class:`~.fine_faces.Remembered`):
        a claim asked of it once — on the level's own lines, or against the finest grid's in
        any round — gets that first answer every time it is asked again, without a query."""
        decider = self.decider(level, system)
        if decider is None:
            return None
        return Remembered(decider, self.answers.setdefault(level, {}))

    def level_record(self, level: int) -> FaceRecord:
        """The proved face claims about cells of ``level`` (ids of its grid; level 0 is
        :attr:`record`, the base abstraction's)."""
        if level == 0:
            return self.record
        return self.records.setdefault(level, FaceRecord())

    def fine_record(self, level: int) -> FaceRecord:
        """The proved claims of the last partition's sources of ``level`` on its finest grid's
        lines (:mod:`.fine_faces`; :meth:`FaceRecord.claims` with that grid gives the bounds)."""
        return self.fine_records.setdefault(level, FaceRecord())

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
            sys_l = level_system(self.system, partition, level)
            decider, record = self.remembered(level, sys_l), self.level_record(level)
            dims = partition.dims if level > 0 else None    # (a split's sibling blocks)
            chunks = [level_results(sys_l, new_ids[a:a + _CELLS], self.methods, decider,
                                    self.stats, record, dims)     # bounded temporaries
                      for a in range(0, len(new_ids), _CELLS)]
            got = {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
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
                  record: FaceRecord | None = None, dims=None) -> dict:
    """Φ and the successor boxes of the cells ``ids`` of ``system.grid`` (SPEC §3), faces
    decided exactly on that grid's lines; sinks only for the region's faces (removed cells are
    the partition's business: ``boxes=[]``). ``dims``: the partition's halved dimensions, for
    Φ by whole sibling blocks where they pay (:func:`~.phi.blocks_pay`; the same bits)."""
    g = system.grid
    U, n, M = len(system.inputs), g.dim, len(ids)
    out = {"ids": np.asarray(ids, dtype=np.int64),
           "phi_lo": np.empty((M, U, n)), "phi_hi": np.empty((M, U, n))}
    for key in ("fo_lo", "fo_hi", "fu_lo", "fu_hi"):
        out[key] = np.empty((M, U, n), dtype=np.int32)
    out["fo_sink"], out["fu_sink"] = np.empty((M, U), dtype=bool), np.empty((M, U), dtype=bool)
    if M == 0:
        return out
    names = system.state_names
    cells = cell_parts(g, out["ids"], dims if dims is not None and blocks_pay(system) else None)
    for k in range(U):
        jac = jacobian(system.dynamics[k], names) if ("centred" in methods or
                                                       "monotone" in methods) else None
        P_lo, P_hi, extremes = cells_phi(system, k, cells, methods, jac)
        r = pair_successors(system, k, ids, P_lo, P_hi, methods, face_decider,
                            extremes=extremes, jac=jac, boxes=[], stats=stats, record=record)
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


def _coarsen(lo: np.ndarray, hi: np.ndarray, s: np.ndarray, g) -> tuple[np.ndarray, np.ndarray]:
    """Fine index boxes ``(P, n)`` as boxes of a coarser level's grid ``g`` (``s`` halvings per
    dimension): the level's cells that hold a fine cell of the box; a box of n or more cells on
    a periodic dimension is the whole circle there. Empty stays empty (0/−1 shifts to 0/−1)."""
    lo_m, hi_m = lo >> s, hi >> s
    for d, per in enumerate(g.periodic):
        if per:
            hi_m[:, d] = np.minimum(hi_m[:, d], lo_m[:, d] + g.n[d] - 1)
    return lo_m, hi_m


def _fu_union(a: tuple, b: tuple, g) -> tuple[tuple[np.ndarray, np.ndarray], int]:
    """One box per pair for Fu's two rules on one level (the module docstring): ``a`` (the fine
    per-point rule coarsened) and ``b`` (the source level's face-decided box coarsened). Where
    one holds the other their union is the larger; where neither does, ``b`` alone — a subset
    of the union, sound (Fu smaller) — and the count of such pairs is returned."""
    a_empty, b_empty = (a[1] < a[0]).any(axis=1), (b[1] < b[0]).any(axis=1)
    take_a = b_empty | (~a_empty & box_inside(b[0], b[1], a[0], a[1], g.n, g.periodic))
    both = ~a_empty & ~b_empty
    lost = both & ~take_a & ~box_inside(a[0], a[1], b[0], b[1], g.n, g.periodic)
    w = take_a[:, None]
    return (np.where(w, a[0], b[0]), np.where(w, a[1], b[1])), int(lost.sum())


def _level_box_arrays(partition: Partition, levels: list[int], res: dict, system: System,
                      src_removed: np.ndarray, U: int, cache: LevelCache
                      ) -> tuple[dict, dict, int]:
    """Per level m the boxes ``(lo, hi)`` (int32 ``(P, n)``) of Fo and Fu on level m's grid
    (the module docstring's rules; the fine boxes with their faces decided on the fine lines,
    :func:`~.fine_faces.fine_boxes`, for the sources coarser than the finest level — a source
    of the finest level has its level boxes as fine boxes), computed in batches of pairs so
    that the fine-grid temporaries stay small; and the count of pairs whose Fu rules were not
    nested."""
    P, n, fine, L = len(src_removed), partition.base.dim, partition.grid(), partition.depth
    out_fo = {m: (np.empty((P, n), np.int32), np.empty((P, n), np.int32)) for m in levels}
    out_fu = {m: (np.empty((P, n), np.int32), np.empty((P, n), np.int32)) for m in levels}
    noise = NoiseBounds(system.noise, system.noise_under)
    plo_all, phi_all = res["phi_lo"].reshape(P, n), res["phi_hi"].reshape(P, n)
    pair_level = np.repeat(partition.level.astype(np.int64), U)
    pair_cell = np.repeat(res["cell_ids"], U)
    pair_input = np.tile(np.arange(U, dtype=np.int64), len(res["cell_ids"]))
    systems = {m: level_system(system, partition, m) for m in levels}

    def source_of(m: int):
        return systems[m], cache.remembered(m, systems[m]), cache.fine_record(m)
    lost = 0
    for a0 in range(0, P, _PAIRS):
        sl = slice(a0, min(P, a0 + _PAIRS))
        s_pair = partition.shift(pair_level[sl])
        lv_fo = _expand(res["fo_lo"].reshape(P, n)[sl], res["fo_hi"].reshape(P, n)[sl], s_pair)
        lv_fu = _expand(res["fu_lo"].reshape(P, n)[sl], res["fu_hi"].reshape(P, n)[sl], s_pair)
        # a source of the finest level has its own level's boxes as fine boxes: the float rule
        # on the same grid, with its faces decided (Fo ⊆ the rule, Fu ⊇ it), so the rule's
        # boxes would change nothing below (the intersection keeps Fo's, the union Fu's)
        fl = [lv_fo[0].copy(), lv_fo[1].copy(), lv_fu[0].copy(), lv_fu[1].copy()]
        coarse = np.flatnonzero(pair_level[sl] < L)
        if len(coarse):
            got = fine_boxes(fine, noise, source_of, pair_level[sl][coarse],
                             pair_cell[sl][coarse], pair_input[sl][coarse],
                             ~src_removed[sl][coarse], plo_all[sl][coarse], phi_all[sl][coarse],
                             cache.fine_stats, "monotone" in cache.methods)
            for whole, part in zip(fl, got):
                whole[coarse] = part
        fo_lo, fo_hi = _intersect(fl[0], fl[1], lv_fo[0], lv_fo[1], fine.n, fine.periodic)
        gone = src_removed[sl]
        for arr in (fo_lo, fl[2], lv_fu[0]):
            arr[gone] = 0
        for arr in (fo_hi, fl[3], lv_fu[1]):
            arr[gone] = -1
        for m in levels:
            g, s_m = partition.grid(m), partition.shift(np.int64(m))
            fo_m = _coarsen(fo_lo, fo_hi, s_m, g)
            a = _coarsen(fl[2], fl[3], s_m, g)
            b_lo, b_hi = _coarsen(lv_fu[0], lv_fu[1], s_m, g)
            finer = pair_level[sl] < m                       # rule (b): J no finer than x̂
            b_lo[finer], b_hi[finer] = 0, -1
            fu_m, k = _fu_union(a, (b_lo, b_hi), g)
            lost += k
            fu_m = _intersect(fo_m[0], fo_m[1], fu_m[0], fu_m[1], g.n, g.periodic)
            for out, (lo, hi) in ((out_fo, fo_m), (out_fu, fu_m)):
                out[m][0][sl], out[m][1][sl] = lo, hi
    return out_fo, out_fu, lost


def _sink_at_removed(system: System, partition: Partition, rels, removed_base: np.ndarray,
                     removed: np.ndarray) -> None:
    """φ for the pairs of ``rels`` whose box meets a removed cell (SPEC §3). The removed
    partition cells are the base grid's (never split; a child's interior lies in its
    parent's, so no finer cell is removed): then only the level-0 boxes can meet one, and
    they are tested against the obstacles' index boxes (:func:`~.index_boxes.meets_boxes`,
    what the uniform abstraction does), with no summed-area table per level; else (never
    seen) every level's count."""
    obstacles = removed_boxes(system, system.grid, removed_base)
    coarse = not (removed & (partition.level > 0)).any()
    for rel in rels:
        if obstacles is None or not coarse:
            rel.sink |= rel.count_in(removed) > 0
        else:
            b = rel.boxes[rel.levels.index(0)]
            n = b.lo.shape[1]
            rel.sink |= meets_boxes(system.grid, [b.lo[:, d] for d in range(n)],
                                    [b.hi[:, d] for d in range(n)], obstacles)


def partition_abstraction(system: System, partition: Partition,
                          cache: LevelCache | None = None, lists: bool = False,
                          keep_phi: bool = False) -> Abstraction:
    """The abstraction of ``system`` on ``partition`` (SPEC §3 per partition cell; the module
    docstring), as :class:`ListRelation` Fo and Fu over the partition's cell ids; ``grid`` is
    None (the cells are the partition's, ``info["partition"]`` says so). The base partition
    itself is the uniform abstraction (boxes, the grid), unless ``lists``. ``keep_phi``: Φ of
    every pair, ``(N, U, n)``, stays on the abstraction (``phi_lo``, ``phi_hi``; step two's
    bounds read it), taken from the cache as the boxes are.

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
    N, U, L = partition.size, len(system.inputs), partition.depth
    levels = sorted(int(v) for v in np.unique(partition.level))
    removed = np.zeros(N, dtype=bool)
    cell_ids = np.empty(N, dtype=np.int64)       # each cell's id on its level's grid
    cache.fine_stats, cache.fine_records = FaceStats(), {}   # this partition's fine faces
    res: dict[str, np.ndarray] = {"cell_ids": cell_ids}
    for lv in levels:
        sel = np.flatnonzero(partition.level == lv)
        sys_l = level_system(system, partition, lv)
        ids_l = sys_l.grid.flat(partition.index[sel])
        cell_ids[sel] = ids_l
        removed[sel] = sys_l.removed_mask()[ids_l] if sys_l.obstacles else False
        got = cache.get(partition, lv, ids_l)
        for key, v in got.items():
            if key != "ids":
                res.setdefault(key, np.empty((N,) + v.shape[1:], dtype=v.dtype))[sel] = v
        del got
    P = N * U
    src_removed = np.repeat(removed, U)
    fo_sink, fu_sink = res["fo_sink"].reshape(P).copy(), res["fu_sink"].reshape(P).copy()
    fo_box, fu_box, lost = _level_box_arrays(partition, levels, res, system, src_removed, U,
                                             cache)
    phi = (res["phi_lo"], res["phi_hi"]) if keep_phi else (None, None)
    del res
    tables = [partition.level_table(m) for m in levels]
    fo_boxes = [level_boxes(partition.grid(m), U, fo_box[m][0], fo_box[m][1], fo_sink)
                for m in levels]
    fu_boxes = [level_boxes(partition.grid(m), U, fu_box[m][0], fu_box[m][1], fu_sink)
                for m in levels]
    del fo_box, fu_box
    f_over: Relation = LevelRelation(N, U, levels, tables, fo_boxes, fo_sink)
    f_under: Relation = LevelRelation(N, U, levels, tables, fu_boxes, fu_sink)
    if removed.any():        # meeting a removed partition cell reaches φ (in place: shared)
        _sink_at_removed(system, partition, (f_over, f_under), removed_base, removed)
    f_over.sink[src_removed], f_under.sink[src_removed] = True, False
    valid = ~removed
    for m, fo_m, fu_m in zip(levels, fo_boxes, fu_boxes):   # Fu ⊆ Fo box by box, per level
        check_fu_in_fo(fo_m, fu_m, valid, f"refined abstraction (level {m})")
    sys_f = level_system(system, partition, L)
    bu_f, bo_f = sys_f.target_masks()
    b_under = partition.every_fine(bu_f) & valid
    b_over = partition.some_fine(bo_f) & valid
    info = {"phi_methods": list(cache.methods), "partition": partition.counts(),
            "eta_effective": [float(e) for e in partition.base.eta],
            "grid_n": list(partition.base.n), "faces": cache.stats.as_dict(),
            "faces_fine": cache.fine_stats.as_dict(),
            "face_decider": cache.face_decider is not None, "fu_union_not_nested": lost}
    if lists:
        f_over, f_under = f_over.as_list(), f_under.as_list()
    return Abstraction(N, U, valid, b_under, b_over, f_over, f_under, grid=None,
                       inputs=[[float(v) for v in u] for u in system.inputs], info=info,
                       faces=None, phi_lo=phi[0], phi_hi=phi[1], partition=partition)
