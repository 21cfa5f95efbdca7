"""The product of an abstraction with a parity automaton as a set algebra (SPEC §11 "Product",
"Operators"), built on top of any backend's cell-level :class:`~.protocol.SetAlgebra`.

A *product set* is a tuple of ``|Q|`` base sets, ``T = (T_0, …, T_{|Q|−1})``: the product state
``(x, q)`` is in T iff ``x ∈ T_q``. The Boolean operations work componentwise; ``from_mask`` and
``to_mask`` take and give ``(|Q|, cells)`` bool arrays. On the symbolic backends (sat, sat-qe,
bdd) a product set is the formula ``⋁_q (qbits = q ∧ T_q)`` with ``T_q`` the base formula;
:meth:`ProductAlgebra.components` gives the ``T_q``; the q bits are
:class:`~.encoding.ProductEncoding`'s, and :mod:`satsynth.formats.product_formulas` writes the
one formula over q and cell bits that ``export`` gives.

The operators of SPEC §11 translate into the base operators. With ``L_v`` the cells whose
``Labels`` contain the valuation v (:meth:`~satsynth.abstraction.labels.Labels.valuation_masks`)
and ``R(q,x') = {δ(q,v) : v ∈ Labels(x')}``:

* ``A_q(T) = {x' | all_T(q,x')} = ⋂_v (¬L_v ∪ T_{δ(q,v)})`` (inside the base's full set),
* ``E_q(T) = {x' | some_T(q,x')} = ⋃_v (L_v ∩ T_{δ(q,v)})``;
* ``Cpre(T)_q = Cpre_F(A_q(T))``, ``Apre(T,S)_q = Apre(A_q(T), A_q(S))``,
  ``Upre(Y,Z)_q = Upre(E_q(Y), E_q(Z))``;
* ``Pre_F(T)_q = Pre_F(E_q(T))``: some F successor with *some* resolution in T (the reading in
  the controller's favour, as for W̄); :meth:`ProductAlgebra.pre_all` is ``Pre_F(A_q(T))``,
  some F successor with *every* resolution in T (the guaranteed reading, used for L̄).

Each base operator quantifies the input once, so one u serves both parts of Apre and Upre, as
SPEC §11 asks; ``u`` and ``within`` (per component) pass through. Automaton states whose rows of
δ agree on the valuations that occur get the same translated set and share one base call.
"""
from __future__ import annotations

from typing import Any, Callable, Sequence

import numpy as np

from ..errors import InternalError, SpecError
from .protocol import SetAlgebraBase

#: translated sets kept per product set (the fixed first argument of Apre in a μ-loop)
_CACHE = 16
#: product unions remembered (:meth:`ProductAlgebra._grown`)
_UNIONS = 64


class ProductAlgebra(SetAlgebraBase):
    """The set algebra over product states ``(x, q)`` (module doc; SPEC §11), on ``base``.

    ``automaton`` is a :class:`~satsynth.model.automata.parity.ParityAutomaton`;
    ``valuation_masks`` the ``(2^|AP|, cells)`` array of
    :meth:`~satsynth.abstraction.labels.Labels.valuation_masks` for the automaton's
    propositions, in their order."""

    def __init__(self, base, automaton, valuation_masks: np.ndarray):
        self.base = base
        self.automaton = automaton
        self.n_inputs = base.n_inputs
        self.n_states = automaton.n_states
        self.cheap_masks = base.cheap_masks
        masks = np.asarray(valuation_masks, dtype=bool)
        if masks.ndim != 2 or masks.shape[0] != automaton.n_valuations:
            raise SpecError("labels", f"valuation masks of shape {masks.shape}",
                            f"give {automaton.n_valuations} rows (one per valuation)")
        self.n_cells = masks.shape[1]
        bare = base.to_mask(base.full()) & ~masks.any(axis=0)
        if bare.any():   # R(q, x') = ∅ would make all_T vacuously true there
            raise SpecError("labels", f"state cells without a valuation: "
                            f"{np.flatnonzero(bare)[:10].tolist()}",
                            "every state cell carries at least one valuation (SPEC §11)")
        self.name = f"product({base.name})"
        #: the valuations some cell carries, and their cells ``L_v`` as base sets
        self.occurring = [v for v in range(automaton.n_valuations) if masks[v].any()]
        self.label_sets = {v: base.from_mask(masks[v]) for v in self.occurring}
        self._not_lv = {v: base.difference(base.full(), self.label_sets[v]) for v in self.occurring}
        # automaton states that translate alike: same successor on every occurring valuation
        groups: dict[tuple, list[int]] = {}
        for q in range(self.n_states):
            groups.setdefault(tuple(int(automaton.delta[q, v]) for v in self.occurring),
                              []).append(q)
        self.groups = [(key, qs) for key, qs in groups.items()]
        self._cache: dict[tuple, tuple[Any, list]] = {}
        self._unions: dict[int, tuple] = {}
        self._calls = {"base_calls": 0, "translations": 0}

    # -- Boolean operations, componentwise -------------------------------------------------
    def empty(self):
        e = self.base.empty()
        return tuple(e for _ in range(self.n_states))

    def full(self):
        f = self.base.full()
        return tuple(f for _ in range(self.n_states))

    def from_mask(self, mask):
        m = np.asarray(mask, dtype=bool)
        if m.shape != (self.n_states, self.n_cells):
            raise SpecError("mask", f"of shape {m.shape}",
                            f"give one of shape ({self.n_states}, {self.n_cells})")
        e = self.base.empty()   # an empty row costs no encoding (symbolic backends)
        return tuple(self.base.from_mask(m[q]) if m[q].any() else e for q in range(self.n_states))

    def to_mask(self, s) -> np.ndarray:
        out = np.zeros((self.n_states, self.n_cells), dtype=bool)
        for q in range(self.n_states):
            if not self.base.is_empty(s[q]):   # nothing to decode in an empty component
                out[q] = self.base.to_mask(s[q])
        return out

    def components(self, s) -> tuple:
        """The base sets ``T_q`` of a product set, one per automaton state (the symbolic view:
        on sat/bdd the product set is ``⋁_q (qbits = q ∧ T_q)``)."""
        return tuple(s)

    def _map2(self, f: Callable, a, b):
        return tuple(f(x, y) for x, y in zip(a, b))

    def union(self, a, b):
        out = self._map2(self.base.union, a, b)
        if len(self._unions) >= _UNIONS:
            self._unions.pop(next(iter(self._unions)))
        self._unions[id(out)] = (out, a, b)   # for translate: out = a ∪ b
        return out

    def intersection(self, a, b):
        return self._map2(self.base.intersection, a, b)

    def difference(self, a, b):
        return self._map2(self.base.difference, a, b)

    def equal(self, a, b) -> bool:
        return all(self.base.equal(x, y) for x, y in zip(a, b))

    def count(self, a) -> int:
        return sum(self.base.count(x) for x in a)

    def is_empty(self, a) -> bool:
        return all(self.base.is_empty(x) for x in a)

    # -- translation to the base -----------------------------------------------------------
    def translate(self, t, kind: str) -> list:
        """``A_q(T)`` (kind "all") or ``E_q(T)`` (kind "some") per group of automaton states."""
        if len(t) != self.n_states:
            raise InternalError(f"product: a set of {len(t)} components for "
                                f"{self.n_states} automaton states")
        key = (id(t), kind)
        hit = self._cache.get(key)
        if hit is not None and hit[0] is t:
            return hit[1]
        out = self._grown(t, kind)
        if out is None:
            out = self._translate_plain(t, kind)
        if len(self._cache) >= _CACHE:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = (t, out)   # the reference to t keeps its id from being reused
        return out

    def _cached(self, t, kind: str) -> list | None:
        hit = self._cache.get((id(t), kind))
        return hit[1] if hit is not None and hit[0] is t else None

    def _grown(self, t, kind: str) -> list | None:
        """The translation of ``t = a ∪ b`` (a product union, e.g. a μ-iterate ``Z ∪ new``)
        from a's cached one, as ``old ∪ frontier`` base unions — the same sets, in the form
        the symbolic backends' incremental operators recognise (``E`` distributes over ∪:
        ``E_q(a ∪ b) = E_q(a) ∪ E_q(b)``; ``A`` does not, so its frontier is
        ``A_q(t) ∖ A_q(a)``)."""
        rec = self._unions.get(id(t))
        if rec is None or rec[0] is not t:
            return None
        _, a, c = rec
        old = self._cached(a, kind)
        if old is None:
            a, c = c, a
            old = self._cached(a, kind)
            if old is None:
                return None
        b = self.base
        if kind == "some":
            return [b.union(o, n) for o, n in zip(old, self.translate(c, kind))]
        return [b.union(o, b.difference(n, o))
                for o, n in zip(old, self._translate_plain(t, kind))]

    def _translate_plain(self, t, kind: str) -> list:
        b = self.base
        out = []
        for succ, _ in self.groups:
            self._calls["translations"] += 1
            if kind == "all":
                acc = b.full()
                for v, q2 in zip(self.occurring, succ):
                    acc = b.intersection(acc, b.union(self._not_lv[v], t[q2]))
            else:
                acc = b.empty()
                for v, q2 in zip(self.occurring, succ):
                    acc = b.union(acc, b.intersection(self.label_sets[v], t[q2]))
            out.append(acc)
        return out

    def all_set(self, t, q: int):
        """``A_q(T) = {x' | all_T(q,x')}``: the cells whose every resolution from q is in T."""
        return self.translate(t, "all")[self._group_of(q)]

    def some_set(self, t, q: int):
        """``E_q(T) = {x' | some_T(q,x')}``: the cells with some resolution from q in T."""
        return self.translate(t, "some")[self._group_of(q)]

    def _group_of(self, q: int) -> int:
        for g, (_, qs) in enumerate(self.groups):
            if q in qs:
                return g
        raise InternalError(f"product: no automaton state {q}")

    def _per_group(self, op: Callable, args: Sequence[list], within) -> tuple:
        """Apply ``op(*translated, within=w_group)`` per group; spread over its states."""
        b = self.base
        out: list = [b.empty()] * self.n_states
        for g, (_, qs) in enumerate(self.groups):
            w = None
            if within is not None:
                w = b.empty()
                for q in qs:
                    w = b.union(w, within[q])
                if b.is_empty(w):
                    continue
            self._calls["base_calls"] += 1
            r = op(*(a[g] for a in args), within=w)
            for q in qs:
                out[q] = r
        return tuple(out)

    # -- the operators of SPEC §11 ---------------------------------------------------------
    def cpre(self, rel: str, t, u: int | None = None, within=None):
        """``Cpre_F(T)_q = Cpre_F(A_q(T))``: an input with every F successor and every
        resolution in T (φ never in T)."""
        return self._per_group(lambda a, within: self.base.cpre(rel, a, u=u, within=within),
                               [self.translate(t, "all")], within)

    def pre(self, rel: str, t, u: int | None = None, within=None):
        """``Pre_F(T)_q = Pre_F(E_q(T))``: some F successor with some resolution in T."""
        return self._per_group(lambda a, within: self.base.pre(rel, a, u=u, within=within),
                               [self.translate(t, "some")], within)

    def pre_all(self, rel: str, t, u: int | None = None, within=None):
        """``Pre_F(A_q(T))``: some F successor whose every resolution is in T (guaranteed)."""
        return self._per_group(lambda a, within: self.base.pre(rel, a, u=u, within=within),
                               [self.translate(t, "all")], within)

    def apre(self, t, s, u: int | None = None, within=None):
        """``Apre(T,S)_q = Apre(A_q(T), A_q(S))`` (one input for both parts)."""
        return self._per_group(lambda a, c, within: self.base.apre(a, c, u=u, within=within),
                               [self.translate(t, "all"), self.translate(s, "all")], within)

    def apre_since(self, t, s, s0, u: int | None = None, within=None):
        """``Apre(A_q(T), A_q(S) ∖ A_q(S0))``: Apre(T,S) with the witnesses that were not in
        the translation of ``S0 ⊆ S`` already — the frontier of a μ-iterate ``S = S0 ∪ new``
        in the form :meth:`_grown` gives it, ``A_q(S) = A_q(S0) ∪ frontier`` (the replay of the
        controller, :mod:`satsynth.synthesis.parity_controller`)."""
        return self._per_group(lambda a, c, within: self.base.apre(a, c, u=u, within=within),
                               [self.translate(t, "all"), self._frontier(s, s0)], within)

    def _frontier(self, s, s0) -> list:
        b = self.base
        return [b.difference(n, o) for n, o in zip(self._translate_plain(s, "all"),
                                                    self.translate(s0, "all"))]

    def upre(self, t, s, u: int | None = None, within=None):
        """``Upre(Y,Z)_q = Upre(E_q(Y), E_q(Z))`` (one input for both parts)."""
        return self._per_group(lambda a, c, within: self.base.upre(a, c, u=u, within=within),
                               [self.translate(t, "some"), self.translate(s, "some")], within)

    # -- operators as (|Q|, cells) masks: the controller's per-input questions ---------------
    def cpre_cells(self, rel: str, t, u: int, within: np.ndarray) -> np.ndarray:
        """``Cpre_{rel,u}(T)`` on the states of the mask ``within``, as a mask (per group by
        the base, :func:`cells_of`)."""
        return self._cells_per_group("cpre", lambda g: (rel, self.translate(t, "all")[g]), u,
                                     within)

    def apre_cells(self, t, s, u: int, within: np.ndarray, since=None) -> np.ndarray:
        """``Apre_u(T, S)`` on the states of the mask ``within``, as a mask; with ``since``
        the witnesses in ``A_q(S) ∖ A_q(since)`` only, as :meth:`apre_since`."""
        second = self.translate(s, "all") if since is None else self._frontier(s, since)
        return self._cells_per_group("apre", lambda g: (self.translate(t, "all")[g],
                                                        second[g]), u, within)

    def _cells_per_group(self, op: str, args_of: Callable[[int], tuple], u: int,
                         within: np.ndarray) -> np.ndarray:
        out = np.zeros((self.n_states, self.n_cells), dtype=bool)
        for g, (_, qs) in enumerate(self.groups):
            w = np.asarray(within[qs].any(axis=0))
            if w.any():
                self._calls["base_calls"] += 1
                out[qs] = cells_of(self.base, op, args_of(g), u, w) & within[qs]
        return out

    def lfp(self, step) -> tuple | None:
        """μZ.F(Z) for a μ-step over product states (:class:`~satsynth.synthesis.fixpoints.Step`)
        in one pass, where the base can (the explicit backend's ``product_lfp``,
        :mod:`.product_lfp`); None otherwise (the caller iterates)."""
        solve = getattr(self.base, "product_lfp", None)
        return None if solve is None else solve(self, step)

    def stats(self) -> dict:
        return {"product": dict(self._calls, states=self.n_states, groups=len(self.groups)),
                **self.base.stats()}


def cells_of(alg, op: str, args: tuple, u: int, within: np.ndarray) -> np.ndarray:
    """``op_u(*args)`` — op "cpre" with args ``(rel, T)`` or "apre" with ``(T, S)`` — on the
    cells (product states) of the mask ``within``, as a mask: by the algebra's
    ``cpre_cells``/``apre_cells`` where it has them (sat: the structural query evaluated on
    every cell code, :mod:`.sat_cells`; a product: per group), else the operator decoded."""
    fn = getattr(alg, f"{op}_cells", None)
    if fn is not None:
        return fn(*args, u=u, within=within)
    return alg.to_mask(getattr(alg, op)(*args, u=u, within=alg.from_mask(within))) & within


__all__ = ["ProductAlgebra", "cells_of"]
