"""``satsynth check`` of a refined run (issue 21; docs/checking.md, "Refined runs"): the
certificate ``(W̲, A, r)`` over the cells of a dyadic partition, whatever their sizes.

1. The abstraction is rebuilt from the system on the certificate's partition
   (:func:`~satsynth.abstraction.refine.partition_abstraction`, never read from the run).
2. SPEC §10's conditions are decided on it by numpy (:func:`.check.condition_verdicts`; the
   relations are lists, which the SAT evaluation of :mod:`.check_sat` does not take).
3. z3 proves, per used pair ``(x, u)`` and on x's own closed box (the grid of x's level):
   Φ's faces (:func:`.check_boxes.phi_face_tasks`), and every claim of the pair's successors
   that the proved Φ does not imply, as exact comparisons with the **finest grid's** lines
   (every cell is an aligned cube of it):

   * **Fo** — the image ``f(cl x) ⊕ D`` lies in the union of Fo's cells (and the sink's side of
     the region where φ ∈ Fo): the fine box that Φ ⊕ D spans is taken, and while a face layer of
     it holds a fine cell outside Fo's cells (or outside the region, φ ∉ Fo), that face moves in
     by one fine line and becomes a direct claim ``f_d ≥ line − d_lo`` / ``f_d ≤ line − d_hi``;
   * **Fu** — every J ∈ Fu is met with positive volume by every point's noise box: per
     dimension ``f_d + d̲_lo < hi_d(J)`` and ``f_d + d̲_hi > lo_d(J)`` on J's own box (placed at
     the multiple of the period nearest Φ on a periodic dimension; no claim where the noise arc
     is longer than the period less J's width: the gap it leaves is shorter than J), strict
     claims proved with :data:`~.check_boxes.STRICT_MARGIN`, as for a uniform grid.

4. Step two's V of a ``--probability`` run (SPEC §9 per partition cell): the rows ``V
   domain``, ``V step``, ``V reach`` of :mod:`.check_value`, unchanged, on the interval MDP of
   the rebuilt partition abstraction — its Fo lists with the bounds of
   :func:`~satsynth.abstraction.partition_probability.partition_bounds` on the Φ the rebuild
   computed (each successor J a box on its own lines, whatever its size); the pairs
   ``(x, σ(x))`` join the z3 proofs, so that the Φ those bounds come from is proved too.

A z3 ``unknown`` is "not certified", never a pass. Failures name the partition cell: its id,
level, index on its level's grid and centre.
"""
from __future__ import annotations

import time
from fractions import Fraction
from typing import Any

import numpy as np

from ..abstraction.partition_probability import partition_imdp
from ..abstraction.refine import LevelCache, level_system, partition_abstraction
from ..errors import InternalError, SpecError
from ..model.partition import Partition
from ..model.system import System
from .check import (SKIPPED, CheckReport, Runner, Verdict, boxes_verdict, certificate_shapes,
                    condition_verdicts, empty_claim, failure_dict, from_checkpoint,
                    inline_runner, value_pairs, value_rows)
from .check_value import ValueClaim
from .check_boxes import STRICT_MARGIN, compare, line, phi_face_tasks
from .prove import DEFAULT_TIMEOUT, MAX_SPLIT_DEPTH, QueryResult, Status
from .reach import VerifyTask


def partition_cell_info(p: Partition, cell: int) -> dict:
    """A partition cell for a report: its id, level, index on its level's grid and centre."""
    lo, hi = p.box(cell)
    return {"cell": int(cell), "level": int(p.level[cell]),
            "index": [int(v) for v in p.index[cell]],
            "centre": [round(float((a + b) / 2), 12) for a, b in zip(lo, hi)]}


def _failure(system: System, p: Partition, cell: int, u: int | None, succ: int | None,
             reason: str) -> dict:
    return failure_dict(lambda c: partition_cell_info(p, c), system.inputs, cell, u, succ, reason)


def _fine_ids(fine, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The fine cells of the unwrapped index box ``[lo, hi]`` (wrapped on periodic
    dimensions), shaped like the box (order ``ij``)."""
    axes = [np.arange(lo[d], hi[d] + 1) % fine.n[d] for d in range(fine.dim)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return fine.flat(np.stack([m.reshape(-1) for m in mesh], axis=1)).reshape(mesh[0].shape)


def _fo_claims(system: System, p: Partition, owner: np.ndarray, pair: int, U: int,
               members: np.ndarray, sink: bool, P_lo: np.ndarray, P_hi: np.ndarray
               ) -> tuple[list[tuple[int, str, Fraction]] | None, int]:
    """The direct claims ``(dim, side, bound)`` of one pair's Fo (the module docstring), and
    the number of faces checked; None when no box inside Fo's cells is left to claim. A pair
    with φ ∈ Fo claims nothing here: it fails closure if it is used."""
    if sink:
        return [], 0
    fine = p.grid()
    (d_lo, d_hi), n = system.noise, fine.dim
    lo = np.zeros(n, dtype=np.int64)
    hi = np.zeros(n, dtype=np.int64)
    full = np.zeros(n, dtype=bool)
    for d in range(n):
        eta = float(fine.eta[d])
        a = (float(P_lo[d]) + float(d_lo[d]) - float(fine.lo[d])) / eta
        b = (float(P_hi[d]) + float(d_hi[d]) - float(fine.lo[d])) / eta
        if not (np.isfinite(a) and np.isfinite(b)):
            lo[d], hi[d] = -(1 << 40), 1 << 40
        else:
            lo[d], hi[d] = int(np.floor(a)) + 1, int(np.ceil(b)) - 2
            # exactly: line(lo) ≤ Φ_lo + d_lo and Φ_hi + d_hi ≤ line(hi + 1)
            while compare(P_lo[d:d + 1], d_lo[d], fine, d, np.array([lo[d]]))[0] < 0:
                lo[d] -= 1
            while compare(P_hi[d:d + 1], d_hi[d], fine, d, np.array([hi[d] + 1]))[0] > 0:
                hi[d] += 1
        full[d] = bool(fine.periodic[d]) and hi[d] - lo[d] + 1 >= fine.n[d]
        if full[d]:
            lo[d], hi[d] = 0, fine.n[d] - 1
    moved = {}
    for d in range(n):         # outside the region (φ ∉ Fo): the face is claimed there
        if fine.periodic[d]:
            continue
        if lo[d] < 0:
            lo[d] = 0
            moved[(d, "lo")] = 0
        if hi[d] > fine.n[d] - 1:
            hi[d] = fine.n[d] - 1
            moved[(d, "hi")] = fine.n[d] - 1
    inside = np.zeros(p.size, dtype=bool)
    inside[members] = True
    while (hi >= lo).all():
        ok = inside[owner[_fine_ids(fine, lo, hi)]]
        if ok.all():
            break
        # move in the one face whose layer holds the most fine cells outside Fo
        bad = [(int((~np.moveaxis(ok, d, 0)[i]).sum()), -d, side) for d in range(n)
               if not full[d] for i, side in ((0, "lo"), (-1, "hi"))]
        if not bad or max(bad)[0] == 0:
            break
        count, neg_d, side = max(bad)
        d = -neg_d
        if side == "lo":
            lo[d] += 1
            moved[(d, "lo")] = int(lo[d])
        else:
            hi[d] -= 1
            moved[(d, "hi")] = int(hi[d])
    if (hi < lo).any():
        return None, 2 * int((~full).sum())
    out = []
    for (d, side), k in sorted(moved.items()):
        if side == "lo":
            out.append((d, "lo", line(fine, d, k) - d_lo[d]))
        else:
            out.append((d, "hi", line(fine, d, k + 1) - d_hi[d]))
    return out, 2 * int((~full).sum())


def _fu_claims(system: System, p: Partition, members: np.ndarray, P_lo: np.ndarray,
               P_hi: np.ndarray) -> tuple[list[tuple[int, str, Fraction]], int]:
    """The direct claims of one pair's Fu cells (the module docstring), and the number
    checked."""
    fine = p.grid()
    (u_lo, u_hi), n = system.noise_under, fine.dim
    out: list[tuple[int, str, Fraction]] = []
    checked = 0
    if not len(members):
        return out, 0
    first, last = p.fine_range(members)
    for d in range(n):
        period = fine.hi[d] - fine.lo[d]
        width = (last[:, d] - first[:, d] + 1)
        m = np.zeros(len(members), dtype=np.int64)
        if fine.periodic[d]:
            c = ((float(P_lo[d]) + float(P_hi[d])) / 2 + float(u_lo[d] + u_hi[d]) / 2
                 - float(fine.lo[d])) / float(fine.eta[d])
            c = 0.0 if not np.isfinite(c) else c
            m = np.round((c - (first[:, d] + last[:, d] + 1) / 2) / fine.n[d]).astype(
                np.int64) * fine.n[d]
        for j in range(len(members)):
            if fine.periodic[d] and u_hi[d] - u_lo[d] > period - int(width[j]) * fine.eta[d]:
                continue
            checked += 2
            k_hi, k_lo = int(last[j, d] + 1 + m[j]), int(first[j, d] + m[j])
            # f + d̲_lo < line(k_hi)  ⟸  Φ_hi + d̲_lo < line(k_hi);  f + d̲_hi > line(k_lo)  ⟸ …
            if compare(P_hi[d:d + 1], u_lo[d], fine, d, np.array([k_hi]))[0] >= 0:
                B = line(fine, d, k_hi) - u_lo[d]
                out.append((d, "hi", B - STRICT_MARGIN * max(abs(B), Fraction(1))))
            if compare(P_lo[d:d + 1], u_hi[d], fine, d, np.array([k_lo]))[0] <= 0:
                B = line(fine, d, k_lo) - u_hi[d]
                out.append((d, "lo", B + STRICT_MARGIN * max(abs(B), Fraction(1))))
    return out, checked


def prove_partition_boxes(system: System, p: Partition, a, cache: LevelCache,
                          pairs: np.ndarray, timeout: float, runner: Runner, progress,
                          stats: dict, split_depth: int = MAX_SPLIT_DEPTH) -> Verdict:
    """The z3 part of a refined run's check (verdict "boxes"), level by level: each used pair's
    Φ and the direct claims of its Fo and Fu (the module docstring) on its cell's own box."""
    t0 = time.perf_counter()
    U = a.n_inputs
    owner = p.owner()
    phi_res: list[QueryResult] = []
    claim_res: list[QueryResult] = []
    n_phi = n_claims = checked = resumed = 0
    cells, us = pairs // U, pairs % U
    for lv in sorted(int(v) for v in np.unique(p.level[cells])):
        sel = np.flatnonzero(p.level[cells] == lv)
        sys_l = level_system(system, p, lv)
        ids_l = sys_l.grid.flat(p.index[cells[sel]])
        order = np.unique(ids_l)
        got = cache.get(p, lv, order)
        pos = np.searchsorted(order, ids_l)
        P_lo, P_hi = got["phi_lo"][pos, us[sel]], got["phi_hi"][pos, us[sel]]
        tasks, trivial = phi_face_tasks(sys_l, ids_l, us[sel], P_lo, P_hi, timeout,
                                        split_depth)
        ctasks: list[VerifyTask] = []
        for j, pair in enumerate(pairs[sel]):
            fo, c1 = _fo_claims(system, p, owner, int(pair), U, a.f_over.members(int(pair)),
                                bool(a.f_over.sink[pair]), P_lo[j], P_hi[j])
            fu, c2 = _fu_claims(system, p, np.asarray(a.f_under.members(int(pair))),
                                P_lo[j], P_hi[j])
            checked += c1 + c2
            if fo is None:
                claim_res.append(QueryResult(      # (a partition id: not mapped back)
                    int(cells[sel][j]), int(us[sel][j]), 0, "lo", 0.0, Status.UNKNOWN, 0.0, 0,
                    reason="no box around Φ ⊕ D lies inside Fo's cells: its claim is not "
                           "derived"))
                fo = []
            faces: list = [(d, side, b, None) for d, side, b in fo + fu]   # exact bounds
            if faces:
                n_claims += len(faces)
                ctasks.append((int(ids_l[j]), int(us[sel][j]), faces, timeout, split_depth))
        before = from_checkpoint(runner)
        results = runner(sys_l, list(tasks) + ctasks, progress)
        resumed += from_checkpoint(runner) - before
        if len(results) != len(tasks) + len(ctasks):
            raise InternalError(f"check: {len(results)} proof results for "
                                f"{len(tasks) + len(ctasks)} tasks")
        to_cell = dict(zip(ids_l.tolist(), cells[sel].tolist()))
        n_phi += sum(len(t[2]) for t in tasks)

        def back(rs: list[QueryResult]) -> list[QueryResult]:
            for r in rs:
                r.cell = int(to_cell[int(r.cell)])
            return rs
        phi_res += back([r for rs in results[:len(tasks)] for r in rs] + trivial)
        claim_res += back([r for rs in results[len(tasks):] for r in rs])
    stats["z3"] = {"queries": n_phi + n_claims, "phi_queries": n_phi,
                   "claims_checked": checked, "direct_claims": n_claims,
                   "from_checkpoint": resumed}
    return boxes_verdict(phi_res, claim_res, stats, t0, len(pairs),
                         lambda c, u, why: _failure(system, p, c, u, None, why))


def check_refined(system: System, partition: Partition, w_under: np.ndarray,
                  allowed: np.ndarray, rank: np.ndarray | None = None, *, z3: bool = True,
                  timeout: float = DEFAULT_TIMEOUT, runner: Runner | None = None,
                  progress=None, face_decider=None, allow_empty: bool = False,
                  value: ValueClaim | None = None) -> CheckReport:
    """Check a certificate over the cells of ``partition`` against ``system`` (the module
    docstring; the arguments as :func:`.check.check`'s, ``value`` step two's V over the
    partition's cells)."""
    if not isinstance(system, System) or system.grid != partition.base:
        raise SpecError("spec", "the partition's base grid is not the spec's grid",
                        "check the run with the spec (and --eta) it was made for")
    t_abs = time.perf_counter()
    cache = LevelCache(system, face_decider=face_decider)
    a = (partition_abstraction(system, partition, cache, lists=True) if value is None
         else partition_imdp(system, partition, cache))     # with step two's bounds
    stats: dict[str, Any] = {"abstraction_seconds": round(time.perf_counter() - t_abs, 3),
                             "partition": {str(k): v for k, v in partition.counts().items()}}
    N, U = a.n_cells, a.n_inputs
    w, A = certificate_shapes(w_under, allowed, N, U, "the partition",
                              "check it against its own run")
    verdicts, ev, ranks_kind = condition_verdicts(
        a, w, A, rank, False, stats,
        lambda c, u, sx, why: _failure(system, partition, c, u, sx, why))
    pairs = np.flatnonzero(ev.allowed.reshape(-1)).astype(np.int64)
    if value is not None:
        verdicts += value_rows(a, None, value, lambda x, q, u, why: _failure(
            system, partition, x, u, None, why))
        pairs = np.union1d(pairs, value_pairs(a, value))
    if z3:
        verdicts.append(prove_partition_boxes(system, partition, a, cache, pairs, timeout,
                                              runner or inline_runner, progress, stats))
    else:
        verdicts.append(Verdict("boxes", SKIPPED, "z3 part not run (--no-z3)"))
    verdicts += empty_claim(ev.w, allow_empty)
    return CheckReport(system.name, int(ev.w.sum()), int(ev.allowed.sum()), verdicts,
                       ranks_kind, stats)


__all__ = ["check_refined", "partition_cell_info", "prove_partition_boxes"]
