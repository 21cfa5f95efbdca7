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

**The lowest μ level** (docs/method.md "The controller with memory"). The lowest level that
matters, when it is a μ level L, is replayed as W̲'s own iteration runs it: the μ-step of
:attr:`~.parity.Nested.step` (inside ``Y = Y_{L+1}``, its Cpre term only on
``D = Cpre_Fu(∅)``) iterated as :func:`.fixpoints.mu` does, so the sets are W̲'s last-pass
iterates ``Z_0 = ∅ ⊂ Z_1 ⊂ …`` and the operator calls the very ones of that pass (a backend
that remembers its results, sat, answers them without work). The states new at iterate k
(``Z_k ∖ Z_{k−1}``, not seen before) are those the literal rule gives rank k there, and per
input only the terms that can add them are asked — the same answer as every term of the class:

* a term that does not read Z (a fixed variable) only at k = 1: a state it holds for, with any
  input, is in the step's seed, hence in ``Z_1``;
* ``Apre(Y, Z)`` (Z last) on the translated frontier ``A_q(Z_{k−1}) ∖ A_q(Z_{k−2})``
  (:meth:`ProductAlgebra.apre_since <satsynth.algebra.product.ProductAlgebra.apre_since>`): a
  witness in ``A_q(Z_{k−2})`` would have put the state (in ``C_i ∩ Y``) into ``Z_{k−1}``;
* ``Cpre(Z)`` only on D: an input u with ``Fo(x,u) ⊆ A_q(Z)`` and ``Fu(x,u) ≠ ∅`` realises
  ``Apre(Y_{L+1}, Y_L)`` of class L — the only class with this term — for the same u
  (``Fu ⊆ Fo``, ``Z ⊆ Y``).

Where masks are cheap (explicit, sat) the replay's states are ``(|Q|, cells)`` masks and the
per-input questions are asked as masks (:func:`~satsynth.algebra.product.cells_of`: sat
evaluates its structural query on every cell instead of covering it by SAT,
:mod:`satsynth.algebra.sat_cells`); on bdd they stay sets until the end.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property
from typing import Callable

import numpy as np

from ..algebra.product import cells_of
from ..errors import InternalError
from .fixpoints import mu
from .parity import MU, NU, solve_level, term_at, w_under_spec, w_under_terms_of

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
    if not alg.equal(got, w) or not r.table.assigned_is(w):
        raise InternalError("parity controller: the replay did not reproduce W̲ (is the given "
                            "set the fixed point?)")
    for u in range(alg.n_inputs):
        if not r.table.stays(w, u):
            raise InternalError(f"parity controller: input {u} leaves W̲ from a state of W̲")
    return ParityController(r.table.inputs(), r.table.ranks, time.perf_counter() - t0)


class _Decoded:
    """The controller's table as arrays, written as the replay goes, and the replay's states
    as ``(|Q|, cells)`` masks (``to_mask`` is cheap: explicit, sat); the per-input questions
    are asked as masks too (:func:`~satsynth.algebra.product.cells_of`)."""

    masks = True

    def __init__(self, alg, C, shape, n_odd: int):
        self.alg = alg
        self.table = np.full(shape, NO_INPUT, dtype=np.int64)
        self._ranks = np.zeros(shape + (n_odd,), dtype=np.int64)
        self.classes = [alg.to_mask(c) for c in C]

    def fresh(self, out) -> np.ndarray:
        """The states of ``out`` without an input yet."""
        return self.alg.to_mask(out) & (self.table == NO_INPUT)

    def part(self, fresh: np.ndarray, i: int) -> np.ndarray:
        return fresh & self.classes[i]

    @staticmethod
    def is_empty(states: np.ndarray) -> bool:
        return not states.any()

    def rank(self, states: np.ndarray, vec: list[int]) -> None:
        self._ranks[states] = vec

    def give(self, got: np.ndarray, u: int, left: np.ndarray) -> np.ndarray:
        """Input u for the states of ``got`` among ``left``; the states still without one."""
        self.table[got & left] = u
        return left & ~got

    def close(self, fresh) -> None:
        """The states of ``fresh`` have their input (the table says so already)."""

    def assigned_is(self, w) -> bool:
        return bool(np.array_equal(self.table != NO_INPUT, self.alg.to_mask(w)))

    def stays(self, w, u: int) -> bool:
        """Does input u keep every state it is given inside W̲ (Fo, every resolution)?"""
        mine = self.table == u
        return not mine.any() or not (mine & ~cells_of(self.alg, "cpre", ("fo", w), u,
                                                       mine)).any()

    def inputs(self) -> np.ndarray:
        return self.table

    def ranks(self) -> np.ndarray:
        return self._ranks


class _Symbolic(_Decoded):
    """The controller's table as sets until the end: one set per input, the ranks in binary
    (one set per bit), each decoded once (``to_mask`` walks a diagram: bdd); the replay's
    states are sets."""

    masks = False

    def __init__(self, alg, C, shape, n_odd: int):
        self.alg, self.C = alg, C
        self.table = np.full(shape, NO_INPUT, dtype=np.int64)
        self._ranks = np.zeros(shape + (n_odd,), dtype=np.int64)
        self.per_input = [alg.empty() for _ in range(alg.n_inputs)]
        self.bits: list[list] = [[] for _ in range(n_odd)]   # [k][b]: bit b of rank k set
        self.assigned = alg.empty()

    def fresh(self, out):
        return self.alg.difference(out, self.assigned)

    def part(self, fresh, i: int):
        return self.alg.intersection(fresh, self.C[i])

    def is_empty(self, states) -> bool:   # type: ignore[override]
        return self.alg.is_empty(states)

    def rank(self, states, vec: list[int]) -> None:
        alg = self.alg
        for c, bits in zip(vec, self.bits):
            bits.extend(alg.empty() for _ in range(c.bit_length() - len(bits)))
            for b in range(c.bit_length()):
                if (c >> b) & 1:
                    bits[b] = alg.union(bits[b], states)

    def give(self, got, u: int, left):
        self.per_input[u] = self.alg.union(self.per_input[u], got)
        return self.alg.difference(left, got)

    def close(self, fresh) -> None:
        self.assigned = self.alg.union(self.assigned, fresh)

    def assigned_is(self, w) -> bool:
        return self.alg.equal(self.assigned, w)

    def stays(self, w, u: int) -> bool:
        mine = self.per_input[u]
        return self.alg.subset(mine, self.alg.cpre("fo", w, u=u, within=mine))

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
        self.table = kind(alg, C, shape, len(self.odd))
        self.nonempty = [not alg.is_empty(c) for c in C]
        self.terms_of = w_under_terms_of(d)
        self._no_fu: list = []

    def at_body(self, env, rank):
        """Evaluate the body; give each state seen for the first time its rank and input."""
        out = self.spec.body(env, None)

        def realised(i, u, fresh):
            got = None
            for op, lv in self.terms_of(i):
                got = self.union(got, self.term(op, [env[k] for k in lv], u, fresh))
            return got
        self.assign(out, rank, realised)
        return out

    def assign(self, out, rank, realised) -> None:
        """Give the states of ``out`` not seen before the rank ``rank`` and, per class i, the
        lowest input u whose ``realised(i, u, fresh)`` contains them."""
        t = self.table
        fresh_all = t.fresh(out)
        if t.is_empty(fresh_all):
            return
        t.rank(fresh_all, [rank.get(lv, 0) for lv in self.odd])
        for i in range(self.d + 1):
            if not self.nonempty[i]:
                continue
            fresh = t.part(fresh_all, i)
            for u in range(self.alg.n_inputs):
                if t.is_empty(fresh):
                    break
                got = realised(i, u, fresh)
                if got is not None:
                    fresh = t.give(got, u, fresh)
            if not t.is_empty(fresh):
                raise InternalError("parity controller: a state entered without an input "
                                    "realising its term")
        t.close(fresh_all)

    def term(self, op: str, args: list, u: int, within, since=None):
        """One term for input u inside ``within`` (a mask or a set, as the table keeps them);
        with ``since``, Apre's witnesses only in the translated frontier (module doc)."""
        alg = self.alg
        if since is not None and not hasattr(alg, "apre_since"):   # cells: S ∖ S0
            args, since = [args[0], alg.difference(args[1], since)], None
        if self.table.masks:
            if since is not None:
                return alg.apre_cells(*args, u=u, within=within, since=since)
            return cells_of(alg, op, ("fo", *args) if op == "cpre" else tuple(args), u, within)
        if since is not None:
            got = alg.apre_since(*args, since, u=u, within=within)
        else:
            got = term_at(alg, op, args, u, within)
        return alg.intersection(got, within)

    def union(self, a, b):
        """``a ∪ b`` of two term answers (None: nothing yet)."""
        if a is None or b is None:
            return b if a is None else a
        return a | b if self.table.masks else self.alg.union(a, b)

    def replay_step(self, level, env, rank, step):
        """The lowest μ level, whose body is the μ-step ``step`` in ``Z = Y_level``
        (:attr:`~.parity.Nested.step`), by the Kleene iteration of :func:`.fixpoints.mu` —
        the very operator calls of W̲'s last pass, which a backend that remembers its results
        answers without work (module doc "The lowest μ level")."""
        for lv in range(level):
            if self.spec.kinds[lv] == MU:
                rank = {**rank, lv: 1}
        zs = [self.alg.empty()]   # Z_0, Z_1, …

        def at_iterate(k: int, z) -> None:   # Z_k = z is new: its states not seen get rank k
            env[level], before = zs[-1], zs[-2] if k > 1 else None
            self.assign(z, {**rank, level: k},
                        lambda i, u, fresh: self.realised_at(env, level, i, u, fresh, before, k))
            zs.append(z)
        # the Kleene loop of mu (keep: never the algebra's one-pass lfp)
        z, _ = mu(self.alg, step, keep=[], on_step=at_iterate)
        env[level] = z
        return z

    def on_no_fu(self, fresh):
        """``fresh ∩ D`` with ``D = Cpre_Fu(∅)``: the states with an input whose Fu is empty
        (a mask or a set, as the table keeps them)."""
        if not self._no_fu:
            d = self.alg.cpre("fu", self.alg.empty())
            self._no_fu.append(self.alg.to_mask(d) if self.table.masks else d)
        return fresh & self._no_fu[0] if self.table.masks else \
            self.alg.intersection(fresh, self._no_fu[0])

    def realised_at(self, env, level, i, u, fresh, before, k):
        """Class i's terms for input u at the fresh states of iteration k of the lowest μ
        level (``env[level] = Z_{k−1}``, ``before = Z_{k−2}``) — those that can add a state
        there, which gives the same lowest input as all of them (module doc "The lowest μ
        level"): a term that does not read Z only at k = 1, ``Apre(Y, Z)`` on the translated
        frontier ``A(Z_{k−1}) ∖ A(Z_{k−2})``, ``Cpre(Z)`` only on D."""
        got = None
        for op, lv in self.terms_of(i):
            args = [env[j] for j in lv]
            if level not in lv:
                if k == 1:
                    got = self.union(got, self.term(op, args, u, fresh))
            elif op == "cpre":
                w = self.on_no_fu(fresh)
                if not self.table.is_empty(w):
                    got = self.union(got, self.term(op, args, u, w))
            elif k > 1:
                got = self.union(got, self.term(op, args, u, fresh, since=before))
        return got

    def replay(self, level, env, rank):
        """The value of ``level`` in the last pass, every body evaluation seen in order."""
        alg, spec = self.alg, self.spec
        if level < 0:
            return self.at_body(env, rank)
        kind = spec.kinds[level]
        if not spec.matters[level]:
            env[level] = alg.full() if kind == NU else alg.empty()
            return self.replay(level - 1, env, {**rank, level: 1} if kind == MU else rank)
        if kind == MU and spec.step is not None and not any(spec.matters[:level]):
            for lv in range(level):
                env[lv] = alg.full() if spec.kinds[lv] == NU else alg.empty()
            step = spec.step(env, level)
            if step is not None:
                return self.replay_step(level, env, rank, step)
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
