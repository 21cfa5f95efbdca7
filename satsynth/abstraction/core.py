"""The finite abstraction (paper Sec. 5, Thm. 3; SPEC §3): one pass over the grid.

:func:`abstract` encloses every cell's image by Φ (:mod:`.phi`), turns it into the index boxes
of Fo and Fu with sink flags, the faces near a grid line decided exactly (:mod:`.successors`,
:mod:`.faces`), slab by slab of whole rows of the last dimension, and checks ``Fu ⊆ Fo``
(:func:`check_fu_in_fo`, the one check every producer and importer of an abstraction runs).
:class:`Abstraction` is the result: data that can be saved, loaded, exported and compared.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import SpecError
from ..model import expr as E
from ..model.grid import Grid
from ..model.partition import Partition
from ..model.system import OmegaSpec, System
from .faces import FaceBatch, FaceDecider, FaceRecord, FaceStats
from .domain import check as check_domain
from .phi import METHODS, jacobian, phi_vars
from .index_boxes import box_inside, removed_boxes, slab_vars
from .relation import BoxRelation, ExplicitBounds, Relation
from .successors import NoiseBounds, successor_boxes, successors

_CHUNK = 1 << 17
_SLAB = 1 << 15       # elements per array of the Φ evaluation of a slab (stay in cache)
_SLAB_MAX = 1 << 18   # cells per slab at most (the boxes and flags are full-size)
_CHECK_PAIRS = 1 << 14  # pairs per block of the Fu ⊆ Fo check
_WRITE_BYTES = 1 << 17  # bytes of an (N, U, n) float array written per round (see _write_rows)


@dataclass
class Abstraction:
    """A finite abstraction (X̂, U, Fo, Fu) with its target sets and the cell validity mask.

    ``valid`` marks the cells that are states (not removed by an obstacle); φ is implicit.
    ``grid`` is ``None`` for a finite abstraction given directly (then there is no geometry).
    """

    n_cells: int
    n_inputs: int
    valid: np.ndarray
    b_under: np.ndarray
    b_over: np.ndarray
    f_over: Relation
    f_under: Relation
    grid: Grid | None = None
    inputs: list | None = None
    cell_names: list[str] | None = None
    phi_lo: np.ndarray | None = None   # float[N, U, n] when computed from a system
    phi_hi: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    probabilities: ExplicitBounds | None = None   # a finite abstraction's p_lo/p_hi (SPEC §9)
    faces: FaceRecord | None = None    # the proved face claims (SPEC §3), grid abstractions
    #: a finite file's ``[labels]`` and ``[spec]`` (SPEC §11): proposition → cell names
    omega: OmegaSpec | None = None
    #: the dyadic partition whose cells these are (issue 21;
    #: :func:`~satsynth.abstraction.refine.partition_abstraction`): its fine cell → cell map
    #: (:meth:`~satsynth.model.partition.Partition.owner`) is the one the symbolic backends
    #: encode (:mod:`satsynth.algebra.partition_encoding`)
    partition: Partition | None = None

    def relation(self, which: str) -> Relation:
        """``"fo"`` → Fo, ``"fu"`` → Fu."""
        return {"fo": self.f_over, "fu": self.f_under}[which]

    def stats(self) -> dict:
        """Cell, input and successor counts (``summary.json`` under ``abstraction``)."""
        return {
            "cells": int(self.valid.sum()),
            "grid_cells": int(self.n_cells),
            "inputs": int(self.n_inputs),
            "fo_successor_cells": int(self.f_over.n_edges()),
            "fu_successor_cells": int(self.f_under.n_edges()),
            "b_under": int(self.b_under.sum()),
            "b_over": int(self.b_over.sum()),
            **({k: self.info[k] for k in ("faces", "faces_fine") if k in self.info}),
        }


def _slab_rows(system: System, grid: Grid) -> int:
    """Rows of the last dimension per slab. An array of the Φ evaluation of output i depends
    only on the variables of f_i (the Jacobian, the centre and the face boxes have no others),
    so it has ``Π n_d`` elements per row over those d < last: as many rows as keep that near
    :data:`_SLAB`, and at most :data:`_SLAB_MAX` cells in all."""
    names = system.state_names
    row = grid.size // grid.n[-1]
    per_row = 1
    for fs in system.dynamics:
        for f in fs:
            used = E.variables(f)
            per_row = max(per_row, int(np.prod([grid.n[d] for d, x in enumerate(names[:-1])
                                                if x in used])))
    return max(1, min(_SLAB // per_row, _SLAB_MAX // row))


def _write_rows(writes, shape, row_bytes):
    """Write every broadcastable source into its strided 1-D destination (a column (k, d) of an
    (N, U, n) array, restricted to the slab) seen as ``shape``, a few rows at a time: all the
    columns of those rows are written while their cache lines are hot, instead of one pass
    over the whole slab per column."""
    views = []
    for dst, src in writes:
        view = dst.view()
        view.shape = shape    # raises instead of copying if the view cannot be reshaped
        src = np.asarray(src)
        src = src.reshape((1,) * (len(shape) - src.ndim) + src.shape)
        views.append((view, src, src.shape[0] != 1))
    step = max(1, _WRITE_BYTES // row_bytes)
    for r0 in range(0, shape[0], step):
        r1 = r0 + step
        for view, src, per_row in views:
            view[r0:r1] = src[r0:r1] if per_row else src


def abstract(system: System, methods=METHODS, progress: Callable[[int, int], None] | None = None,
             keep_phi: bool = True, phi_override=None,
             face_decider: FaceDecider | None = None) -> Abstraction:
    """Compute the abstraction of ``system`` on its grid (SPEC §3), vectorised in chunks.

    ``phi_override(k, ids, lo, hi) -> (Φ_lo, Φ_hi)`` replaces Φ (z3-tightened boxes).
    ``face_decider`` decides the face claims that exact evaluation cannot (:mod:`.faces`; the
    z3 one is :func:`satsynth.verify.faces.z3_face_decider`, built by the caller: this floor
    never imports the verification floor). Without it those faces stay as the float rule has
    them. The counts go to ``info["faces"]``, the proved claims to ``Abstraction.faces``.
    """
    t0 = time.perf_counter()
    grid = system.grid
    N, U, n = grid.size, len(system.inputs), grid.dim
    valid = system.valid_mask()
    check_domain(system, valid)   # f defined and finite on every state cell (SPEC §3)
    removed = ~valid
    b_under, b_over = system.target_masks()
    noise = NoiseBounds(system.noise, system.noise_under)
    stats, record = FaceStats(), FaceRecord()
    names = system.state_names
    jacs = [jacobian(system.dynamics[k], names) if ("centred" in methods or
            "monotone" in methods) else None for k in range(U)]
    boxes = removed_boxes(system, grid, removed) if removed.any() else []

    def batch(k, shape, cells_of, valid_b, extremes):
        return FaceBatch(grid, system.dynamics[k], names, k, shape, cells_of, valid_b, extremes,
                         system.noise, system.noise_under, face_decider, stats, record, boxes)

    if phi_override is not None:
        fo_lo = np.zeros((N, U, n), dtype=np.int32)
        fo_hi = np.full((N, U, n), -1, dtype=np.int32)
        fu_lo = np.zeros((N, U, n), dtype=np.int32)
        fu_hi = np.full((N, U, n), -1, dtype=np.int32)
        fo_sink = np.ones((N, U), dtype=bool)
        fu_sink = np.zeros((N, U), dtype=bool)
        phi_lo: np.ndarray | None = np.full((N, U, n), np.nan) if keep_phi else None
        phi_hi: np.ndarray | None = np.full((N, U, n), np.nan) if keep_phi else None
    else:   # the slabs write every cell (removed ones are reset below)
        fo_lo, fo_hi, fu_lo, fu_hi = (np.empty((N, U, n), dtype=np.int32) for _ in range(4))
        fo_sink, fu_sink = np.empty((N, U), dtype=bool), np.empty((N, U), dtype=bool)
        phi_lo = np.empty((N, U, n)) if keep_phi else None
        phi_hi = np.empty((N, U, n)) if keep_phi else None
    ids_all = np.flatnonzero(valid)
    done, total = 0, len(ids_all) * U
    if phi_override is not None:   # per-cell boxes from elsewhere (z3-tightened)
        for start in range(0, len(ids_all), _CHUNK):
            ids = ids_all[start:start + _CHUNK]
            clo, chi = grid.cell_box(ids)
            for k in range(U):
                got = phi_override(k, ids, clo, chi)
                p_lo, p_hi = got[0], got[1]
                if phi_lo is not None and phi_hi is not None:
                    phi_lo[ids, k], phi_hi[ids, k] = p_lo, p_hi
                r = pair_successors(system, k, ids, p_lo, p_hi, methods, face_decider,
                                    extremes=got[2] if len(got) > 2 else None, jac=jacs[k],
                                    boxes=boxes, stats=stats, record=record, cell_box=(clo, chi))
                fo_lo[ids, k], fo_hi[ids, k], fo_sink[ids, k] = r[:3]
                fu_lo[ids, k], fu_hi[ids, k], fu_sink[ids, k] = r[3:]
                done += len(ids)
                if progress:
                    progress(done, total)
    else:
        # Slabs of whole rows of the last dimension (contiguous cell ids), every cell of the
        # slab at once with the variables on broadcast axes: a subexpression that depends on
        # few variables is evaluated once per value of those (sin x3 once per heading row).
        # Removed cells are computed too (their faces are not decided) and reset below.
        row = grid.size // grid.n[-1]
        rows = _slab_rows(system, grid)
        full = tuple(reversed(grid.n))
        for r0 in range(0, grid.n[-1], rows):
            r1 = min(grid.n[-1], r0 + rows)
            sl = slice(r0 * row, r1 * row)
            shape = (r1 - r0,) + full[1:]
            clo, chi = slab_vars(grid, r0, r1)
            writes = []   # (destination seen as the slab's shape, broadcastable source)
            for k in range(U):
                extremes: dict = {}
                p_lo, p_hi = phi_vars(system.dynamics[k], names, clo, chi, methods, jacs[k],
                                      extremes=extremes)
                fb = batch(k, shape, lambda idx, off=r0 * row: idx + off,
                           valid[sl].reshape(shape), extremes)
                o_lo, o_hi, o_out, u_lo, u_hi, u_out = successors(grid, noise, p_lo, p_hi, fb,
                                                                  boxes)
                for d in range(n):
                    if phi_lo is not None and phi_hi is not None:
                        writes += [(phi_lo[sl, k, d], p_lo[d]), (phi_hi[sl, k, d], p_hi[d])]
                    writes += [(fo_lo[sl, k, d], o_lo[d]), (fo_hi[sl, k, d], o_hi[d]),
                               (fu_lo[sl, k, d], u_lo[d]), (fu_hi[sl, k, d], u_hi[d])]
                writes += [(fo_sink[sl, k], o_out), (fu_sink[sl, k], u_out)]
            _write_rows(writes, shape, row * U * n * 8)
            done += int(valid[sl].sum()) * U
            if progress:
                progress(done, total)
        if removed.any():   # removed cells are φ: no successor box, Φ undefined
            fo_lo[removed], fo_hi[removed], fo_sink[removed] = 0, -1, True
            fu_lo[removed], fu_hi[removed], fu_sink[removed] = 0, -1, False
            if phi_lo is not None and phi_hi is not None:
                phi_lo[removed], phi_hi[removed] = np.nan, np.nan
    f_over = BoxRelation(grid, U, fo_lo.reshape(N * U, n), fo_hi.reshape(N * U, n),
                         fo_sink.reshape(-1))
    f_under = BoxRelation(grid, U, fu_lo.reshape(N * U, n), fu_hi.reshape(N * U, n),
                          fu_sink.reshape(-1))
    if removed.any() and boxes is None:  # S overlapping a removed cell reaches φ
        f_over.sink |= f_over.count_in(removed) > 0
        f_under.sink |= f_under.count_in(removed) > 0
    check_fu_in_fo(f_over, f_under, valid, "abstraction")
    info = {"phi_methods": list(methods), "seconds": time.perf_counter() - t0,
            "eta_effective": [float(e) for e in grid.eta], "grid_n": list(grid.n),
            "faces": stats.as_dict(), "face_decider": face_decider is not None}
    return Abstraction(N, U, valid, b_under, b_over, f_over, f_under, grid=grid,
                       inputs=[[float(v) for v in u] for u in system.inputs],
                       phi_lo=phi_lo, phi_hi=phi_hi, info=info, faces=record)


def pair_successors(system: System, k: int, ids: np.ndarray, p_lo: np.ndarray,
                    p_hi: np.ndarray, methods=METHODS, face_decider: FaceDecider | None = None,
                    *, extremes: dict | None = None, jac=None, boxes=None,
                    stats: FaceStats | None = None, record: FaceRecord | None = None,
                    cell_box: tuple | None = None) -> tuple:
    """Fo and Fu (SPEC §3) of the cells ``ids`` (valid ones) under input k for boxes Φ given as
    arrays ``(M, n)``: ``(fo_lo, fo_hi, fo_sink, fu_lo, fu_hi, fu_sink)`` (``(M, n)`` index
    boxes, ``(M,)`` flags), faces decided exactly as :func:`abstract` does — the one rule for
    every caller that turns a Φ into successors (a ``phi_override``, tightening's selection).

    The exact extremes are facts about f, whatever Φ is: they come from the mixed-monotone
    analysis of the cells (:func:`~.phi.phi_vars`, when ``methods`` has "monotone") unless
    ``extremes`` gives them.
    """
    grid = system.grid
    ids = np.asarray(ids, dtype=np.int64)
    if extremes is None:
        extremes = {}
        if "monotone" in methods:
            clo, chi = cell_box if cell_box is not None else grid.cell_box(ids)
            n = system.dim
            phi_vars(system.dynamics[k], system.state_names, [clo[:, j] for j in range(n)],
                     [chi[:, j] for j in range(n)], ("monotone",), jac, extremes=extremes)
    if boxes is None:
        removed = ~system.valid_mask()
        boxes = removed_boxes(system, grid, removed) if removed.any() else []
    fb = FaceBatch(grid, system.dynamics[k], system.state_names, k, (len(ids),),
                   lambda idx: ids[idx], True, extremes, system.noise, system.noise_under,
                   face_decider, stats if stats is not None else FaceStats(), record, boxes)
    return successor_boxes(system, p_lo, p_hi, fb, boxes)


def _first_box_pair_outside(fo: BoxRelation, fu: BoxRelation, pv: np.ndarray) -> int | None:
    """Box relations: compared per dimension (in int32, over blocks of pairs that stay in
    cache), without expanding a box."""
    P = len(pv)
    for start in range(0, P, _CHECK_PAIRS):
        sl = slice(start, min(P, start + _CHECK_PAIRS))
        a_, b_ = fu.lo[sl], fu.hi[sl]
        fu_nonempty = (b_ >= a_).all(axis=1) & pv[sl]
        bad = ~box_inside(a_, b_, fo.lo[sl], fo.hi[sl], fo.grid.n, fo.grid.periodic)
        bad &= fu_nonempty
        bad |= fu.sink[sl] & ~fo.sink[sl] & pv[sl]
        if bad.any():
            return start + int(np.flatnonzero(bad)[0])
    return None


def first_fu_outside_fo(fo, fu, valid: np.ndarray) -> int | None:
    """The first valid pair p with Fu(p) ⊄ Fo(p) (a successor cell, or φ, of Fu missing from
    Fo), or None. SPEC §3 guarantees Fu ⊆ Fo for grid abstractions; an abstraction read from
    a file must be checked, since the fixed points rely on it (fixpoints.py)."""
    pv = np.repeat(valid, fo.n_inputs)
    if isinstance(fo, BoxRelation) and isinstance(fu, BoxRelation):
        return _first_box_pair_outside(fo, fu, pv)
    bad = fu.sink & ~fo.sink
    fo_keys = np.sort(np.concatenate(list(fo.edge_keys()) or [np.zeros(0, np.int64)]))
    for keys in fu.edge_keys():       # cell·2³² + pair, for every edge of Fu
        pos = np.minimum(np.searchsorted(fo_keys, keys), max(len(fo_keys) - 1, 0))
        found = fo_keys[pos] == keys if len(fo_keys) else np.zeros(len(keys), dtype=bool)
        bad[keys[~found] & 0xFFFFFFFF] = True
    hit = np.flatnonzero(bad & pv)
    return int(hit[0]) if len(hit) else None


# -- finite abstractions given directly (SPEC §6.1) ----------------------------------------


def check_fu_in_fo(fo: Relation, fu: Relation, valid: np.ndarray, source: str,
                   cell_names: list[str] | None = None, input_names: list | None = None) -> None:
    """Refuse an abstraction whose Fu is not inside its Fo (SPEC §3), naming the first pair.

    Every producer and importer runs this one check — :func:`abstract` (a violation there means
    an inverted Φ, e.g. from a ``phi_override``), :func:`~satsynth.abstraction.finite.finite`,
    and the npz and JSON readers — since the fixed points rely on it (synthesis.fixpoints).
    ``source`` names what is checked (a file, a field) in the :class:`SpecError`; the pair is
    named by ``cell_names`` and ``input_names`` when given, else by ids.
    """
    p = first_fu_outside_fo(fo, fu, valid)
    if p is not None:
        U = fo.n_inputs
        c = cell_names[p // U] if cell_names else f"cell {p // U}"
        u = input_names[p % U] if input_names else f"input {p % U}"
        raise SpecError(source, f"Fu({c}, {u}) is not a subset of Fo({c}, {u}) "
                        "(a successor or the sink of Fu is missing from Fo)",
                        "Fu ⊆ Fo must hold (SPEC §3): add the missing successors to f_over")
