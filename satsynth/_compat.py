"""Deprecated module paths of satsynth 0.1, kept for one release (issue 9).

0.1 was one flat package (``satsynth.pipeline``, ``satsynth.spec``, ``satsynth.io``, ...). Each
old path still imports, with a :class:`DeprecationWarning` naming its new home: the module it
gives is a stand-in whose names are those of the new module(s), so ``from satsynth.pipeline
import run`` keeps working. Nothing inside satsynth imports an old path (tests/test_layers.py).
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
import types
import warnings

#: old module → the new module(s) whose names it offers (later ones win on a clash)
ALIASES: dict[str, tuple[str, ...]] = {
    "satsynth.expr": ("satsynth.model.expr", "satsynth.model.parse"),
    "satsynth.interval": ("satsynth.model.interval",),
    "satsynth.grid": ("satsynth.model.grid",),
    "satsynth.system": ("satsynth.model.system",),
    "satsynth.spec": ("satsynth.model.spec", "satsynth.abstraction.finite"),
    "satsynth.relation": ("satsynth.abstraction.relation",),
    "satsynth.explicit": ("satsynth.algebra.explicit_counts", "satsynth.algebra.explicit_lfp",
                          "satsynth.algebra.explicit"),
    "satsynth.encoding": ("satsynth.algebra.encoding",),
    "satsynth.aig": ("satsynth.algebra.aig", "satsynth.formats.formula_files"),
    "satsynth.sat_backend": ("satsynth.algebra.box_tables", "satsynth.algebra.sat_circuits",
                             "satsynth.algebra.sat_solver", "satsynth.algebra.sat_covers",
                             "satsynth.algebra.sat", "satsynth.algebra.sat_qe"),
    "satsynth.bdd_backend": ("satsynth.algebra.bdd_manager", "satsynth.algebra.bdd_relations",
                             "satsynth.algebra.bdd"),
    "satsynth.fixpoints": ("satsynth.synthesis.fixpoints",),
    "satsynth.pipeline": ("satsynth.synthesis.pipeline",),
    "satsynth.controller": ("satsynth.synthesis.controller",),
    "satsynth.crosscheck": ("satsynth.synthesis.crosscheck",),
    "satsynth.io": ("satsynth.formats.runs",),
    "satsynth.abstraction_json": ("satsynth.formats.abstraction_json",),
    "satsynth.scots": ("satsynth.formats.scots",),
    "satsynth.formula_api": ("satsynth.formats.formulas",),
    "satsynth.z3check": ("satsynth.verify.enclosures", "satsynth.verify.z3ops",
                         "satsynth.verify.prove", "satsynth.verify.pool",
                         "satsynth.verify.sampling", "satsynth.verify.reach",
                         "satsynth.verify.tighten", "satsynth.verify.legacy"),
}


class _AliasFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old paths of :data:`ALIASES` and loads each as a stand-in module."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname in ALIASES:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return None          # the default module object

    def exec_module(self, module: types.ModuleType) -> None:
        targets = ALIASES[module.__name__]
        warnings.warn(f"{module.__name__} is deprecated: use {' and '.join(targets)} "
                      "(satsynth 0.2 is organised in floors; docs/architecture.md)",
                      DeprecationWarning, stacklevel=2)
        for name in targets:
            new = importlib.import_module(name)
            module.__dict__.update({k: v for k, v in vars(new).items()
                                    if not (k.startswith("__") and k.endswith("__"))})
        module.__doc__ = f"Deprecated alias of {', '.join(targets)}."


_FINDER = _AliasFinder()


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if _FINDER not in sys.meta_path:
        sys.meta_path.append(_FINDER)
