"""The automata room of the model floor (SPEC §11): ω-regular specifications as deterministic
parity automata.

* :mod:`.parity` — :class:`ParityAutomaton`, the one form every backend reads: deterministic,
  complete, state-based, max-even;

Imports only the model floor and :mod:`satsynth.errors`.
"""
from .parity import MAX_APS, ParityAutomaton, valuation_names

__all__ = ["MAX_APS", "ParityAutomaton", "valuation_names"]
