"""The set-algebra floor: sets of cells and the predecessor operators, one interface, many
backends (SPEC §4).

* :mod:`.protocol` — the :class:`SetAlgebra` interface every backend implements, the registry,
  and :class:`~.protocol.OperatorTimes` (per-operator timing of every backend);
* :mod:`.explicit` — numpy masks (``explicit``), with :mod:`.explicit_counts` (per-pair
  counters) and :mod:`.explicit_lfp` (one-pass μ-loops);
* :mod:`.encoding` — the Boolean encoding of cells and inputs the symbolic backends share;
* :mod:`.box_tables` — a box relation's per-pair tables over the (x, u) code space, shared by
  the SAT and BDD relation builders;
* :mod:`.aig` — the And-Inverter Graph that stores every formula of the SAT backends, and the
  one Tseitin encoder;
* :mod:`.sat` — sets as formulas, predecessors by incremental SAT (``sat``), with
  :mod:`.sat_circuits` (relation circuits), :mod:`.sat_solver` (solver contexts, the
  enumerate → lift → block loop) and :mod:`.sat_covers` (cube covers); :mod:`.sat_qe` — the
  same by z3 quantifier elimination (``sat-qe``);
* :mod:`.bdd` — CUDD BDDs through ``dd`` (``bdd``), with :mod:`.bdd_manager` and
  :mod:`.bdd_relations`.

Imports the abstraction and model floors. A backend registers itself with ``@register(name)``.
"""
from .protocol import (SetAlgebra, SetAlgebraBase, backend_names, make_backend, register,
                       unregister)

__all__ = ["SetAlgebra", "SetAlgebraBase", "backend_names", "make_backend", "register",
           "unregister"]
