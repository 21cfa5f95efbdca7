"""The closed-loop MDP of a product run (issue 22 for SPEC §11; docs/checking.md, "Checking
with Storm"): the model :func:`~.explicit_models.closed_loop` builds for a Büchi run, on the
product states ``(x, q)`` of W̲_product under the controller with memory ``input_product[q, x]``.

**States.** Every product state ``(x, q)`` of W̲_product (cell-major: x, then q), then one
*reading* state ``L(x', q)`` per landed pair that has more than one resolution, then ``sink``
(φ, the removed cells) and ``leaveW`` (anything outside W̲_product), both absorbing.

**Actions.** From ``(x, q)`` with ``u = input_product[q, x]`` nature's actions are those of the
Büchi closed loop (:func:`~.explicit_models.nature_actions`): per ``j ∈ Fo(x, u)`` one action
uniform over ``Fu(x, u) ∪ {j}``. A landed cell x' goes to

* ``sink`` if x' is removed;
* the product state ``(x', q')`` (or ``leaveW``) if ``R(q, x') = {δ(q, v) : v ∈ Labels(x')}``
  is one state q';
* the reading state ``L(x', q)`` otherwise, where **nature picks the resolution**: one
  deterministic action ``q'`` per ``q' ∈ R(q, x')`` to ``(x', q')`` or ``leaveW``.

This is exact and compact: nature resolving q' after the cell is drawn (and knowing the whole
history) is SPEC §11's semantics, and it costs one state per landed pair and one action per
resolution — not an action per (j, resolution vector), which is exponential in |Fu|. It is the
graph :mod:`satsynth.verify.end_components` decides (its ``L(x', q)`` nodes). Identical actions
are merged.

**Labels.** A product state carries ``p<k>`` for its priority ``k = pri(q)`` and ``le_<p>`` for
every even priority ``p ≥ k`` of the automaton; ``init`` marks the product states. A reading
state carries every ``le_<p>`` and no ``p<k>``: it has no priority (SPEC §11's automaton reads a
cell's label once, at the product state it lands in), and since every cycle passes through a
product state, it changes neither which priorities occur infinitely often nor whether from
some point on all of them are ≤ p. ``sink`` and ``leaveW`` carry no priority label at all, so a
run ending in them satisfies no disjunct of :func:`parity_ltl`. The max-even parity condition is
then the LTL formula of :func:`parity_ltl`: the largest priority seen infinitely often is even
iff for some even p, ``p`` occurs infinitely often and from some point on every state is ≤ p.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..abstraction.core import Abstraction
from ..errors import SpecError
from ..model.automata.parity import ParityAutomaton
from ..model.noise import NoiseModel
from .explicit_models import (DEFAULT_DELTA, ExplicitModel, StateSpace, band_edges,
                              controller_rows, edges_by_pair, finish_model, interval_rows,
                              nature_actions)


@dataclass
class ProductSpace(StateSpace):
    """The product and reading states of a product closed loop (module docstring): ``cells``
    and ``qs`` per state, the first ``n_product`` of them product states ``(x, q)``, the rest
    reading states ``L(x', q)``."""

    qs: np.ndarray
    automaton: ParityAutomaton
    n_product: int

    def __post_init__(self) -> None:
        """No cell → state map (a cell is many states here); a cache of described cells."""
        self.described: dict[int, dict] = {}

    def state_name(self, state: int) -> str:
        """``(cell, automaton state)``; a reading state ``(cell, automaton state, reading)``."""
        c, q = int(self.cells[state]), int(self.qs[state])
        return (f"({self.cell_name(c)}, {self.automaton.names[q]}"
                + (")" if state < self.n_product else ", reading)"))

    def state_names(self) -> list[str]:
        """Every state's :meth:`state_name`."""
        return [self.state_name(i) for i in range(self.n)]

    def describe_state(self, state: int, cell: int) -> dict:
        """A state for a report: its cell, automaton state and kind (product or reading)."""
        q = int(self.qs[state])
        if cell not in self.described:
            self.described[cell] = self.describe(cell)
        return {**self.described[cell], "name": self.state_name(state), "q": q,
                "automaton_state": self.automaton.names[q],
                "kind": "product" if state < self.n_product else "reading"}


def even_priorities(automaton: ParityAutomaton) -> list[int]:
    """The even priorities that some state of the automaton has, ascending."""
    return sorted({int(p) for p in automaton.priority.tolist() if p % 2 == 0})


def parity_ltl(automaton: ParityAutomaton) -> str:
    """The max-even parity condition over the labels of :func:`closed_loop_product`:
    ``(G F "p0" & F G "le_0") | (G F "p2" & F G "le_2") | …`` over the even priorities that
    occur (``false`` if none does)."""
    parts = [f'(G F "p{p}" & F G "le_{p}")' for p in even_priorities(automaton)]
    return " | ".join(parts) if parts else "false"


def resolution_table(automaton: ParityAutomaton, masks: np.ndarray) -> np.ndarray:
    """``R[q, q', x]``: ``q' ∈ R(q, x) = {δ(q, v) : v ∈ Labels(x)}`` (bool ``[Q, Q, N]``)."""
    m = np.asarray(masks, dtype=bool)
    Q = automaton.n_states
    R = np.zeros((Q, Q, m.shape[1]), dtype=bool)
    for v in np.flatnonzero(m.any(axis=1)).tolist():
        for q in range(Q):
            R[q, automaton.step(q, v)] |= m[v]
    return R


def first_states(automaton: ParityAutomaton, masks: np.ndarray) -> np.ndarray:
    """``first[q, x]``: ``q = δ(q_init, v)`` for some ``v ∈ Labels(x)`` — the states a
    trajectory from cell x may start in (SPEC §11, "Cells")."""
    m = np.asarray(masks, dtype=bool)
    start = np.asarray(automaton.delta, dtype=np.int64)[automaton.init]
    first = np.zeros((automaton.n_states, m.shape[1]), dtype=bool)
    for val in np.flatnonzero(m.any(axis=1)).tolist():
        first[start[val]] |= m[val]
    return first


def closed_loop_product(a: Abstraction, automaton: ParityAutomaton, masks: np.ndarray,
                        w_product: np.ndarray, input_product: np.ndarray) -> ExplicitModel:
    """The closed-loop MDP of a product run (module docstring), nature as the scheduler.

    ``masks[v, x]``: v ∈ Labels(x); ``w_product[q, x]``: W̲_product; ``input_product[q, x]``
    the controller (an input on every state of W̲_product)."""
    N, U, Q = a.n_cells, a.n_inputs, automaton.n_states
    w = np.asarray(w_product, dtype=bool)
    inp = np.asarray(input_product, dtype=np.int64)
    m = np.asarray(masks, dtype=bool)
    for what, arr, shape in (("w_under_product", w, (Q, N)), ("input_product", inp, (Q, N)),
                             ("valuation masks", m, (automaton.n_valuations, N))):
        if arr.shape != shape:
            raise SpecError(what, f"has shape {arr.shape}, not {shape}",
                            "give the run's arrays with the spec and automaton it was made for")
    valid = np.asarray(a.valid, dtype=bool)
    sidx = np.flatnonzero(w.T.reshape(-1))              # x·Q + q
    xs, qs = sidx // Q, sidx % Q
    us = inp[qs, xs]
    bad = ~valid[xs] | (us < 0) | (us >= U)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise SpecError("input_product", f"product state (cell {int(xs[i])}, q {int(qs[i])}) "
                        f"of W_under_product has {'no valid cell' if not valid[xs[i]] else 'no input'}",
                        "give the run's controller.npz with its sets.npz")
    R = resolution_table(automaton, m)
    n = len(sidx)
    state_of = {int(k): i for i, k in enumerate(sidx.tolist())}
    reading: dict[tuple[int, int], int] = {}            # (x', q) → reading index
    SINK, LEAVE = -1, -2

    landed: dict[tuple[int, int], int] = {}

    def land(x2: int, q: int) -> int:
        """Where landing in x' from q leads (a code: state, SINK, LEAVE or a reading state)."""
        t = landed.get((x2, q))
        if t is None:
            t = landed[(x2, q)] = _land(x2, q)
        return t

    def _land(x2: int, q: int) -> int:
        if not valid[x2]:
            return SINK
        r = np.flatnonzero(R[q, :, x2])
        if len(r) == 0:
            raise SpecError("labels", f"cell {x2} carries no valuation",
                            "every state cell has a label (SPEC §11)")
        if len(r) == 1:
            return state_of.get(x2 * Q + int(r[0]), LEAVE)
        return -3 - reading.setdefault((x2, q), len(reading))
    pairs = xs * U + us
    upairs, back = np.unique(pairs, return_inverse=True)   # a pair's edges read once
    fo_u, fu_u = edges_by_pair(a.f_over, upairs), edges_by_pair(a.f_under, upairs)
    fo, fu = [fo_u[i] for i in back.tolist()], [fu_u[i] for i in back.tolist()]
    fo_sink, fu_sink = a.f_over.sink[pairs], a.f_under.sink[pairs]
    raw: list[list] = []
    for k in range(n):
        q = int(qs[k])
        fu_k = fu[k].tolist()
        base = [land(c, q) for c in fu_k] + ([SINK] if fu_sink[k] else [])
        ex = {land(c, q) for c in set(fo[k].tolist()).difference(fu_k)}
        if fo_sink[k] and not fu_sink[k]:
            ex.add(SINK)
        raw.append([base, sorted(ex)])
    n_read = len(reading)
    S = n + n_read + 2
    sink, leave = S - 2, S - 1

    def sid(t: int) -> int:
        return sink if t == SINK else leave if t == LEAVE else n + (-3 - t) if t <= -3 else t
    rows_of: list[list] = [[] for _ in range(S)]
    actions: list[str] = []
    for k, (base, ex) in enumerate(raw):
        for st, ct, total, j in nature_actions([sid(t) for t in base],
                                               sorted({sid(t) for t in ex})):
            rows_of[k].append((st, ct, [total] * len(st)))
            actions.append(f"u{int(us[k])}" if j is None else f"u{int(us[k])}_{j}")
    r_cells = np.zeros(n_read, dtype=np.int64)
    r_qs = np.zeros(n_read, dtype=np.int64)
    for (x2, q), i in reading.items():
        r_cells[i], r_qs[i] = x2, q
        targets: dict[int, int] = {}
        for q2 in np.flatnonzero(R[q, :, x2]).tolist():
            targets.setdefault(sid(state_of.get(x2 * Q + q2, LEAVE)), q2)
        for t, q2 in sorted(targets.items()):
            rows_of[n + i].append(([t], [1], [1]))
            actions.append(f"q{q2}")
    if len(actions) != sum(len(r) for r in rows_of) or not all(rows_of[:sink]):
        raise SpecError("closed loop", "a state without an action, or an unnamed action",
                        "report this: the product closed loop is malformed")
    for s in (sink, leave):
        rows_of[s].append(([s], [1], [1]))
    actions += ["stay", "stay"]
    space = ProductSpace(a, np.r_[xs, r_cells].astype(np.int64), valid, np.r_[qs, r_qs],
                         automaton, n)
    pri = np.asarray(automaton.priority, dtype=np.int64)[qs]
    labels: dict[str, np.ndarray] = {"init": np.r_[np.ones(n, bool), np.zeros(n_read + 2, bool)]}
    for p in sorted(set(automaton.priority.tolist())):
        labels[f"p{p}"] = np.r_[pri == p, np.zeros(n_read + 2, bool)]
    for p in even_priorities(automaton):
        labels[f"le_{p}"] = np.r_[pri <= p, np.ones(n_read, bool), np.zeros(2, bool)]
    labels["reading"] = np.r_[np.zeros(n, bool), np.ones(n_read, bool), np.zeros(2, bool)]
    labels["sink"] = np.zeros(S, bool)
    labels["sink"][sink] = True
    labels["leaveW"] = np.zeros(S, bool)
    labels["leaveW"][leave] = True
    return _assemble(space, ["sink", "leaveW"], rows_of, labels, actions,
                     {"product_states": n, "reading_states": n_read,
                      "parity_ltl": parity_ltl(automaton)})


def _assemble(space: ProductSpace, extra: list[str], rows_of: list[list],
              labels: dict[str, np.ndarray], actions: list[str], info: dict) -> ExplicitModel:
    """The CSR arrays of ``rows_of`` (per state a list of ``(states, counts, totals)``)."""
    S = len(rows_of)
    groups = np.zeros(S + 1, dtype=np.int64)
    groups[1:] = np.cumsum([len(r) for r in rows_of])
    flat = [row for rows in rows_of for row in rows]
    row_ptr = np.zeros(len(flat) + 1, dtype=np.int64)
    row_ptr[1:] = np.cumsum([len(c) for c, _, _ in flat])
    cat = (lambda i, dt: np.asarray([v for row in flat for v in row[i]], dtype=dt))
    return ExplicitModel("closed-loop", space.state_names() + extra,
                         np.r_[space.cells, -np.ones(len(extra), np.int64)], labels, groups,
                         row_ptr, cat(0, np.int64), num=cat(1, np.int64), den=cat(2, np.int64),
                         actions=actions, space=space, info={"target_set": None, **info})


def interval_mdp_product(a: Abstraction, automaton: ParityAutomaton, masks: np.ndarray,
                         w_product: np.ndarray, l_product: np.ndarray,
                         noise: NoiseModel | None, mode: str = "plain",
                         delta: float = DEFAULT_DELTA,
                         controller: np.ndarray | None = None) -> ExplicitModel:
    """The interval MDP of step two on the product (SPEC §9 with §11; docs/method.md §8): the
    model :func:`~.explicit_models.interval_mdp` builds, on the product states ``(x, q)`` of
    the band (valid, outside W̲_product ∪ L̄_product; cell-major), inputs as actions (or only
    ``controller[q, x]``, −1: absorbing).

    From ``(x, q)`` under u the next cell is j with probability in ``[p_lo, p_hi]``; then the
    label is read: ``(j, q')`` for the one ``q' ∈ R(q, j)``, or, when the resolutions lead to
    different states, the *reading* state ``L(j, q)``, whose one action goes to every
    resolution's state with the interval ``[0, 1]`` — nature, which picks the kernel, picks
    the resolution too, so the robust value there is the minimum over the resolutions, as SPEC
    §11 wants. ``(j, q')`` in W̲_product is ``goal``; φ, removed cells and every other state
    are ``sink``. The references: ``"merged"`` sends a reading state to the sink (value 0, a
    lower bound on the minimum); ``"delta"`` gives its resolutions ``[δ, 1]`` (nature has fewer
    choices: an upper bound)."""
    if mode not in ("plain", "merged", "delta"):
        raise SpecError("--reference", f"unknown reference {mode!r}", "plain, merged or delta")
    N, U, Q = a.n_cells, a.n_inputs, automaton.n_states
    valid = np.asarray(a.valid, dtype=bool)
    wp = np.asarray(w_product, dtype=bool)
    band = valid[None, :] & ~wp & ~np.asarray(l_product, dtype=bool)
    sidx = np.flatnonzero(band.T.reshape(-1))             # x·Q + q
    xs, qs = sidx // Q, sidx % Q
    n = len(sidx)
    state_of = np.full(N * Q, -1, dtype=np.int64)
    state_of[sidx] = np.arange(n)
    R = resolution_table(automaton, np.asarray(masks, dtype=bool))
    src, uin = controller_rows(n, U, None if controller is None else
                               np.asarray(controller, np.int64)[qs, xs])
    row, cell_e, lo, hi, out_lo, out_hi = band_edges(a, xs, src, uin, noise)
    GOAL, SINK = -1, -2
    keys, back = np.unique(qs[src[row]] * N + cell_e, return_inverse=True)
    reading: dict[tuple[int, int], list[int]] = {}         # (j, q) → target codes
    code = np.zeros(len(keys), dtype=np.int64)
    for k, key in enumerate(keys.tolist()):
        q, j = divmod(key, N)
        if not valid[j]:
            code[k] = SINK
            continue
        ts = sorted({GOAL if wp[q2, j] else (int(state_of[j * Q + q2]) if
                                              state_of[j * Q + q2] >= 0 else SINK)
                     for q2 in np.flatnonzero(R[q, :, j]).tolist()})
        if not ts:
            raise SpecError("labels", f"cell {j} carries no valuation",
                            "every state cell has a label (SPEC §11)")
        if len(ts) == 1:
            code[k] = ts[0]
        else:
            code[k] = -3 - len(reading)
            reading[(j, q)] = ts
    n_read = len(reading)
    goal, sink = n + n_read, n + n_read + 1

    def sid(c: int) -> int:
        return goal if c == GOAL else sink if c == SINK else n + (-3 - c) if c <= -3 else c
    tgt = np.array([sid(int(c)) for c in code.tolist()], dtype=np.int64)[back] \
        if len(row) else np.zeros(0, np.int64)
    extra: dict[int, list] = {}
    for i, ts in enumerate(reading.values()):
        t = [sid(c) for c in ts]
        if mode == "merged":
            extra[n + i] = [([sink], [1.0], [1.0], "resolve")]
        else:
            low = delta if mode == "delta" else 0.0
            extra[n + i] = [(t, [low] * len(t), [1.0] * len(t), "resolve")]
    rows_of, actions = interval_rows(n + n_read + 2, goal, sink, src, uin, row, tgt, lo, hi,
                                     out_lo, out_hi, mode, delta, extra)
    r_cells = np.array([j for j, _ in reading], dtype=np.int64)
    r_qs = np.array([q for _, q in reading], dtype=np.int64)
    space = ProductSpace(a, np.r_[xs, r_cells].astype(np.int64), valid,
                         np.r_[qs, r_qs].astype(np.int64), automaton, n)
    labels = {"init": np.r_[np.ones(n, bool), np.zeros(n_read, bool)],
              "reading": np.r_[np.zeros(n, bool), np.ones(n_read, bool)]}
    return finish_model("imdp", space, ["goal", "sink"], {"goal": goal, "sink": sink},
                        rows_of, labels, False, actions,
                        {"mode": mode, "delta": delta if mode == "delta" else None,
                         "controlled": controller is not None, "product_states": n,
                         "reading_states": n_read})


__all__ = ["ProductSpace", "closed_loop_product", "even_priorities", "first_states",
           "interval_mdp_product",
           "parity_ltl", "resolution_table"]
