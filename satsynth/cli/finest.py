"""A refined run (issue 21) seen on its finest grid, for the commands that move points:
``simulate``, ``plot`` and ``simulate --probability`` (docs/method.md, "Mixed cell sizes").

Every fine cell takes its partition cell's row — the input, the sets, the product sets and
step two's V and inputs (SPEC §9, with §11 on a product run). That is the same function of the
state: the partition's locator ``Q(s)`` is the owner of the fine locator's cell, so
``C(s) = Ĉ(Q(s))`` and ``P_s(◇W̲) ≥ V(Q(s))`` hold unchanged at every point of a fine cell,
which lies inside its partition cell.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..abstraction.refine import level_system
from ..model.partition import Partition
from ..model.system import System
from ..synthesis.controller import Controller
from ..synthesis.value import ProbabilityResult


@dataclass
class FineRun:
    """A refined run on its finest grid: the ``system`` on that grid, the ``controller`` (step
    two's ``reach_table`` outside W̲ when the run has one), the cell ``sets``, the product sets
    ``(|Q|, fine cells)`` (empty for a Büchi run), step two's ``probability`` (None without),
    the ``partition`` and ``valid`` (the fine cells whose base cell is a state cell: removed
    cells are never split)."""

    system: System
    controller: Controller
    sets: dict[str, np.ndarray]
    product_sets: dict[str, np.ndarray]
    probability: ProbabilityResult | None
    partition: Partition
    valid: np.ndarray


def fine_probability(pr: ProbabilityResult, own: np.ndarray) -> ProbabilityResult:
    """Step two's arrays per fine cell, ``own``: fine cell → partition cell."""
    def rows(x):
        return None if x is None else np.asarray(x)[..., own]
    return replace(pr, v_lower=rows(pr.v_lower), table=rows(pr.table),
                   v_product=rows(pr.v_product), table_product=rows(pr.table_product))


def on_finest_grid(run, system: System) -> FineRun:
    """The refined ``run`` (a :class:`~satsynth.formats.manifest.Run` with a partition) of
    ``system`` on its finest grid (the module docstring)."""
    part = run.partition()
    own = part.owner()
    ctrl = run.controller()
    pr = run.probability() if run.has("probability.npz") else None
    if pr is not None:   # outside W̲ step two's input (SPEC §9), per partition cell
        ctrl.reach_table = pr.table
    g = part.grid()     # a fine cell is a state iff its base cell is (never split)
    base = g.unflat(np.arange(g.size)) >> part.shift(0)
    product_sets = run.product_sets() if run.has("automaton.hoa") else {}
    return FineRun(level_system(system, part, part.depth), ctrl.on_fine_grid(),
                   {k: part.to_fine(v) for k, v in run.sets().items()},
                   {k: np.asarray(v)[:, own] for k, v in product_sets.items()},
                   None if pr is None else fine_probability(pr, own), part,
                   system.valid_mask()[system.grid.flat(base)])


__all__ = ["FineRun", "fine_probability", "on_finest_grid"]
