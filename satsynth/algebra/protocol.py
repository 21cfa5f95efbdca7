"""The set-algebra interface every backend implements (SPEC §4), and a registry of backends.

A backend represents sets of cells of one :class:`~satsynth.abstraction.core.Abstraction` (φ is
never in a set) in its own way — numpy masks, Boolean formulas, BDDs — and implements the Boolean
operations and the four predecessor operators. The fixed points in :mod:`satsynth.synthesis.fixpoints`
are written once against this interface.

Predecessor operators take ``rel`` in ``{"fo", "fu"}`` (``pre`` also ``"fo-fu"``, the
successors in Fo but not in Fu), an optional input index ``u`` (``None``: there exists an input)
and an optional ``within`` set: the caller needs only ``result ∩ within``, and a backend may
use it to skip work (a μ-loop passes the cells not yet in Z). Backends are free to keep state
between calls (incremental counters, live solvers) as long as every answer is exact.

Optional: ``lfp(step) -> (Z, n) | None`` computes a whole μ-loop given as a
:class:`~satsynth.synthesis.fixpoints.Step` — the least fixed point and the number of evaluations of the
step that Kleene iteration takes — or declines with None (see :func:`satsynth.synthesis.fixpoints.mu`).
"""
from __future__ import annotations

import importlib
import time
from typing import TYPE_CHECKING, Any, Callable, Protocol, runtime_checkable

import numpy as np

from ..errors import SpecError
from .partition_encoding import on_partition


@runtime_checkable
class SetAlgebra(Protocol):
    """The interface of a set-algebra backend (SPEC §4; module docstring): sets of cells of one
    abstraction, the Boolean operations and the four predecessor operators."""

    name: str

    def empty(self) -> Any: ...
    def full(self) -> Any: ...
    def from_mask(self, mask: np.ndarray) -> Any: ...
    def to_mask(self, s: Any) -> np.ndarray: ...
    def union(self, a: Any, b: Any) -> Any: ...
    def intersection(self, a: Any, b: Any) -> Any: ...
    def difference(self, a: Any, b: Any) -> Any: ...
    def equal(self, a: Any, b: Any) -> bool: ...
    def count(self, a: Any) -> int: ...
    def is_empty(self, a: Any) -> bool: ...

    def cpre(self, rel: str, t: Any, u: int | None = None, within: Any = None) -> Any:
        """Cpre_F(T) = {x | ∃u. F(x,u) ⊆ T} (φ ∉ T, so a pair reaching φ never qualifies)."""

    def pre(self, rel: str, t: Any, u: int | None = None, within: Any = None) -> Any:
        """Pre_F(T) = {x | ∃u. F(x,u) ∩ T ≠ ∅}; ``rel="fo-fu"`` is Pre_{Fo∖Fu}."""

    def apre(self, t: Any, s: Any, u: int | None = None, within: Any = None) -> Any:
        """Apre(T,S) = {x | ∃u. Fo(x,u) ⊆ T ∧ Fu(x,u) ∩ S ≠ ∅}."""

    def upre(self, t: Any, s: Any, u: int | None = None, within: Any = None) -> Any:
        """Upre(T,S) = {x | ∃u. Fu(x,u) ⊆ T ∧ Fo(x,u) ∩ S ≠ ∅}."""

    def stats(self) -> dict: ...


class SetAlgebraBase:
    """Conveniences derived from the primitive operations."""

    n_inputs: int
    #: whether ``to_mask`` costs about a Boolean operation (explicit: a copy; sat: a
    #: simulation) — False where it walks a diagram (bdd), so callers keep sets instead
    cheap_masks = True

    if TYPE_CHECKING:        # the primitives every backend defines
        def empty(self) -> Any: ...
        def full(self) -> Any: ...
        def to_mask(self, s: Any) -> np.ndarray: ...
        def union(self, a: Any, b: Any) -> Any: ...
        def difference(self, a: Any, b: Any) -> Any: ...
        def count(self, a: Any) -> int: ...

    def complement(self, a):
        return self.difference(self.full(), a)

    def is_empty(self, a) -> bool:
        return self.count(a) == 0

    def subset(self, a, b) -> bool:
        return self.is_empty(self.difference(a, b))

    def members(self, a) -> np.ndarray:
        return np.flatnonzero(self.to_mask(a))

    def union_all(self, sets):
        out = self.empty()
        for s in sets:
            out = self.union(out, s)
        return out

    def stats(self) -> dict:
        return {}


class OperatorTimes:
    """Per-operator call counts and seconds of a backend — the one timing helper of every
    backend (reported in ``backend_stats``, SPEC §5).

    ``with times.timed("cpre_fo"): ...`` counts one call of the operator and adds its wall
    ``seconds`` and its ``cpu_seconds`` (``time.process_time``) when the block completes (an exception, or ``cancel()`` on the object the ``with``
    gives, records nothing). ``counters``, if given,
    reads backend counters (name → int) whose increments during the block are recorded per
    operator as well (the SAT backend's SAT calls and cubes)."""

    def __init__(self, counters: Callable[[], dict[str, int]] | None = None):
        self.records: dict[str, dict[str, Any]] = {}
        self.counters = counters

    def timed(self, op: str) -> "_Timed":
        """A context manager timing one call of ``op``."""
        return _Timed(self, op)

    def calls(self) -> dict[str, int]:
        """Operator → number of calls."""
        return {k: v["calls"] for k, v in self.records.items()}

    def rounded(self) -> dict[str, dict[str, Any]]:
        """The records with their seconds rounded to 0.1 ms (for a summary)."""
        return {k: dict(v, seconds=round(v["seconds"], 4), cpu_seconds=round(v["cpu_seconds"], 4))
                for k, v in self.records.items()}


class _Timed:
    __slots__ = ("times", "op", "t0", "p0", "c0", "cancelled")

    def __init__(self, times: OperatorTimes, op: str):
        self.times, self.op, self.cancelled = times, op, False

    def __enter__(self) -> "_Timed":
        self.t0 = time.perf_counter()
        self.p0 = time.process_time()
        counters = self.times.counters
        self.c0: dict[str, int] | None = counters() if counters is not None else None
        return self

    def cancel(self) -> None:
        """Record nothing for this call (the backend declined it)."""
        self.cancelled = True

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None or self.cancelled:
            return
        times = self.times
        rec = times.records.get(self.op)
        if rec is None:
            rec = {"calls": 0, "seconds": 0.0, "cpu_seconds": 0.0}
            if self.c0 is not None:
                rec.update((k, 0) for k in self.c0)
            times.records[self.op] = rec
        rec["calls"] += 1
        rec["seconds"] += time.perf_counter() - self.t0
        rec["cpu_seconds"] += time.process_time() - self.p0
        counters = times.counters
        if self.c0 is not None and counters is not None:
            for k, v in counters().items():
                rec[k] += v - self.c0[k]


_BACKENDS: dict[str, Callable] = {}
#: the factories of backends for a partition's abstraction (level boxes, issue 21)
_PARTITION_BACKENDS: dict[str, Callable] = {}


def register(name: str, partition: bool = False):
    """Decorator: ``@register("explicit")`` on a factory ``f(abstraction, **options)``; with
    ``partition``, the backend's factory for a partition's abstraction
    (:func:`~.partition_encoding.on_partition`), which :func:`make_backend` prefers there."""
    def deco(factory):
        (_PARTITION_BACKENDS if partition else _BACKENDS)[name] = factory
        return factory
    return deco


def unregister(name: str) -> None:
    """Remove a backend from the registry (for tests that register a deliberately broken one)."""
    _BACKENDS.pop(name, None)
    _PARTITION_BACKENDS.pop(name, None)


def backend_names() -> list[str]:
    """The registered backends' names, sorted."""
    _load_all()
    return sorted(_BACKENDS)


def make_backend(name: str, abstraction, **options) -> SetAlgebra:
    """A backend of the registry on ``abstraction`` (``--backend NAME``). A built-in one loads
    only its own modules (:data:`BUILTIN_MODULES`: importing bdd, sat and z3 to run the explicit
    backend cost ≈ 0.2 s CPU of every timed run); any other name loads them all first."""
    _load(BUILTIN_MODULES.get(name, BUILTIN_BACKENDS))
    if name not in _BACKENDS:
        raise SpecError("--backend", f"unknown backend {name!r}",
                        f"choose one of {sorted(_BACKENDS)}")
    if name in _PARTITION_BACKENDS and on_partition(abstraction):
        return _PARTITION_BACKENDS[name](abstraction, **options)
    return _BACKENDS[name](abstraction, **options)


#: per built-in backend name, the modules that register it (its uniform and partition
#: factories), loaded on first use of the registry (the one lazy import of the layering: this
#: module sits below its own backends)
BUILTIN_MODULES = {"explicit": ("satsynth.algebra.explicit",),
                   "sat": ("satsynth.algebra.sat", "satsynth.algebra.sat_partition"),
                   "sat-qe": ("satsynth.algebra.sat_qe",),
                   "bdd": ("satsynth.algebra.bdd", "satsynth.algebra.bdd_partition")}
#: every module of :data:`BUILTIN_MODULES`, once each
BUILTIN_BACKENDS = tuple(dict.fromkeys(m for ms in BUILTIN_MODULES.values() for m in ms))


def _load(modules) -> None:
    for mod in modules:
        importlib.import_module(mod)


def _load_all():
    _load(BUILTIN_BACKENDS)
