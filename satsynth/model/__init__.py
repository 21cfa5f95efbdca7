"""The model floor: what a system *is*, with no abstraction, backend or command line in sight.

* :mod:`.expr` — the one definition of the dynamics (an expression tree) and its float and
  mpmath interpretations; :mod:`.parse` — text and Python functions into expressions;
* :mod:`.interval` — vectorised interval arithmetic with exact directed rounding;
* :mod:`.grid` — the uniform grid: cell ids, exact grid lines, overlaps, the locator Q (SPEC §2);
* :mod:`.system` — a validated system ``s⁺ = f(s, u) + w`` (SPEC §1) and :func:`make_system`;
* :mod:`.spec` — the TOML format (docs/spec-format.md).

Imports only :mod:`satsynth.errors` from the rest of the package (tests/test_layers.py).
"""
from .grid import Grid
from .spec import FiniteSpec, from_dict, read
from .system import System, make_system

__all__ = ["Grid", "System", "make_system", "FiniteSpec", "read", "from_dict"]
