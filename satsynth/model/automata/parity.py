"""The deterministic parity automaton of SPEC §11, in the one form every backend reads.

``A = (Q, q_init, δ, pri)``: states ``0 .. n−1``; ``δ: Q × 2^AP → Q`` a table over *valuations*,
a valuation being an int whose bit k says whether ``aps[k]`` holds; ``pri: Q → {0..d}``. A run is
accepted iff the largest priority seen infinitely often is even ("max even"). The automaton is
complete by construction (every state has a successor for every valuation) and state-based (the
priority belongs to the state, SPEC §11 "Automaton"): HOA input in other forms is converted into
this one before it gets here.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...errors import SpecError

#: the most atomic propositions an automaton may read: δ is a table of 2^|AP| columns per state
MAX_APS = 16


@dataclass(frozen=True, eq=False)
class ParityAutomaton:
    """A deterministic, complete, state-based max-even parity automaton (SPEC §11).

    ``delta[q, v]`` is the successor of state q under valuation v (bit k of v: ``aps[k]``
    holds); ``priority[q]`` its priority. ``names`` are display names of the states (HOA
    names, or ``"q<k>"``). Checked on construction; the arrays are made read-only.
    """

    aps: tuple[str, ...]
    init: int
    delta: np.ndarray
    priority: np.ndarray
    names: tuple[str, ...] = field(default=())

    def __post_init__(self):
        aps = tuple(self.aps)
        if len(aps) > MAX_APS:
            raise SpecError("spec.automaton", f"{len(aps)} atomic propositions, more than "
                            f"{MAX_APS}", "use fewer propositions")
        if len(set(aps)) != len(aps):
            raise SpecError("spec.automaton", f"atomic propositions repeat: {list(aps)}",
                            "name each proposition once")
        delta = np.array(self.delta, dtype=np.int64)
        pri = np.array(self.priority, dtype=np.int64)
        n = len(pri)
        if n == 0 or pri.ndim != 1:
            raise SpecError("spec.automaton", "the automaton has no states",
                            "give at least one state")
        if delta.shape != (n, 1 << len(aps)):
            raise SpecError("spec.automaton", f"the transition table is {delta.shape}, not "
                            f"{(n, 1 << len(aps))} (states × valuations)",
                            "give one successor per state and valuation")
        if delta.size and (delta.min() < 0 or delta.max() >= n):
            raise SpecError("spec.automaton", "a transition leads to a state that does not "
                            "exist", f"use states 0..{n - 1}")
        if pri.min() < 0:
            raise SpecError("spec.automaton", "a priority is negative",
                            "use priorities 0, 1, 2, ...")
        if not 0 <= int(self.init) < n:
            raise SpecError("spec.automaton", f"the initial state {self.init} does not exist",
                            f"use a state 0..{n - 1}")
        names = tuple(self.names) or tuple(f"q{k}" for k in range(n))
        if len(names) != n:
            raise SpecError("spec.automaton", f"{len(names)} state names for {n} states",
                            "give one name per state")
        delta.setflags(write=False)
        pri.setflags(write=False)
        object.__setattr__(self, "aps", aps)
        object.__setattr__(self, "init", int(self.init))
        object.__setattr__(self, "delta", delta)
        object.__setattr__(self, "priority", pri)
        object.__setattr__(self, "names", names)

    @property
    def n_states(self) -> int:
        """|Q|."""
        return len(self.priority)

    @property
    def n_valuations(self) -> int:
        """2^|AP|: the columns of :attr:`delta`."""
        return 1 << len(self.aps)

    @property
    def max_priority(self) -> int:
        """d, the largest priority, made even (SPEC §11 adds an empty top level if needed)."""
        d = int(self.priority.max())
        return d + (d % 2)

    def step(self, q: int, valuation: int) -> int:
        """δ(q, v)."""
        return int(self.delta[q, valuation])

    def valuation(self, true_aps) -> int:
        """The valuation (bitmask) in which exactly the propositions ``true_aps`` hold."""
        v = 0
        for p in true_aps:
            if p not in self.aps:
                raise SpecError("spec.automaton", f"unknown proposition {p!r}",
                                f"use one of {list(self.aps)}")
            v |= 1 << self.aps.index(p)
        return v

    def same_as(self, other: "ParityAutomaton") -> bool:
        """Equal as data: propositions, initial state, δ and priorities (names aside)."""
        return (self.aps == other.aps and self.init == other.init
                and np.array_equal(self.delta, other.delta)
                and np.array_equal(self.priority, other.priority))


def valuation_names(aps: tuple[str, ...], v: int) -> list[str]:
    """The propositions true in valuation ``v``."""
    return [p for k, p in enumerate(aps) if v >> k & 1]


__all__ = ["MAX_APS", "ParityAutomaton", "valuation_names"]
