"""The boxes of a certificate on the continuous system (SPEC §10, §3, §8; docs/checking.md,
"The boxes"): every Fo/Fu box of a used pair ``(x, u)``, u an allowed input of x ∈ W̲, is
re-derived from a z3-proved Φ, and any face the proved Φ does not imply is proved directly.

What the abstraction's boxes must claim, per dimension d of a used pair (``[a_j, b_j]`` the
closure of cell index j, D = [d_lo, d_hi] for Fo and D̲ for Fu):

* Fo box ``[lo, hi]`` (all successors with positive probability inside it): for every s in the
  closed cell, ``f_d(s) + d_lo ≥ a_lo`` and ``f_d(s) + d_hi ≤ b_hi`` — except a face on the
  border of the working box when the sink flag is set (φ takes the rest), and a periodic
  dimension the box spans whole;
* Fu box ``[lo, hi]`` (every point's noise box meets every cell of it with positive volume,
  SPEC §3 per point): ``f_d(s) + d̲_lo < b_lo`` and ``f_d(s) + d̲_hi > a_hi`` — except a
  periodic dimension the box spans whole when ``d̲_hi − d̲_lo > period − η_d``: the noise arc
  then leaves a gap shorter than a cell, so it meets every cell with positive length whatever
  f is (exact rationals, no query).

Each claim is first **derived** from Φ: once z3 has proved ``Φ_lo,d ≤ f_d ≤ Φ_hi,d`` on the
closed cell (:func:`~.prove.check_face`, the queries of verify-reach), the claim follows from an
exact rational comparison of ``Φ + d`` with the grid line (:func:`compare`, this module's own
few lines — the abstraction's box code is not used). Where it does not follow — the abstraction
decided the face exactly and dropped a layer or a sink flag that the float Φ, rounded outward,
would keep (SPEC §3 "Faces are decided exactly"), or Fu claims a cell the proved Φ does not
give — the claim itself is proved by z3 over the closed cell: ``f_d ≤ b_hi − d_hi``, or for a
strict Fu claim ``f_d ≤ b_lo − d̲_lo − δ`` (δ = :data:`STRICT_MARGIN`, sound: it only asks more).
On periodic dimensions the box is placed at the multiple of the period nearest the estimate;
any placement whose claims are proved is sound.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import BoxRelation
from ..model.grid import Grid
from ..model.system import System
from .prove import DEFAULT_TIMEOUT, MAX_SPLIT_DEPTH, SIDES, QueryResult, Status
from .reach import VerifyTask
from .sampling import samples_for

#: a strict claim ``f < B`` is proved as ``f ≤ B − δ`` with this δ (relative to max(1, |B|))
STRICT_MARGIN = Fraction(1, 2 ** 64)
#: a float comparison decides only when the two sides differ by more than this (relative)
FLOAT_MARGIN = 1e-9


def line(grid: Grid, d: int, k: int) -> Fraction:
    """The exact grid line ``lo_d + k·η_d`` (any integer k: unwrapped on periodic dimensions)."""
    return grid.lo[d] + Fraction(int(k)) * (grid.hi[d] - grid.lo[d]) / grid.n[d]


def compare(phi: np.ndarray, offset: Fraction, grid: Grid, d: int, k: np.ndarray) -> np.ndarray:
    """The sign of ``Φ + offset − line_d(k)`` per entry, exactly (int8; Φ a double, ±inf
    allowed): a float estimate where it is far from 0, exact rationals elsewhere."""
    phi = np.asarray(phi, dtype=float)
    k = np.asarray(k, dtype=np.int64)
    eta = (grid.hi[d] - grid.lo[d]) / grid.n[d]
    with np.errstate(invalid="ignore"):
        lhs = phi + float(offset)
        rhs = float(grid.lo[d]) + k * float(eta)
        diff = lhs - rhs
        scale = 1.0 + np.abs(lhs) + np.abs(rhs)
    out = np.sign(np.nan_to_num(diff)).astype(np.int8)
    out[np.isposinf(phi)] = 1
    out[np.isneginf(phi)] = -1
    near = np.isfinite(phi) & ~(np.abs(diff) > FLOAT_MARGIN * scale)
    for i in np.flatnonzero(near):
        v = Fraction(float(phi[i])) + offset - line(grid, d, int(k[i]))
        out[i] = (v > 0) - (v < 0)
    return out


@dataclass(frozen=True)
class Claim:
    """One face of a used box that the proved Φ does not imply: prove ``f_dim ≤ bound``
    (side "hi") or ``f_dim ≥ bound`` (side "lo") on the closed cell."""

    cell: int
    input: int
    rel: str          # "fo" or "fu"
    dim: int
    side: str
    bound: Fraction
    why: str


def _shift(grid: Grid, d: int, centre: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per pair the multiple m of the period that places the unwrapped box ``[lo, hi] + m·n``
    nearest the estimated centre (in cell-index units); 0 on a non-periodic dimension."""
    if not grid.periodic[d]:
        return np.zeros(len(lo), dtype=np.int64)
    n = grid.n[d]
    c = np.nan_to_num(centre, nan=0.0, posinf=0.0, neginf=0.0)
    return np.round((c - (lo + hi + 1) / 2) / n).astype(np.int64)


def derive_claims(system: System, a: Abstraction, pairs: np.ndarray) -> tuple[list[Claim], int]:
    """The claims of the used pairs' boxes (module docstring) that Φ does not imply, and the
    number of claims checked. ``pairs``: pair ids ``cell·U + u``."""
    grid = a.grid
    if grid is None or a.phi_lo is None or a.phi_hi is None:
        raise ValueError("derive_claims needs a grid abstraction with Φ")
    U, n = a.n_inputs, grid.dim
    cells, us = pairs // U, pairs % U
    P_lo, P_hi = a.phi_lo[cells, us], a.phi_hi[cells, us]
    out: list[Claim] = []
    checked = 0
    eta = grid.eta
    for rel, (d_lo, d_hi) in (("fo", system.noise), ("fu", system.noise_under)):
        r = a.relation(rel)
        if not isinstance(r, BoxRelation):
            raise ValueError("derive_claims needs index-box relations")
        b_lo = r.lo[pairs].astype(np.int64)
        b_hi = r.hi[pairs].astype(np.int64)
        sink = r.sink[pairs]
        nonempty = (b_hi >= b_lo).all(axis=1)
        for d in range(n):
            nd = grid.n[d]
            centre = ((P_lo[:, d] + P_hi[:, d]) / 2 + float(d_lo[d] + d_hi[d]) / 2
                      - float(grid.lo[d])) / float(eta[d])
            m = _shift(grid, d, centre, b_lo[:, d], b_hi[:, d]) * nd
            if rel == "fo":
                full = grid.periodic[d] & (b_hi[:, d] - b_lo[:, d] + 1 >= nd)
                need_lo = nonempty & ~full & ~(~np.bool_(grid.periodic[d]) & (b_lo[:, d] == 0)
                                               & sink)
                need_hi = nonempty & ~full & ~(~np.bool_(grid.periodic[d])
                                               & (b_hi[:, d] == nd - 1) & sink)
                # f + d_lo ≥ a_lo  ⟸  Φ_lo + d_lo ≥ line(lo);  f + d_hi ≤ b_hi  ⟸  Φ_hi + d_hi ≤ …
                k_lo, k_hi = b_lo[:, d] + m, b_hi[:, d] + 1 + m
                ok_lo = compare(P_lo[:, d], d_lo[d], grid, d, k_lo) >= 0
                ok_hi = compare(P_hi[:, d], d_hi[d], grid, d, k_hi) <= 0
                faces = (("lo", need_lo & ~ok_lo, k_lo, d_lo[d], 0),
                         ("hi", need_hi & ~ok_hi, k_hi, d_hi[d], 0))
                checked += int(need_lo.sum() + need_hi.sum())
            else:
                # A Fu box spanning a periodic dimension whole claims that every point's noise
                # arc meets every cell of the circle with positive length: true for every f
                # when the arc is longer than the period less one cell (the gap it leaves is
                # shorter than a cell), exactly; otherwise the unwrapped claims below.
                period = grid.hi[d] - grid.lo[d]
                wraps = bool(grid.periodic[d]) and d_hi[d] - d_lo[d] > period - eta[d]
                need = nonempty & ~(np.bool_(wraps) & (b_hi[:, d] - b_lo[:, d] + 1 >= nd))
                # f + d̲_lo < b_lo (line lo + 1)  ⟸  Φ_hi + d̲_lo < …;  f + d̲_hi > a_hi  ⟸  …
                k_a, k_b = b_lo[:, d] + 1 + m, b_hi[:, d] + m
                ok_a = compare(P_hi[:, d], d_lo[d], grid, d, k_a) < 0
                ok_b = compare(P_lo[:, d], d_hi[d], grid, d, k_b) > 0
                faces = (("hi", need & ~ok_a, k_a, d_lo[d], -1),
                         ("lo", need & ~ok_b, k_b, d_hi[d], 1))
                checked += 2 * int(need.sum())
            for side, bad, k, off, strict in faces:
                for i in np.flatnonzero(bad):
                    B = line(grid, d, int(k[i])) - off
                    if strict:
                        B += strict * STRICT_MARGIN * (abs(B) if abs(B) > 1 else 1)
                    why = (f"{rel.capitalize()} box {'lower' if side == 'lo' else 'upper'} "
                           f"face of x{d + 1} not implied by Φ")
                    out.append(Claim(int(cells[i]), int(us[i]), rel, d, side, B, why))
    return out, checked


def phi_tasks(system: System, a: Abstraction, pairs: np.ndarray, timeout: float = DEFAULT_TIMEOUT,
              split_depth: int = MAX_SPLIT_DEPTH, seed: int = 0
              ) -> tuple[list[VerifyTask], list[QueryResult]]:
    """verify-reach's face queries of the used pairs' Φ (tasks for
    :func:`~.reach.prove_faces`), and the trivially true faces (infinite bounds)."""
    U = a.n_inputs
    if a.phi_lo is None or a.phi_hi is None:
        raise ValueError("phi_tasks needs an abstraction with Φ")
    cells, us = pairs // U, pairs % U
    return phi_face_tasks(system, cells, us, a.phi_lo[cells, us], a.phi_hi[cells, us], timeout,
                          split_depth, seed)


def phi_face_tasks(system: System, cells: np.ndarray, us: np.ndarray, P_lo: np.ndarray,
                   P_hi: np.ndarray, timeout: float = DEFAULT_TIMEOUT,
                   split_depth: int = MAX_SPLIT_DEPTH, seed: int = 0
                   ) -> tuple[list[VerifyTask], list[QueryResult]]:
    """The face queries of Φ ``[P_lo, P_hi]`` (``(P, n)``) of the pairs ``(cells, us)`` of
    ``system.grid`` (a refined run's check gives each level's grid, :mod:`.check_partition`)."""
    n = system.dim
    S_lo, S_hi = samples_for(system, np.stack([cells, us], axis=1), seed=seed)
    tasks: list[VerifyTask] = []
    trivial: list[QueryResult] = []
    for j in range(len(cells)):
        faces = []
        for d in range(n):
            for side in SIDES:
                b = float(P_hi[j, d] if side == "hi" else P_lo[j, d])
                if not math.isfinite(b):
                    trivial.append(QueryResult(int(cells[j]), int(us[j]), d, side, b,
                                               Status.TRIVIAL, 0.0, 0, reason="infinite bound"))
                    continue
                hint = (b - S_hi[j, d]) if side == "hi" else (S_lo[j, d] - b)
                faces.append((d, side, b, float(hint)))
        if faces:
            tasks.append((int(cells[j]), int(us[j]), faces, timeout, split_depth))
    return tasks, trivial


def claim_tasks(claims: list[Claim], timeout: float = DEFAULT_TIMEOUT,
                split_depth: int = MAX_SPLIT_DEPTH) -> list[VerifyTask]:
    """The direct z3 queries of the claims, one task per (cell, input) (bounds exact)."""
    by_pair: dict[tuple[int, int], list] = {}
    for c in claims:
        by_pair.setdefault((c.cell, c.input), []).append((c.dim, c.side, c.bound, None))
    return [(cell, u, faces, timeout, split_depth)
            for (cell, u), faces in sorted(by_pair.items())]
