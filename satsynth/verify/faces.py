"""The z3 decider of face claims (SPEC §3 "Faces are decided exactly";
:mod:`satsynth.abstraction.faces`; docs/method.md §3).

The abstraction decides a face near a grid line by exact evaluation wherever the extreme of f
over the cell is at a known corner; every other claim — ``∀ s ∈ cl(x̂): f_d(s) ≤ b`` (or
``≥``, ``<``, ``>``) — it hands to a :data:`~satsynth.abstraction.faces.FaceDecider`. This one
asks z3 (:func:`~.prove.check_face` over the closed rational cell, with the encoding's side
conditions): unsat of the violation proves the claim, a genuine counterexample refutes it,
anything else (unknown, a resource limit) leaves it undecided — and the abstraction then keeps
the float rule's answer. Each query is bounded by a deterministic z3 resource limit
(:data:`DEFAULT_RLIMIT`), so that the same spec and η give the same abstraction on any machine
load; the wall-clock ``timeout`` is only a safety net.

The command line builds it (``satsynth run``; ``--no-face-z3`` leaves it out) and hands it to
:func:`satsynth.synthesis.pipeline.run`: the abstraction floor never imports this one.
"""
from __future__ import annotations

import time
from typing import Any, Sequence

from ..abstraction.faces import FaceClaim
from ..model.system import System
from .prove import Status, cell_rational_box, check_face

#: z3's resource count per attempt of one face query: a polynomial face of VdP takes about
#: 10^3 (a millisecond), a face of dubins with Taylor models of sin and cos below 10^5; z3
#: counts roughly 10^6 per CPU second, so this stops an attempt after about 2 s of CPU
DEFAULT_RLIMIT = 2_000_000
#: the wall-clock safety net per attempt: far above what DEFAULT_RLIMIT allows even on a loaded
#: machine, so that the deterministic limit, not the clock, ends a hard query
SAFETY_TIMEOUT = 120.0
#: bisections of the cell on spurious models (Taylor relaxations) before a face is undecided.
#: One: a face that a Taylor model cannot settle on the whole cell is, in practice, one that f
#: touches at an irrational point (e.g. ``0.1·sin(x2)`` reaching its maximum at π/2 exactly on
#: the line) — no bisection settles it, and each level doubles the queries (issue 10's fuzz
#: spec: 17 such faces took 32 s CPU at depth 2, fewer at depth 1; the budget below bounds it)
SPLIT_DEPTH = 1
#: z3 attempts one abstraction may spend on faces at most (deterministic, like the rlimit):
#: the claims beyond it stay undecided (the float rule's conservative answer, sound) and are
#: counted as ``skipped``; VdP asks at most 4 faces of z3 at any η measured, dubins none
DEFAULT_QUERY_BUDGET = 200


class Z3FaceDecider:
    """``decider(claims) -> [True | False | None]`` (proved, refuted, undecided) by z3, for the
    abstraction of ``system``; ``stats`` counts queries, proved, refuted, unknown and z3 CPU
    seconds over every call."""

    def __init__(self, system: System, rlimit: int = DEFAULT_RLIMIT,
                 timeout: float = SAFETY_TIMEOUT, query_budget: int = DEFAULT_QUERY_BUDGET):
        self.system, self.rlimit, self.timeout = system, rlimit, timeout
        self.query_budget = query_budget
        self.stats: dict[str, Any] = {"claims": 0, "queries": 0, "proved": 0, "refuted": 0,
                                      "unknown": 0, "skipped": 0, "z3_cpu_seconds": 0.0,
                                      "seconds": 0.0}

    def for_system(self, system: System) -> "Z3FaceDecider":
        """The decider of the same claims about another grid of the same dynamics (a level of
        a refined run, issue 21: a claim's cell is an id of *that* grid), sharing this one's
        counts and query budget."""
        other = Z3FaceDecider(system, self.rlimit, self.timeout, self.query_budget)
        other.stats = self.stats
        return other

    def __call__(self, claims: Sequence[FaceClaim]) -> list:
        system, grid = self.system, self.system.grid
        names = system.state_names
        out: list = []
        t0 = time.perf_counter()
        for c in claims:
            self.stats["claims"] += 1
            if self.stats["queries"] >= self.query_budget:
                self.stats["skipped"] += 1
                out.append(None)
                continue
            lo, hi = cell_rational_box(grid, c.cell)
            r = check_face(system.dynamics[c.input][c.dim], names, lo, hi, c.side, c.bound,
                           self.timeout, hint=0.0, split_depth=SPLIT_DEPTH, retries=1,
                           strict=c.strict, rlimit=self.rlimit)
            self.stats["queries"] += r["attempts"]
            self.stats["z3_cpu_seconds"] += r["cpu"]
            if r["status"] == Status.PROVED:
                self.stats["proved"] += 1
                out.append(True)
            elif r["status"] == Status.REFUTED:
                self.stats["refuted"] += 1
                out.append(False)
            else:
                self.stats["unknown"] += 1
                out.append(None)
        self.stats["seconds"] += time.perf_counter() - t0
        return out


def z3_face_decider(system: System, *, rlimit: int = DEFAULT_RLIMIT,
                    timeout: float = SAFETY_TIMEOUT,
                    query_budget: int = DEFAULT_QUERY_BUDGET) -> Z3FaceDecider:
    """The z3 :data:`~satsynth.abstraction.faces.FaceDecider` of ``system`` (the module
    docstring): pass it as ``face_decider`` to :func:`satsynth.abstraction.abstract` or
    :func:`satsynth.synthesis.pipeline.run`."""
    return Z3FaceDecider(system, rlimit, timeout, query_budget)
