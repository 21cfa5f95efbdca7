"""The automata room of the model floor (SPEC §11): ω-regular specifications as deterministic
parity automata.

* :mod:`.parity` — :class:`ParityAutomaton`, the one form every backend reads: deterministic,
  complete, state-based, max-even; and its HOA writer;
* :mod:`.hoa` — HOA v1 files in (any parity-like acceptance, converted) and out
  (:mod:`.hoa_syntax` reads the syntax);
* :mod:`.ltl` — the built-in LTL fragment, translated by our own construction
  (:mod:`.ltl_parse` reads the formula).

Imports only the model floor and :mod:`satsynth.errors`.
"""
from .hoa import check_aps, read_hoa, read_hoa_file, write_hoa
from .ltl import translate
from .parity import MAX_APS, ParityAutomaton, valuation_names

__all__ = ["MAX_APS", "ParityAutomaton", "check_aps", "read_hoa", "read_hoa_file",
           "translate", "valuation_names", "write_hoa"]
