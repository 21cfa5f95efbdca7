"""The certificate of a run's almost-sure claim: ``(W̲, C, r)`` (SPEC §10; docs/checking.md).

A :class:`Certificate` is plain data — masks and tables over cell ids — so that any tool can
write one (``certificate.npz``, :mod:`satsynth.formats.certificate`) and an independent
checker (:mod:`satsynth.verify.check`) can verify it without the fixed-point code:

* ``w_under`` — W̲, a cell mask;
* ``table`` — the controller, one input index per cell (``NO_INPUT`` = −1 outside W̲);
* ``rank`` — r, per cell of W̲ the μ-level at which it enters Z in the last outer iteration of
  W̲'s ν-loop (0 exactly on B̲ ∩ W̲), −1 outside W̲;
* ``allowed`` — optionally, every input the controller may use per cell (bool ``[N, U]``); a
  controller imported from SCOTS may allow several, and then each of them must satisfy
  closure and progress. Without it the allowed inputs are ``{table[x]}``.

:func:`from_levels` builds one from the controller replay's levels
(:func:`satsynth.synthesis.fixpoints.controller` with ``levels``, a :class:`LevelRanks`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InternalError
from .controller import NO_INPUT

#: the rank of a cell outside W̲ (and of a cell of W̲ that a certificate leaves unranked)
NO_RANK = -1


@dataclass
class Certificate:
    """``(W̲, C, r)`` over cell ids (module docstring), with optional allowed-input sets."""

    w_under: np.ndarray                 # bool[N]
    table: np.ndarray                   # int32[N], NO_INPUT outside W̲
    rank: np.ndarray                    # int32[N], NO_RANK outside W̲
    allowed: np.ndarray | None = None   # bool[N, U] or None: {table[x]}
    info: dict = field(default_factory=dict)

    @property
    def n_ranks(self) -> int:
        """The largest rank R plus one (0 for an empty W̲)."""
        w = np.asarray(self.w_under, dtype=bool)
        return int(self.rank[w].max()) + 1 if w.any() else 0

    def allowed_inputs(self, n_inputs: int) -> np.ndarray:
        """Per cell and input: may the controller use it there (bool ``[N, U]``) — the given
        sets, or ``{table[x]}`` inside W̲."""
        if self.allowed is not None:
            return np.asarray(self.allowed, dtype=bool)
        t = np.asarray(self.table)
        out = np.zeros((len(t), n_inputs), dtype=bool)
        ids = np.flatnonzero((t >= 0) & (t < n_inputs))
        out[ids, t[ids]] = True
        return out


class LevelRanks:
    """The controller replay's μ-levels as they come (``append``, as on a list: what
    :func:`satsynth.synthesis.fixpoints.controller` takes as ``levels``), written at once into
    one rank array — level j's cells get rank j — instead of kept as one mask per level (on
    VdP refined, 104 masks of 420 k cells: 42 MB at the run's peak; issue 21). ``to_mask``
    turns a set of the backend into a cell mask."""

    def __init__(self, n_cells: int, to_mask=None):
        self.rank = np.full(n_cells, NO_RANK, dtype=np.int32)
        self.count = 0
        self._to_mask = to_mask if to_mask is not None else (lambda m: m)

    def append(self, level) -> None:
        """Rank ``count + 1`` on the cells of ``level`` (a set of the backend, or a cell
        mask; a cell entering Z twice is a bug)."""
        self.count += 1
        m = np.asarray(level if isinstance(level, np.ndarray) else self._to_mask(level),
                       dtype=bool)
        if (self.rank[m] != NO_RANK).any():
            raise InternalError(f"certificate: a cell entered Z twice (level {self.count})")
        self.rank[m] = self.count


def from_levels(w_under: np.ndarray, b_under: np.ndarray, table: np.ndarray,
                levels: LevelRanks | list[np.ndarray], info: dict | None = None) -> Certificate:
    """The certificate of a run: rank 0 on ``B̲ ∩ W̲``, rank j on the cells outside B̲ that
    entered Z at Kleene iteration j of the last outer iteration (``levels``: the replay's
    :class:`LevelRanks`, or its masks, ``levels[j - 1]``)."""
    if not isinstance(levels, LevelRanks):
        got = LevelRanks(len(w_under))
        for m in levels:
            got.append(m)
        levels = got
    w = np.asarray(w_under, dtype=bool)
    rank = levels.rank.copy()
    start = w & np.asarray(b_under, dtype=bool)
    if (rank[start] != NO_RANK).any():
        raise InternalError("certificate: a cell of B̲ ∩ W̲ entered Z at a level")
    rank[start] = 0
    missing = np.flatnonzero(w & (rank == NO_RANK))
    if len(missing):
        raise InternalError(f"certificate: cells of W̲ without a level: {missing[:10]}")
    if (rank[~w] != NO_RANK).any():
        raise InternalError("certificate: a cell outside W̲ entered Z")
    t = np.asarray(table, dtype=np.int32)
    if ((t != NO_INPUT) != w).any():
        raise InternalError("certificate: the controller's domain is not W̲")
    return Certificate(w.copy(), t.copy(), rank, None, dict(info or {}))
