"""verify-reach: prove, with z3, that every box Φ(x̂, u) of the abstraction contains the image of
its closed cell (SPEC §3, §8; docs/z3-verification.md).

For each selected (cell, input) pair (:mod:`.sampling`) and each output dimension and side, one
face query (:func:`~.prove.check_face`), run inline or in a pool (:mod:`.pool`). The
:class:`Report` counts proved / refuted / unknown and names every failure. The *mutation check*
(:func:`mutate`) shrinks one face into f's sampled range, so that every query must come out
refuted with a counterexample: the check that the proofs can fail.
"""
from __future__ import annotations

import math
import statistics
import sys
import time
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Sequence, TextIO

import numpy as np

from ..errors import InternalError, SpecError
from ..model.system import System
from .pool import ProofWorker, Progress, resolve_jobs, run_tasks
from .prove import DEFAULT_TIMEOUT, MAX_SPLIT_DEPTH, SIDES, QueryResult, Status, check_face
from .sampling import PhiFn, phi_for, samples_for, select_pairs

#: a mutated face moves this share of Φ's width past the sampled extreme of f ...
MUTATION_STEP = 1e-9
#: ... measured on a width of at least this (a degenerate Φ still gets a visible step) ...
MUTATION_MIN_WIDTH = 1e-6
#: ... and at least this far: well above the rounding of f's float samples, well below any gap
#: between the sampled and the true extreme, so the mutated face is wrong
MUTATION_MIN_STEP = 1e-12

#: verify-reach's task for one pair: ``(cell, input, [(dim, side, bound, hint)], timeout,
#: split depth)``
VerifyTask = tuple[int, int, list[tuple[int, str, float, float]], float, int]


def mutate(P_lo: np.ndarray, P_hi: np.ndarray, S_lo: np.ndarray, S_hi: np.ndarray, dim: int,
           side: str) -> tuple[np.ndarray, np.ndarray]:
    """Φ (copies) shrunk on face ``(dim, side)`` so that it is *wrong*: the face moved just
    inside the sampled range of f — past a point where f is known to be — by
    :data:`MUTATION_STEP` of the box width (at least :data:`MUTATION_MIN_STEP`)."""
    if side not in SIDES:
        raise SpecError("--mutate", f"unknown side {side!r}", "use lo or hi")
    P_lo, P_hi = P_lo.copy(), P_hi.copy()
    width = np.maximum(P_hi[:, dim] - P_lo[:, dim], MUTATION_MIN_WIDTH)
    eps = np.maximum(MUTATION_STEP * width, MUTATION_MIN_STEP)
    if side == "hi":
        P_hi[:, dim] = np.minimum(P_hi[:, dim], S_hi[:, dim] - eps)
    else:
        P_lo[:, dim] = np.maximum(P_lo[:, dim], S_lo[:, dim] + eps)
    return P_lo, P_hi


@dataclass
class Report:
    """The outcome of :func:`verify`: every query's :class:`~.prove.QueryResult`, sorted by
    (cell, input, dim, side), and how they were run."""

    name: str
    boxes: int
    total_boxes: int
    results: list[QueryResult]
    seconds: float
    jobs: int
    mutation: str | None = None

    def count(self, status: str) -> int:
        """How many queries have this status."""
        return sum(1 for r in self.results if r.status == status)

    @property
    def proved(self) -> int:
        """Proved queries, the trivial ones (infinite bounds) included."""
        return self.count(Status.PROVED) + self.count(Status.TRIVIAL)

    @property
    def refuted(self) -> int:
        """Refuted queries (each with a counterexample)."""
        return self.count(Status.REFUTED)

    @property
    def unknown(self) -> int:
        """Undecided queries: failures (SPEC §8)."""
        return self.count(Status.UNKNOWN)

    @property
    def all_proved(self) -> bool:
        """There were queries and each one passed."""
        return bool(self.results) and all(r.ok for r in self.results)

    @property
    def all_refuted(self) -> bool:
        """There were queries and each one was refuted (the mutation check passes)."""
        return bool(self.results) and all(r.status == Status.REFUTED for r in self.results)

    def query_times(self, cpu: bool = False) -> list[float]:
        """z3's wall (or CPU) seconds per non-trivial query."""
        return [r.cpu if cpu else r.seconds for r in self.results if r.status != Status.TRIVIAL]

    def format(self, names: Sequence[str], show: int = 10) -> str:
        """The report verify-reach prints: counts, z3 time per query, the first ``show``
        failures in full."""
        t = self.query_times()
        what = "all" if self.boxes == self.total_boxes else "a seeded sample"
        lines = [f"verify-reach {self.name}: {self.boxes} of {self.total_boxes} boxes "
                 f"(cell x input; {what}), {len(self.results)} queries"
                 + (f"; MUTATION CHECK: face {self.mutation} shrunk into f's range"
                    if self.mutation else "")]
        lines.append(f"proved {self.proved}, refuted {self.refuted}, unknown {self.unknown}"
                     + (f" (of the proved, {self.count(Status.TRIVIAL)} infinite bounds)"
                        if self.count(Status.TRIVIAL) else "")
                     + f" — {self.seconds:.1f} s wall on {self.jobs} process(es)")
        if t:
            c = self.query_times(cpu=True)
            lines.append(f"z3 time per query: mean {1000 * statistics.fmean(t):.2f} ms, median "
                         f"{1000 * statistics.median(t):.2f} ms, max {1000 * max(t):.1f} ms "
                         f"(CPU: mean {1000 * statistics.fmean(c):.2f} ms, median "
                         f"{1000 * statistics.median(c):.2f} ms, max {1000 * max(c):.1f} ms)")
        bad = [r for r in self.results if not r.ok]
        for r in bad[:show]:
            lines.append("  " + describe(r, names))
        if len(bad) > show:
            lines.append(f"  ... and {len(bad) - show} more")
        return "\n".join(lines)


def describe(r: QueryResult, names: Sequence[str], grid: Any = None, inputs: Any = None) -> str:
    """One line for a failed query: cell, input, face and bound (float and exact rational), and
    z3's counterexample with f there (a refutation) or the reason (unknown). ``grid`` and
    ``inputs`` are accepted and unused."""
    face = f"{'upper' if r.side == 'hi' else 'lower'} bound of {names[r.dim]}"
    op = "<=" if r.side == "hi" else ">="
    head = (f"{r.status.upper()}: cell {r.cell}, input {r.input}, {face}: "
            f"{names[r.dim]}+ {op} {r.bound!r} (= {Fraction(r.bound)})")
    if r.status == Status.REFUTED:
        if r.point is None:
            raise InternalError(f"a refutation of cell {r.cell}, input {r.input} has no point")
        pt = ", ".join(f"{x} = {p} (~{float(Fraction(p)):.17g})" for x, p in zip(names, r.point))
        return head + f"; z3 counterexample {pt}; f_{r.dim + 1} there = {r.value} (mpmath)"
    return head + f"; {r.reason} after {r.attempts} attempt(s), {r.seconds:.3f} s"


def prove_faces(worker: ProofWorker, task: VerifyTask) -> list[QueryResult]:
    """Task function (:mod:`.pool`): prove the faces of one (cell, input) box."""
    cell, k, faces, timeout, depth = task
    lo, hi = worker.cell_box(cell)
    out = []
    for dim, side, bound, hint in faces:
        r = check_face(worker.exprs[k][dim], worker.names, lo, hi, side, bound, timeout, hint,
                       split_depth=depth)
        out.append(QueryResult(cell, k, dim, side, bound, r["status"], r["seconds"],
                               r["attempts"], r.get("point"), r.get("value"),
                               r.get("reason", ""), r["cpu"]))
    return out


def verify(system: System, *, sample: int | None = None, seed: int = 0,
           cells: Sequence[int] | np.ndarray | None = None, timeout: float = DEFAULT_TIMEOUT,
           jobs: int | None = 0, progress: Progress | None = None,
           mutation: tuple[int, str] | None = None, methods: Sequence[str] | None = None,
           phi_fn: PhiFn | None = None, split_depth: int = MAX_SPLIT_DEPTH,
           runner: Any = None) -> Report:
    """``satsynth verify-reach``: prove Φ — the abstraction's (``methods``), ``phi_fn``'s, or,
    with ``mutation=(dim, side)``, a mutated one (:func:`mutate`, only that face queried) — for
    the selected boxes (:func:`~.sampling.select_pairs`), in ``jobs`` processes, or through
    ``runner(system, tasks, progress)`` (Dask and checkpoints, :mod:`.runners`)."""
    check_options(timeout, sample, jobs)
    t0 = time.perf_counter()
    pairs = select_pairs(system, sample, seed, cells)
    total = int(system.valid_mask().sum()) * len(system.inputs)
    P_lo, P_hi = phi_for(system, pairs, methods, phi_fn)
    S_lo, S_hi = samples_for(system, pairs, seed=seed)
    if mutation is not None:
        P_lo, P_hi = mutate(P_lo, P_hi, S_lo, S_hi, *mutation)
    tasks: list[VerifyTask] = []
    trivial = []
    n = system.dim
    for j, (cell, k) in enumerate(pairs):
        faces = []
        for d in range(n):
            for side in SIDES:
                if mutation is not None and (d, side) != tuple(mutation):
                    continue
                b = P_hi[j, d] if side == "hi" else P_lo[j, d]
                if not math.isfinite(b):
                    trivial.append(QueryResult(int(cell), int(k), d, side, float(b),
                                               Status.TRIVIAL, 0.0, 0, reason="infinite bound"))
                    continue
                hint = (b - S_hi[j, d]) if side == "hi" else (S_lo[j, d] - b)
                faces.append((d, side, float(b), float(hint)))
        if faces:
            tasks.append((int(cell), int(k), faces, timeout, split_depth))
    out = (runner(system, tasks, progress) if runner is not None else
           run_tasks(system, prove_faces, tasks, jobs, progress))
    results = sorted([r for rs in out for r in rs] + trivial,
                     key=lambda r: (r.cell, r.input, r.dim, r.side))
    return Report(system.name, len(pairs), total, results, time.perf_counter() - t0,
                  resolve_jobs(jobs) if len(tasks) > 1 else 1,
                  None if mutation is None else f"{system.state_names[mutation[0]]}:{mutation[1]}")


def check_options(timeout: Any, sample: Any, jobs: Any) -> None:
    """Raise :class:`~satsynth.errors.SpecError` unless ``timeout`` is a positive number of
    seconds, ``sample`` None or a positive count, and ``jobs`` None or a count ≥ 0."""
    if timeout is None or not (isinstance(timeout, (int, float)) and math.isfinite(timeout)
                               and timeout > 0):
        raise SpecError("--timeout", f"{timeout!r} is not a positive number of seconds",
                        "give e.g. --timeout 10")
    if sample is not None and (isinstance(sample, bool) or int(sample) != sample or sample < 1):
        raise SpecError("--sample", f"{sample!r} is not a positive number of boxes",
                        "give e.g. --sample 200, or --all")
    if jobs is not None and (int(jobs) != jobs or jobs < 0):
        raise SpecError("--jobs", f"{jobs!r} is not a number of processes",
                        "give a number >= 1, or 0 for all cores")


def verify_before_run(spec: System, timeout: float = DEFAULT_TIMEOUT, jobs: int | None = 0,
                      progress: Progress | None = None, out: TextIO | None = None) -> bool:
    """``satsynth run --verify-reach``: prove every box; print the report to ``out`` (default
    stdout); True iff all proved."""
    rep = verify(spec, timeout=timeout, jobs=jobs, progress=progress)
    print(rep.format(spec.state_names), file=out or sys.stdout)
    return rep.all_proved
