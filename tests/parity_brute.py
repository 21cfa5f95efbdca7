"""A brute-force solver of the product games of SPEC §11, independent of satsynth's fixed points
(imported as ``parity_brute`` by tests/test_parity_fixpoints.py).

**The game.** Product states ``s = (x, q)``; under the controller's input ``u = C(s)`` nature
picks ``j ∈ Fo(x,u)`` (a cell or φ), then the next cell ``x'`` is uniform over ``Fu(x,u) ∪ {j}``,
then nature resolves ``q' ∈ R(q,x') = {δ(q,v) : v ∈ Labels(x')}``. φ is losing. With the
controller fixed this is an MDP whose nondeterminism is nature's (the pick j and the
resolution; the resolution is a node of its own, ``(x', q)`` "arrived"). The controller wins
almost surely from s iff nature cannot reach, with positive probability, φ or an end component
whose largest priority is odd. Positive-probability reachability is plain graph reachability;
per odd p the bad end components are the maximal end components, on the states of priority
≤ p (the resolution nodes have none), that contain a state of priority p — nature can stay in
an end component forever and see every state of it infinitely often.

**Why memoryless controllers on the product suffice** (so that the union over them of the
won states is the ground truth): with the labels' resolution given to nature, the game is a
2½-player game (controller, nature, uniform chance) on a finite arena with a parity objective,
whose arena is the product (the automaton is deterministic, so its state is part of the game
state; the resolution is a nature move like the pick j). Almost-sure winning in 2½-player
parity games admits pure memoryless strategies (Chatterjee, Jurdziński, Henzinger, SODA 2004),
so every state from which some controller wins a.s. is won by a memoryless one. The uniform
distribution over ``Fu ∪ {j}`` gives every Fu successor probability ≥ 1/(|Fu|+1) at each use:
a.s. strong transition fairness, the semantics of W̲ (SPEC §11) — and an adversary that is
only fair can be matched by nature's choices of j. Enumeration prunes one thing: an input
with φ ∈ Fo loses its state (nature picks j = φ) and changes nothing for the states that a
controller wins (they never reach a losing state), so only φ-free inputs are enumerated.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from support import random_abstraction, table

PHI = ("phi",)


@dataclass
class Game:
    """The product of a finite abstraction's table with labels and an automaton, as sets."""

    cells: list[int]
    n_inputs: int
    fo: dict            # (x, u) -> (frozenset cells, sink)
    fu: dict
    labels: dict        # x -> frozenset of valuations
    delta: np.ndarray
    priority: np.ndarray
    init: int

    @property
    def states(self) -> list[tuple[int, int]]:
        return [(x, q) for x in self.cells for q in range(len(self.priority))]

    def resolutions(self, q: int, x: int) -> set[int]:
        return {int(self.delta[q, v]) for v in self.labels[x]}


def game_of(a, valuations: dict, automaton) -> Game:
    """A :class:`Game` of an abstraction, ``valuations[x]`` = Labels(x), a ParityAutomaton."""
    t = table(a)
    fo = {k: v[0] for k, v in t.items()}
    fu = {k: v[1] for k, v in t.items()}
    cells = [int(x) for x in np.flatnonzero(a.valid)]
    return Game(cells, a.n_inputs, fo, fu, {x: frozenset(valuations[x]) for x in cells},
                np.asarray(automaton.delta), np.asarray(automaton.priority), automaton.init)


def _mdp(g: Game, ctrl: dict):
    """Nature's MDP: node -> list of supports (frozensets of nodes). Real nodes ("s", x, q),
    resolution nodes ("m", x, q), and PHI."""
    act: dict = {}
    for (x, q) in g.states:
        u = ctrl[(x, q)]
        o_cells, o_sink = g.fo[(x, u)]
        u_cells, u_sink = g.fu[(x, u)]
        base = {("m", y, q) for y in u_cells} | ({PHI} if u_sink else set())
        picks = [("m", j, q) for j in o_cells] + ([PHI] if o_sink else [])
        act[("s", x, q)] = [frozenset(base | {j}) for j in picks]
    for x in g.cells:
        for q in range(len(g.priority)):
            act[("m", x, q)] = [frozenset({("s", x, q2)}) for q2 in g.resolutions(q, x)]
    return act


def _reach(succ: dict, sources, allowed=None) -> set:
    seen = set(sources)
    stack = list(seen)
    while stack:
        n = stack.pop()
        for m in succ.get(n, ()):
            if m not in seen and (allowed is None or m in allowed):
                seen.add(m)
                stack.append(m)
    return seen


def _mecs(nodes: set, act: dict) -> list[set]:
    """Maximal end components of the sub-MDP on ``nodes`` (actions leaving it dropped)."""
    S = set(nodes)
    A = {n: [a for a in act[n] if a <= S] for n in S}
    while True:
        dead = {n for n in S if not A[n]}
        if dead:
            S -= dead
            A = {n: [a for a in A[n] if a <= S] for n in S}
            continue
        succ = {n: set().union(*A[n]) for n in S}
        fwd = {n: _reach(succ, [n]) for n in S}
        scc = {n: frozenset(m for m in fwd[n] if n in fwd[m]) for n in S}
        A2 = {n: [a for a in A[n] if a <= scc[n]] for n in S}
        if all(len(A2[n]) == len(A[n]) for n in S):
            return list({scc[n] for n in S})
        A = A2


def won(g: Game, ctrl: dict) -> set:
    """The product states from which the memoryless controller ``ctrl`` wins a.s."""
    act = _mdp(g, ctrl)
    pri = {n: int(g.priority[n[2]]) if n[0] == "s" else 0 for n in act}
    bad = {PHI}
    for p in range(1, int(g.priority.max()) + 1, 2):
        nodes = {n for n in act if pri[n] <= p}
        for ec in _mecs(nodes, act):
            if any(n[0] == "s" and pri[n] == p for n in ec):
                bad |= ec
    pred: dict = {}
    for n, supports in act.items():
        for a in supports:
            for m in a:
                pred.setdefault(m, set()).add(n)
    losing = _reach(pred, bad)
    return {(n[1], n[2]) for n in act if n[0] == "s" and n not in losing}


def controllers(g: Game, budget: int):
    """Every memoryless controller over the φ-free inputs (module doc), or None if more than
    ``budget``."""
    options = []
    for s in g.states:
        safe = [u for u in range(g.n_inputs) if not g.fo[(s[0], u)][1]]
        options.append(safe or [0])
    if int(np.prod([len(o) for o in options], dtype=float)) > budget:
        return None
    return (dict(zip(g.states, choice)) for choice in itertools.product(*options))


def brute_w_under(g: Game, budget: int = 512):
    """⋃ over memoryless controllers of the states won (None: too many controllers)."""
    cs = controllers(g, budget)
    if cs is None:
        return None
    out: set = set()
    everything = set(g.states)
    for c in cs:
        out |= won(g, c)
        if out == everything:
            break
    return out


# -- random games -------------------------------------------------------------------------------
def random_labels(rng, cells: int, n_aps: int, p_straddle: float = 0.3):
    """Per proposition ``(may_true, may_false)`` masks: true, false, or both (a straddling
    cell), as :class:`~satsynth.abstraction.labels.Labels` keeps them."""
    out = []
    for _ in range(n_aps):
        r = rng.random(cells)
        out.append((r < (1 + p_straddle) / 2, (r < p_straddle) | (r >= (1 + p_straddle) / 2)))
    return out


def valuation_sets(props, cells: int) -> dict:
    """Labels(x) as a set of valuations, the product of each proposition's options."""
    out = {}
    for x in range(cells):
        opts = [[b for b, ok in ((True, t[x]), (False, f[x])) if ok] for t, f in props]
        out[x] = {sum(1 << k for k, b in enumerate(bits) if b) for bits in itertools.product(*opts)}
    return out


def random_automaton(rng, n_aps: int, dense: bool = False):
    """A random complete deterministic parity automaton: 1–4 states, priorities from 3–5
    consecutive values starting at 0 or 1; ``dense``: 3–4 states whose priorities include
    0, 1 and 2 (where a low even state needs fair progress at a higher odd level)."""
    from satsynth.model.automata.parity import ParityAutomaton
    if dense:
        n = int(rng.integers(3, 5))
        pri = rng.permutation(np.concatenate([[0, 1, 2], rng.integers(0, 4, size=n - 3)]))
    else:
        n = int(rng.integers(1, 5))
        k = int(rng.integers(3, 6))
        lo = int(rng.integers(0, 2))
        pri = rng.integers(lo, lo + k, size=n)
    delta = rng.integers(0, n, size=(n, 1 << n_aps))
    return ParityAutomaton(tuple(f"p{i}" for i in range(n_aps)), int(rng.integers(0, n)), delta,
                           pri)


def random_finite(rng, n_cells: int, n_inputs: int, p_sink: float, p_fu: float):
    """A random finite abstraction (satsynth.abstraction.finite) with sink probability
    ``p_sink`` per pair and each Fo successor in Fu with probability ``p_fu``."""
    from satsynth.abstraction import finite
    cells = [f"c{i}" for i in range(n_cells)]
    inputs = [f"u{j}" for j in range(n_inputs)]
    fo, fu = {}, {}
    for c in cells:
        for u in inputs:
            o = sorted(set(rng.choice(cells, size=int(rng.integers(1, 4))).tolist()))
            sink = bool(rng.random() < p_sink)
            fo[(c, u)] = o + (["sink"] if sink else [])
            fu[(c, u)] = [x for x in o if rng.random() < p_fu]
    return finite(cells, inputs, fo, fu, [])


def random_game(rng, dense: bool = False):
    """(abstraction, label masks per proposition, automaton): 3–6 cells, 1–2 inputs; ``dense``:
    3–5 cells, few sinks, many Fu successors, an automaton with priorities 0, 1, 2."""
    n_aps = int(rng.integers(1, 3))
    if dense:
        n_cells = int(rng.integers(3, 6))
        a = random_finite(rng, n_cells, int(rng.integers(1, 3)), 0.05, 0.5)
    else:
        n_cells = int(rng.integers(3, 7))
        a = random_abstraction(rng, "finite", (n_cells,), n_inputs=int(rng.integers(1, 3)),
                               p_removed=float(rng.choice([0.0, 0.15])))
    return a, random_labels(rng, n_cells, n_aps), random_automaton(rng, n_aps, dense)
