"""Running a ParityAutomaton on an ultimately periodic word u·v^ω (shared by the automata tests).

A word is a list of letters, a letter the set of propositions that hold. The run goes through
u, then through v again and again until it is back at a state it began a round of v in; the
rounds since then repeat forever, and the run is accepted iff the largest priority of a state
visited in them is even (max even, SPEC §11).
"""
from __future__ import annotations

import itertools


def accepts(aut, u, v) -> bool:
    """Whether ``aut`` accepts u·v^ω."""
    vals_u = [aut.valuation(x & set(aut.aps)) for x in u]
    vals_v = [aut.valuation(x & set(aut.aps)) for x in v]
    q = aut.init
    for x in vals_u:
        q = aut.step(q, x)
    seen: dict[int, int] = {}
    rounds: list[int] = []
    while q not in seen:
        seen[q] = len(rounds)
        top = -1
        for x in vals_v:
            q = aut.step(q, x)
            top = max(top, int(aut.priority[q]))
        rounds.append(top)
    return max(rounds[seen[q]:]) % 2 == 0


def letters(aps):
    """Every letter over ``aps``."""
    return [set(c) for n in range(len(aps) + 1) for c in itertools.combinations(aps, n)]


def words(aps, max_u: int, max_v: int):
    """Every lasso (u, v) with |u| ≤ max_u and 1 ≤ |v| ≤ max_v over ``aps``."""
    ls = letters(aps)
    us = [list(w) for n in range(max_u + 1) for w in itertools.product(ls, repeat=n)]
    vs = [list(w) for n in range(1, max_v + 1) for w in itertools.product(ls, repeat=n)]
    return [(u, v) for u in us for v in vs]
