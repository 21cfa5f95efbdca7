"""The synthesis floor: the fixed points of SPEC §4 and the controller of SPEC §5 over any
backend, and one whole run.

* :mod:`.fixpoints` — every fixed point, written once against the set-algebra interface
  (μ-steps as data); the canonical controller replay;
* :mod:`.controller` — the refined controller ``C(s) = Ĉ(Q(s))`` and closed-loop simulation;
* :mod:`.pipeline` — one run: abstraction → W̄ → W̲ → controller → L̄, timed per phase;
* :mod:`.crosscheck` — every backend on one abstraction, compared cell by cell.

Imports the algebra, abstraction and model floors; never the verification floor (a tightened Φ
comes in as a ``phi_override`` callable).
"""
from .controller import Controller, simulate
from .pipeline import RunResult, build_abstraction, run, synthesize

__all__ = ["Controller", "simulate", "RunResult", "build_abstraction", "run", "synthesize"]
