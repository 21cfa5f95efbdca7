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

    def to_hoa(self, name: str = "") -> str:
        """This automaton in HOA v1 (state-based ``parity max even``): see :func:`parity_to_hoa`."""
        return parity_to_hoa(self, name)

    def same_as(self, other: "ParityAutomaton") -> bool:
        """Equal as data: propositions, initial state, δ and priorities (names aside)."""
        return (self.aps == other.aps and self.init == other.init
                and np.array_equal(self.delta, other.delta)
                and np.array_equal(self.priority, other.priority))


def valuation_names(aps: tuple[str, ...], v: int) -> list[str]:
    """The propositions true in valuation ``v``."""
    return [p for k, p in enumerate(aps) if v >> k & 1]


def _cubes(vals: list[int], n_aps: int) -> list[tuple[int, int]]:
    """A cover of the valuations ``vals`` by cubes (care mask, value), merging pairs that
    differ in one bit until none do (not minimal, but short for small labels)."""
    cubes = {((1 << n_aps) - 1, v) for v in vals}
    changed = True
    while changed:
        changed = False
        for care, val in sorted(cubes):
            for k in range(n_aps):
                bit = 1 << k
                other = (care, val ^ bit)
                if care & bit and other in cubes and (care, val) in cubes:
                    cubes -= {(care, val), other}
                    cubes.add((care & ~bit, val & ~bit))
                    changed = True
    return sorted(cubes)


def _label(cubes: list[tuple[int, int]], n_aps: int) -> str:
    """``0&!1 | 2``-style text of a cube cover (``t`` for everything)."""
    parts = []
    for care, val in cubes:
        lits = [("" if val >> k & 1 else "!") + str(k) for k in range(n_aps) if care >> k & 1]
        parts.append("&".join(lits) or "t")
    if "t" in parts:
        return "t"
    return " | ".join(parts)


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def parity_acceptance(k: int) -> str:
    """The HOA formula of ``parity max even k`` (k ≥ 1): ``Inf(k−1) | (Fin(k−2) & (…))``."""
    text = "Inf(0)"
    for i in range(1, k):
        text = f"{'Inf' if i % 2 == 0 else 'Fin'}({i}) {'|' if i % 2 == 0 else '&'} " + \
            (f"({text})" if i > 1 else text)
    return text


def parity_to_hoa(aut: ParityAutomaton, name: str = "") -> str:
    """HOA v1 text of ``aut``: ``acc-name: parity max even k``, each state's priority as its
    acceptance set ``{p}``, one explicitly labelled edge per successor. Reading it back
    (:func:`satsynth.model.automata.hoa.read_hoa`) gives the same automaton."""
    k = int(aut.priority.max()) + 1
    n_aps = len(aut.aps)
    lines = ["HOA: v1"]
    if name:
        lines.append(f"name: {_quote(name)}")
    lines += [f"States: {aut.n_states}", f"Start: {aut.init}",
              f"AP: {n_aps}" + "".join(" " + _quote(p) for p in aut.aps),
              f"acc-name: parity max even {k}", f"Acceptance: {k} {parity_acceptance(k)}",
              "properties: trans-labels explicit-labels state-acc deterministic complete",
              "--BODY--"]
    for q in range(aut.n_states):
        lines.append(f"State: {q} {_quote(aut.names[q])} {{{int(aut.priority[q])}}}")
        row = aut.delta[q]
        for d in sorted(set(int(x) for x in row)):
            vals = [v for v in range(len(row)) if row[v] == d]
            lines.append(f"[{_label(_cubes(vals, n_aps), n_aps)}] {d}")
    lines.append("--END--")
    return "\n".join(lines) + "\n"


def same_automaton(run: ParityAutomaton, spec: ParityAutomaton) -> str | None:
    """None if the run's automaton (``automaton.hoa``) is the spec's, else what differs first
    (SPEC §11 "Automaton": a run is read against its spec's automaton, never its own alone)."""
    if tuple(run.aps) != tuple(spec.aps):
        return f"its propositions {list(run.aps)} are not the spec's {list(spec.aps)}"
    if run.n_states != spec.n_states:
        return f"it has {run.n_states} states, the spec's automaton {spec.n_states}"
    if run.init != spec.init:
        return f"its start state {run.init} is not the spec's {spec.init}"
    pr, ps = np.asarray(run.priority), np.asarray(spec.priority)
    if not np.array_equal(pr, ps):
        q = int(np.flatnonzero(pr != ps)[0])
        return f"state {q} has priority {int(pr[q])}, in the spec's automaton {int(ps[q])}"
    dr, ds = np.asarray(run.delta), np.asarray(spec.delta)
    if not np.array_equal(dr, ds):
        q, v = (int(t) for t in np.argwhere(dr != ds)[0])
        return f"δ(state {q}, valuation {v}) is {int(dr[q, v])}, in the spec's {int(ds[q, v])}"
    return None


__all__ = ["MAX_APS", "ParityAutomaton", "parity_acceptance", "parity_to_hoa", "same_automaton",
           "valuation_names"]
