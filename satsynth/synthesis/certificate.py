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
(:func:`satsynth.synthesis.fixpoints.controller` with ``levels``).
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


def from_levels(w_under: np.ndarray, b_under: np.ndarray, table: np.ndarray,
                level_masks: list[np.ndarray], info: dict | None = None) -> Certificate:
    """The certificate of a run: rank 0 on ``B̲ ∩ W̲``, rank j on the cells outside B̲ that
    entered Z at Kleene iteration j of the last outer iteration (``level_masks[j - 1]``)."""
    w = np.asarray(w_under, dtype=bool)
    rank = np.full(len(w), NO_RANK, dtype=np.int32)
    rank[w & np.asarray(b_under, dtype=bool)] = 0
    for j, m in enumerate(level_masks, start=1):
        m = np.asarray(m, dtype=bool)
        if (rank[m] != NO_RANK).any():
            raise InternalError(f"certificate: a cell entered Z twice (level {j})")
        rank[m] = j
    missing = np.flatnonzero(w & (rank == NO_RANK))
    if len(missing):
        raise InternalError(f"certificate: cells of W̲ without a level: {missing[:10]}")
    t = np.asarray(table, dtype=np.int32)
    if ((t != NO_INPUT) != w).any():
        raise InternalError("certificate: the controller's domain is not W̲")
    return Certificate(w.copy(), t.copy(), rank, None, dict(info or {}))
