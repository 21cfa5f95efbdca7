"""Certified tightening of Φ: each face shrunk by bisection, every shrunk bound an unsat proof
(docs/z3-verification.md, "Tightening"; ``satsynth run --tighten``).

Between the interval bound (``good``: sound) and the sampled extreme of f (``bad``: an
estimate, :mod:`.sampling`) the probe is the float midpoint; z3 proves the face there
(:func:`~.prove.check_face`) → ``good = m``, anything else → ``bad = m``. After ``steps``
probes the face is ``good``: the interval bound or a bound with a proof — never a bound
without one. Probes are floats, so the proved rational is exactly the float the abstraction
uses. :func:`tightened_phi` packs this as the abstraction's ``phi_override``.
"""
from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from ..abstraction.core import pair_successors
from ..abstraction.phi import METHODS, phi
from ..errors import SpecError
from ..model.system import System
from .pool import ProofWorker, Progress, run_tasks
from .prove import DEFAULT_TIMEOUT, SIDES, Status, check_face
from .reach import check_options
from .sampling import sample_range

#: bisection probes per face unless the caller says otherwise (``tighten.steps``)
DEFAULT_STEPS = 8
#: a face at most this many ulps (of the bound) from the sampled extreme has nothing to gain:
#: the samples are themselves rounded by a few ulps, and no float probe fits in between
NOTHING_TO_GAIN_ULPS = 4
#: the keys of :attr:`TightenedPhi.stats` summed over the override's calls
_SUMMED = ("pairs", "faces", "queries", "proofs", "z3_seconds", "seconds")

#: tightening's task for one pair: ``(cell, input, [(dim, side, bound, sampled)], timeout,
#: steps)``
TightenTask = tuple[int, int, list[tuple[int, str, float, float]], float, int]
#: its answer: ``(cell, input, [(dim, side, accepted bound)], queries, z3 seconds, proofs)``
TightenAnswer = tuple[int, int, list[tuple[int, str, float]], int, float, int]


def bisect_faces(worker: ProofWorker, task: TightenTask) -> TightenAnswer:
    """Task function (:mod:`.pool`): bisect the faces of one (cell, input) box, each
    ``steps`` times, accepting a probe only after an unsat proof."""
    cell, k, faces, timeout, steps = task
    lo, hi = worker.cell_box(cell)
    out, queries, secs, proofs = [], 0, 0.0, 0
    for dim, side, bound, sampled in faces:
        good, bad = bound, sampled          # good: proved (or the interval bound); bad: not
        for _ in range(steps):
            m = bad + (good - bad) / 2
            if not (min(good, bad) < m < max(good, bad)) or not math.isfinite(m):
                break
            r = check_face(worker.exprs[k][dim], worker.names, lo, hi, side, m, timeout,
                           hint=abs(m - bad), split_depth=0, retries=0)
            queries += r["attempts"]
            secs += r["seconds"]
            if r["status"] == Status.PROVED:   # only an unsat proof moves the accepted bound
                good = m
                proofs += 1
            else:
                bad = m
        out.append((dim, side, good))
    return cell, k, out, queries, secs, proofs


def tighten_pairs(system: System, pairs: np.ndarray, P_lo: np.ndarray, P_hi: np.ndarray,
                  S_lo: np.ndarray, S_hi: np.ndarray, *, steps: int = DEFAULT_STEPS,
                  timeout: float = DEFAULT_TIMEOUT, jobs: int | None = 0,
                  progress: Progress | None = None
                  ) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Certified tighter Φ for the given (cell, input) pairs: each face bisected ``steps``
    times between the interval bound ``P`` and the sampled value ``S`` (the module docstring).
    Returns ``(T_lo, T_hi, stats)``; stats: pairs, faces, queries, proofs, z3_seconds,
    seconds."""
    T_lo, T_hi = P_lo.copy(), P_hi.copy()
    n = system.dim
    tasks: list[TightenTask] = []
    for j, (cell, k) in enumerate(pairs):
        faces = []
        for d in range(n):
            for side in SIDES:
                b = P_hi[j, d] if side == "hi" else P_lo[j, d]
                sv = S_hi[j, d] if side == "hi" else S_lo[j, d]
                if not (math.isfinite(b) and math.isfinite(sv)):
                    continue
                gap = (b - sv) if side == "hi" else (sv - b)
                if gap <= NOTHING_TO_GAIN_ULPS * np.spacing(abs(b)):
                    continue
                faces.append((d, side, float(b), float(sv)))
        if faces:
            tasks.append((int(cell), int(k), faces, timeout, steps))
    t0 = time.perf_counter()
    out = run_tasks(system, bisect_faces, tasks, jobs, progress)
    index = {(int(c), int(k)): j for j, (c, k) in enumerate(pairs)}
    queries = proofs = 0
    secs = 0.0
    for cell, k, bounds, q, s, p in out:
        j = index[(cell, k)]
        queries += q
        secs += s
        proofs += p
        for d, side, b in bounds:
            if side == "hi":
                T_hi[j, d] = b
            else:
                T_lo[j, d] = b
    stats = {"pairs": len(pairs), "faces": sum(len(t[2]) for t in tasks), "queries": queries,
             "proofs": proofs, "z3_seconds": secs, "seconds": time.perf_counter() - t0}
    return T_lo, T_hi, stats


def could_change(system: System, k: int, ids: np.ndarray, p_lo: np.ndarray, p_hi: np.ndarray,
                 s_lo: np.ndarray, s_hi: np.ndarray) -> np.ndarray:
    """Rows (cells ``ids`` under input k) where the successors (SPEC §3: Fo, Fu boxes and sink
    flags) of the sampled hull ``[s_lo, s_hi]`` differ from those of Φ — both computed by the
    abstraction's one rule, faces decided exactly (:func:`~satsynth.abstraction.core.
    pair_successors`).

    A certified tighter box lies between the two (f(cell) ⊇ the samples, up to their float
    error) and successor boxes are monotone in Φ, so on the other rows tightening cannot change
    Fo or Fu. Only a selection heuristic: it never affects soundness.
    """
    a = pair_successors(system, k, ids, p_lo, p_hi)
    b = pair_successors(system, k, ids, np.minimum(s_lo, p_hi), np.maximum(s_hi, p_lo))
    out = np.zeros(len(p_lo), dtype=bool)
    for x, y in zip(a, b):
        x, y = np.asarray(x), np.asarray(y)
        out |= (x != y).any(axis=1) if x.ndim > 1 else (x != y)
    return out


class TightenedPhi:
    """The ``phi_override`` of :func:`satsynth.abstraction.abstract` built by
    :func:`tightened_phi`: called as ``(k, ids, lo, hi) -> (Φ_lo, Φ_hi)``, it returns the
    interval Φ with the selected pairs tightened (:func:`tighten_pairs`).

    ``stats`` — cells, selection, and summed over the calls pairs, faces, queries, proofs,
    z3_seconds, seconds; ``chosen`` — the cell mask of the selection (before ``useful``
    filtering).
    """

    def __init__(self, system: System, chosen: np.ndarray, explicit: bool, where: str,
                 seed: int, steps: int, timeout: float, jobs: int | None,
                 methods: Sequence[str], progress: Progress | None, selection: str):
        self.system, self.chosen, self.explicit, self.where = system, chosen, explicit, where
        self.seed, self.steps, self.timeout, self.jobs = seed, steps, timeout, jobs
        self.methods, self.progress = methods, progress
        self.stats: dict[str, Any] = {"pairs": 0, "faces": 0, "queries": 0, "proofs": 0,
                                      "z3_seconds": 0.0, "seconds": 0.0,
                                      "cells": int(chosen.sum()), "selection": selection}

    def __call__(self, k: int, ids: np.ndarray, lo: np.ndarray, hi: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        system = self.system
        p_lo, p_hi = phi(system, k, lo, hi, self.methods)
        sel = np.flatnonzero(self.chosen[ids])
        if len(sel) == 0:
            return p_lo, p_hi
        s_lo, s_hi = sample_range(system, k, ids[sel], seed=self.seed)
        if not self.explicit and self.where == "useful":
            keep = could_change(system, k, ids[sel], p_lo[sel], p_hi[sel], s_lo, s_hi)
            sel, s_lo, s_hi = sel[keep], s_lo[keep], s_hi[keep]
            if len(sel) == 0:
                return p_lo, p_hi
        pairs = np.stack([ids[sel], np.full(len(sel), k)], axis=1)
        t_lo, t_hi, st = tighten_pairs(system, pairs, p_lo[sel], p_hi[sel], s_lo, s_hi,
                                       steps=self.steps, timeout=self.timeout, jobs=self.jobs,
                                       progress=self.progress)
        for key in _SUMMED:
            self.stats[key] += st[key]
        p_lo, p_hi = p_lo.copy(), p_hi.copy()
        p_lo[sel], p_hi[sel] = t_lo, t_hi
        return p_lo, p_hi


def tightened_phi(system: System, *, sample: int | None = None,
                  cells: Sequence[int] | np.ndarray | None = None, where: str = "useful",
                  seed: int = 0, steps: int = DEFAULT_STEPS, timeout: float = DEFAULT_TIMEOUT,
                  jobs: int | None = 0, methods: Sequence[str] | None = None,
                  progress: Progress | None = None) -> TightenedPhi:
    """The ``phi_override`` of :func:`satsynth.abstraction.abstract` with z3-tightened boxes
    (``satsynth run --tighten``): a :class:`TightenedPhi`.

    Φ is the interval enclosure (``methods``, default all; SPEC §3); on the selected (cell,
    input) pairs each face is shrunk by certified bisection (:func:`tighten_pairs`). Selection:
    ``cells`` (ids) or a seeded ``sample`` of cells, each with every input; otherwise
    ``where="all"`` — every valid cell — or ``where="useful"`` (default) — the pairs where
    tightening can change the successors (:func:`could_change`, judged against sampled f
    values).
    """
    check_options(timeout, sample, jobs)
    if where not in ("useful", "all"):
        raise SpecError("tighten.where", f"unknown selection {where!r}", "use useful or all")
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise SpecError("tighten.steps", f"{steps!r} is not a positive number of steps",
                        "give e.g. 8")
    valid = system.valid_mask()
    explicit = cells is not None or sample is not None
    if cells is not None:
        chosen = np.zeros(len(valid), dtype=bool)
        chosen[np.asarray(cells, dtype=np.int64)] = True
        chosen &= valid
    elif sample is not None:
        ids = np.flatnonzero(valid)
        rng = np.random.default_rng(seed)
        chosen = np.zeros(len(valid), dtype=bool)
        chosen[rng.choice(ids, size=min(sample, len(ids)), replace=False)] = True
    else:
        chosen = valid.copy()
    selection = "cells" if cells is not None else "sample" if sample is not None else where
    return TightenedPhi(system, chosen, explicit, where, seed, steps, timeout, jobs,
                        methods or METHODS, progress, selection)
