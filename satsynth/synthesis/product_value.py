"""Step two on the product (SPEC §9 with §11; issue 18 item 8): a lower bound on ``P(◇W̲)`` on
the product interval MDP, hence on ``P(spec)``, per product state and per cell from the start.

**The product interval MDP.** From ``(x, q)`` under ``u`` the next cell is ``j`` with
probability in ``[p_lo(x,u,j), p_hi(x,u,j)]`` (the bounds of SPEC §9, which do not depend on q;
``φ`` has value 0), and then the automaton reads the new point's label: ``q' = δ(q, L(s'))`` for
some ``q' ∈ R(q, j) = {δ(q, v) : v ∈ Labels(j)}``. Which one depends on where in ``j`` the point
lands; nothing bounds the probability of each, so the bound must hold for every resolution,
and the successor ``j`` counts with ``W_q(j) = min_{q' ∈ R(q,j)} V(j, q')``. That is sound:
given that the point lands in ``j``, the conditional expectation of ``V(j, q')`` over whatever
distribution of resolutions the dynamics make is at least the minimum. Hence

    ``V(x, q) = max_u min_{p ∈ [p_lo, p_hi], Σp = 1} Σ_j p_j · min_{q' ∈ R(q,j)} V(j, q')``,

with ``V = 1`` on ``W̲`` (product), ``0`` on φ, removed cells and ``L̄`` (product). Per q this
is the interval MDP of :mod:`.value` whose successor values are ``W_q`` — a successor ``j`` is
fixed at 1 when every resolution is in W̲, at 0 when one is 0 (φ, L̄), variable otherwise —
so the dual evaluation (every iterate a sound lower bound, in floats) and the update rule
(value and input change only on a strict raise: ``V ≤ T_σ V`` and every state with ``V > 0``
in σ's attractor of W̲, now whatever the resolutions) carry over unchanged: ``W_q`` is monotone
in V. With the controller with memory — ``C(x, q)`` on W̲, step two's ``σ(x, q)`` outside —
``P_{(s, q)}(◇W̲) ≥ V(Q(s), q)``, and from W̲ the spec holds a.s. (SPEC §11), so
``P(spec) ≥ V``.

**From the start.** A trajectory from ``s_0`` begins in ``(Q(s_0), δ(q_init, L(s_0)))``; its
label is one of ``Labels(x)``, so the cell-level bound is
``V(x) = min_{v ∈ Labels(x)} V(x, δ(q_init, v))`` (1 exactly on the cell-level W̲).
"""
from __future__ import annotations

import time
from typing import Callable

import numpy as np

from ..abstraction.core import Abstraction
from ..abstraction.probability import pair_edges
from ..errors import InternalError
from ..model.automata.parity import ParityAutomaton
from ..model.noise import NoiseModel
from .controller import NO_INPUT
from .value import (DEFAULT_MAX_ITERATIONS, DEFAULT_TOLERANCE, ProbabilityResult, assemble_imdp,
                    check_bounds_available, check_options)


def resolution_min(aut: ParityAutomaton, masks: np.ndarray, v_full: np.ndarray) -> np.ndarray:
    """``W[q, j] = min_{v ∈ Labels(j)} v_full[δ(q, v), j]`` (1 where j has no valuation: a
    removed cell, whose value is set apart as φ's)."""
    Q, n = v_full.shape
    out = np.ones((Q, n))
    delta = np.asarray(aut.delta)
    for q in range(Q):
        for v in range(masks.shape[0]):
            m = masks[v]
            out[q, m] = np.minimum(out[q, m], v_full[delta[q, v], m])
    return out


def product_reach_probability(a: Abstraction, aut: ParityAutomaton, masks: np.ndarray,
                              w_under: np.ndarray, l_over: np.ndarray,
                              noise: NoiseModel | None, tolerance: float = DEFAULT_TOLERANCE,
                              max_iterations: int = DEFAULT_MAX_ITERATIONS,
                              method: str = "sort",
                              progress: Callable[[int, float], None] | None = None
                              ) -> ProbabilityResult:
    """Step two on the product (module doc). ``masks[v]``: the cells with ``v ∈ Labels(x)``;
    ``w_under``, ``l_over``: the product sets ``(|Q|, cells)``. Returns a
    :class:`~.value.ProbabilityResult` whose ``v_product`` / ``table_product`` are
    ``(|Q|, cells)`` and whose cell-level ``v_lower`` is the bound from the start (``table``:
    the step-two input of the first state ``(x, δ(q_init, v))``, v the lowest valuation, where
    the cell-level bound is positive and the cell is outside the cell-level W̲)."""
    check_options(tolerance, max_iterations, method)
    check_bounds_available(a)
    c0 = time.process_time()
    Q, U, n = aut.n_states, a.n_inputs, a.n_cells
    valid = np.asarray(a.valid, dtype=bool)
    wu = np.asarray(w_under, dtype=bool) & valid
    mid = valid & ~wu & ~np.asarray(l_over, dtype=bool)
    delta = np.asarray(aut.delta)
    # per q: the successors j fixed at 1 (every resolution in W̲), variable, or 0
    one = np.zeros((Q, n), dtype=bool)
    var = np.zeros((Q, n), dtype=bool)
    for q in range(Q):
        all_one = valid.copy()
        any_zero = ~valid
        for v in range(masks.shape[0]):
            m = masks[v]
            q2 = delta[q, v]
            all_one &= ~m | wu[q2]
            any_zero |= m & ~wu[q2] & ~mid[q2]
        one[q] = all_one & valid
        var[q] = valid & ~all_one & ~any_zero
    cells = np.flatnonzero(mid.any(axis=0))
    row_of_cell = np.full(n, -1, dtype=np.int64)
    row_of_cell[cells] = np.arange(len(cells))
    pairs = (cells[:, None] * U + np.arange(U)[None, :]).reshape(-1)
    chunks, out_lo, out_hi = pair_edges(a, pairs, noise)
    parts = [tuple(np.asarray(c) for c in ch) for ch in chunks]
    er, ec, el, eh = (np.concatenate([p[i] for p in parts]) if parts else
                      np.zeros(0, np.int64 if i < 2 else float) for i in range(4))
    imdps, ids = [], []
    for q in range(Q):
        mq = np.flatnonzero(mid[q])
        prow = (row_of_cell[mq][:, None] * U + np.arange(U)[None, :]).reshape(-1)
        new_row = np.full(len(pairs), -1, dtype=np.int64)
        new_row[prow] = np.arange(len(prow))
        keep = new_row[er] >= 0
        pos = np.where(var[q], np.arange(n), -1)
        chunk = [(new_row[er[keep]], ec[keep], el[keep], eh[keep])]
        imdps.append(assemble_imdp(len(prow), chunk, out_lo[prow], out_hi[prow], pos, one[q]))
        ids.append(mq)
    c1 = time.process_time()
    v_full = wu.astype(float)
    sigma = np.full((Q, n), NO_INPUT, dtype=np.int32)
    residual, it = 0.0, 0
    for it in range(1, max_iterations + 1):
        w = resolution_min(aut, masks, v_full)
        residual = 0.0
        new = v_full.copy()
        for q in range(Q):
            imdp, mq = imdps[q], ids[q]
            if not len(mq):
                continue
            best, arg = imdp.best(w[q], method, U)
            cur = v_full[q, mq]
            up = best > cur
            if up.any():
                residual = max(residual, float((best[up] - cur[up]).max()))
                new[q, mq[up]] = best[up]
                sigma[q, mq[up]] = arg[up]
        v_full = new
        if progress is not None:
            progress(it, residual)
        if residual < tolerance:
            break
    c2 = time.process_time()
    if (v_full > 1).any() or (v_full < 0).any():
        raise InternalError("product value iteration left [0, 1]")
    table_product = np.where(v_full > 0, sigma, NO_INPUT).astype(np.int32)
    table_product[wu] = NO_INPUT
    # from the start: the worst first state of each cell (SPEC §11 "Cells")
    v_cell = np.ones(n)
    first = np.full(n, -1, dtype=np.int64)
    for v in range(masks.shape[0] - 1, -1, -1):   # the lowest valuation last: it stays
        m = masks[v]
        q0 = int(delta[aut.init, v])
        v_cell[m] = np.minimum(v_cell[m], v_full[q0, m])
        first[m] = q0
    v_cell[~valid] = 0.0
    table = np.full(n, NO_INPUT, dtype=np.int32)
    ok = (first >= 0) & (v_cell > 0) & (v_cell < 1)
    table[ok] = table_product[first[ok], np.flatnonzero(ok)]
    stats = {"band_pairs": int(sum(m.R for m in imdps)),
             "band_fo_successors": int(sum(m.n_edges for m in imdps)),
             "variable_edges": int(sum(len(m.row) for m in imdps)),
             "rows_resorted": int(sum(m.resorted for m in imdps)),
             "cpu_per_iteration": (c2 - c1) / max(it, 1), "automaton_states": Q}
    res = ProbabilityResult(v_cell, table, float(tolerance), int(max_iterations), it, residual,
                            None if noise is None or a.grid is None else noise.describe(),
                            method, {"bounds": c1 - c0, "iterate": c2 - c1}, stats)
    res.v_product = v_full
    res.table_product = table_product
    return res


__all__ = ["product_reach_probability", "resolution_min"]
