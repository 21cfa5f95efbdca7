"""The finite models a probabilistic model checker reads (issue 22; SPEC §4, §9, §10;
docs/checking.md, "Checking with Storm"), as plain sparse arrays: written to DRN and PRISM by
:mod:`satsynth.formats.storm_files`, built in memory by :mod:`satsynth.verify.storm`.

* :func:`closed_loop` — the closed-loop MDP of a certificate ``(W̲, C)`` in which **nature is
  the scheduler**: per state of W̲ and allowed input u, per successor ``j ∈ Fo(x, u)`` one action
  uniform over ``Fu(x, u) ∪ {j}`` (identical actions merged). Every real kernel of the noise puts
  probability ≥ ε on each cell of Fu and only on cells of Fo, so the almost-sure facts of SPEC §10
  (never φ, never out of W̲, B̲ infinitely often) hold under every such kernel iff they hold in
  this MDP for every scheduler: ``Pmin>=1``. φ and the removed cells are one absorbing state
  ``sink``, the cells outside W̲ one absorbing state ``leaveW``; the states of ``B̲ ∩ W̲`` carry
  ``target`` (B̲ is the target set the certificate's ranks and W̲'s fixed point use, SPEC §4).
  Probabilities are exact fractions ``c/k`` (numerator, denominator arrays).
* :func:`interval_mdp` — the interval MDP of step two (SPEC §9) over the cells outside
  ``W̲ ∪ L̄``, inputs as actions; W̲ is one absorbing state ``goal`` (value 1), φ, the removed
  cells and L̄ one absorbing ``sink`` (value 0) — aggregating successors of equal value into one
  with the summed interval is exact for the robust value. ``mode`` picks the plain model or a
  reference Storm accepts (it refuses lower bounds of 0): ``"merged"`` (every successor with
  ``p_lo = 0`` merged into the sink: a lower reference) or ``"delta"`` (those lower bounds raised
  to δ: an upper reference).

:class:`StateSpace` names and describes a model's states; product runs (SPEC §11) have their own
closed loop in :mod:`.explicit_product` (a :class:`StateSpace` of product and reading states),
which shares :func:`nature_actions` and :func:`edges_by_pair` with :func:`closed_loop`.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass, field

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.probability import pair_edges
from ..errors import InternalError, SpecError
from ..model.noise import NoiseModel

#: the successor-state codes before the special states get their indices
SINK_CODE, LEAVE_CODE, GOAL_CODE = -1, -2, -3
#: δ of the upper reference (lower bounds 0 raised to it)
DEFAULT_DELTA = 1e-9
_EPS = 2.0 ** -52


@dataclass
class StateSpace:
    """The cell states of a model (one per cell of ``cells``, in that order) and how a
    successor cell maps to a state (SPEC §10). Subclass for a product (SPEC §11): override
    :meth:`successor_states`, :meth:`state_names` and :meth:`extra_labels`."""

    abstraction: Abstraction
    cells: np.ndarray            # int64[S]: the cell of each state
    member: np.ndarray           # bool[N]: the cells that are states

    def __post_init__(self) -> None:
        self.pos = np.full(self.abstraction.n_cells, -1, dtype=np.int64)
        self.pos[self.cells] = np.arange(len(self.cells))

    @property
    def n(self) -> int:
        """The number of cell states."""
        return len(self.cells)

    def successor_states(self, src: np.ndarray, cells: np.ndarray, outside: int) -> np.ndarray:
        """Per edge from state ``src`` to cell ``cells``: the successor's state, or
        :data:`SINK_CODE` for a removed cell, ``outside`` for a valid cell that is no state."""
        a = self.abstraction
        out = self.pos[cells]
        out = np.where(out >= 0, out, np.where(a.valid[cells], outside, SINK_CODE))
        return out

    def cell_name(self, cell: int) -> str:
        """A cell as the files name it: its finite name, or ``c<id>[i,j]`` on a grid."""
        a = self.abstraction
        if a.cell_names is not None:
            return str(a.cell_names[cell])
        if a.grid is not None:
            idx = a.grid.unflat(np.array([cell]))[0]
            return f"c{cell}[" + ",".join(str(int(v)) for v in idx) + "]"
        return f"c{cell}"

    def state_names(self) -> list[str]:
        """The names of the cell states (a product adds the automaton state)."""
        return [self.cell_name(int(c)) for c in self.cells]

    def extra_labels(self) -> dict[str, np.ndarray]:
        """Labels beyond sink/leaveW/target/goal (a product: ``p<k>``), bool per cell state."""
        return {}

    def describe_state(self, state: int, cell: int) -> dict:
        """State ``state`` (of cell ``cell``) for a report (a product adds its automaton
        state)."""
        return self.describe(cell)

    def describe(self, cell: int) -> dict:
        """A cell for a report: id, name, and on a grid its index and centre."""
        a = self.abstraction
        out: dict = {"cell": int(cell), "name": self.cell_name(cell)}
        if a.grid is not None:
            out["index"] = [int(v) for v in a.grid.unflat(np.array([cell]))[0]]
            out["centre"] = [round(float(v), 12) for v in a.grid.cell_center(np.array([cell]))[0]]
        return out


@dataclass
class ExplicitModel:
    """An MDP (or interval MDP) as CSR arrays: ``groups[s]..groups[s+1]`` are the rows
    (actions) of state s, ``row_ptr[r]..row_ptr[r+1]`` the entries of row r. Exact entries
    (``num/den``) for a closed loop, intervals (``lo``, ``hi``) for an interval MDP."""

    kind: str                          # "closed-loop" or "imdp"
    names: list[str]
    cells: np.ndarray                  # int64[S]: the cell of each state, -1 for a special one
    labels: dict[str, np.ndarray]      # label → bool[S]
    groups: np.ndarray                 # int64[S + 1]
    row_ptr: np.ndarray                # int64[R + 1]
    cols: np.ndarray                   # int64[E]
    num: np.ndarray | None = None      # int64[E]
    den: np.ndarray | None = None
    lo: np.ndarray | None = None       # float64[E]
    hi: np.ndarray | None = None
    actions: list[str] = field(default_factory=list)   # a name per row
    space: StateSpace | None = None
    info: dict = field(default_factory=dict)

    @property
    def n_states(self) -> int:
        """States."""
        return len(self.names)

    @property
    def n_choices(self) -> int:
        """Rows (choices) over all states."""
        return len(self.row_ptr) - 1

    @property
    def n_transitions(self) -> int:
        """Non-zero entries."""
        return len(self.cols)

    def values(self) -> np.ndarray:
        """The float value of each entry (closed loop: ``num/den``; interval: the midpoint)."""
        if self.num is not None and self.den is not None:
            return self.num / self.den
        if self.lo is None or self.hi is None:
            raise InternalError("explicit model without values")
        return (self.lo + self.hi) / 2

    def describe(self, state: int) -> dict:
        """A state for a report (its cell, when it is one)."""
        c = int(self.cells[state])
        if c < 0 or self.space is None:
            return {"state": int(state), "name": self.names[state]}
        return {"state": int(state), **self.space.describe_state(int(state), c)}


def _grouped(pairs_e: np.ndarray, cells_e: np.ndarray, pairs: np.ndarray) -> list[np.ndarray]:
    order = np.argsort(pairs_e, kind="stable")
    pe, ce = pairs_e[order], cells_e[order]
    cuts = np.searchsorted(pe, pairs)
    ends = np.searchsorted(pe, pairs, side="right")
    return [ce[s:e] for s, e in zip(cuts, ends)]


def edges_by_pair(rel, pairs: np.ndarray) -> list[np.ndarray]:
    """Per pair of ``pairs`` the array of its successor cells under ``rel``."""
    ps, cs = [], []
    for p, c in rel.edges(pairs):
        ps.append(np.asarray(p, dtype=np.int64))
        cs.append(np.asarray(c, dtype=np.int64))
    pe = np.concatenate(ps) if ps else np.zeros(0, np.int64)
    ce = np.concatenate(cs) if cs else np.zeros(0, np.int64)
    return _grouped(pe, ce, pairs)


def finish_model(kind, space: StateSpace, extra: list[str], special_labels: dict[str, int],
            rows_of: list[list], labels: dict[str, np.ndarray], exact: bool,
            actions: list[str], info: dict) -> ExplicitModel:
    """The :class:`ExplicitModel` of per-state rows ``rows_of`` (``(targets, a, b)``: exact
    ``num/den`` if ``exact``, else interval bounds) on ``space``'s states, then the special
    states ``extra`` (labelled by ``special_labels``)."""
    S = space.n + len(extra)
    groups = np.zeros(S + 1, dtype=np.int64)
    row_ptr = [0]
    cols: list = []
    a_val: list = []
    b_val: list = []
    for s, rows in enumerate(rows_of):
        groups[s + 1] = groups[s] + len(rows)
        for c, x, y in rows:
            cols.extend(list(c))
            a_val.extend(list(x))
            b_val.extend(list(y))
            row_ptr.append(row_ptr[-1] + len(c))
    names_r = actions

    def cat(xs: list, dt) -> np.ndarray:
        return np.asarray(xs, dtype=dt) if xs else np.zeros(0, dt)
    full = {k: np.concatenate([v, np.zeros(len(extra), bool)]) for k, v in labels.items()}
    for name, s in special_labels.items():
        full.setdefault(name, np.zeros(S, bool))[s] = True
    m = ExplicitModel(kind, space.state_names() + extra,
                      np.concatenate([space.cells, -np.ones(len(extra), np.int64)]), full,
                      groups, np.asarray(row_ptr, np.int64), cat(cols, np.int64),
                      space=space, actions=names_r, info=info)
    if exact:
        m.num, m.den = cat(a_val, np.int64), cat(b_val, np.int64)
    else:
        m.lo, m.hi = cat(a_val, np.float64), cat(b_val, np.float64)
    return m


def nature_actions(base: list[int], extra: list[int]) -> list[tuple[list[int], list[int], int,
                                                                     int | None]]:
    """Nature's actions of one pair (SPEC §10): ``base`` the states of ``Fu`` (with
    multiplicity: cells mapped to one state count once each), ``extra`` the distinct states of
    ``Fo ∖ Fu``. Per action ``(states, counts, total, j)``: uniform over ``Fu ∪ {j}``, the
    entry of ``states[i]`` being ``counts[i] / total``; ``j = None`` for "j ∈ Fu" (only when Fu
    has a cell). Actions with the same distribution are returned once."""
    counts: dict[int, int] = {}
    for t in base:
        counts[t] = counts.get(t, 0) + 1
    b_states = sorted(counts)
    b_counts = [counts[t] for t in b_states]
    out: list[tuple[list[int], list[int], int, int | None]] = []
    seen: set = set()
    for j in ([None] if base else []) + list(extra):
        st, ct = b_states, b_counts
        if j is not None:
            i = bisect.bisect_left(st, j)
            if i < len(st) and st[i] == j:
                ct = ct[:i] + [ct[i] + 1] + ct[i + 1:]
            else:
                st, ct = st[:i] + [j] + st[i:], ct[:i] + [1] + ct[i:]
        key = (tuple(st), tuple(ct))
        if key in seen:
            continue
        seen.add(key)
        out.append((st, ct, len(base) + (j is not None), j))
    return out


def closed_loop(a: Abstraction, w_under: np.ndarray, allowed: np.ndarray,
                space: StateSpace | None = None) -> ExplicitModel:
    """The closed-loop MDP of ``(W̲, allowed)`` with nature as the scheduler (module docstring;
    SPEC §10). States: the cells of W̲ (cell order), then ``sink``, then ``leaveW``."""
    N, U = a.n_cells, a.n_inputs
    w = np.asarray(w_under, dtype=bool)
    A = np.asarray(allowed, dtype=bool)
    if w.shape != (N,) or A.shape != (N, U):
        raise SpecError("certificate", f"arrays of shapes {w.shape}, {A.shape} for {N} cells "
                        f"and {U} inputs", "check it against the spec it was made for")
    space = space or StateSpace(a, np.flatnonzero(w).astype(np.int64), w)
    n = space.n
    sink, leave = n, n + 1
    src_states = np.repeat(np.arange(n), U)
    pairs_all = (space.cells[:, None] * U + np.arange(U)[None, :]).reshape(-1)
    keep = A[space.cells].reshape(-1)
    pairs, src = pairs_all[keep], src_states[keep]
    fo_cells, fu_cells = edges_by_pair(a.f_over, pairs), edges_by_pair(a.f_under, pairs)
    fo_sink, fu_sink = a.f_over.sink[pairs], a.f_under.sink[pairs]
    code = {SINK_CODE: sink, LEAVE_CODE: leave}

    def mapped(groups_: list[np.ndarray]) -> list[list[int]]:
        """Every pair's successor cells as states, mapped in one vectorised call."""
        sizes = [len(g) for g in groups_]
        if not sizes or sum(sizes) == 0:
            return [[] for _ in groups_]
        st = space.successor_states(np.repeat(src, sizes), np.concatenate(groups_),
                                    LEAVE_CODE).tolist()
        st = [code.get(t, t) for t in st]
        ends = np.cumsum(sizes).tolist()
        return [st[e - z:e] for e, z in zip(ends, sizes)]

    fu_states = mapped(fu_cells)
    extra_cells = [np.setdiff1d(fo, fu, assume_unique=True) for fo, fu in zip(fo_cells, fu_cells)]
    ex_states = mapped(extra_cells)
    rows_of: list[list] = [[] for _ in range(n + 2)]
    actions: list[str] = []
    seen: list[set] = [set() for _ in range(n)]
    for k, p in enumerate(pairs.tolist()):
        s = int(src[k])
        base = fu_states[k] + ([sink] if fu_sink[k] else [])
        extra = sorted(set(ex_states[k]) | ({sink} if fo_sink[k] and not fu_sink[k] else set()))
        for st, ct, total, j in nature_actions(base, extra):
            if (tuple(st), tuple(ct)) in seen[s]:
                continue
            seen[s].add((tuple(st), tuple(ct)))
            rows_of[s].append((st, ct, [total] * len(st)))
            actions.append(f"u{p % U}" if j is None else f"u{p % U}_{j}")
    for s in (sink, leave):
        rows_of[s].append(([s], [1], [1]))
        actions.append("stay")
    if sum(len(r) for r in rows_of) != len(actions) or not all(rows_of):
        raise InternalError("closed loop: a state without an action, or unnamed actions")
    labels = {"target": np.asarray(a.b_under, bool)[space.cells], "init": np.ones(n, bool)}
    labels.update(space.extra_labels())
    return finish_model("closed-loop", space, ["sink", "leaveW"],
                        {"sink": sink, "leaveW": leave}, rows_of, labels, True, actions,
                        {"target_set": "B_under"})


def _sum_rows(row: np.ndarray, x: np.ndarray, R: int, up: bool) -> np.ndarray:
    out = np.zeros(R)
    np.add.at(out, row, x)
    cnt = np.bincount(row, minlength=R)
    slack = out * (cnt + 1) * _EPS
    return np.minimum(out + slack, 1.0) if up else np.maximum(out - slack, 0.0)


def controller_rows(n: int, U: int, controller: np.ndarray | None) -> tuple[np.ndarray,
                                                                              np.ndarray]:
    """(state, input) of every row of an interval MDP on ``n`` states: every input of every
    state, or only ``controller[s]`` (−1: the state gets no row)."""
    if controller is None:
        return np.repeat(np.arange(n), U), np.tile(np.arange(U), n)
    ctl = np.asarray(controller, np.int64)
    if len(ctl) and (int(ctl.max()) >= U or int(ctl.min()) < -1):
        raise SpecError("probability.npz", f"a step-two input outside -1..{U - 1}",
                        "give the run's own probability.npz")
    src = np.flatnonzero(ctl >= 0)
    return src, ctl[src]


def band_edges(a: Abstraction, cells: np.ndarray, src: np.ndarray, uin: np.ndarray,
               noise: NoiseModel | None) -> tuple[np.ndarray, ...]:
    """The edges ``(row, cell, p_lo, p_hi)`` of the rows ``(cells[src], uin)`` (SPEC §9's
    bounds, :func:`~satsynth.abstraction.probability.pair_edges`), and per row the bounds of
    the mass that leaves the working box."""
    chunk_iter, out_lo, out_hi = pair_edges(a, cells[src] * a.n_inputs + uin, noise)
    chunks = list(chunk_iter)
    cat = (lambda xs, dt: np.concatenate(xs).astype(dt) if xs else np.zeros(0, dt))
    row: np.ndarray = cat([c[0] for c in chunks], np.int64)
    cell_e: np.ndarray = cat([c[1] for c in chunks], np.int64)
    lo, hi = cat([c[2] for c in chunks], float), cat([c[3] for c in chunks], float)
    return row, cell_e, lo, hi, np.asarray(out_lo, float), np.asarray(out_hi, float)


def interval_mdp(a: Abstraction, w_under: np.ndarray, l_over: np.ndarray,
                 noise: NoiseModel | None, mode: str = "plain",
                 delta: float = DEFAULT_DELTA,
                 controller: np.ndarray | None = None) -> ExplicitModel:
    """The interval MDP of step two (SPEC §9; module docstring) in ``mode`` ``"plain"``,
    ``"merged"`` or ``"delta"``. States: the band cells (valid, outside W̲ ∪ L̄), then
    ``goal``, then ``sink``; one action per input ``u<k>``. ``controller`` (an input per cell,
    −1 for none: step two's table) keeps only the controller's action per state, and makes a
    state without an input absorbing (value 0: the controller stops there) — the model of the
    run's own controller, whose value V must not exceed."""
    if mode not in ("plain", "merged", "delta"):
        raise InternalError(f"interval_mdp: unknown mode {mode!r}")
    w = np.asarray(w_under, bool)
    band = np.asarray(a.valid, bool) & ~w & ~np.asarray(l_over, bool)
    space = StateSpace(a, np.flatnonzero(band).astype(np.int64), band)
    n = space.n
    goal, sink = n, n + 1
    src, uin = controller_rows(n, a.n_inputs, None if controller is None else
                               np.asarray(controller)[space.cells])
    row, cell_e, lo, hi, out_lo, out_hi = band_edges(a, space.cells, src, uin, noise)
    tgt = space.successor_states(src[row], cell_e, LEAVE_CODE)
    tgt = np.where(tgt == LEAVE_CODE, np.where(w[cell_e], goal, sink), tgt)
    tgt = np.where(tgt == SINK_CODE, sink, tgt)
    rows_of, actions = interval_rows(n + 2, goal, sink, src, uin, row, tgt, lo, hi, out_lo,
                                     out_hi, mode, delta)
    labels = {"init": np.ones(n, bool)}
    return finish_model("imdp", space, ["goal", "sink"], {"goal": goal, "sink": sink},
                        rows_of, labels, False, actions,
                        {"mode": mode, "delta": delta if mode == "delta" else None,
                         "controlled": controller is not None})


def interval_rows(S: int, goal: int, sink: int, src: np.ndarray, uin: np.ndarray,
                  row: np.ndarray, tgt: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  out_lo: np.ndarray, out_hi: np.ndarray, mode: str, delta: float,
                  extra: dict[int, list] | None = None) -> tuple[list[list], list[str]]:
    """Per state of ``S`` its rows ``(targets, lo, hi)`` and the action names, from the edges
    ``(row, tgt, lo, hi)`` of the rows ``(src, uin)`` and their φ mass ``out_lo/out_hi``
    (module docstring: goal and sink aggregated per row, ``mode``'s reference applied).
    ``extra[s]``: rows ``(targets, lo, hi, name)`` given whole (a product's reading states); a
    state left without a row becomes absorbing."""
    R = len(src)
    # the sink's own interval enters as one more edge per row
    row = np.concatenate([row, np.arange(R)])
    tgt = np.concatenate([tgt, np.full(R, sink)])
    lo, hi = np.concatenate([lo, out_lo]), np.concatenate([hi, out_hi])
    present = hi > 0
    row, tgt, lo, hi = row[present], tgt[present], lo[present], hi[present]
    if mode == "merged":   # a successor with lower bound 0 becomes the sink (value 0)
        tgt = np.where(lo > 0, tgt, sink)
    agg = (tgt == goal) | (tgt == sink)     # aggregated per row
    keep_rows, keep_t = row[~agg], tgt[~agg]
    keep_lo, keep_hi = lo[~agg], hi[~agg]
    rows_of: list[list] = [[] for _ in range(S)]
    per_row: list[list] = [[] for _ in range(R)]
    for r, t, x, y in zip(keep_rows.tolist(), keep_t.tolist(), keep_lo.tolist(),
                          keep_hi.tolist()):
        per_row[r].append((t, x, y))
    kept_lo = _sum_rows(keep_rows, keep_lo, R, up=True)
    for special in (goal, sink):
        m = agg & (tgt == special)
        s_lo = _sum_rows(row[m], lo[m], R, up=False)
        s_hi = _sum_rows(row[m], hi[m], R, up=True)
        has = np.bincount(row[m], minlength=R) > 0
        if mode == "merged" and special == sink:
            # the sink has the lowest value: the adversary's optimum gives it
            # m* = min(hi, 1 − Σ lo of the others) > 0, so raising its lower bound up to m* is
            # exact (the optimum stays feasible)
            others = kept_lo + _sum_rows(row[agg & (tgt == goal)], lo[agg & (tgt == goal)],
                                         R, up=True)
            m_star = np.minimum(s_hi, np.nextafter(1.0 - others, 0.0) * (1 - 4 * _EPS))
            s_lo = np.maximum(s_lo, np.clip(np.minimum(m_star, delta), 5e-324, None))
        for r in np.flatnonzero(has):
            per_row[r].append((special, float(s_lo[r]), float(s_hi[r])))
    acts: list[list[str]] = [[] for _ in range(S)]
    for r in range(R):
        entries = sorted(per_row[r])
        if not entries:
            continue
        t = np.array([e[0] for e in entries], np.int64)
        x = np.array([e[1] for e in entries])
        y = np.array([e[2] for e in entries])
        if mode == "delta":
            y = np.maximum(y, delta)
            x = np.maximum(x, delta)
        if mode != "plain" and x.sum() > 1:
            raise InternalError(f"interval MDP: lower bounds over 1 in row {r} (δ = {delta})")
        rows_of[int(src[r])].append((t, x, y))
        acts[int(src[r])].append(f"u{int(uin[r])}")
    for s, rows in (extra or {}).items():
        for t, x, y, name in rows:
            rows_of[s].append((np.asarray(t, np.int64), np.asarray(x, float),
                               np.asarray(y, float)))
            acts[s].append(name)
    for s in range(S):     # goal, sink, and a state the controller gives no input
        if not rows_of[s]:
            rows_of[s].append((np.array([s]), np.ones(1), np.ones(1)))
            acts[s].append("stay" if s in (goal, sink) else "none")
    return rows_of, [x for xs in acts for x in xs]


__all__ = ["StateSpace", "ExplicitModel", "closed_loop", "edges_by_pair", "nature_actions",
           "interval_mdp", "interval_rows", "band_edges", "controller_rows", "finish_model",
           "DEFAULT_DELTA"]
