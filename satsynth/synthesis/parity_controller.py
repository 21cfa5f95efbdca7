"""The controller with memory of SPEC §11 "Controller": ``C(x, q)`` on the product, by a replay of
the last pass of W̲'s nested fixed point (:mod:`.parity`).

The *rank* of a product state is the vector of the μ-iteration counts at the odd levels,
outermost first (levels d−1, d−3, …, 1), in the last pass: with Y_d = W̲, every ν-loop at its
fixed point (given the levels above it) and every μ-loop replayed iterate by iterate, the body
is evaluated in lexicographic order of the counts. A state gets, at the first evaluation of
the body that contains it — its lexicographically least rank — the lowest-index input u that
realises one of the terms of its class there (``Cpre(Y_i)`` or ``Apre(Y_{j+1}, Y_j)``, j odd,
``i ≤ j < d``, for that u).

Why it keeps W̲: in the last pass every variable is inside W̲ (a μ iterate lies in the μ-loop's
result, a ν-loop's value is the set it returns, and level d returns W̲), so Fo with every
resolution stays in W̲. :func:`parity_controller` checks it, per input, and raises
:class:`InternalError` otherwise.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from ..errors import InternalError
from .parity import MU, NU, solve_level, w_under_spec, w_under_terms

#: no input (outside W̲)
NO_INPUT = -1


@dataclass
class ParityController:
    """``input_product[q, x]`` = the input of product state (x, q), −1 outside W̲;
    :attr:`ranks` ``[q, x]`` its rank (μ counts at the odd levels d−1, d−3, …, 1; 0 outside
    W̲), decoded from the replay's rank sets when first asked for (a run does not need them)."""

    input_product: np.ndarray
    rank_source: Callable[[], np.ndarray]
    seconds: float = 0.0

    @cached_property
    def ranks(self) -> np.ndarray:
        """The rank vectors per product state (class doc)."""
        return self.rank_source()

    def input(self, q: int, x: int) -> int:
        """C(x, q), or −1."""
        return int(self.input_product[q, x])


def parity_controller(alg, C, w) -> ParityController:
    """The canonical controller of SPEC §11 on W̲ = ``w`` (the fixed point of
    :func:`~.parity.w_under_parity` on the same ``alg`` and classes ``C``)."""
    t0 = time.perf_counter()
    r = _Replay(alg, C, w)
    got = r.replay(len(C) - 1, [None] * len(C), {})
    if not alg.equal(got, w) or not alg.equal(r.assigned, w):
        raise InternalError("parity controller: the replay did not reproduce W̲ (is the given "
                            "set the fixed point?)")
    for u in range(alg.n_inputs):
        mine = r.table.input_set(u)
        if not alg.subset(mine, alg.cpre("fo", w, u=u, within=mine)):
            raise InternalError(f"parity controller: input {u} leaves W̲ from a state of W̲")
    return ParityController(r.table.inputs(), r.table.ranks, time.perf_counter() - t0)


class _Decoded:
    """The controller's table as arrays, written as the replay goes (``to_mask`` is cheap:
    explicit, sat)."""

    def __init__(self, alg, shape, n_odd: int):
        self.alg = alg
        self.table = np.full(shape, NO_INPUT, dtype=np.int64)
        self._ranks = np.zeros(shape + (n_odd,), dtype=np.int64)

    def rank(self, states, vec: list[int]) -> None:
        self._ranks[self.alg.to_mask(states)] = vec

    def input(self, states, u: int) -> None:
        self.table[self.alg.to_mask(states)] = u

    def input_set(self, u: int):
        return self.alg.from_mask(self.table == u)

    def inputs(self) -> np.ndarray:
        return self.table

    def ranks(self) -> np.ndarray:
        return self._ranks


class _Symbolic(_Decoded):
    """The controller's table as sets until the end: one set per input, the ranks in binary
    (one set per bit), each decoded once (``to_mask`` walks a diagram: bdd)."""

    def __init__(self, alg, shape, n_odd: int):
        super().__init__(alg, shape, n_odd)
        self.per_input = [alg.empty() for _ in range(alg.n_inputs)]
        self.bits: list[list] = [[] for _ in range(n_odd)]   # [k][b]: bit b of rank k set

    def rank(self, states, vec: list[int]) -> None:
        alg = self.alg
        for c, bits in zip(vec, self.bits):
            bits.extend(alg.empty() for _ in range(c.bit_length() - len(bits)))
            for b in range(c.bit_length()):
                if (c >> b) & 1:
                    bits[b] = alg.union(bits[b], states)

    def input(self, states, u: int) -> None:
        self.per_input[u] = self.alg.union(self.per_input[u], states)

    def input_set(self, u: int):
        return self.per_input[u]

    def inputs(self) -> np.ndarray:
        for u, s in enumerate(self.per_input):
            if not self.alg.is_empty(s):
                self.table[self.alg.to_mask(s)] = u
        return self.table

    def ranks(self) -> np.ndarray:
        for k, bits in enumerate(self.bits):
            for b, s in enumerate(bits):
                if not self.alg.is_empty(s):
                    self._ranks[..., k] |= self.alg.to_mask(s).astype(np.int64) << b
        return self._ranks


class _Replay:
    """The last pass of W̲'s nested fixed point, level by level (module doc)."""

    def __init__(self, alg, C, w):
        self.alg, self.C, self.w = alg, C, w
        self.spec = w_under_spec(alg, C)
        self.d = d = len(C) - 1
        self.odd = list(range(d - 1, 0, -2))
        shape = alg.to_mask(alg.empty()).shape
        kind = _Decoded if getattr(alg, "cheap_masks", True) else _Symbolic
        self.table = kind(alg, shape, len(self.odd))
        self.assigned = alg.empty()
        self.nonempty = [not alg.is_empty(c) for c in C]

    def at_body(self, env, rank):
        """Evaluate the body; give each state seen for the first time its rank and input."""
        alg, C = self.alg, self.C
        out = self.spec.body(env, None)
        fresh_all = alg.difference(out, self.assigned)
        if alg.is_empty(fresh_all):
            return out
        self.table.rank(fresh_all, [rank.get(lv, 0) for lv in self.odd])
        for i in range(self.d + 1):
            if not self.nonempty[i]:
                continue
            fresh = alg.intersection(fresh_all, C[i])
            for u in range(alg.n_inputs):
                if alg.is_empty(fresh):
                    break
                got = w_under_terms(alg, C, env, i, u, fresh)
                self.table.input(got, u)
                fresh = alg.difference(fresh, got)
            if not alg.is_empty(fresh):
                raise InternalError("parity controller: a state entered without an input "
                                    "realising its term")
        self.assigned = alg.union(self.assigned, fresh_all)
        return out

    def replay(self, level, env, rank):
        """The value of ``level`` in the last pass, every body evaluation seen in order."""
        alg, spec = self.alg, self.spec
        if level < 0:
            return self.at_body(env, rank)
        kind = spec.kinds[level]
        if not spec.matters[level]:
            env[level] = alg.full() if kind == NU else alg.empty()
            return self.replay(level - 1, env, {**rank, level: 1} if kind == MU else rank)
        if kind == NU:
            y = self.w if level == self.d else solve_level(alg, spec, level, env)
            env[level] = y
            got = self.replay(level - 1, env, rank)
            if not alg.equal(alg.intersection(got, y), y):
                raise InternalError("parity controller: a ν level is not at its fixed point")
            env[level] = y
            return y
        y = alg.empty()
        k = 0
        while True:
            k += 1
            env[level] = y
            y2 = alg.union(self.replay(level - 1, env, {**rank, level: k}), y)
            if alg.equal(y2, y):
                env[level] = y
                return y
            y = y2


__all__ = ["NO_INPUT", "ParityController", "parity_controller"]
