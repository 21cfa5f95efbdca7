"""The set-algebra floor: sets of cells and the predecessor operators, one interface, many
backends (SPEC §4).

* :mod:`.protocol` — the :class:`SetAlgebra` interface every backend implements, and the registry;
* :mod:`.explicit` — numpy masks, counters and a worklist (the fast path);
* :mod:`.encoding` — the Boolean encoding of cells and inputs the symbolic backends share;
* :mod:`.aig` — the And-Inverter Graph that stores every formula of the SAT backends;
* :mod:`.sat` — sets as formulas, predecessors by incremental SAT (``sat``) or z3 quantifier
  elimination (``sat-qe``);
* :mod:`.bdd` — CUDD BDDs through ``dd`` (``bdd``).

Imports the abstraction and model floors. A backend registers itself with ``@register(name)``.
"""
from .protocol import (SetAlgebra, SetAlgebraBase, backend_names, make_backend, register,
                       unregister)

__all__ = ["SetAlgebra", "SetAlgebraBase", "backend_names", "make_backend", "register",
           "unregister"]
