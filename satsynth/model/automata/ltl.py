"""The built-in LTL fragment, translated into one deterministic parity automaton by our own
construction (SPEC §11): :func:`translate`.

The fragment (syntax in :mod:`.ltl_parse`) is a conjunction of ``G p``, ``F p``,
``F(p1 & F(p2 & … F pn))``, ``GF p``, ``FG p`` and ``GF p -> GF q``, each p a proposition
(``! & | -> <->``, ``true``, ``false`` over names). The automaton is a product, built
breadth-first from the start (only reachable states), of:

* safety — the conjunction of all ``G p``: a letter violating it leads to a rejecting sink
  (priority 1, looping);
* reach — one counter per sequence (``F p`` has length 1), advanced greedily (as far as the
  letter allows: ``F`` includes the present); while some counter is short of its end, the
  state has the top priority, odd, so a run that never completes one is rejected;
* a Streett condition with one pair (R, G) — "R infinitely often ⇒ G infinitely often" — for
  each of: all ``GF p`` together, as a round-robin counter whose wrap-around is G (R = true);
  all ``FG p`` together (R = ¬(p1 ∧ p2 …), G = false); each ``GF p -> GF q`` (R = p, G = q);
* the Streett pairs made one parity condition by an index appearance record: a permutation
  of the k pairs; each letter moves the pairs it grants (G holds) to the back, keeping their
  order. With positions taken before the move, the step's priority is the larger of
  ``2(k − a)`` (a: the first granted position; 0 if none is granted) and ``2(k − b) − 1``
  (b: the first position of a pair requested, R, and not granted). Eventually the pairs
  granted finitely often stand still at the front; those granted infinitely often pass the
  first place behind them infinitely often. So the largest priority seen infinitely often is
  odd iff a front pair is requested infinitely often, i.e. iff some pair fails. With one pair
  this is Büchi ``{1, 2}`` (GF), co-Büchi ``{0, 1}`` (FG) or ``{0, 1, 2}`` (response).

The priority is that of the step into the state (it is part of the state, SPEC §11:
state-based). State names say what each state remembers. The construction is checked against
a direct evaluation of the formula on hundreds of ultimately periodic words
(``tests/test_automata_ltl.py``).
"""
from __future__ import annotations

import numpy as np

from ...errors import SpecError
from .ltl_parse import FIELD, FIX, Conjuncts, aps_of, classify, parse, show
from .parity import MAX_APS, ParityAutomaton

#: the most Streett pairs (GF group, FG group, each response): the record has k! orders
MAX_PAIRS = 6
#: the most states the product may have
MAX_STATES = 200_000


def _truth(t: tuple, aps: list[str]) -> np.ndarray:
    """A propositional tree's value over all 2^|aps| valuations (bit k: aps[k])."""
    size = 1 << len(aps)
    kind = t[0]
    if kind == "const":
        return np.full(size, bool(t[1]))
    if kind == "ap":
        return (np.arange(size) >> aps.index(t[1]) & 1).astype(bool)
    if kind == "!":
        return ~_truth(t[1], aps)
    a, b = _truth(t[1], aps), _truth(t[2], aps)
    return {"&": a & b, "|": a | b, "->": ~a | b, "<->": a == b}[kind]


class _Product:
    """The components of :func:`translate`, their step, and state names."""

    def __init__(self, parts: Conjuncts, aps: list[str]):
        size = 1 << len(aps)
        self.ok = np.ones(size, dtype=bool)
        for p in parts.safety:
            self.ok &= _truth(p, aps)
        self.seqs = [[_truth(p, aps) for p in seq] for seq in parts.reach]
        self.seq_text = [" ; ".join(show(p) for p in seq) for seq in parts.reach]
        self.gf = [_truth(p, aps) for p in parts.recur]
        # Streett pairs: (name, request, grant); grant None = the GF counter's wrap
        pairs: list[tuple[str, np.ndarray, np.ndarray | None]] = []
        if parts.persist:
            c = np.ones(size, dtype=bool)
            for p in parts.persist:
                c &= _truth(p, aps)
            pairs.append(("FG", ~c, np.zeros(size, dtype=bool)))
        if parts.recur:
            pairs.append(("GF", np.ones(size, dtype=bool), None))
        for i, (p, q) in enumerate(parts.response):
            pairs.append((f"R{i + 1}", _truth(p, aps), _truth(q, aps)))
        if len(pairs) > MAX_PAIRS:
            raise SpecError(FIELD, f"{len(pairs)} recurrence/persistence/response groups, "
                            f"more than {MAX_PAIRS}", FIX)
        self.pairs = pairs
        self.k = len(pairs)
        self.top = 2 * self.k + 1

    def start(self) -> tuple:
        """(reach counters, GF counter, record, priority). The start's priority is never seen
        again; it is chosen to be that of a step that completes nothing, so that the start
        often is a state that recurs (GF a: two states, not three)."""
        pri = 0
        names = [p[0] for p in self.pairs]
        if self.seqs:
            pri = self.top
        elif "GF" in names:
            pri = 2 * (self.k - names.index("GF")) - 1
        return (tuple(0 for _ in self.seqs), 0, tuple(range(self.k)), pri)

    def step(self, state: tuple, v: int) -> tuple | None:
        """The successor under valuation v; None: the safety sink."""
        if not self.ok[v]:
            return None
        counters, c, record, _ = state
        new = []
        for seq, n in zip(self.seqs, counters):
            while n < len(seq) and seq[n][v]:
                n += 1
            new.append(n)
        wrap = False
        if self.gf:
            while c < len(self.gf) and self.gf[c][v]:
                c += 1
            if c == len(self.gf):
                wrap, c = True, 0
        granted = [wrap if g is None else bool(g[v]) for _, _, g in self.pairs]
        pri = 0
        moved, kept = [], []
        for pos, i in enumerate(record):
            if granted[i]:
                pri = max(pri, 2 * (self.k - pos))
                moved.append(i)
            else:
                if self.pairs[i][1][v]:
                    pri = max(pri, 2 * (self.k - pos) - 1)
                kept.append(i)
        if any(n < len(seq) for seq, n in zip(self.seqs, new)):
            pri = self.top
        return (tuple(new), c, tuple(kept + moved), pri)

    def name(self, state: tuple | None) -> str:
        """What the state remembers."""
        if state is None:
            return "sink (G violated)"
        counters, c, record, pri = state
        parts = [f"F[{t}]:{n}/{len(s)}" for t, n, s in zip(self.seq_text, counters, self.seqs)]
        if len(self.gf) > 1:
            parts.append(f"GF:{c}/{len(self.gf)}")
        if self.k > 1:
            parts.append("order:" + "<".join(self.pairs[i][0] for i in record))
        parts.append(f"pri:{pri}")
        return " ".join(parts)


def translate(formula: str) -> ParityAutomaton:
    """The deterministic parity automaton of a formula of the built-in fragment (module
    docstring); a SpecError naming the construct for anything outside it."""
    try:
        return _translate(formula)
    except RecursionError:
        raise SpecError(FIELD, "the formula is nested too deeply", "use fewer parentheses") \
            from None


def _translate(formula: str) -> ParityAutomaton:
    tree = parse(formula)
    parts = classify(tree)
    aps = aps_of(tree, [])
    if len(aps) > MAX_APS:
        raise SpecError(FIELD, f"{len(aps)} propositions, more than {MAX_APS}",
                        "use fewer propositions")
    prod = _Product(parts, aps)
    size = 1 << len(aps)
    start = prod.start()
    index: dict[tuple | None, int] = {start: 0}
    order: list[tuple | None] = [start]
    rows: list[list[int]] = []
    i = 0
    while i < len(order):
        s = order[i]
        i += 1
        row = []
        for v in range(size):
            t = None if s is None else prod.step(s, v)
            if t not in index:
                if len(order) >= MAX_STATES:
                    raise SpecError(FIELD, f"the automaton has more than {MAX_STATES} states",
                                    FIX)
                index[t] = len(order)
                order.append(t)
            row.append(index[t])
        rows.append(row)
    pri = [1 if s is None else s[3] for s in order]
    return ParityAutomaton(tuple(aps), 0, np.array(rows, dtype=np.int64).reshape(len(order), size),
                           np.array(pri), tuple(prod.name(s) for s in order))


__all__ = ["MAX_PAIRS", "translate"]
