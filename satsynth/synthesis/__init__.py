"""The synthesis floor: the fixed points of SPEC §4 and the controller of SPEC §5 over any
backend, and one whole run.

* :mod:`.fixpoints` — every fixed point, written once against the set-algebra interface
  (μ-steps as data); the canonical controller replay;
* :mod:`.controller` — the refined controller ``C(s) = Ĉ(Q(s))`` and closed-loop simulation;
* :mod:`.pipeline` — one run: abstraction → W̄ → W̲ → controller → L̄, timed per phase;
* :mod:`.crosscheck` — every backend on one abstraction, compared cell by cell;
* :mod:`.value` — the second step (SPEC §9): interval-MDP value iteration, a lower bound on
  ``P(◇W̲)`` outside W̲ and its controller; :mod:`.reach_check` — that bound against the
  simulated closed loop.

Imports the algebra, abstraction and model floors; never the verification floor (a tightened Φ
comes in as a ``phi_override`` callable).
"""
from .controller import Controller, simulate
from .pipeline import RunResult, build_abstraction, run, step_two, synthesize
from .value import ProbabilityResult, reach_probability

__all__ = ["Controller", "simulate", "RunResult", "build_abstraction", "run", "synthesize",
           "step_two", "ProbabilityResult", "reach_probability"]
