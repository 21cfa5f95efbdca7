"""Names of ``satsynth.z3check`` (satsynth 0.1) that the verification floor renamed: deprecated,
kept for one release, reachable only through the alias ``satsynth.z3check``
(:data:`satsynth._compat.ALIASES`). Nothing in satsynth imports this module.

* ``to_fraction`` is :func:`~.enclosures.binary_fraction` (the exact binary value of a double;
  the value a user *wrote* is :func:`satsynth.model.expr.decimal_fraction`);
* ``PROVED``, ``REFUTED``, ``UNKNOWN``, ``TRIVIAL`` are the members of :class:`~.prove.Status`.

``hull_phi``, the unsound sampling hull, left the library: it is ``benchmarks/_hull.py``.
"""
from .enclosures import binary_fraction as to_fraction
from .prove import Status

PROVED, REFUTED, UNKNOWN, TRIVIAL = Status.PROVED, Status.REFUTED, Status.UNKNOWN, Status.TRIVIAL

__all__ = ["to_fraction", "PROVED", "REFUTED", "UNKNOWN", "TRIVIAL"]
