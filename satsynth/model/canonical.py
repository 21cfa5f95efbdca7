"""The canonical form and digest of a parsed system: what makes two specs "the same system"
(docs/file-formats.md, "The run directory"; issue 10).

A run directory records the digest of the system it was computed from, and every reader given
a spec refuses a run of another one — even on the same grid. The digest is of the **parsed**
system, not of the file's bytes: comments, key order, parameter names, ``x^2`` for ``x**2``,
``0.10`` for ``0.1`` do not change it; every number enters as the exact rational it denotes and
every component of f as the canonical text of its expression tree (parameters and inputs
substituted, constants folded: :func:`satsynth.model.expr.to_text`).

Two fields are left out on purpose: ``name`` (a label) and ``eta`` (a run records its grid
separately, and a reader takes η from the run). ``source`` (the raw document) is not part of the
system; ``omega`` (the ω-regular spec of SPEC §11) enters only when given, so a ``[target]``
spec keeps its digest. Every other field of :class:`~satsynth.model.system.System` is included **by
enumeration of the dataclass**, so a field added later (a noise density, say) is part of the
digest without anyone having to remember it; :data:`EXCLUDED` is the whole list of exceptions.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
from fractions import Fraction
from typing import Any

from ..errors import InternalError
from . import expr as E
from .automata.parity import ParityAutomaton
from .system import OmegaSpec, System

#: the version of the canonical form (part of the digest: a change of form changes it)
CANONICAL_VERSION = 1
#: the fields of System that are not part of its identity (see the module docstring)
EXCLUDED = frozenset({"name", "eta", "source"})


def _value(v: Any) -> Any:
    """One field's value in canonical JSON form: rationals as ``"p/q"``, expressions as text."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, Fraction):
        return f"{v.numerator}/{v.denominator}"
    if isinstance(v, int):
        return f"{v}/1"
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, E.Expr):
        return E.to_text(v)
    if isinstance(v, ParityAutomaton):   # as data (SPEC §11): names are display only
        return {"aps": list(v.aps), "init": v.init, "delta": v.delta.tolist(),
                "priority": v.priority.tolist()}
    if isinstance(v, OmegaSpec):         # how the automaton was given is no part of it
        return {"automaton": _value(v.automaton), "labels": _value(list(v.labels))}
    if isinstance(v, (tuple, list)):
        return [_value(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _value(x) for k, x in sorted(v.items())}
    if dataclasses.is_dataclass(v) and not isinstance(v, type):   # e.g. the noise density
        return {"type": type(v).__name__,
                **{f.name: _value(getattr(v, f.name)) for f in dataclasses.fields(v)}}
    raise InternalError(f"canonical form: no rule for a {type(v).__name__} field value")


def canonical(system: System) -> dict[str, Any]:
    """The system as a JSON-able dict of exactly the fields that define it."""
    out: dict[str, Any] = {"canonical_version": CANONICAL_VERSION, "dim": system.dim}
    for f in dataclasses.fields(system):
        if f.name not in EXCLUDED:
            if f.name == "omega" and system.omega is None:
                continue    # a Büchi spec (SPEC §4): its digest is what it always was
            out[f.name] = _value(getattr(system, f.name))
    if "density" in out:   # no [noise] density is the uniform one on D: the same system
        out["density"] = _value(system.noise_model)
    return out


def field_digests(system: System) -> dict[str, str]:
    """Per field of :func:`canonical`, a short sha256 of its value: what a reader compares to
    say *which* fields of two systems differ (the run directory's manifest keeps them)."""
    return {k: hashlib.sha256(json.dumps(v, sort_keys=True, separators=(",", ":")).encode())
            .hexdigest()[:16] for k, v in canonical(system).items()}


def digest(system: System) -> str:
    """``"sha256:<hex>"`` of :func:`canonical` serialised with sorted keys."""
    text = json.dumps(canonical(system), sort_keys=True, separators=(",", ":"))
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()
