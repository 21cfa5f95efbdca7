"""The cofactors of iterates' cube covers on the blocks of the code space (docs/sat-backend.md
"Blocks"; issue 20).

A block's query is cofactored to the block (:meth:`Circuits.block_part
<satsynth.algebra.sat_circuits.Circuits.block_part>`): the top index bits fixed. Most of what
it composes are the iterates' cube covers — every structural result is a cover whose cubes
each lie in one block — and composing a cover walks every cube of every block. The cofactor
of ``∨ cubes`` on a block is the cover of the cubes that meet the block, the block's literals
left out (a cube with a literal contradicting the block drops): :class:`BlockCovers` sorts a
noted cover's cubes by block once and seeds each block's composition memo with that cover,
so the composition stops there. The seeded formula is the same function of the free bits as
the composed one (the block's query, its simulation and its checks are unchanged; the
formula is smaller, and a block whose iterate has no cell folds to FALSE).

A hit query's block whose successor boxes can meet no target cube is FALSE (``hits`` keeps
only the cubes within the block's hull): :class:`BlockHulls` finds the blocks that are near
a target in one vectorised test, so the others' queries are not built (a μ-step's frontier
lies near a few of them).
"""
from __future__ import annotations

from typing import Iterable

import numpy as np

from .aig import AIG


class BlockCovers:
    """Noted cube covers (``lit`` is ``aig.cover(cubes)``) and their cofactors per block."""

    def __init__(self, aig: AIG):
        self.aig = aig
        self.noted: list[tuple[int, list]] = []
        self._seeded: dict[tuple, int] = {}         # block -> noted covers in its memo
        self._split: dict[int, dict] = {}           # cover literal -> block -> cubes

    def note(self, lit: int, cubes: list) -> None:
        """``lit`` is ``aig.cover(cubes)``: cofactor it per block from its cubes."""
        if lit >> 1:
            self.noted.append((lit, cubes))

    def seed(self, block: tuple, memo: dict) -> None:
        """Put every noted cover not yet in the block's composition memo (node → image
        literal) there as the cover of its cubes that meet the block."""
        seen = self._seeded.get(block, 0)
        for lit, cubes in self.noted[seen:]:
            if lit >> 1 not in memo:
                part = self.by_block(lit, cubes, block).get(block, ())
                memo[lit >> 1] = self.aig.cover(part) ^ (lit & 1)
        self._seeded[block] = len(self.noted)

    def by_block(self, lit: int, cubes: list, block: tuple) -> dict[tuple, list[tuple]]:
        """Per block (its literals, in the order of ``block``'s variables) the cubes that
        meet it, without the literals of the block's variables (remembered per cover)."""
        got = self._split.get(lit)
        if got is not None:
            return got
        vs = [abs(l) for l in block]
        bvars = set(vs)
        got = {}
        for cube in cubes:
            own = {abs(l): l for l in cube if abs(l) in bvars}
            rest = tuple(l for l in cube if abs(l) not in bvars)
            keys: list[tuple] = [()]
            for v in vs:
                keys = ([k + (own[v],) for k in keys] if v in own
                        else [k + (s,) for k in keys for s in (-v, v)])
            for k in keys:
                got.setdefault(k, []).append(rest)
        self._split[lit] = got
        return got


def spans_meet(span: np.ndarray, hull: np.ndarray) -> np.ndarray:
    """Per cube span ``(…, dim, 2)`` and hull ``(…, dim, 2)`` (broadcast): do they overlap in
    every dimension — the test by which ``Circuits.hits`` keeps a target cube in a block and
    :class:`BlockHulls` keeps a block in a query."""
    return np.asarray(((span[..., 0] <= hull[..., 1]) & (span[..., 1] >= hull[..., 0])).all(axis=-1))


class BlockHulls:
    """The hulls of the blocks' successor boxes (:meth:`Circuits.block_hull
    <satsynth.algebra.sat_circuits.Circuits.block_hull>`) per relation and input, as arrays
    over the blocks (``circuits``: anything with ``block_hull`` and ``spans``)."""

    def __init__(self, circuits, blocks: list):
        self.c, self.blocks = circuits, blocks
        self._arrays: dict[tuple, tuple] = {}

    def _hulls(self, rel: str, u: int) -> tuple[np.ndarray, np.ndarray]:
        """(has, hull): per block, does it have a non-empty box, and its hull (blocks, dim, 2)."""
        got = self._arrays.get((rel, u))
        if got is None:
            hs = [self.c.block_hull(rel, u, tuple(lits)) for lits, _ in self.blocks]
            dim = len(next((h for h in hs if h is not None), ((0, 0),)))
            has = np.array([h is not None for h in hs], dtype=bool)
            hull = np.array([h if h is not None else ((0, 0),) * dim for h in hs],
                            dtype=np.int64).reshape(len(hs), dim, 2)
            got = self._arrays[(rel, u)] = (has, hull)
        return got

    def near(self, rel: str, us: Iterable[int], cubes: list) -> np.ndarray:
        """Per block: can a non-empty box ``F_rel(x, u)`` of one of its cells, for some u of
        ``us``, meet a cube of ``cubes`` — the test ``hits`` makes inside the block, so a
        block that fails it has a FALSE hit formula for every u."""
        out = np.zeros(len(self.blocks), dtype=bool)
        span, named = self.c.spans(cubes)
        if not named:
            return out
        for u in us:
            has, hull = self._hulls(rel, u)
            for i in range(0, len(named), 512):      # (blocks, cubes, dim) at a time
                out |= spans_meet(span[None, i:i + 512], hull[:, None]).any(axis=1) & has
        return out


def seed_flags(circuits, block: tuple, memo: dict, exact: set[int]) -> None:
    """Seed a block's composition memo with every box relation's per-input flags (non-empty
    box, sink) as diagrams over the block's free bits (:meth:`BoundPredicates.flags_in_block
    <satsynth.algebra.sat_predicates.BoundPredicates.flags_in_block>`): the same function
    on the block's valid cells as composing the whole-space flags, whose diagrams span every
    x bit — composing them walked their cones once per block (VdP η = 0.05: 1 s of 256
    blocks × 4,700 gates). The memo is keyed by node and nodes are shared, so a flag node in
    ``exact`` (the cones of the validity circuits, which must compose to their exact
    cofactors: they are what makes the don't-cares harmless) is left to the composition."""
    preds = circuits.preds
    for r in preds.tables:
        for u in range(circuits.enc.n_inputs):
            flags = (circuits.fix_u(circuits.nonempty[r], u), circuits.fix_u(circuits.sink[r], u))
            for lit, local in zip(flags, preds.flags_in_block(r, u, block)):
                if lit >> 1 and lit >> 1 not in exact:     # (a constant flag needs nothing)
                    memo.setdefault(lit >> 1, local ^ (lit & 1))
