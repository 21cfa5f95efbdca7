"""The controller with memory on the system (SPEC §11 "Controller"), and its closed loop.

A product run's controller is a table ``C(x, q)`` (``input_product``, ``(|Q|, cells)``, −1
outside W̲). On the system the automaton state is carried along the trajectory:
``q_0 = δ(q_init, L(s_0))`` and ``q_{k+1} = δ(q_k, L(s_{k+1}))``, and the input at step k is
``C(Q(s_k), q_k)``; with step two on the product (SPEC §9, :mod:`.product_value`), outside W̲
the step-two input ``σ(Q(s_k), q_k)``.

``L(s)`` is the valuation of the *point* s — proposition p holds iff s lies in one of p's closed
boxes — not of its cell. It is computed exactly in floats: for a double s and a rational bound b,
``s ≥ b`` iff ``s ≥ ⌈b⌉`` and ``s ≤ b`` iff ``s ≤ ⌊b⌋``, where ``⌈b⌉`` (``⌊b⌋``) is the least
double ≥ b (the greatest ≤ b), found once per bound from ``Fraction``. Since s lies in the
closure of its cell ``Q(s)``, ``L(s) ∈ Labels(Q(s))`` (SPEC §11 "Labels": p may be true iff the
closed cell meets P, may be false iff it is not inside P), so the automaton state tracked here is
always one of the resolutions ``R(q, x')`` the product accounts for.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Callable, Mapping, Sequence

import numpy as np

from ..errors import SpecError
from ..model.automata.parity import ParityAutomaton
from .controller import NO_INPUT, Controller, closed_loop


def _ceil_double(b: Fraction) -> float:
    """The least double ≥ b (exact: compared as rationals)."""
    d = float(b)
    if math.isfinite(d) and Fraction(d) < b:
        d = math.nextafter(d, math.inf)
    return d


def _floor_double(b: Fraction) -> float:
    """The greatest double ≤ b (exact)."""
    d = float(b)
    if math.isfinite(d) and Fraction(d) > b:
        d = math.nextafter(d, -math.inf)
    return d


class PointLabels:
    """``L(s)`` for points (module doc): per proposition of ``aps`` its closed boxes, with each
    rational bound replaced by the double that decides ``s ≥ lo`` / ``s ≤ hi`` exactly."""

    def __init__(self, aps: Sequence[str], boxes: Mapping[str, Sequence]):
        missing = [p for p in aps if p not in boxes]
        if missing:
            raise SpecError("labels", f"the automaton reads propositions without a label: "
                            f"{missing}", "label them in [labels]")
        self.aps = tuple(aps)
        self._boxes = []
        for p in self.aps:
            bs = []
            for lo, hi in boxes[p]:
                bs.append((np.array([_ceil_double(Fraction(v)) for v in lo]),
                           np.array([_floor_double(Fraction(v)) for v in hi])))
            self._boxes.append(bs)

    def valuation(self, states: np.ndarray) -> np.ndarray:
        """The valuation (bit k: ``aps[k]`` holds at the point) of each row of ``states``;
        rows with NaN carry no proposition (they are not states)."""
        s = np.atleast_2d(np.asarray(states, dtype=float))
        v = np.zeros(len(s), dtype=np.int64)
        for k, bs in enumerate(self._boxes):
            holds = np.zeros(len(s), dtype=bool)
            for lo, hi in bs:
                holds |= ((s >= lo) & (s <= hi)).all(axis=1)
            v |= holds.astype(np.int64) << k
        return v


@dataclass
class MemoryController:
    """``C(s, q)`` on the system (SPEC §11 "Controller"): the product table ``controller``'s
    ``input_product`` (and its step-two ``reach_product``, SPEC §9, outside W̲), the automaton,
    and the point labels that update q."""

    controller: Controller
    automaton: ParityAutomaton
    labels: PointLabels
    reach_product: np.ndarray | None = None     # int32 (|Q|, cells): step two's input

    def __post_init__(self):
        ip = self.controller.input_product
        if ip is None:
            raise SpecError("controller", "has no input_product (not a product run)",
                            "give the run of a spec with [spec]")
        if ip.shape[0] != self.automaton.n_states:
            raise SpecError("controller", f"input_product has {ip.shape[0]} automaton states, "
                            f"the automaton {self.automaton.n_states}", "rerun `satsynth run`")
        if self.controller.grid is None:
            raise SpecError("controller", "a finite abstraction's controller has no states to "
                            "locate", "look the cell up in input_product")

    @staticmethod
    def of(controller: Controller, automaton: ParityAutomaton, label_boxes: Mapping[str, Sequence],
           reach_product: np.ndarray | None = None) -> "MemoryController":
        """From a product run's controller, its automaton and the spec's label boxes
        (``OmegaSpec.label_map()``)."""
        return MemoryController(controller, automaton, PointLabels(automaton.aps, label_boxes),
                                reach_product)

    def start(self, states) -> np.ndarray:
        """``q_0 = δ(q_init, L(s_0))`` per row (−1 for a NaN row)."""
        s = np.atleast_2d(np.asarray(states, dtype=float))
        q = np.asarray(self.automaton.delta[self.automaton.init])[self.labels.valuation(s)]
        return np.where(np.isnan(s).any(axis=1), -1, q)

    def advance(self, q: np.ndarray, states) -> np.ndarray:
        """``q_{k+1} = δ(q_k, L(s_{k+1}))`` per row (−1 stays −1, and a NaN row gives −1)."""
        s = np.atleast_2d(np.asarray(states, dtype=float))
        v = self.labels.valuation(s)
        nxt = np.asarray(self.automaton.delta)[np.maximum(q, 0), v]
        return np.where((q < 0) | np.isnan(s).any(axis=1), -1, nxt)

    def input_index(self, states, q: np.ndarray) -> np.ndarray:
        """``C(Q(s), q)`` as input indices (the almost-sure input inside W̲, the step-two
        input outside when set); NO_INPUT where none is defined or s is outside the region."""
        s = np.atleast_2d(np.asarray(states, dtype=float))
        grid = self.controller.grid
        ids = grid.cell_of(np.nan_to_num(s, nan=np.inf))   # type: ignore[union-attr]
        out = np.full(len(s), NO_INPUT, dtype=np.int32)
        ok = (ids >= 0) & (q >= 0)
        ip = self.controller.input_product
        out[ok] = ip[q[ok], ids[ok]]                       # type: ignore[index]
        if self.reach_product is not None:
            r = self.reach_product[q[ok], ids[ok]]
            out[ok] = np.where(out[ok] == NO_INPUT, r, out[ok])
        return out


def simulate_memory(system, mc: MemoryController, x0, steps: int, seed: int = 0,
                    progress: Callable[[int, int], None] | None = None):
    """The closed loop with memory ``s⁺ = f(s, C(s, q)) + w`` (SPEC §11), q updated with the
    label of every new state: :func:`.controller.closed_loop` with ``mc`` as its memory (same
    noise, statuses and stopping rules; an autonomous system runs everywhere in the region),
    and returns the automaton states too: ``(states[T+1, K, n], inputs[T, K], status[K],
    q[T+1, K])`` (q −1 after a trajectory stops)."""
    return closed_loop(system, None, x0, steps, seed, progress, memory=mc)


def last_half_priority(automaton: ParityAutomaton, qs: np.ndarray) -> tuple[np.ndarray,
                                                                            np.ndarray]:
    """Per trajectory (column of ``qs``, −1 after it stopped): the largest priority among the
    automaton states of the last half of its states (from index ⌊n/2⌋ of its n), and whether it
    is even — the finite-horizon view of "max even" (SPEC §11 "Automaton")."""
    pri = np.asarray(automaton.priority)
    K = qs.shape[1]
    top = np.full(K, -1, dtype=np.int64)
    for k in range(K):
        seq = qs[:, k]
        seq = seq[seq >= 0]
        if len(seq):
            top[k] = int(pri[seq[len(seq) // 2:]].max())
    return top, (top >= 0) & (top % 2 == 0)


__all__ = ["MemoryController", "PointLabels", "last_half_priority", "simulate_memory"]
