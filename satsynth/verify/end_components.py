"""The independent end-component check of a controller on the product (SPEC §11, "Independent
check"): a different algorithm from the fixed points, which it never imports.

**The MDP.** Fix the controller ``C(x, q)``. From a product state ``s = (x, q)`` with
``u = C(x, q)`` nature picks ``j ∈ Fo(x, u)``; the next cell is then drawn from ``Fu(x, u) ∪ {j}``
(uniformly; only the support matters here), and nature resolves the automaton's step
``q' ∈ R(q, x') = {δ(q, v) : v ∈ Labels(x')}``. Nature is the only player: the controller is
fixed. The graph has two kinds of nodes, *nature* nodes (they choose an edge) and *random* nodes
(every edge has positive probability):

* ``(x, q)`` — a claimed product state, nature, priority ``pri(q)``;
* ``L(x', q)`` — "landed in ``x'`` with the automaton in q, the label not read yet": nature,
  edges to ``(x', q')`` for every ``q' ∈ R(q, x')``;
* ``H(s)`` — random, edges to ``L(x', q)`` for ``x' ∈ Fu(x, u)`` (only where Fu has a cell);
* ``N(s, j)`` for ``j ∈ Fo ∖ Fu`` — random, edges to ``H(s)`` and ``L(j, q)``.

``s`` has the edges ``s → H(s)`` (any ``j ∈ Fu``: the support is Fu itself) and ``s → N(s, j)``
for ``j ∈ Fo ∖ Fu``; with ``Fu = ∅`` nature picks the next cell outright: ``s → L(j, q)``,
``j ∈ Fo``. ``N(s, j) → H(s) → Fu`` splits one random choice of support ``Fu ∪ {j}`` into two
with the same reachable support, so the end components (ECs) are the same up to that node.
Intermediate nodes carry no priority; every cycle passes through a product state.

**Compact form** (what is built). An EC holds s iff it holds ``L(x', q)`` for every
``x' ∈ Fu`` (H(s) or some N(s, j) is in it, and either needs H(s)), and then s may move inside
it to any ``L(j, q)``, ``j ∈ Fo``, held by it. So H and N are dropped: s gets a *required* edge
to ``L(x', q)`` for each ``x' ∈ Fu`` and an optional one for each ``j ∈ Fo ∖ Fu`` (all optional
when ``Fu = ∅``); a random node is a node whose edges are all required, a nature node one with
none required. An ``L(x', q)`` with one resolution is its successor ``(x', q')`` itself. The
ECs of the two graphs are the same sets of product states (add H(s) and the N(s, j) of the held
``L(j, q)`` back: closed, strongly connected), which is all the decision below reads.

**The decision.** Closure first (every successor ``(x', q')`` of every claimed state over all of
Fo and all of R is claimed, and ``φ ∉ Fo``), so the graph lives on claimed states. For every
strategy of nature, almost surely the set of nodes seen infinitely often is an EC (a strongly
connected set, closed under random edges, with a kept edge at every nature node); and in any
EC nature can stay forever and see every node of it infinitely often with probability one.
So nature wins with positive probability from ``s`` — the controller does not win almost
surely — iff ``s`` reaches (by a path: nature picks every choice, random edges have positive
probability) an EC whose largest priority is odd. Such an EC with largest priority p (odd) lies
in the states of priority ≤ p, hence in a maximal EC (MEC) of that sub-MDP, and that MEC
contains a state of priority exactly p: it is bad itself. Conversely a MEC of the states
≤ p with a state of priority p is a bad EC. So for every odd p the MECs of the sub-MDP on the
product states of priority ≤ p are computed (plus all intermediate nodes), and the bad ones are
those with a state of priority p. MECs by the classical refinement: SCCs (an iterative Tarjan,
no recursion), remove the nodes with a required edge leaving their SCC or no edge inside it,
repeat until nothing changes.

**Why this is strong transition fairness** (SPEC §11, W̲). A play is fair if every Fu successor
of a product state that is left infinitely often is taken infinitely often. A fair play that
loses has an infinity set I of product states; from each s ∈ I the cells taken infinitely often
are the choices j of nature, and fairness puts all of Fu(s) (resolved somehow into I) into I:
I with those intermediate nodes is an EC with odd largest priority that the play reached.
Conversely from a reachable bad EC, a finite path to it followed by a round-robin tour of all
its edges is a fair play that loses. So "no reachable bad EC" is exactly "every fair play from
W̲ is accepted", and on the system every Fu successor has probability at least ε, so almost
every run is fair. (Fairness is per product state, the pair the controller with memory uses.)
The resolution of q' is nature's choice, as SPEC §11 asks of W̲.

:func:`check_buchi_by_end_components` runs the same check for a Büchi run (automaton ``{1, 2}``).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.relation import Relation
from ..errors import SpecError
from ..model.automata.parity import ParityAutomaton

#: product states listed in a report (an end component, a path)
SHOW = 8
#: the successor cell of a closure failure that is the sink φ
SINK = -2
#: the conditions, in the order they are checked
CONDITIONS = ("domain", "closure", "end component")


@dataclass
class ProductVerdict:
    """The verdict of :func:`check_product_controller`.

    ``state`` is the first failing claimed product state ``(cell, q)`` (lowest cell, then
    lowest q) of the first failing ``condition``, with ``reason``; ``successor`` is the
    ``(cell, q')`` that breaks closure (``(SINK, -1)`` for φ); ``end_component`` the first
    product states of a bad end component that nature reaches from ``state``, of largest
    priority ``ec_priority``, and ``path`` product states from ``state`` into it. ``losing`` counts
    the claimed states from which a bad end component is reachable; ``counts`` has the sizes of
    the graph and per odd p the MECs found and the bad ones.
    """

    ok: bool
    condition: str | None = None
    state: tuple[int, int] | None = None
    cell_name: str | None = None
    reason: str = ""
    successor: tuple[int, int] | None = None
    end_component: list[tuple[int, int]] = field(default_factory=list)
    ec_priority: int | None = None
    path: list[tuple[int, int]] = field(default_factory=list)
    losing: int = 0
    counts: dict = field(default_factory=dict)
    seconds: float = 0.0


def resolutions(automaton: ParityAutomaton, valuation_masks: np.ndarray) -> np.ndarray:
    """``R[q, q', x]``: ``q' ∈ R(q, x) = {δ(q, v) : v ∈ Labels(x)}`` (bool ``[Q, Q, N]``)."""
    masks = np.asarray(valuation_masks, dtype=bool)
    Q = automaton.n_states
    R = np.zeros((Q, Q, masks.shape[1]), dtype=bool)
    for v in np.flatnonzero(masks.any(axis=1)):            # the valuations some cell carries
        for q in range(Q):
            R[q, automaton.step(q, int(v))] |= masks[v]
    return R


def _unique(a: np.ndarray) -> np.ndarray:
    """The sorted distinct values of ``a`` (a sort: numpy's hashing unique is slower here)."""
    a = np.sort(np.asarray(a, dtype=np.int64))
    return a[np.r_[True, a[1:] != a[:-1]]] if len(a) else a


def _successors(rel: Relation, pairs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(state positions, cells), sorted: every successor cell of every state's pair
    ``pairs[i]`` (each pair's edges read once)."""
    upairs = _unique(pairs)
    k = np.searchsorted(upairs, pairs)
    got = [(np.asarray(p, np.int64), np.asarray(c, np.int64)) for p, c in rel.edges(upairs)]
    p_all = np.concatenate([p for p, _ in got] + [np.zeros(0, np.int64)])
    c_all = np.concatenate([c for _, c in got] + [np.zeros(0, np.int64)])
    pos = np.searchsorted(upairs, p_all)
    cells = c_all[np.lexsort((c_all, pos))]
    indptr = np.zeros(len(upairs) + 1, dtype=np.int64)
    np.cumsum(np.bincount(pos, minlength=len(upairs)), out=indptr[1:])
    starts, lens = indptr[k], indptr[k + 1] - indptr[k]
    offs = np.repeat(starts - np.cumsum(lens) + lens, lens) + np.arange(int(lens.sum()))
    return np.repeat(np.arange(len(k)), lens), cells[offs]


def _scc(ptr: list, idx: list, alive: list, roots: list) -> np.ndarray:
    """Strongly connected components of the graph on the ``alive`` nodes (Tarjan, iterative),
    started from ``roots`` (all the alive nodes, or those of one part: then ``alive`` is that
    part): a component id per node, −1 for nodes not visited."""
    n = len(alive)
    index, low, comp = [-1] * n, [0] * n, [-1] * n
    onstack = [False] * n
    stack: list[int] = []
    counter = ncomp = 0
    for root in roots:
        if not alive[root] or index[root] >= 0:
            continue
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        onstack[root] = True
        work = [(root, ptr[root])]
        while work:
            v, i = work[-1]
            end = ptr[v + 1]
            descended = False
            while i < end:
                w = idx[i]
                i += 1
                if not alive[w]:
                    continue
                if index[w] < 0:
                    work[-1] = (v, i)
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    onstack[w] = True
                    work.append((w, ptr[w]))
                    descended = True
                    break
                if onstack[w] and index[w] < low[v]:
                    low[v] = index[w]
            if descended:
                continue
            work.pop()
            if low[v] == index[v]:
                while True:
                    w = stack.pop()
                    onstack[w] = False
                    comp[w] = ncomp
                    if w == v:
                        break
                ncomp += 1
            if work:
                u = work[-1][0]
                if low[v] < low[u]:
                    low[u] = low[v]
    return np.asarray(comp, dtype=np.int64)


@dataclass
class MDPGraph:
    """A graph in CSR form whose edges are *required* (a random move: all are taken) or optional
    (nature's choice): ``indices[indptr[v]:indptr[v+1]]`` are v's successors, ``src`` and
    ``required`` the source and kind of every edge. For the product: the compact MDP of the
    module docstring, its nodes ``0..S-1`` the product states (priority −1: no priority)."""

    indptr: np.ndarray
    indices: np.ndarray
    src: np.ndarray
    required: np.ndarray
    priority: np.ndarray

    def __post_init__(self):
        self.ptr_list = self.indptr.tolist()
        self.idx_list = self.indices.tolist()
        order = np.argsort(self.indices, kind="stable")
        rptr = np.zeros(self.n + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.indices, minlength=self.n), out=rptr[1:])
        self.rptr_list = rptr.tolist()          # predecessors: CSR of the reversed edges
        self.rsrc_list = self.src[order].tolist()
        self.rreq_list = self.required[order].tolist()

    @staticmethod
    def from_edges(src, dst, required, priority) -> "MDPGraph":
        """The graph of the edges ``src[i] → dst[i]`` on ``len(priority)`` nodes."""
        src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
        n = len(priority)
        order = np.argsort(src, kind="stable")
        indptr = np.zeros(n + 1, dtype=np.int64)
        np.cumsum(np.bincount(src, minlength=n), out=indptr[1:])
        return MDPGraph(indptr, dst[order], src[order], np.asarray(required, dtype=bool)[order],
                        np.asarray(priority, dtype=np.int64))

    @property
    def n(self) -> int:
        """The number of nodes."""
        return len(self.priority)


def maximal_end_components(g: MDPGraph, alive0: np.ndarray) -> np.ndarray:
    """The MECs of the sub-MDP on the nodes ``alive0``: a MEC id per node, −1 outside every MEC.

    The refinement of the module docstring: SCCs; then the nodes that break their SCC (a
    required edge out of it, or no edge inside it) are removed, with what that drags along
    inside the SCC (a worklist over the predecessors: one whose edge to a removed node was
    required goes, another when its last inside edge does); only the SCCs that lost a node are
    split again.
    """
    alive = np.asarray(alive0, dtype=bool).copy()
    comp = _scc(g.ptr_list, g.idx_list, alive.tolist(), np.flatnonzero(alive).tolist())
    rp, rs, rq = g.rptr_list, g.rsrc_list, g.rreq_list
    while True:
        internal = alive[g.src] & alive[g.indices] & (comp[g.src] == comp[g.indices])
        n_in = np.bincount(g.src[internal], minlength=g.n)
        n_out = np.bincount(g.src[g.required & ~internal], minlength=g.n)
        bad = alive & ((n_in == 0) | (n_out > 0))
        if not bad.any():
            return np.where(alive, comp, -1)
        al, cm, nin = alive.tolist(), comp.tolist(), n_in.tolist()
        todo = np.flatnonzero(bad).tolist()
        for v in todo:
            al[v] = False
        hit = set()
        while todo:
            v = todo.pop()
            hit.add(cm[v])
            for i in range(rp[v], rp[v + 1]):
                w = rs[i]
                if not al[w] or cm[w] != cm[v]:
                    continue
                nin[w] -= 1
                if rq[i] or nin[w] == 0:
                    al[w] = False
                    todo.append(w)
        alive = np.asarray(al, dtype=bool)
        lost = np.zeros(int(comp.max()) + 2, dtype=bool)   # the last entry: comp −1
        lost[list(hit)] = True
        part = alive & lost[comp]
        new = _scc(g.ptr_list, g.idx_list, part.tolist(), np.flatnonzero(part).tolist())
        comp = np.where(part, new + int(comp.max()) + 1, comp)


def _build(R: np.ndarray, qs: np.ndarray, fo: tuple, fu: tuple, pri: np.ndarray,
           sid) -> MDPGraph:
    """The compact graph of the module docstring for the claimed states (closed under Fo, Fu
    and R)."""
    S, Q = len(qs), R.shape[0]
    n = max(int(fo[1].max(initial=0)), int(fu[1].max(initial=0))) + 1
    fu_keys = fu[0] * n + fu[1]
    keys = _unique(np.r_[fo[0] * n + fo[1], fu_keys])     # (state, successor cell), Fo ∪ Fu
    e_s, e_c = keys // n, keys % n
    required = np.zeros(len(keys), dtype=bool)
    required[np.searchsorted(keys, fu_keys)] = True
    q = qs[e_s]
    many = R[q, :, e_c].sum(axis=1) > 1                    # more than one resolution: L(x', q)
    lkeys = _unique(e_c[many] * Q + q[many])
    dst = np.empty(len(keys), dtype=np.int64)
    dst[many] = S + np.searchsorted(lkeys, e_c[many] * Q + q[many])
    dst[~many] = sid(e_c[~many], R[q[~many], :, e_c[~many]].argmax(axis=1))
    lx, lq = lkeys // Q, lkeys % Q
    li, lq2 = np.nonzero(R[lq, :, lx])                     # L(x', q) → (x', q')
    src = np.r_[e_s, S + li]
    req = np.r_[required, np.zeros(len(li), dtype=bool)]
    priority = np.r_[pri, np.full(len(lkeys), -1, dtype=np.int64)]
    return MDPGraph.from_edges(src, np.r_[dst, sid(lx[li], lq2)], req, priority)


def _reverse_reach(g: MDPGraph, targets: np.ndarray) -> np.ndarray:
    """Nodes with a path to some node of ``targets`` (bool mask)."""
    rp, rs = g.rptr_list, g.rsrc_list
    seen = targets.tolist()
    todo = np.flatnonzero(targets).tolist()
    while todo:
        v = todo.pop()
        for i in range(rp[v], rp[v + 1]):
            w = rs[i]
            if not seen[w]:
                seen[w] = True
                todo.append(w)
    return np.asarray(seen, dtype=bool)


def _path(g: MDPGraph, start: int, targets: np.ndarray) -> list[int]:
    """A shortest path (node ids) from ``start`` to a node of ``targets`` (breadth first)."""
    parent, frontier, tl = {start: -1}, [start], targets.tolist()
    while frontier:
        nxt = []
        for v in frontier:
            if tl[v]:
                out = [v]
                while parent[out[-1]] >= 0:
                    out.append(parent[out[-1]])
                return out[::-1]
            for i in range(g.ptr_list[v], g.ptr_list[v + 1]):
                w = g.idx_list[i]
                if w not in parent:
                    parent[w] = v
                    nxt.append(w)
        frontier = nxt
    return []


def check_product_controller(abstraction: Abstraction, automaton: ParityAutomaton,
                             valuation_masks: np.ndarray, input_product: np.ndarray,
                             claimed: np.ndarray | None = None) -> ProductVerdict:
    """Does the controller ``input_product[q, x]`` (−1: no input) win almost surely, under strong
    transition fairness, from every claimed product state (``claimed[q, x]``)? (module docstring)

    ``valuation_masks[v, x]``: v ∈ Labels(x) (bool ``[2^|AP|, cells]``). Checked in order:
    *domain* (every claimed state is a state of the abstraction with an input), *closure* (φ ∉
    Fo and every ``(x', q')``, ``x' ∈ Fo``, ``q' ∈ R(q, x')``, claimed), *end component* (no
    bad end component reachable). The first failing state is named; see :class:`ProductVerdict`.
    ``claimed=None`` claims the states with an input (``check --controller``).
    """
    t0 = time.perf_counter()
    a, A = abstraction, automaton
    N, U, Q = a.n_cells, a.n_inputs, A.n_states
    masks = np.asarray(valuation_masks, dtype=bool)
    inp = np.asarray(input_product, dtype=np.int64)
    cl = inp >= 0 if claimed is None else np.asarray(claimed, dtype=bool)
    for what, arr, shape in (("valuation_masks", masks, (A.n_valuations, N)),
                             ("input_product", inp, (Q, N)), ("claimed", cl, (Q, N))):
        if arr.shape != shape:
            raise SpecError(f"check.{what}", f"has shape {arr.shape}, not {shape}",
                            "give one entry per valuation (masks) or automaton state and cell")
    valid = np.asarray(a.valid, dtype=bool)
    no_label = np.flatnonzero(valid & ~masks.any(axis=0))
    if len(no_label):
        raise SpecError("check.valuation_masks", f"cell {int(no_label[0])} has no valuation",
                        "every state cell carries at least one valuation (SPEC §11)")
    names = a.cell_names

    def state(x: int, q: int) -> str:
        nm = f" ({names[x]})" if names else ""
        return f"cell {x}{nm}, automaton state {A.names[q]}"

    def verdict(cond: str, x: int, q: int, reason: str, **kw) -> ProductVerdict:
        return ProductVerdict(False, cond, (int(x), int(q)), names[x] if names else None,
                              f"{state(x, q)}: {reason}", seconds=time.perf_counter() - t0,
                              **kw)

    sidx = np.flatnonzero(cl.T.reshape(-1))                 # s = x·Q + q, cell-major
    xs, qs = sidx // Q, sidx % Q
    us = inp[qs, xs]
    bad_dom = ~valid[xs] | (us < 0) | (us >= U)
    if bad_dom.any():
        i = int(np.flatnonzero(bad_dom)[0])
        why = ("the cell is not a state (removed: φ)" if not valid[xs[i]] else
               "the controller gives no input" if us[i] < 0 else
               f"input {int(us[i])} does not exist ({U} inputs)")
        return verdict("domain", xs[i], qs[i], why)
    pairs = xs * U + us
    fo, fu = _successors(a.f_over, pairs), _successors(a.f_under, pairs)
    R = resolutions(A, masks)
    sink = a.f_over.sink[pairs]
    e_s = np.concatenate([fo[0], fu[0]])                   # Fo and Fu (Fu ⊆ Fo, SPEC §3)
    e_c = np.concatenate([fo[1], fu[1]])
    removed = ~valid[e_c]                                  # a removed cell is φ
    leave = R[qs[e_s], :, e_c] & ~cl[:, e_c].T             # (edges, q'): (x', q') unclaimed
    out_edge = leave.any(axis=1) | removed
    bad_cl = sink.copy()
    bad_cl[e_s[out_edge]] = True
    if bad_cl.any():
        i = int(np.flatnonzero(bad_cl)[0])
        if sink[i]:
            return verdict("closure", xs[i], qs[i], f"Fo(x, u={int(us[i])}) contains the sink φ",
                           successor=(SINK, -1))
        e = int(np.flatnonzero(out_edge & (e_s == i))[0])
        x2 = int(e_c[e])
        if removed[e]:
            return verdict("closure", xs[i], qs[i], f"under u={int(us[i])} the successor cell "
                           f"{x2} is removed (φ)", successor=(SINK, -1))
        q2 = int(np.flatnonzero(leave[e])[0])
        return verdict("closure", xs[i], qs[i], f"under u={int(us[i])} the successor "
                       f"{state(x2, q2)} is not claimed", successor=(x2, q2))

    def sid(x, q):
        return np.searchsorted(sidx, x * Q + q)

    pri = np.asarray(A.priority, dtype=np.int64)[qs]
    g = _build(R, qs, fo, fu, pri, sid)
    counts: dict = {"states": len(sidx), "nodes": g.n, "edges": len(g.indices), "ecs": {}}
    bad_nodes = np.zeros(g.n, dtype=bool)
    ec_of = np.full(g.n, -1, dtype=np.int64)
    ecs: list[tuple[int, np.ndarray]] = []
    for p in range(1, int(pri.max(initial=0)) + 1, 2):
        if not (pri == p).any():
            continue
        mec = maximal_end_components(g, g.priority <= p)
        ids = _unique(mec[mec >= 0])
        top = np.full(len(ids), -1, dtype=np.int64)
        np.maximum.at(top, np.searchsorted(ids, mec[mec >= 0]), g.priority[mec >= 0])
        bad_ids = ids[top == p]
        counts["ecs"][p] = {"mecs": len(ids), "bad": len(bad_ids)}
        for b in bad_ids:
            members = (mec == b) & ~bad_nodes
            if members.any():
                ec_of[members] = len(ecs)
                ecs.append((p, np.flatnonzero(mec == b)))
                bad_nodes |= members
    losing = _reverse_reach(g, bad_nodes)[:len(sidx)] if bad_nodes.any() else \
        np.zeros(len(sidx), dtype=bool)
    counts["losing"] = int(losing.sum())
    if losing.any():
        i = int(np.flatnonzero(losing)[0])
        at_state = bad_nodes.copy()
        at_state[len(sidx):] = False                       # every EC has a product state
        path = _path(g, i, at_state)
        p, members = ecs[int(ec_of[path[-1]])]
        prod = [(int(xs[m]), int(qs[m])) for m in members if m < len(sidx)]
        walk = [(int(xs[m]), int(qs[m])) for m in path if m < len(sidx)]
        shown = ", ".join(f"({x}, {A.names[q]})" for x, q in prod[:SHOW])
        more = f" and {len(prod) - SHOW} more" if len(prod) > SHOW else ""
        return verdict("end component", xs[i], qs[i],
                       f"nature reaches an end component of largest priority {p} (odd), "
                       f"{len(prod)} product states: {shown}{more}",
                       end_component=prod[:SHOW], ec_priority=p, path=walk[:SHOW],
                       losing=int(losing.sum()), counts=counts)
    return ProductVerdict(True, counts=counts, seconds=time.perf_counter() - t0)


def buchi_automaton() -> ParityAutomaton:
    """The Büchi automaton ``{1, 2}`` over the proposition ``target`` (SPEC §11): state 1
    ("the last cell read carried the target", priority 2) and 0 (priority 1);
    ``δ(q, v) = 1`` iff v has the target bit."""
    return ParityAutomaton(("target",), 0, np.array([[0, 1], [0, 1]]), np.array([1, 2]),
                           ("other", "target"))


def check_buchi_by_end_components(abstraction: Abstraction, target_mask: np.ndarray | None,
                                  controller_table: np.ndarray,
                                  claimed_cells: np.ndarray | None = None,
                                  target_over: np.ndarray | None = None) -> ProductVerdict:
    """The end-component check of a Büchi run (``GF target``; SPEC §4 eq. 4) by
    :func:`check_product_controller` on :func:`buchi_automaton`.

    ``target_mask`` is B̲ (the cells inside the target; ``None``: the abstraction's), and
    ``target_over`` B̄ (the cells that meet it; default the abstraction's ``b_over`` joined with
    B̲). Labels (SPEC §11): ``target`` may hold in a cell of B̄ and may fail outside B̲, so a
    cell of B̄ ∖ B̲ carries both valuations and nature resolves it. A product state ``(x, q)``
    means the automaton has read x's label, so q ∈ R(·, x) (the same for every q here): the
    claimed states are ``{(x, q) : x claimed, q a possible reading of x}``, and the controller is
    ``input_product[q, x] = controller_table[x]`` for every q. That set is closed under the
    product's successors iff the claimed cells are closed under Fo. ``claimed_cells=None``
    claims the cells with an input.
    """
    a = abstraction
    bu = np.asarray(a.b_under if target_mask is None else target_mask, dtype=bool)
    bo = (np.asarray(a.b_over, dtype=bool) if target_over is None
          else np.asarray(target_over, dtype=bool)) | bu
    valid = np.asarray(a.valid, dtype=bool)
    masks = np.stack([~bu & valid, bo & valid])           # v = 0: not target, v = 1: target
    table = np.asarray(controller_table, dtype=np.int64)
    cells = table >= 0 if claimed_cells is None else np.asarray(claimed_cells, dtype=bool)
    claimed = np.stack([cells & (masks[0] | ~valid), cells & masks[1]])
    return check_product_controller(a, buchi_automaton(), masks, np.stack([table, table]),
                                    claimed)


__all__ = ["CONDITIONS", "SHOW", "SINK", "MDPGraph", "ProductVerdict", "buchi_automaton",
           "check_buchi_by_end_components", "check_product_controller",
           "maximal_end_components", "resolutions"]
