"""Step two against reality (SPEC §9): the empirical frequency of reaching W̲ versus the bound V.

From each of K start states the closed loop ``s⁺ = f(s, C(s)) + w`` — ``C`` the step-two
controller outside W̲, ``w`` drawn from the system's declared density — is run ``runs`` times for
at most ``horizon`` steps. A run succeeds when it enters W̲; it fails when it leaves the working
region, enters a removed cell, or reaches a cell without an input (V = 0 there, so the bound
promised nothing; any behaviour there keeps it valid). A horizon only lowers the frequency, so
the comparison can only raise false alarms, never hide an unsound bound.

Per start state, ``P(◇W̲) ≥ V(Q(s))`` must hold; the empirical frequency of ``runs`` Bernoulli
trials lies below ``V − 3 σ_binomial`` (``σ = sqrt(V(1−V)/runs)``) with probability ≈ 0.13 %
if it does. :func:`compare` reports the fraction of start states below that line: anything
clearly above 0.13 % is a soundness bug.

On a product run (SPEC §11; issue 18 item 8) the same loop runs the controller with memory,
success is entering ``W̲_product`` and the bound is ``V(Q(s_0), q_0)``
(:func:`reach_frequency`'s ``memory``), whose W̲ is where the spec then holds almost surely: so
the frequency also estimates a lower bound on ``P(spec)``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.system import System
from .controller import NO_INPUT, Controller, Memory


@dataclass
class ReachCheck:
    """Per start state: the state, its bound V, the successes out of ``runs``; and the
    aggregate (:meth:`summary`)."""

    x0: np.ndarray          # (K, n)
    v: np.ndarray           # (K,)
    hits: np.ndarray        # (K,) runs that reached W̲
    runs: int
    horizon: int
    unfinished: int         # runs still undecided at the horizon (counted as failures)

    @property
    def frequency(self) -> np.ndarray:
        """The empirical frequency of reaching W̲ per start state."""
        return self.hits / self.runs

    @property
    def below(self) -> np.ndarray:
        """Start states whose frequency is below ``V − 3 σ_binomial``."""
        sd = np.sqrt(self.v * (1 - self.v) / self.runs)
        return self.frequency < self.v - 3 * sd

    def summary(self) -> dict:
        """Aggregates: mean V and frequency, mean gap, fraction below ``V − 3σ``."""
        return {"states": int(len(self.v)), "runs": self.runs, "horizon": self.horizon,
                "mean_v": float(self.v.mean()) if len(self.v) else None,
                "mean_frequency": float(self.frequency.mean()) if len(self.v) else None,
                "median_gap": float(np.median(self.frequency - self.v)) if len(self.v) else None,
                "fraction_below_v_minus_3sigma": float(self.below.mean()) if len(self.v) else 0.0,
                "unfinished_runs": int(self.unfinished)}


def start_states(system: System, v_lower: np.ndarray, k: int, rng: np.random.Generator
                 ) -> np.ndarray:
    """K states drawn uniformly from the union of the cells with ``0 < V < 1`` (empty if none)."""
    ids = np.flatnonzero((v_lower > 0) & (v_lower < 1))
    if len(ids) == 0 or k == 0:
        return np.zeros((0, system.dim))
    pick = rng.choice(ids, size=k, replace=True)
    lo, hi = system.grid.cell_box(pick)
    return lo + (hi - lo) * rng.random(lo.shape)


def reach_frequency(system: System, controller: Controller | None, w_under: np.ndarray,
                    v_lower: np.ndarray, x0: np.ndarray, runs: int = 200,
                    horizon: int = 1000, seed: int = 0,
                    memory: Memory | None = None) -> ReachCheck:
    """Run the closed loop ``runs`` times from each row of ``x0`` (noise from the declared
    density) and count the runs that enter W̲ within ``horizon`` steps.

    With ``memory`` (a product run, SPEC §11 with §9: the controller with memory, step two's
    ``table_product`` outside W̲) the state is ``(s, q)``, q starting at ``δ(q_init, L(s_0))``
    and following the label of every new point; ``w_under`` and ``v_lower`` are then the
    product arrays ``(|Q|, cells)``, a run succeeds on entering ``W̲_product``, and each start
    state's bound is ``V(Q(s_0), q_0)`` of its own q_0 — at least the cell-level bound from
    the start (the minimum over the cell's labels), so the check is the sharper one."""
    rng = np.random.default_rng(seed)
    grid = system.grid
    noise = system.noise_model
    valid = system.valid_mask()
    K = len(x0)
    x = grid.wrap(np.repeat(np.asarray(x0, dtype=float), runs, axis=0))
    owner = np.repeat(np.arange(K), runs)
    hits = np.zeros(K, dtype=np.int64)
    ids0 = grid.cell_of(x0) if K else np.zeros(0, dtype=np.int64)
    q = np.zeros(len(x), dtype=np.int64) if memory is None else memory.start(x)
    c0 = np.maximum(ids0, 0)
    if memory is None:
        v = np.where(ids0 >= 0, v_lower[c0], 0.0) if K else np.zeros(0)
    else:       # each start's own q_0 (the rows of x are x0's, each repeated runs times)
        q0 = q[::runs] if K else np.zeros(0, dtype=np.int64)
        v = np.where((ids0 >= 0) & (q0 >= 0), v_lower[np.maximum(q0, 0), c0], 0.0) if K \
            else np.zeros(0)
    for _ in range(horizon + 1):
        if len(x) == 0:
            break
        cell = grid.cell_of(x)
        inside = cell >= 0
        c = np.maximum(cell, 0)
        ok = inside & valid[c]
        won = ok & (w_under[c] if memory is None else w_under[np.maximum(q, 0), c])
        np.add.at(hits, owner[won], 1)
        k = np.full(len(x), NO_INPUT, dtype=np.int32)
        go = ok & ~won
        k[go] = (controller.input_index(x[go]) if memory is None  # type: ignore[union-attr]
                 else memory.input_index(x[go], q[go]))
        alive = go & (k != NO_INPUT)
        x, owner, k, q = x[alive], owner[alive], k[alive], q[alive]
        nxt = np.empty_like(x)
        for u in np.unique(k):
            sel = k == u
            nxt[sel] = system.f_float(int(u), x[sel])
        x = grid.wrap(nxt + noise.sample(rng, len(x)))
        if memory is not None:
            q = memory.advance(q, x)
    return ReachCheck(np.asarray(x0, dtype=float), v, hits, runs, horizon, int(len(x)))
