"""The abstraction floor: from a system to a finite abstraction (paper Sec. 5, Thm. 3; SPEC §3).

* :mod:`.phi` — Φ, the sound box around each cell's image (natural ∩ centred ∩ mixed-monotone);
* :mod:`.successors` — S1 and S2 and the index boxes of Fo and Fu with their sink flags;
* :mod:`.relation` — successor relations stored as index boxes or explicit lists;
* :mod:`.core` — :class:`Abstraction`, :func:`abstract`, and the one Fu ⊆ Fo check;
* :mod:`.finite` — finite abstractions given directly, and :func:`load` for either spec kind.

Imports only the model floor below it.
"""
from .core import Abstraction, abstract, check_fu_in_fo
from .finite import finite, from_spec, load
from .phi import METHODS, phi
from .relation import BoxRelation, ListRelation, Relation

__all__ = ["Abstraction", "abstract", "check_fu_in_fo", "finite", "from_spec", "load", "phi",
           "METHODS", "BoxRelation", "ListRelation", "Relation"]
