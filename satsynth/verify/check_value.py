"""``satsynth check`` on step two's bound V (SPEC §9, with §11 on a product run; docs/checking.md,
"Step two's bound V"): an independent check, in exact rationals, that ``V`` is a lower bound on
``P(◇W̲)`` under the run's own controller, sharing no code with :mod:`satsynth.synthesis.value`
or :mod:`satsynth.synthesis.product_value` (only the abstraction's transition bounds, rebuilt
from the spec: :func:`~satsynth.abstraction.probability.pair_edges`).

The claim is, per state ``s = (x, q)`` (a Büchi run: one automaton state, no resolution), a
value ``V(s) ∈ [0, 1]`` and an input ``σ(s)``; ``goal`` is W̲ (W̲_product), certified by the
almost-sure check beside this one. The successor ``j`` of ``(x, q)`` counts with
``W_q(j) = min_{q' ∈ R(q, j)} V(j, q')`` (nature resolves the label, SPEC §11), φ and removed
cells with 0. Write ``T_σ V(s) = min_{p ∈ P(x, σ(s))} Σ_j p_j W_q(j)`` with
``P(x, u) = {p_lo ≤ p ≤ p_hi, Σ p = 1}``. For every state outside ``goal`` with ``V > 0``:

* ``V domain``: it lies on a state cell (not removed) and has an input;
* ``V step`` (a sub-fixpoint): ``T_σ V(s) ≥ V(s)``, exactly. Every double is a dyadic rational,
  so the minimum — successors by value, each at its lower bound, the rest of the mass to the
  lowest values first (the LP optimum over P) — is computed in integers scaled by 2^1074 with
  no rounding. Bounds with ``Σ p_lo > 1`` or ``Σ p_hi < 1`` fail (P is empty);
* ``V reach``: s is in σ's attractor of ``goal``, ``A_0 = goal``,
  ``A_{r+1} = A_r ∪ {s : min_{p ∈ P} p(slots of s in A_r) > 0}``, a slot j being in A when
  every resolution ``(j, q')`` is; ``min_p p(T) = max(Σ_T p_lo, 1 − Σ_{¬T} p_hi)``, exact.

With the three, ``V(s_{t∧τ})`` is a bounded submartingale under every kernel the bounds allow
(every real one: SPEC §9), and from every visit to ``{V > 0}`` W̲ is reached within |A| steps
with probability at least some δ > 0, so off ``{τ < ∞}`` the process leaves ``{V > 0}`` for
good: ``P(◇W̲) ≥ V(s_0)`` (docs/method.md §6, "Soundness of the controller and of every
iterate" — the argument, here checked rather than assumed). A V raised above its true value
breaks ``V step`` at a cell of the raise's reach (its own, or a predecessor's); V > 0 where no
path leads to W̲ breaks ``V reach`` (the trivial fixpoint, V = 1 on a trap, is a sub-fixpoint);
a wrong input breaks ``V step`` where it lowers the expectation.

A product run adds ``V start``: the cell-level bound ``v_lower(x)`` is at most
``V(x, δ(q_init, v))`` for every ``v ∈ Labels(x)`` (SPEC §11, "From the start").
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.probability import pair_edges
from ..errors import SpecError
from ..model.noise import NoiseModel

#: the scale of the exact integers: every double is a multiple of 2^-1074
_BITS = 1074
_ONE = 1 << _BITS
#: the verdict names, in report order
CONDITIONS = ("V domain", "V step", "V reach", "V start")
#: ``describe(cell, q, input, reason) -> failure dict`` (the caller's cell description)
Describe = Callable[[int, "int | None", "int | None", str], dict]


@dataclass
class ValueClaim:
    """Step two's claim (module docstring), per automaton state ``q`` (one for a Büchi run) and
    cell: ``v[q, x]``, the input ``table[q, x]`` (−1: none), ``goal[q, x]`` (W̲ or W̲_product);
    a product run also ``resolution[q, q', x]`` (``q' ∈ R(q, x)``), the cell-level bound
    ``v_start`` and ``first[q, x]`` (``q = δ(q_init, v)`` for some ``v ∈ Labels(x)``)."""

    v: np.ndarray
    table: np.ndarray
    goal: np.ndarray
    resolution: np.ndarray | None = None
    v_start: np.ndarray | None = None
    first: np.ndarray | None = None


@dataclass
class ValueVerdict:
    """One condition of the V check: its failing states (count) and the first one."""

    condition: str
    holds: bool
    detail: str
    failing: int = 0
    failure: dict | None = None
    seconds: float = 0.0


def exact_ints(x: np.ndarray) -> list[int]:
    """Every double of ``x`` (≥ 0) times 2^1074, exactly, as a Python integer."""
    out = []
    for v in np.asarray(x, dtype=np.float64).tolist():
        n, d = float(v).as_integer_ratio()
        out.append(n << (_BITS + 1 - d.bit_length()))
    return out


def _slot_values(claim: ValueClaim, valid: np.ndarray, qs: np.ndarray,
                 cells: np.ndarray) -> np.ndarray:
    """``W_q(j)`` per edge (``qs``: the source's q, ``cells``: j; −1 for φ)."""
    v = np.asarray(claim.v, dtype=np.float64)
    ok = (cells >= 0) & valid[np.maximum(cells, 0)]
    out = np.zeros(len(cells))
    j = cells[ok]
    if claim.resolution is None:
        out[ok] = v[0, j]
    else:
        R = np.asarray(claim.resolution, dtype=bool)
        w = np.where(R[qs[ok], :, j], v[:, j].T, np.inf).min(axis=1)
        out[ok] = np.where(np.isfinite(w), w, 0.0)
    return out


def _slots_in(claim: ValueClaim, A: np.ndarray, valid: np.ndarray, qs: np.ndarray,
              cells: np.ndarray) -> np.ndarray:
    """Per edge: every resolution of the slot is in ``A`` (φ and removed cells never)."""
    ok = (cells >= 0) & valid[np.maximum(cells, 0)]
    out = np.zeros(len(cells), dtype=bool)
    j = cells[ok]
    if claim.resolution is None:
        out[ok] = A[0, j]
    else:
        R = np.asarray(claim.resolution, dtype=bool)
        some = R[qs[ok], :, j]
        out[ok] = some.any(axis=1) & ~(some & ~A[:, j].T).any(axis=1)
    return out


def check_value(a: Abstraction, noise: NoiseModel | None, claim: ValueClaim,
                describe: Describe) -> list[ValueVerdict]:
    """The V check of the module docstring: ``V domain``, ``V step``, ``V reach`` (and ``V
    start`` with ``claim.v_start``), each with its first failing state described by
    ``describe``."""
    v = np.asarray(claim.v, dtype=np.float64)
    table = np.asarray(claim.table, dtype=np.int64)
    goal = np.asarray(claim.goal, dtype=bool)
    Q, N = v.shape
    U = a.n_inputs
    if table.shape != (Q, N) or goal.shape != (Q, N) or N != a.n_cells:
        raise SpecError("probability.npz", f"V of shape {v.shape}, its controller "
                        f"{table.shape}, W_under {goal.shape}, for {a.n_cells} cells",
                        "check it against the spec (and --eta) it was made for")
    if not (np.isfinite(v).all() and (v >= 0).all() and (v <= 1).all()):
        raise SpecError("probability.npz", "V is not a probability in every state",
                        "give the file the run wrote")
    valid = np.asarray(a.valid, dtype=bool)
    out: list[ValueVerdict] = []
    t0 = time.perf_counter()
    qs, xs = np.nonzero((v > 0) & ~goal)
    us = table[qs, xs]
    bad = ~valid[xs] | (us < 0) | (us >= U)
    dom = ValueVerdict("V domain", not bad.any(), f"{len(qs)} state(s) outside W_under with "
                       "V > 0, each on a state cell with an input", int(bad.sum()))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        dom.failure = describe(int(xs[i]), int(qs[i]) if claim.resolution is not None else
                               None, None, "V > 0 on a removed cell" if not valid[xs[i]] else
                               "V > 0 but no input")
    dom.seconds = time.perf_counter() - t0
    out.append(dom)
    keep = ~bad
    qs, xs, us = qs[keep], xs[keep], us[keep]
    n = len(qs)
    pairs = xs * U + us
    chunks, out_lo, out_hi = pair_edges(a, pairs, noise)
    parts = [(r, c, lo, hi) for r, c, lo, hi in chunks]
    rows = np.concatenate([p[0] for p in parts] + [np.arange(n)]).astype(np.int64)
    cells = np.concatenate([p[1] for p in parts] + [np.full(n, -1)]).astype(np.int64)
    lo = np.concatenate([p[2] for p in parts] + [np.asarray(out_lo, float)])
    hi = np.concatenate([p[3] for p in parts] + [np.asarray(out_hi, float)])
    present = (hi > 0) | (lo > 0)
    rows, cells, lo, hi = rows[present], cells[present], lo[present], hi[present]
    out.append(_step(claim, valid, qs, xs, us, rows, cells, lo, hi, describe))
    out.append(_reach(claim, valid, qs, xs, us, rows, cells, lo, hi, describe))
    if claim.v_start is not None and claim.first is not None:
        out.append(_start(claim, describe))
    return out


def _step(claim, valid, qs, xs, us, rows, cells, lo, hi, describe) -> ValueVerdict:
    """``T_σ V(s) ≥ V(s)`` in exact integers (module docstring)."""
    t0 = time.perf_counter()
    val = _slot_values(claim, valid, qs[rows], cells)
    order = np.lexsort((val, rows))
    v_i, lo_i, hi_i = exact_ints(val[order]), exact_ints(lo[order]), exact_ints(hi[order])
    bounds = np.searchsorted(rows[order], np.arange(len(qs) + 1)).tolist()
    own = exact_ints(np.asarray(claim.v, float)[qs, xs])
    failing: list[tuple[int, str]] = []
    for s in range(len(qs)):
        a_, b_ = bounds[s], bounds[s + 1]
        s_lo = sum(lo_i[a_:b_])
        s_hi = sum(hi_i[a_:b_])
        if s_lo > _ONE or s_hi < _ONE:
            failing.append((s, "the transition bounds admit no distribution (Σ p_lo > 1 or "
                            "Σ p_hi < 1)"))
            continue
        rest = _ONE - s_lo
        total = 0
        for e in range(a_, b_):
            add = min(hi_i[e] - lo_i[e], rest)
            rest -= add
            total += (lo_i[e] + add) * v_i[e]
        if total < own[s] << _BITS:
            lower = total / (1 << (2 * _BITS))       # int / int: correctly rounded
            failing.append((s, f"the worst kernel's expectation of V over the successors is "
                            f"{lower:.12g} < V = {float(claim.v[qs[s], xs[s]]):.12g}"))
    ok = not failing
    vd = ValueVerdict("V step", ok, f"{len(qs)} state(s): min over the interval kernels of "
                      "Σ p·V ≥ V, in exact rationals", len(failing))
    if failing:
        s, why = failing[0]
        vd.failure = describe(int(xs[s]), int(qs[s]) if claim.resolution is not None else None,
                              int(us[s]), why)
    vd.seconds = time.perf_counter() - t0
    return vd


def _reach(claim, valid, qs, xs, us, rows, cells, lo, hi, describe) -> ValueVerdict:
    """Every state with V > 0 in σ's attractor of ``goal`` (module docstring), exact."""
    t0 = time.perf_counter()
    A = np.asarray(claim.goal, dtype=bool).copy()
    n = len(qs)
    inside = np.zeros(n, dtype=bool)
    src_q = qs[rows]
    rounds = 0
    while True:
        rounds += 1
        t = _slots_in(claim, A, valid, src_q, cells)
        by_lo = np.bincount(rows[t & (lo > 0)], minlength=n) > 0
        out_hi = np.bincount(rows[~t], weights=hi[~t], minlength=n)
        new = ~inside & by_lo
        for s in np.flatnonzero(~inside & ~by_lo & (out_hi < 1 + 1e-6)).tolist():
            m = (rows == s) & ~t
            if sum(exact_ints(hi[m])) < _ONE:       # 1 − Σ_{¬T} p_hi > 0, exactly
                new[s] = True
        if not new.any():
            break
        inside |= new
        A[qs[new], xs[new]] = True
    miss = np.flatnonzero(~inside)
    vd = ValueVerdict("V reach", not len(miss), f"{n} state(s) in the controller's attractor "
                      f"of W_under ({rounds} rounds): W_under reached with positive "
                      "probability under every kernel", len(miss))
    if len(miss):
        s = int(miss[0])
        vd.failure = describe(int(xs[s]), int(qs[s]) if claim.resolution is not None else None,
                              int(us[s]), "V > 0 but nature can keep the controlled chain from "
                              "ever reaching W_under (the state is outside the attractor)")
    vd.seconds = time.perf_counter() - t0
    return vd


def _start(claim: ValueClaim, describe) -> ValueVerdict:
    """``v_start(x) ≤ V(x, q)`` for every first state ``(x, q)`` of x (SPEC §11)."""
    t0 = time.perf_counter()
    v = np.asarray(claim.v, dtype=np.float64)
    first = np.asarray(claim.first, dtype=bool)
    worst = np.where(first, v, np.inf).min(axis=0)
    worst = np.where(first.any(axis=0), worst, 0.0)
    vs = np.asarray(claim.v_start, dtype=np.float64)
    bad = np.flatnonzero(vs > worst)
    vd = ValueVerdict("V start", not len(bad), f"{int((vs > 0).sum())} cell(s): the bound from "
                      "the start ≤ V of every first state (x, δ(q_init, v)), v ∈ Labels(x)",
                      len(bad))
    if len(bad):
        x = int(bad[0])
        q = int(np.flatnonzero(first[:, x] & (v[:, x] == worst[x]))[0]) if first[:, x].any() \
            else None
        vd.failure = describe(x, q, None, f"the cell's bound {vs[x]:.12g} exceeds V = "
                              f"{worst[x]:.12g} of its first state")
    vd.seconds = time.perf_counter() - t0
    return vd


__all__ = ["ValueClaim", "ValueVerdict", "check_value", "exact_ints", "CONDITIONS"]
