"""The refinement loop (issue 21): solve, split the undecided cells, solve again.

Round 0 is the base grid. Each round builds the abstraction on the current partition
(:func:`~satsynth.abstraction.refine.partition_abstraction`; Φ and the face decisions of a cell
are computed once, the first round that cell exists, and kept — the mapping of successors to
partition cells is redone every round, since a successor may have been split), solves SPEC §4
on it with :func:`~.pipeline.synthesize` (any backend: the relations are lists), and measures
``λ(W̲)/λ(W̄)`` by **volume**. It then splits every cell of ``W̄ ∖ W̲`` and the valid cells
within ``band`` layers of them, until ``rounds`` splits were made or a round gains less than
``until`` percentage points. What a round solves is a :class:`Solver`: the Büchi run here; a
spec with a parity automaton (SPEC §11) solves the product and splits its undecided cells
(:mod:`.refine_product`).

No warm start across rounds: Φ is natural ∩ centred ∩ mixed-monotone, and the centred form of
a sub-box is not in general inside the parent's, so the finer abstraction is not provably
monotone (its W̄ need not lie inside the old W̄ refined). Each round's W̲ is still warm-started
from that round's W̄ (SPEC §4, same result).
"""
from __future__ import annotations

import gc
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np

from ..abstraction.faces import FaceDecider
from ..abstraction.refine import LevelCache, partition_abstraction
from ..algebra.protocol import make_backend
from ..errors import InternalError, SpecError
from ..model.partition import Partition, parse_dims
from ..model.system import System
from . import fixpoints as fp
from .pipeline import SET_NAMES, RunResult, peak_memory_mb, synthesize
from .resources import automaton_states, available_memory, estimate, fmt_bytes

#: rounds a partition can take (levels are int8 and fine indices shift by the level)
MAX_ROUNDS = 60
#: bytes per cell of the finest grid reached: the fine cell → cell map and the finest level's
#: table (int64 each), the summed-area tables of a count on that level (int32, doubled along
#: a periodic dimension), the fine target masks — what grows with the depth, not the cells
PER_FINE_CELL = 48


@dataclass
class Round:
    """One round: cells per level, the volumes of W̲ and W̄ (in the region's units), their
    ratio, the cells whose Φ was computed this round, CPU and wall seconds, peak memory (MB)."""

    index: int
    cells: dict
    w_under: float
    w_over: float
    computed: int
    cpu: float
    wall: float
    memory_mb: float

    @property
    def ratio(self) -> float | None:
        """λ(W̲)/λ(W̄), None when W̄ is empty."""
        return self.w_under / self.w_over if self.w_over > 0 else None

    def line(self) -> str:
        """The one line printed per round."""
        cells = " ".join(f"L{k}:{v:,}" for k, v in sorted(self.cells.items()))
        r = f"{100 * self.ratio:.2f} %" if self.ratio is not None else "—"
        return (f"round {self.index}: cells {cells}  ratio {r}  Φ computed {self.computed:,}  "
                f"cpu {self.cpu:.2f} s  wall {self.wall:.2f} s  peak {self.memory_mb:.0f} MB")

    def as_dict(self) -> dict:
        """The ``refine.rounds`` entry of ``summary.json``."""
        return {"round": self.index, "cells": {str(k): v for k, v in self.cells.items()},
                "w_under_volume": self.w_under, "w_over_volume": self.w_over,
                "ratio": self.ratio, "computed": self.computed, "cpu": round(self.cpu, 4),
                "wall": round(self.wall, 4), "peak_memory_mb": round(self.memory_mb, 1)}


@dataclass
class RefinedRun:
    """The last round's :class:`RunResult` (masks over the partition's cells), the partition,
    and every round."""

    result: RunResult
    partition: Partition
    rounds: list[Round] = field(default_factory=list)
    stopped: str | None = None     # why the loop stopped before its rounds, or None

    def fine_sets(self) -> dict[str, np.ndarray]:
        """Every set of the last round seen on the finest grid reached (masks over its ids)."""
        return {k: self.partition.to_fine(v) for k, v in self.result.sets.items()}

    def controller_at(self, points) -> np.ndarray:
        """C(s) = Ĉ(Q(s)) (SPEC §5) with Q the partition's locator: input indices, -1 where
        there is none (outside W̲, or outside the region)."""
        cells = self.partition.locate(points)
        out = np.full(len(cells), -1, dtype=np.int64)
        ok = cells >= 0
        tab = self.result.controller.table[cells[ok]].astype(np.int64)
        out[ok] = np.where(tab >= 0, tab, -1)
        return out

    def summary(self) -> dict:
        """``summary.json`` of the refined run: the last round's summary, with volumes from the
        partition (every set's, the valid cells' as ``valid``, step two's), and ``refine``
        (rounds, cells by level)."""
        s = self.result.summary()
        vol = self.partition.volumes() * self.partition.base.cell_volume
        s["volume"] = {k: float(vol[m].sum()) for k, m in self.result.sets.items()
                       if k in SET_NAMES}      # (every set of the table: its cells differ in size)
        s["volume"]["valid"] = float(vol[self.result.abstraction.valid].sum())
        s["ratio"] = (s["volume"]["w_under"] / s["volume"]["w_over"]
                      if s["volume"]["w_over"] else None)
        pr = self.result.probability
        if pr is not None:     # step two's volumes too: of the partition cells (SPEC §9)
            s["probability"].update({k: v for k, v in pr.summary(
                self.result.sets["w_under"], self.result.sets["l_over"],
                self.result.abstraction.valid, vol).items() if k.startswith("volume_")})
        s["refine"] = {"rounds": [r.as_dict() for r in self.rounds],
                       "cells_by_level": {str(k): v for k, v in self.partition.counts().items()},
                       "dims": list(self.partition.dims), "depth": self.partition.depth,
                       "stopped": self.stopped}
        return s


@dataclass
class Solver:
    """What the loop solves on each round's abstraction: the Büchi run of SPEC §4 here; a spec
    with an automaton (SPEC §11) has its own (:class:`~.refine_product.ProductSolver`)."""

    system: System
    backend: str = "explicit"
    backend_options: dict | None = None

    def bounds(self, a, partition: Partition) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A round between: the cell masks W̲ and W̄ alone (both warm-started, as the pipeline
        does: W̄ from its body at full, W̲ from W̄) and the undecided cells the loop splits,
        here ``W̄ ∖ W̲``."""
        alg = make_backend(self.backend, a, **(self.backend_options or {}))
        bo = alg.from_mask(a.b_over)
        wo = fp.w_over(alg, bo, start=fp.w_over_start(alg, bo))
        wu = fp.w_under(alg, alg.from_mask(a.b_under), start=fp.w_under_start(alg, wo.set))
        wu_m, wo_m = alg.to_mask(wu.set).copy(), alg.to_mask(wo.set).copy()
        return wu_m, wo_m, wo_m & ~wu_m

    def whole(self, a, partition: Partition) -> RunResult:
        """The last round: every set, the controller, the certificate."""
        return synthesize(a, self.backend, True, name=self.system.name, extras=False,
                          backend_options=self.backend_options, tight=False)


def round_estimate(cells: int, n_inputs: int, dim: int, backends: Sequence[str], longest: int,
                   fine_cells: int, states: int = 1) -> int:
    """The memory estimate of one round on ``cells`` partition cells whose finest grid has
    ``fine_cells`` cells (longest side ``longest``): the run on its cells
    (:func:`~.resources.estimate`, with the automaton's ``states``) plus
    :data:`PER_FINE_CELL` per fine cell."""
    return estimate(cells, n_inputs, dim, backends, longest, states) + PER_FINE_CELL * fine_cells


def check_refine_options(system: System, rounds: int, band: int, until: float | None,
                         dims: Sequence[str] | None, memory_limit: int | None = None,
                         backends: Sequence[str] = ("explicit",),
                         max_cells: int | None = None) -> tuple[bool, ...]:
    """Refuse bad refinement options before any work (exit 2): negative counts, more rounds
    than levels a partition holds, a ``dims`` list that names no dimension, a missing one or
    one twice, a cell cap below the base grid, and a refinement whose memory estimate exceeds
    ``memory_limit`` — that of its round 0 (:func:`round_estimate` on the base grid), the one
    round every refinement runs: the rounds after it depend on the answers, so the loop
    refuses each before it is built (:func:`split_stop`, ``refine.stopped``) and never
    exceeds the limit (docs/method.md "The loop"). Returns the dimension mask."""
    if rounds < 0:
        raise SpecError("--refine", f"{rounds} is negative", "give a number of rounds ≥ 0")
    if rounds > MAX_ROUNDS:
        raise SpecError("--refine", f"{rounds} rounds: a partition holds {MAX_ROUNDS} levels",
                        f"give at most {MAX_ROUNDS} (each round halves the cells again)")
    if max_cells is not None and max_cells < system.grid.size:
        raise SpecError("--refine-max-cells", f"{max_cells:,} is below the "
                        f"{system.grid.size:,} cells of the base grid",
                        f"give at least {system.grid.size:,}, or a coarser --eta")
    if band < 0:
        raise SpecError("--refine-band", f"{band} is negative", "give a number of layers ≥ 0")
    if until is not None and not until >= 0:
        raise SpecError("--refine-until", f"{until} is not a percentage ≥ 0",
                        "give e.g. 0.5 (percentage points of the ratio)")
    mask = parse_dims(dims, system.state_names)
    if memory_limit is not None:
        g = system.grid
        need = round_estimate(g.size, len(system.inputs), system.dim, backends, max(g.n),
                              g.size, automaton_states(system))
        if need > memory_limit:
            raise SpecError("--refine", f"round 0 (the base grid, {g.size:,} cells) needs "
                            f"about {fmt_bytes(need)}, more than the "
                            f"{fmt_bytes(memory_limit)} allowed",
                            "give a coarser --eta, or raise --memory-limit")
    return mask


def split_stop(part: Partition, split: np.ndarray, n_inputs: int, backends: Sequence[str],
               max_cells: int | None, budget: int | None, states: int = 1) -> str | None:
    """Why splitting ``split`` must not happen (a sentence naming the option), or None: the
    new partition would have more than ``max_cells`` cells (``--refine-max-cells``), or its
    round's estimated memory (:func:`round_estimate`, with the automaton's ``states``) would
    exceed ``budget``."""
    r = int(sum(part.dims))
    cells = part.size + ((1 << r) - 1) * int(np.count_nonzero(split))
    deeper = bool((split & (part.level == part.depth)).any())
    fine = part.grid()
    fine_cells, longest = fine.size << (r if deeper else 0), max(fine.n) << int(deeper)
    what = f"splitting {int(np.count_nonzero(split)):,} cells would give {cells:,} cells"
    if max_cells is not None and cells > max_cells:
        return f"{what}, more than --refine-max-cells {max_cells:,}"
    need = round_estimate(cells, n_inputs, part.base.dim, backends, longest, fine_cells, states)
    if budget is not None and need > budget:
        return (f"{what} on a finest grid of {fine_cells:,}, about {fmt_bytes(need)}: more "
                f"than the {fmt_bytes(budget)} budget (--memory-limit)")
    return None


def refine_run(system: System, rounds: int, backend: str = "explicit", band: int = 0,
               until: float | None = None, dims: Sequence[str] | None = None,
               face_decider: FaceDecider | None = None, backend_options: dict | None = None,
               on_round: Callable[[Round], None] | None = None,
               progress: Callable[[int, int], None] | None = None,
               memory_limit: int | None = None, max_cells: int | None = None,
               solver: Solver | None = None, keep_phi: bool = False) -> RefinedRun:
    """Solve, split ``W̄ ∖ W̲`` (and ``band`` layers of neighbours), re-solve — ``rounds``
    times, or until the volume ratio gains less than ``until`` percentage points, or until the
    next split would exceed ``max_cells`` or the memory budget (``memory_limit``, else the
    memory available; :func:`split_stop`) — then the last round is solved whole and
    :attr:`RefinedRun.stopped` says why it stopped early (the module docstring).
    ``on_round`` gets each :class:`Round`, ``progress(done, rounds + 1)`` the loop's
    progress; ``solver`` what is solved per round (:class:`Solver`, the Büchi run, by
    default; a spec with ``[spec]`` needs :func:`~.refine_product.refine_product_run`);
    ``keep_phi`` keeps the last round's Φ on its abstraction (what step two reads,
    :func:`~.refine_probability.refined_step_two`). The cache of Φ and faces is freed before
    the last round is solved whole: nothing after the last abstraction reads it."""
    if solver is None:
        if system.omega is not None:
            raise SpecError("spec", "has [spec] (an automaton): the Büchi loop would ignore it",
                            "use satsynth.synthesis.refine_product.refine_product_run")
        solver = Solver(system, backend, backend_options)
    mask = check_refine_options(system, rounds, band, until, dims, memory_limit, (backend,),
                                max_cells)
    budget = memory_limit if memory_limit is not None else available_memory()
    stopped: str | None = None
    part = Partition.uniform(system.grid, mask)
    cache = LevelCache(system, face_decider=face_decider)
    out: list[Round] = []
    result: RunResult | None = None
    base_vol = system.grid.cell_volume
    t_loop, c_loop = time.perf_counter(), time.process_time()
    for r in range(rounds + 1):
        t, c = time.perf_counter(), time.process_time()
        before = cache.computed
        a = partition_abstraction(system, part, cache, keep_phi=keep_phi)
        a.info["name"] = system.name
        computed = cache.computed - before
        if r == rounds:      # the last round: every set, the controller, the certificate
            del cache        # (freed first: the solve is the run's memory peak)
            result = solver.whole(a, part)
            wu, wo = result.sets["w_under"], result.sets["w_over"]
        else:                # a round between: W̄ and W̲ decide what is split
            wu, wo, undecided = solver.bounds(a, part)
        vol = part.volumes() * base_vol
        rd = Round(r, part.counts(), float(vol[wu].sum()), float(vol[wo].sum()),
                   computed, time.process_time() - c,
                   time.perf_counter() - t, peak_memory_mb())
        out.append(rd)
        if on_round is not None:
            on_round(rd)
        if progress is not None:
            progress(r + 1, rounds + 1)
        if r == rounds:
            break
        split = part.neighbours(undecided, band) & a.valid
        gain = 100 * ((rd.ratio or 0.0) - (out[-2].ratio or 0.0)) if r > 0 else None
        if not split.any():
            stopped = "no undecided cell is left to split"
        elif until is not None and gain is not None and gain < until:
            stopped = (f"the ratio rose {gain:.2f} points this round, less than --refine-until "
                       f"{until:g}")
        else:
            stopped = split_stop(part, split, len(system.inputs), (backend,), max_cells, budget,
                                 automaton_states(system))
        if stopped is not None:     # this round is the last: solve it whole (the cache freed first)
            del cache
            result = solver.whole(a, part)
            break
        part, _ = part.split(split)
        del a, split, undecided      # this round's abstraction and backend (held in reference
        gc.collect()                 # cycles) go before the next round's are built
    if result is None:
        raise InternalError("the refinement loop ended without a result")
    result.system = system
    # the whole loop, the last solve included however the loop ended (the rounds' own times
    # leave out a solve that follows an early stop)
    result.times = {"refine_rounds": time.perf_counter() - t_loop, **result.times}
    result.cpu_times = {"refine_rounds": time.process_time() - c_loop, **result.cpu_times}
    return RefinedRun(result, part, out, stopped)
