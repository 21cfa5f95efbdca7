"""The refined controller C(s) = Ĉ(Q(s)) (paper Sec. 4.4, Thm. 5; SPEC §5) and simulation.

:class:`Controller` holds the abstract controller as one input index per cell (−1: no input,
outside W̲) and refines it through the grid's cell locator Q. Outside W̲ it says so (``None``)
rather than guessing. :func:`simulate` runs the closed loop with noise drawn uniformly from D.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import InternalError, SpecError
from ..model.grid import Grid

NO_INPUT = -1


@dataclass
class Controller:
    """The abstract controller Ĉ as one input index per cell (``NO_INPUT`` outside W̲), refined to
    the continuous states through the grid's cell locator: ``C(s) = Ĉ(Q(s))`` (Thm. 5)."""

    grid: Grid | None
    inputs: list            # the input vectors (floats) or names
    table: np.ndarray       # int[N]: input index per cell, NO_INPUT outside W̲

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

    def input_index(self, states) -> np.ndarray:
        """Ĉ(Q(s)) as input indices, NO_INPUT where s is outside W̲ or the working region."""
        if self.grid is None:
            raise SpecError("controller", "a finite abstraction's controller has no states to "
                            "locate", "look the cell up in the controller's table")
        ids = self.grid.cell_of(states)
        out = np.full(ids.shape, NO_INPUT, dtype=np.int32)
        ok = ids >= 0
        out[ok] = self.table[ids[ok]]
        return out

    def __call__(self, state):
        """The input vector for one state, or ``None`` outside W̲ (no input is defined there)."""
        k = int(self.input_index(np.asarray(state, dtype=float)[None, :])[0])
        return None if k == NO_INPUT else self.inputs[k]

    def per_input_masks(self) -> list[np.ndarray]:
        """One cell mask per input."""
        return [self.table == u for u in range(len(self.inputs))]


def simulate(system, controller: Controller, x0, steps: int, seed: int = 0,
             progress: Callable[[int, int], None] | None = None):
    """Closed-loop trajectories ``s⁺ = f(s, C(s)) + w``, w uniform on D, from each row of x0.

    Returns ``(states[T+1, K, n], inputs[T, K], status[K])``; a trajectory stops (NaN after)
    when it has no input (outside W̲) or leaves the working region; ``status`` is
    ``"ok"``, ``"no-input"`` or ``"left-region"``. ``progress(done, total)`` is called after
    every step (and once more at the end).
    """
    rng = np.random.default_rng(seed)
    x = np.atleast_2d(np.asarray(x0, dtype=float))
    K, n = x.shape
    d_lo = np.array([float(v) for v in system.noise[0]])
    d_hi = np.array([float(v) for v in system.noise[1]])
    states = np.full((steps + 1, K, n), np.nan)
    used = np.full((steps, K), NO_INPUT, dtype=np.int32)
    status = np.array(["ok"] * K, dtype=object)
    alive = np.ones(K, dtype=bool)
    x = system.grid.wrap(x)
    states[0] = x
    for t in range(steps):
        k = controller.input_index(x)
        cell = system.grid.cell_of(x)
        stop_no = alive & (k == NO_INPUT) & (cell >= 0)
        stop_out = alive & (cell < 0)
        status[stop_no] = "no-input"
        status[stop_out] = "left-region"
        alive &= ~(stop_no | stop_out)
        if not alive.any():
            break
        nxt = np.full_like(x, np.nan)
        for u in np.unique(k[alive]):
            sel = alive & (k == u)
            nxt[sel] = system.f_float(int(u), x[sel])
        w = rng.uniform(d_lo, d_hi, size=x.shape)
        x = system.grid.wrap(np.where(alive[:, None], nxt + w, np.nan))
        used[t] = np.where(alive, k, NO_INPUT)
        states[t + 1] = x
        if progress:
            progress(t + 1, steps)
    if progress:
        progress(steps, steps)
    cell = system.grid.cell_of(np.nan_to_num(x, nan=np.inf))
    status[alive & (cell < 0)] = "left-region"
    return states, used, status
