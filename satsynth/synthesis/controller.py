"""The refined controller C(s) = Ĉ(Q(s)) (paper Sec. 4.4, Thm. 5; SPEC §5, §9) and simulation.

:class:`Controller` holds the abstract controller as one input index per cell (−1: no input,
outside W̲) and refines it through the grid's cell locator Q. With the method's second step
(SPEC §9) it also holds ``reach_table``, the input maximising the lower bound on ``P(◇W̲)``
outside W̲ (−1 where that bound is 0), so that ``C`` is defined on all of ``{V > 0}``. Where no
input is defined it says so (``None``) rather than guessing. :func:`simulate` runs the closed
loop with noise drawn from the system's declared density on D (an autonomous system everywhere
in the region, a controlled one wherever it has an input).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Protocol

import numpy as np

from ..errors import InternalError, SpecError
from ..model.grid import Grid
from ..model.partition import Partition

NO_INPUT = -1


@dataclass
class Controller:
    """The abstract controller Ĉ as one input index per cell (``NO_INPUT`` outside W̲), refined to
    the continuous states through the grid's cell locator: ``C(s) = Ĉ(Q(s))`` (Thm. 5)."""

    grid: Grid | None
    inputs: list            # the input vectors (floats) or names
    table: np.ndarray       # int[N]: input index per cell, NO_INPUT outside W̲
    reach_table: np.ndarray | None = None   # int32[N]: step two's input outside W̲ (SPEC §9)
    #: int32[|Q|, N]: the controller with memory C(x, q) of a product run (SPEC §11), −1
    #: outside W̲; ``table`` then holds the input of the first state (x, δ(q_init, v)), v the
    #: lowest valuation of Labels(x)
    input_product: np.ndarray | None = None
    #: the cells of a refined run (issue 21): ``table`` is then over the partition's cells,
    #: ``grid`` is its base grid, and Q is the partition's locator
    partition: Partition | None = None

    @staticmethod
    def from_sets(per_input_masks: list[np.ndarray], grid, inputs) -> "Controller":
        """From one disjoint cell mask per input (what :func:`~satsynth.synthesis.fixpoints.controller`
        returns, as masks)."""
        n = len(per_input_masks[0])
        table = np.full(n, NO_INPUT, dtype=np.int32)
        for u, m in enumerate(per_input_masks):
            if (table[m] != NO_INPUT).any():
                raise InternalError(f"controller: the sets of inputs {int(table[m].max())} and {u} "
                                    "overlap (each cell has one input)")
            table[m] = u
        return Controller(grid, inputs, table)

    @property
    def domain(self) -> np.ndarray:
        """The cells with an input (W̲ for a synthesised controller)."""
        return self.table != NO_INPUT

    @property
    def reach_domain(self) -> np.ndarray:
        """The cells with an input: W̲, and {V > 0} once ``reach_table`` is set."""
        if self.reach_table is None:
            return self.domain
        return self.domain | (self.reach_table != NO_INPUT)

    def cell_input(self, ids: np.ndarray) -> np.ndarray:
        """Ĉ per cell id: the almost-sure input inside W̲, elsewhere step two's (if set)."""
        out = self.table[ids]
        if self.reach_table is not None:
            out = np.where(out == NO_INPUT, self.reach_table[ids], out)
        return out

    def input_index(self, states) -> np.ndarray:
        """Ĉ(Q(s)) as input indices (the almost-sure input inside W̲; outside, step two's
        input when ``reach_table`` is set), NO_INPUT where none is defined or s is outside the
        working region."""
        if self.grid is None:
            raise SpecError("controller", "a finite abstraction's controller has no states to "
                            "locate", "look the cell up in the controller's table")
        arr = np.asarray(states, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != self.grid.dim:
            raise SpecError("state", f"{arr.shape[-1] if arr.ndim else 0} coordinates for a "
                            f"{self.grid.dim}-dimensional state", f"give {self.grid.dim} numbers")
        ids = self.grid.cell_of(arr) if self.partition is None else \
            self.partition.locate(arr.reshape(-1, self.grid.dim)).reshape(arr.shape[:-1])
        out = np.full(ids.shape, NO_INPUT, dtype=np.int32)
        ok = ids >= 0
        out[ok] = self.cell_input(ids[ok])
        return out

    def __call__(self, state):
        """The input vector for one state, or ``None`` where no input is defined (outside W̲,
        and outside {V > 0} with step two)."""
        k = int(self.input_index(np.asarray(state, dtype=float)[None, :])[0])
        return None if k == NO_INPUT else self.inputs[k]

    def on_fine_grid(self) -> "Controller":
        """A refined run's controller as the same function on the finest grid reached (each fine
        cell takes its partition cell's input: ``Ĉ(Q(s))`` unchanged, since Q of the partition
        is the owner of the fine locator's cell); itself for a uniform run."""
        p = self.partition
        if p is None:
            return self
        own = p.owner()
        out = Controller(p.grid(), self.inputs, self.table[own])
        if self.reach_table is not None:
            out.reach_table = self.reach_table[own]
        if self.input_product is not None:
            out.input_product = self.input_product[:, own]
        return out

    def per_input_masks(self) -> list[np.ndarray]:
        """One cell mask per input."""
        return [self.table == u for u in range(len(self.inputs))]


class Memory(Protocol):
    """A controller's memory for :func:`closed_loop`: the automaton state q of SPEC §11 (one
    per trajectory, −1 once it stopped), started from and updated with the states reached, and
    the input it selects with the state (``MemoryController``)."""

    def start(self, states) -> np.ndarray: ...

    def advance(self, q: np.ndarray, states) -> np.ndarray: ...

    def input_index(self, states, q: np.ndarray) -> np.ndarray: ...


def simulate(system, controller: Controller, x0, steps: int, seed: int = 0,
             progress: Callable[[int, int], None] | None = None):
    """Closed-loop trajectories ``s⁺ = f(s, C(s)) + w``, w drawn from the system's declared
    density on D (``noise_model.sample``; uniform by default), from each row of x0.

    Returns ``(states[T+1, K, n], inputs[T, K], status[K])``; a trajectory stops (NaN after)
    when it leaves the working region (``"left-region"``) or reaches a state where the
    controller has no input (``"no-input"``); otherwise its status is ``"ok"``. The input is
    ``controller.input_index`` — the almost-sure input on W̲ and, where the controller has a
    step-two table, its input elsewhere. An autonomous system (one input) needs no choice: it
    runs everywhere in the region. ``progress(done, total)`` is told of every step.
    """
    states, used, status, _ = closed_loop(system, controller, x0, steps, seed, progress)
    return states, used, status


def closed_loop(system, controller: Controller | None, x0, steps: int, seed: int = 0,
                progress: Callable[[int, int], None] | None = None,
                memory: Memory | None = None):
    """The one closed loop of :func:`simulate` and of the controller with memory (SPEC §11):
    with ``memory`` the input is ``memory.input_index(s, q)`` and q follows every new state
    (``controller`` is then unused); returns ``(states, inputs, status, q[T+1, K])`` (q all −1
    without memory)."""
    rng = np.random.default_rng(seed)
    x = np.atleast_2d(np.asarray(x0, dtype=float))
    K, n = x.shape
    noise = system.noise_model
    autonomous = len(system.inputs) == 1
    states = np.full((steps + 1, K, n), np.nan)
    qs = np.full((steps + 1, K), -1, dtype=np.int64)
    used = np.full((steps, K), NO_INPUT, dtype=np.int32)
    status = np.array(["ok"] * K, dtype=object)
    alive = np.ones(K, dtype=bool)
    x = system.grid.wrap(x)
    q = memory.start(x) if memory is not None else qs[0]
    states[0], qs[0] = x, q
    for t in range(steps):
        cell = system.grid.cell_of(np.nan_to_num(x, nan=np.inf))
        if autonomous:
            k = np.where(cell >= 0, 0, NO_INPUT).astype(np.int32)
        elif memory is not None:
            k = memory.input_index(x, q)
        else:
            k = controller.input_index(np.nan_to_num(x, nan=np.inf))  # type: ignore[union-attr]
        stop_no = alive & (k == NO_INPUT) & (cell >= 0)
        stop_out = alive & (cell < 0)
        status[stop_no] = "no-input"
        status[stop_out] = "left-region"
        alive &= ~(stop_no | stop_out)
        if progress:
            progress(t, steps)
        if not alive.any():
            break
        nxt = np.full_like(x, np.nan)
        for u in np.unique(k[alive]):
            sel = alive & (k == u)
            nxt[sel] = system.f_float(int(u), x[sel])
        w = noise.sample(rng, K)
        x = system.grid.wrap(np.where(alive[:, None], nxt + w, np.nan))
        if memory is not None:
            q = np.where(alive, memory.advance(q, x), -1)
        used[t] = np.where(alive, k, NO_INPUT)
        states[t + 1], qs[t + 1] = x, q
    cell = system.grid.cell_of(np.nan_to_num(x, nan=np.inf))
    status[alive & (cell < 0)] = "left-region"
    if progress:
        progress(steps, steps)
    return states, used, status, qs
