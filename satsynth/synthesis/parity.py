"""The ω-regular fixed points of SPEC §11, written once over any set algebra.

They run on :class:`~satsynth.algebra.product.ProductAlgebra` over every backend (explicit, sat,
sat-qe, bdd) unchanged, and on a plain cell-level backend too (the sets are then sets of cells).
``C = [C_0, …, C_d]`` are the priority classes (sets of the algebra), d even
(:func:`priority_classes` builds them for a product algebra).

* :func:`w_under_parity` — ``W̲ = νY_d. μY_{d−1}. … νY_0. ⋃_i C_i ∩ (Cpre(Y_i) ∪
  ⋃_{j odd, i ≤ j < d} Apre(Y_{j+1}, Y_j))``: the inner union over **every** odd level j ≥ i;
* :func:`w_over_parity` — ``W̄ = νY. [νY_d. μY_{d−1}. … ⋃_i C_i ∩ Upre(Y, Y_i)]``;
* :func:`worst_case_parity` — the classic parity game with Cpre only (for contrast);
* :func:`l_over_parity` — L̄, SPEC §4's ``¬ μX. Pre_Fu(X) ∪ W̲`` carried to the product;
* :func:`cells_under`, :func:`cells_over` — the cell-level projections (SPEC §11 "Cells").

The nested fixed point (:func:`nested`) is the plain Emerson–Lei recursion: level l is a ν-loop
(from the full set) or a μ-loop (from ∅) around the levels below it, and the body is evaluated
with every variable fixed. Two exact rewrites keep it small: a level whose variable occurs in no
term of a non-empty class is evaluated once (its loop would repeat the same set); the lowest
level that matters asks the body only for the states that can change (``within = ¬Y`` in a
μ-loop, ``within = Y`` in a ν-loop: the Kleene iterates are monotone). A ν-loop keeps
``inner(Y) ∩ Y``, which makes a warm start from any ``Y₀ ⊇`` the greatest fixed point exact
(as in :mod:`.fixpoints`): the paper's warm start of W̲ from W̄, and a ν level directly inside
a ν level (W̄'s ``νY. νY_d``) starting from its value in the outer loop's previous iteration —
the outer iterates shrink and the inner value is monotone in them, so that value is a superset.

The lowest level, when it is a μ-loop, is handed over as a μ-step
(:class:`~.fixpoints.Step`, :attr:`Nested.step`) to :func:`.fixpoints.mu`, which gives it to the
algebra's one-pass ``lfp`` where there is one (the explicit backend's product worklist,
:mod:`satsynth.algebra.product_lfp`) and iterates it otherwise; same set, same count. W̲'s step
at odd level l runs inside ``Y = Y_{l+1}`` — ``μZ. Y ∩ F(Y, Z)`` instead of ``μZ. F(Y, Z)``,
which leaves the greatest fixed point of level l + 1 unchanged (the argument of
:mod:`.fixpoints`: F is monotone in both) — and then, as in eq. 4, its term ``Cpre(Z)`` only
on ``D = Cpre_Fu(∅)``: with ``Z ⊆ Y``, an input with ``Fo ⊆ A_q(Z)`` and ``Fu ≠ ∅`` also has
``Fu ∩ A_q(Z) ≠ ∅`` and ``Fo ⊆ A_q(Y)``, i.e. realises class l's ``Apre(Y_{l+1}, Y_l)``.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from ..errors import InternalError
from .fixpoints import Op, Result, Step, Term, mu
from .fixpoints import w_under_start as _buchi_w_under_start

log = logging.getLogger(__package__)

#: a body: (variables by level, within or None) -> set
Body = Callable[[list, Any], Any]

NU, MU = "nu", "mu"


@dataclass
class Nested:
    """A nested fixed point as data: ``kinds[l]`` ("nu" or "mu") of level l (0 innermost),
    ``matters[l]`` whether level l's variable occurs in the body, the body, and optionally
    the same body as a μ-step (:class:`~.fixpoints.Step`)."""

    kinds: Sequence[str]
    matters: Sequence[bool]
    body: Body
    #: the body as a μ-step in the variable of a level, all levels below it at their start
    #: values (None: only the body), which :func:`.fixpoints.mu` hands to the algebra's ``lfp``
    step: Callable[[list, int], Step | None] | None = None


def priority_classes(alg) -> list:
    """``[C_0, …, C_d]`` of a :class:`~satsynth.algebra.product.ProductAlgebra`: C_i = the
    product states ``(x, q)`` with ``pri(q) = i``; d = the automaton's even max priority."""
    a = alg.automaton
    full, empty = alg.base.full(), alg.base.empty()
    return [tuple(full if int(a.priority[q]) == i else empty for q in range(a.n_states))
            for i in range(a.max_priority + 1)]


def _nonempty(alg, C) -> list[bool]:
    if len(C) % 2 == 0:
        raise InternalError(f"parity: {len(C)} priority classes, d = {len(C) - 1} is not even")
    return [not alg.is_empty(c) for c in C]


# -- the engine -----------------------------------------------------------------------------
class _Counter:
    def __init__(self):
        self.evaluations = 0
        self.outer = 0
        self.warm: dict[int, Any] = {}   # level -> its last value (a ν level under a ν level)


def _initial(alg, kind):
    return alg.full() if kind == NU else alg.empty()


def solve_level(alg, spec: Nested, level: int, env: list, count: _Counter | None = None,
                start=None):
    """The value of level ``level`` of ``spec`` with the variables above it fixed in ``env``
    (``env[level]`` and below are overwritten); ``start`` warm-starts a ν level."""
    count = count or _Counter()
    if level < 0:
        count.evaluations += 1
        return spec.body(env, None)
    kind = spec.kinds[level]
    if not spec.matters[level]:
        env[level] = _initial(alg, kind)
        return solve_level(alg, spec, level - 1, env, count)
    lowest = not any(spec.matters[:level])
    y = start if start is not None else _initial(alg, kind)
    top = level == len(spec.kinds) - 1
    # a ν level inside a ν level starts where it ended in the previous iteration: the outer
    # iterates shrink, so its greatest fixed point does too (a superset start is exact)
    warm = level >= 1 and kind == NU and spec.kinds[level - 1] == NU and spec.matters[level - 1]
    count.warm.pop(level - 1, None)
    while True:
        env[level] = y
        if top:
            count.outer += 1
        if lowest:
            for lv in range(level):
                env[lv] = _initial(alg, spec.kinds[lv])
            if kind == MU and spec.step is not None:
                step = spec.step(env, level)
                if step is not None:   # one μ-loop, by the algebra's lfp where it has one
                    z, n = mu(alg, step)
                    count.evaluations += n
                    return z
            count.evaluations += 1
            if kind == MU:
                new = alg.difference(spec.body(env, alg.complement(y)), y)
                if alg.is_empty(new):
                    return y
                y = alg.union(y, new)
                continue
            y2 = alg.intersection(spec.body(env, y), y)
        else:
            inner = solve_level(alg, spec, level - 1, env, count,
                                count.warm.get(level - 1) if warm else None)
            if warm:
                count.warm[level - 1] = inner
            y2 = alg.intersection(inner, y) if kind == NU else alg.union(inner, y)
        if alg.equal(y2, y):
            return y
        y = y2


def nested(alg, name: str, spec: Nested, start=None) -> Result:
    """The nested fixed point ``spec`` (outermost level ``len(kinds) − 1``) as a
    :class:`~satsynth.synthesis.fixpoints.Result`: ``outer`` counts the outermost iterations,
    ``inner`` the evaluations of the body."""
    t0 = time.perf_counter()
    count = _Counter()
    env: list = [None] * len(spec.kinds)
    s = solve_level(alg, spec, len(spec.kinds) - 1, env, count, start)
    res = Result(name, s, outer=count.outer, inner=count.evaluations,
                 seconds=time.perf_counter() - t0)
    if log.isEnabledFor(logging.INFO):
        log.info("%s: %d states, %d outer iterations, %d body evaluations, %.3fs", name,
                 alg.count(s), res.outer, res.inner, res.seconds)
    return res


def _kinds(d: int) -> list[str]:
    return [NU if i % 2 == 0 else MU for i in range(d + 1)]


# -- the formulas of SPEC §11 ---------------------------------------------------------------
#: a class's terms: (operator, levels of its arguments); "cpre" takes one, "apre"/"upre" two
Terms = Callable[[int], Sequence[tuple[str, tuple[int, ...]]]]


def w_under_terms_of(d: int) -> Terms:
    """W̲'s terms of class i (SPEC §11): ``Cpre(Y_i)`` and ``Apre(Y_{j+1}, Y_j)`` for every odd
    j with ``i ≤ j < d``."""
    def terms(i):
        return [("cpre", (i,))] + [("apre", (j + 1, j)) for j in range(i + (i % 2 == 0), d, 2)]
    return terms


def term_at(alg, op: str, args: Sequence, u: int | None, within):
    """One term at the sets ``args`` (``op`` as in :data:`Terms`), inside ``within``."""
    if op == "cpre":
        return alg.cpre("fo", args[0], u=u, within=within)
    return getattr(alg, op)(args[0], args[1], u=u, within=within)


def _spec(alg, C, terms_of: Terms, kinds: Sequence[str], matters: Sequence[bool]) -> Nested:
    """The nested fixed point ``⋃_i C_i ∩ ⋃ terms_of(i)`` (the body), with its μ-steps."""
    ne = _nonempty(alg, C)
    classes = [i for i in range(len(C)) if ne[i]]

    def body(env, within):
        out = alg.empty()
        for i in classes:
            w = C[i] if within is None else alg.intersection(C[i], within)
            got = alg.empty()
            for op, lv in terms_of(i):
                got = alg.union(got, term_at(alg, op, [env[k] for k in lv], None, w))
            out = alg.union(out, alg.intersection(got, w))
        return out

    def step(env, level: int) -> Step | None:
        """The body as a μ-step in ``Z = Y_level`` (fixpoints.Step: the terms that read Z
        as their last argument, the rest in the seed), or None if Z is a fixed argument."""
        seed = alg.empty()
        moving: dict[tuple, Any] = {}
        for i in classes:
            for op, lv in terms_of(i):
                if level not in lv:
                    got = term_at(alg, op, [env[k] for k in lv], None, C[i])
                    seed = alg.union(seed, alg.intersection(got, C[i]))
                elif lv[-1] != level or level in lv[:-1]:
                    return None
                else:   # one term per operator and fixed argument, over the union of classes
                    key = (op, lv[:-1])
                    moving[key] = alg.union(moving.get(key, alg.empty()), C[i])
        return Step(seed, tuple(Term(op, w, rel="fo") if op == "cpre" else
                                Term(op, w, t=env[lv[0]]) for (op, lv), w in moving.items()))

    return Nested(kinds, matters, body, step)


def w_under_spec(alg, C) -> Nested:
    """W̲'s nested fixed point (SPEC §11): class i has the terms ``Cpre(Y_i)`` and
    ``Apre(Y_{j+1}, Y_j)`` for every odd j with ``i ≤ j < d``."""
    d = len(C) - 1
    ne = _nonempty(alg, C)
    matters = [ne[lv] or (lv % 2 == 1 and any(ne[:lv + 1]))
               or (lv % 2 == 0 and lv >= 1 and any(ne[:lv])) for lv in range(d + 1)]
    spec = _spec(alg, C, w_under_terms_of(d), _kinds(d), matters)
    plain = spec.step
    no_fu: list = []   # D = Cpre_Fu(∅), computed at the first step

    def step(env, level: int) -> Step | None:
        """The μ-step at odd ``level`` inside ``Y = Y_{level+1}`` (module doc: the same ν
        values), its Cpre term only on ``D = Cpre_Fu(∅)`` (Apre(Y, Z) holds elsewhere)."""
        got = plain(env, level) if plain is not None else None
        if got is None:
            return None
        y = env[level + 1]
        if not no_fu:
            no_fu.append(alg.cpre("fu", alg.empty()))
        return Step(alg.intersection(got.seed, y), tuple(
            Term(t.op, alg.intersection(alg.intersection(t.within, y), no_fu[0]), rel=t.rel)
            if t.op is Op.CPRE else Term(t.op, alg.intersection(t.within, y), t=t.t)
            for t in got.terms))

    return Nested(spec.kinds, spec.matters, spec.body, step)


def w_under_parity(alg, C, start=None) -> Result:
    """W̲ of SPEC §11 (almost-sure winning under strong transition fairness; ``start``
    warm-starts the outermost ν-loop from a superset, e.g. :func:`w_over_parity`'s set)."""
    return nested(alg, "w_under_parity", w_under_spec(alg, C), start)


def w_under_start(alg, w_over):
    """A superset of W̲ to warm-start :func:`w_under_parity` from: ``W̄ ∩ Cpre_Fo(W̄)``
    (:func:`satsynth.synthesis.fixpoints.w_under_start`, the same argument: every state of W̲
    has an input whose Fo, with every resolution, lies in W̲ — the term that added it, Cpre or
    Apre, at variables inside W̲ — so ``W̲ ⊆ Cpre_Fo(W̲) ⊆ Cpre_Fo(W̄)``; robot η = 0.025
    patrol: 2 passes → 1)."""
    return _buchi_w_under_start(alg, w_over)


def _one_term_parity(alg, C, name: str, op: str, outer: bool, start=None) -> Result:
    """``[νY.] νY_d. μY_{d−1}. … ⋃_i C_i ∩ op(…, Y_i)``: class i has the one term ``op``, read
    at ``(Y, Y_i)`` with the outer ν variable Y as level d + 1 (``outer``), else at ``Y_i``;
    ``start`` warm-starts the outermost level."""
    d = len(C) - 1
    ne = _nonempty(alg, C)
    if outer:
        return nested(alg, name, _spec(alg, C, lambda i: [(op, (d + 1, i))], _kinds(d) + [NU],
                                       ne + [any(ne)]), start)
    return nested(alg, name, _spec(alg, C, lambda i: [(op, (i,))], _kinds(d), ne), start)


def w_over_parity(alg, C, start=None) -> Result:
    """W̄ of SPEC §11: ``νY. [νY_d. μY_{d−1}. … ⋃_i C_i ∩ Upre(Y, Y_i)]`` (the outer Y is level
    d + 1; ``start`` warm-starts it from a superset, e.g. :func:`w_over_start`'s)."""
    return _one_term_parity(alg, C, "w_over_parity", "upre", outer=True, start=start)


def w_over_start(alg):
    """A superset of W̄ to warm-start :func:`w_over_parity` from: ``Upre(full, full)``, the
    states with an input whose Fu has no φ (and whose Fo a cell). Exact (the outer ν-loop keeps
    ``inner(Y) ∩ Y``, module doc): ``W̄ = ⋃_i C_i ∩ Upre(W̄, Y_i) ⊆ Upre(full, full)``, Upre
    being monotone in both arguments. It drops the states whose every input may reach φ
    with positive probability — usually all of the complement of W̄: then the first outer
    pass is the last (robot η = 0.025 patrol: 2 passes → 1)."""
    full = alg.full()
    return alg.upre(full, full)


def worst_case_parity(alg, C) -> Result:
    """The worst-case parity region, Cpre only: ``νY_d. μY_{d−1}. … ⋃_i C_i ∩ Cpre(Y_i)``."""
    return _one_term_parity(alg, C, "worst_case_parity", "cpre", outer=False)


def l_over_parity(alg, w_under_set) -> Result:
    """L̄ = ¬ μX. (Pre_Fu(X) ∪ W̲) (SPEC §4) on the product, with the *guaranteed* Pre: some
    input has an Fu successor (positive probability) whose every resolution lies in X
    (``pre_all``, i.e. ``Pre_Fu(A_q(X))``). The resolution has no probability and is the
    adversary's (as for W̲), so this is what makes ``P(◇W̲) > 0`` certain outside L̄; the
    states of L̄ get the lower bound 0 (SPEC §9). A cell-level algebra has no resolution and
    uses its ``pre``."""
    t0 = time.perf_counter()
    pre = getattr(alg, "pre_all", alg.pre)
    x = w_under_set
    n = 0
    while True:
        n += 1
        new = alg.difference(pre("fu", x, within=alg.complement(x)), x)
        if alg.is_empty(new):
            break
        x = alg.union(x, new)
    return Result("l_over_parity", alg.complement(x), outer=1, inner=n,
                  seconds=time.perf_counter() - t0)


# -- cells (SPEC §11 "Cells") -------------------------------------------------------------------
def cells_under(alg, w):
    """The cells in W̲: ``(x, δ(q_init, v)) ∈ W̲`` for every ``v ∈ Labels(x)`` (a base set).
    Every state cell has at least one valuation (each proposition may be true or false)."""
    return alg.all_set(w, alg.automaton.init)


def cells_over(alg, w):
    """The cells in W̄: ``(x, δ(q_init, v)) ∈ W̄`` for some ``v ∈ Labels(x)`` (a base set)."""
    return alg.some_set(w, alg.automaton.init)


__all__ = ["Body", "Nested", "priority_classes", "solve_level", "nested", "w_under_spec",
           "w_under_start", "w_under_parity", "w_over_start", "w_over_parity",
           "worst_case_parity", "l_over_parity", "cells_under", "cells_over"]
