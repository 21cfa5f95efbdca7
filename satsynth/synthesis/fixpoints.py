"""The fixed points of SPEC §4 and the controller of SPEC §5, written once over the set algebra.

Every μ-loop of SPEC §4 has the same shape, a *step* ``F(Z) = seed ∪ ⋃ᵢ (Wᵢ ∩ opᵢ(Z))`` with
``opᵢ`` one of the predecessor operators whose other arguments are fixed while Z varies
(``Cpre_F(Z)``, ``Pre_F(Z)``, ``Apre(Y, Z)``, ``Upre(Y, Z)``). The formulas below build that
step as data (:class:`Step`); :func:`mu` evaluates it by Kleene iteration over the algebra's
operations, or hands it to the backend (``alg.lfp(step)``) when the backend can compute the
least fixed point in one pass — the explicit backend does it with a worklist whose levels are
exactly the Kleene iterates, so both give the same set and the same iteration count.

Four exact rewrites keep the work small:

* A μ-loop asks the backend only for the cells outside the current iterate (``within = ¬Z``):
  the iterates of a monotone operator started at ∅ grow, so ``Z ∪ (F(Z) ∩ ¬Z) = F(Z)``.
* A ν-loop ``νY.μZ.F(Y,Z)`` runs its inner loop inside Y, i.e. computes
  ``H(Y) = μZ.(Y ∩ F(Y,Z))`` instead of ``G(Y) = μZ.F(Y,Z)``. For F monotone in both
  arguments the greatest fixed points agree: at ``Y* = gfp G`` the iterates of G stay inside
  Y*, so ``H(Y*) = Y*`` and ``Y* ⊆ gfp H``; conversely ``H ⊆ G`` makes ``gfp H`` a post-fixed
  point of G, so ``gfp H ⊆ Y*``. H is monotone and ``H(Y) ⊆ Y``, so its iteration shrinks from
  any ``Y₀ ⊇ gfp`` — which is what makes the paper's warm start of W̲ from W̄ exact — and in the
  last iteration (Y = W̲) the inner iterates, hence the controller, are those of Alg. 1.
* In ``Apre(Y,Z) ∪ Cpre_Fo(Z)`` with ``Z ⊆ Y`` (W̲ and almost-sure reach), ``Cpre_Fo(Z)`` adds
  only cells of ``D = Cpre_Fu(∅)`` (the cells with an input whose Fu is empty): if
  ``Fo(x,u) ⊆ Z`` and ``Fu(x,u) ≠ ∅`` then ``Fu(x,u) ⊆ Fo(x,u) ⊆ Z ⊆ Y`` meets Z and
  ``Fo(x,u) ⊆ Y``, so x is in ``Apre(Y,Z)`` already; if ``Fu(x,u)`` is empty, it has no sink
  either (``Fu ⊆ Fo`` with φ, SPEC §3, and Fo(x,u) has none), so x ∈ D. The Cpre term is
  therefore asked only within D — the same sets, a fraction of the work.
* The seed is asked at the first Kleene step only: every ``F(Z)`` contains the seed, so
  every iterate after the first does and ``seed ∩ ¬Z`` is empty (the same iterates and
  count; a backend would otherwise prove that emptiness at every step).
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from enum import StrEnum
from typing import Any, Callable

from ..errors import InternalError

log = logging.getLogger(__package__)   # one logger per package: satsynth.synthesis

Progress = Callable[[str, int, int, int], None] | None   # (name, outer, inner, |Y| or |Z|)
#: seconds between two inner-level progress reports of one fixed point
PROGRESS_INTERVAL = 0.25


class Op(StrEnum):
    """The predecessor operators of SPEC §4 a μ-step term applies (values as the algebra's
    method names, so ``Op.CPRE == "cpre"``)."""

    CPRE = "cpre"     # Cpre_F(Z) = {x | ∃u. F(x,u) ⊆ Z}
    PRE = "pre"       # Pre_F(Z) = {x | ∃u. F(x,u) ∩ Z ≠ ∅}
    APRE = "apre"     # Apre(T, Z) = {x | ∃u. Fo(x,u) ⊆ T ∧ Fu(x,u) ∩ Z ≠ ∅}
    UPRE = "upre"     # Upre(T, Z) = {x | ∃u. Fu(x,u) ⊆ T ∧ Fo(x,u) ∩ Z ≠ ∅}


@dataclass(frozen=True, eq=False)
class Term:
    """``within ∩ op(Z)``: one Z-dependent term of a μ-step.

    ``op`` is :attr:`Op.CPRE` or :attr:`Op.PRE` (with ``rel`` in ``{"fo", "fu"}``, ``pre`` also
    ``"fo-fu"``), or :attr:`Op.APRE` / :attr:`Op.UPRE` (with ``t``, the fixed first argument,
    e.g. Y). A string naming the operator is accepted and converted.
    """

    op: Op
    within: Any
    rel: str | None = None
    t: Any = None

    def __post_init__(self):
        try:
            object.__setattr__(self, "op", Op(self.op))
        except ValueError:
            raise InternalError(f"Term: unknown operator {self.op!r} (one of "
                                f"{[o.value for o in Op]})") from None
        if (self.rel is not None) != (self.op in (Op.CPRE, Op.PRE)):
            raise InternalError(f"Term: {self.op} takes a relation iff it is cpre or pre "
                                f"(rel = {self.rel!r})")
        if self.rel is not None and self.rel not in ("fo", "fu", "fo-fu"):
            raise InternalError(f"Term: unknown relation {self.rel!r}")
        if (self.t is not None) != (self.op in (Op.APRE, Op.UPRE)):
            raise InternalError(f"Term: {self.op} takes a fixed set t iff it is apre or upre")


@dataclass(frozen=True, eq=False)
class Step:
    """A μ-step ``F(Z) = seed ∪ ⋃ terms(Z)`` — the shape of every μ-loop of SPEC §4."""

    seed: Any
    terms: tuple[Term, ...]


def apply(alg, step: Step, z, within, seed: bool = True):
    """``F(Z) ∩ within`` by the algebra's operators; without ``seed`` the seed is left out
    (a Kleene step after the first: Z ⊇ seed, module doc)."""
    out = alg.intersection(step.seed, within) if seed else alg.empty()
    for term in step.terms:
        w = alg.intersection(term.within, within)
        if term.op is Op.CPRE:
            r = alg.cpre(term.rel, z, within=w)
        elif term.op is Op.PRE:
            r = alg.pre(term.rel, z, within=w)
        elif term.op is Op.APRE:
            r = alg.apre(term.t, z, within=w)
        else:
            r = alg.upre(term.t, z, within=w)
        out = alg.union(out, alg.intersection(r, w))
    return out


@dataclass
class Result:
    """A fixed point: the set, the outer (ν) and inner (μ) iteration counts, the time it took,
    and with ``keep_iterates`` every iterate (Y and its Z list per outer iteration)."""

    name: str
    set: Any
    outer: int = 0
    inner: int = 0
    seconds: float = 0.0
    iterates: list = field(default_factory=list)

    def summary(self, alg) -> dict:
        """Cells, iteration counts and seconds, as a dict."""
        return {"cells": alg.count(self.set), "outer_iterations": self.outer,
                "inner_iterations": self.inner, "seconds": round(self.seconds, 4)}


def mu(alg, step: Step, keep: list | None = None,
       on_step: Callable[[int, Any], None] | None = None) -> tuple[Any, int]:
    """μZ. F(Z) from Z = ∅ and the number of evaluations of F (the last one adds nothing).

    A backend with ``lfp(step)`` computes both in one pass (it may decline with ``None``);
    when the iterates are to be kept, the Kleene iteration runs here. ``on_step(n, Z)`` is
    told of each Kleene iterate (progress displays).
    """
    if keep is None and hasattr(alg, "lfp"):
        got = alg.lfp(step)
        if got is not None:
            return got
    z = alg.empty()
    n = 0
    while True:
        n += 1
        outside = alg.difference(alg.full(), z)
        new = apply(alg, step, z, outside, seed=n == 1)
        if alg.is_empty(new):
            return z, n
        z = alg.union(z, new)
        if keep is not None:
            keep.append(z)
        if on_step is not None:
            on_step(n, z)


def nu_mu(alg, name: str, y0, step_of: Callable[[Any], Step], progress: Progress = None,
          keep_iterates: bool = False) -> Result:
    """νY. μZ. F(Y, Z), with ``step_of(Y)`` the μ-step for Y, its seed and every term's
    within inside Y (so every iterate Z ⊆ Y, which the rewrites of the module doc need)."""
    t0 = time.perf_counter()
    if log.isEnabledFor(logging.INFO):
        log.info("%s: start, |Y0| = %d", name, alg.count(y0))
    res = Result(name, y0)
    y = y0
    on_step = None
    if progress:
        shown = [0.0]

        def on_step(n, z):   # inner levels, at most 4 a second (|Z| may cost a decoding)
            now = time.monotonic()
            if now - shown[0] >= PROGRESS_INTERVAL:
                shown[0] = now
                progress(name, res.outer, res.inner + n, alg.count(z))
    while True:
        res.outer += 1
        keep: list | None = [] if keep_iterates else None
        z, n = mu(alg, step_of(y), keep, on_step)
        res.inner += n
        y_next = alg.intersection(z, y)
        if keep_iterates:
            res.iterates.append({"Y": y, "Z": keep})
        if progress:
            progress(name, res.outer, res.inner, alg.count(y_next))
        if alg.equal(y_next, y):
            break
        y = y_next
    res.set = y
    res.seconds = time.perf_counter() - t0
    if log.isEnabledFor(logging.INFO):
        log.info("%s: done, %d cells, %d outer / %d inner iterations, %.3fs", name,
                 alg.count(y), res.outer, res.inner, res.seconds)
    return res


def _timed_mu(alg, name, step: Step, keep_iterates=False) -> Result:
    t0 = time.perf_counter()
    log.info("%s: start", name)
    keep: list | None = [] if keep_iterates else None
    z, n = mu(alg, step, keep)
    res = Result(name, z, outer=1, inner=n, seconds=time.perf_counter() - t0,
                 iterates=keep or [])
    if log.isEnabledFor(logging.INFO):
        log.info("%s: done, %d cells, %d iterations, %.3fs", name, alg.count(z), n, res.seconds)
    return res


# -- the formulas --------------------------------------------------------------------------
def worst_case_reach(alg, b, **kw) -> Result:
    """μZ. Cpre_Fo(Z) ∪ B."""
    return _timed_mu(alg, "worst_case_reach", Step(b, (Term(Op.CPRE, alg.full(), rel="fo"),)),
                     **kw)


def worst_case_buchi(alg, b, progress: Progress = None, **kw) -> Result:
    """νY. μZ. (B ∩ Cpre_Fo(Y)) ∪ Cpre_Fo(Z)."""
    def step_of(y):
        return Step(_b_staying(alg, b, y), (Term(Op.CPRE, y, rel="fo"),))

    return nu_mu(alg, "worst_case_buchi", alg.full(), step_of, progress, **kw)


def _b_staying(alg, b, y):
    """``B ∩ Cpre_Fo(Y)`` inside Y: the seed of W̲ and of the worst-case Büchi region."""
    by = alg.intersection(b, y)
    return alg.intersection(alg.cpre("fo", y, within=by), by)


def _almost_sure_terms(alg, y, not_b, no_fu):
    """``(¬B ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z)))`` inside Y, the Cpre term within D (module doc)."""
    w = alg.intersection(y, not_b)
    return (Term(Op.APRE, w, t=y), Term(Op.CPRE, alg.intersection(w, no_fu), rel="fo"))


def _no_fu(alg):
    """D = Cpre_Fu(∅): the cells with an input whose Fu is empty (and has no sink)."""
    return alg.cpre("fu", alg.empty())


def almost_sure_reach(alg, b, progress: Progress = None, **kw) -> Result:
    """νY. μZ. (¬B ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ B  (paper eq. 3)."""
    not_b, no_fu = alg.difference(alg.full(), b), _no_fu(alg)
    return nu_mu(alg, "almost_sure_reach", alg.full(),
                 lambda y: Step(alg.intersection(b, y), _almost_sure_terms(alg, y, not_b, no_fu)),
                 progress, **kw)


def _w_under_step(alg, b_under, not_b, no_fu) -> Callable[[Any], Step]:
    def step_of(y):
        return Step(_b_staying(alg, b_under, y), _almost_sure_terms(alg, y, not_b, no_fu))
    return step_of


def w_under(alg, b_under, start=None, progress: Progress = None, **kw) -> Result:
    """W̲ = νY. μZ. (¬B̲ ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ (B̲ ∩ Cpre_Fo(Y))  (paper eq. 4, Alg. 1).

    ``start`` warm-starts Y (the paper uses W̄ ⊇ W̲); the result is the same.
    """
    step_of = _w_under_step(alg, b_under, alg.difference(alg.full(), b_under), _no_fu(alg))
    return nu_mu(alg, "w_under", alg.full() if start is None else start, step_of,
                 progress, **kw)


def w_under_start(alg, w_over):
    """A superset of W̲ to warm-start :func:`w_under` from: ``W̄ ∩ Cpre_Fo(W̄)``. Any start
    containing the greatest fixed point gives it (the iterates stay between it and those from
    the full set); ``W̲ ⊆ W̄``, and every cell of W̲ has an input whose Fo lies in W̲ (the term
    that added it — Apre(Y, Z), Cpre_Fo(Z) or B̲'s Cpre_Fo(Y) — at Y = W̲, Z ⊆ W̲), so
    ``W̲ ⊆ Cpre_Fo(W̲) ⊆ Cpre_Fo(W̄)``. It drops the cells of W̄ whose every input may reach φ
    or leave W̄ — where W̄ ∖ W̲ usually lies: then the first pass of W̲ is its last (robot:
    2 passes → 1). The parity W̲ of SPEC §11 starts the same way
    (:func:`satsynth.synthesis.parity.w_under_start`)."""
    return alg.intersection(alg.cpre("fo", w_over, within=w_over), w_over)


def w_over_start(alg, b_over):
    """A superset of W̄ to warm-start :func:`w_over` from: the body at ``Y = Z = full``,
    ``Upre(full, full) ∪ (B̄ ∩ (Cpre_Fu(full) ∪ Pre_{Fo∖Fu}(full)))`` — Upre, Cpre and Pre are
    monotone, and W̄ is the body at ``Y = W̄``, ``Z ⊆ W̄``. It drops the cells whose every
    input may reach φ under Fu (outside B̄), usually all of W̄'s complement: then the first
    pass is the last (robot: 2 passes → 1). As any start ⊇ the greatest fixed point, exact."""
    full = alg.full()
    at_b = alg.intersection(b_over, alg.union(alg.cpre("fu", full), alg.pre("fo-fu", full)))
    return alg.union(alg.upre(full, full), at_b)


def w_over(alg, b_over, progress: Progress = None, start=None, **kw) -> Result:
    """W̄ = νY. μZ. (¬B̄ ∩ Upre(Y,Z)) ∪ (B̄ ∩ (Cpre_Fu(Y) ∪ Pre_{Fo∖Fu}(Y)))  (paper eq. 5);
    ``start`` warm-starts Y from a superset of W̄ (:func:`w_over_start`)."""
    not_b = alg.difference(alg.full(), b_over)

    def step_of(y):
        by = alg.intersection(b_over, y)
        seed = alg.union(alg.cpre("fu", y, within=by), alg.pre("fo-fu", y, within=by))
        return Step(alg.intersection(seed, by),
                    (Term(Op.UPRE, alg.intersection(y, not_b), t=y),))

    return nu_mu(alg, "w_over", alg.full() if start is None else start, step_of, progress,
                 **kw)


def l_over(alg, w_under_set, **kw) -> Result:
    """L̄ = ¬ μX. (Pre_Fu(X) ∪ W̲)  (paper Sec. 4.5); φ is in L̄ too but never in a set."""
    res = _timed_mu(alg, "l_over_complement",
                    Step(w_under_set, (Term(Op.PRE, alg.full(), rel="fu"),)), **kw)
    res.name = "l_over"
    res.set = alg.difference(alg.full(), res.set)
    return res


# -- the controller (SPEC §5) ----------------------------------------------------------------
class _SetView:
    """The controller replay's sets as the algebra's own (the view of :func:`controller`)."""

    def __init__(self, alg):
        self.alg = alg
        self.union, self.intersection = alg.union, alg.intersection
        self.difference, self.is_empty, self.members = alg.difference, alg.is_empty, alg.members

    def of(self, s):
        return s

    def result(self, s):
        return s

    def mask(self, s):
        return self.alg.to_mask(s)

    def equal(self, a, b) -> bool:
        return self.alg.equal(a, b)

    def apre(self, t, s, u, within):
        return self.alg.apre(t, s, u=u, within=within)

    def cpre(self, rel, t, u, within):
        return self.alg.cpre(rel, t, u=u, within=within)


class _MaskView(_SetView):
    """The replay's sets as cell masks, its per-input questions answered by the algebra's
    ``apre_cells``/``cpre_cells`` (the SAT backend evaluates its structural query on every
    cell, docs/sat-backend.md "Operators as cell masks"): the per-input sets are only ever
    decoded (the table, the ranks), and W̲'s step — the sets the fixed point is made of —
    stays the algebra's."""

    def __init__(self, alg):
        self.alg = alg
        self.of = alg.to_mask

    def union(self, a, b):
        return a | b

    def intersection(self, a, b):
        return a & b

    def difference(self, a, b):
        return a & ~b

    def is_empty(self, a) -> bool:
        return not a.any()

    def equal(self, a, b) -> bool:
        return bool((a == b).all())

    def members(self, a):
        return [int(i) for i in a.nonzero()[0]]

    def result(self, m):
        return self.alg.from_mask(m)

    def mask(self, m):
        return m

    def apre(self, t, s, u, within):
        return self.alg.apre_cells(t, s, u=u, within=within)

    def cpre(self, rel, t, u, within):
        return self.alg.cpre_cells(rel, t, u=u, within=within)


def controller(alg, b_under, w, levels: Any = None, masks: bool = False) -> list:
    """The canonical abstract controller of Alg. 1 as one set per input (disjoint, union W̲);
    with ``masks``, as one cell mask per input (what the controller table is made of, without
    building formulas of sets that are only decoded).

    Replays the last outer iteration (Y = W̲): a cell outside B̲ gets, when it first enters Z,
    the lowest-index input with ``Fo ⊆ Y ∧ Fu ∩ Z ≠ ∅`` or ``Fo ⊆ Z`` (Z the previous inner
    iterate); a cell of B̲ ∩ W̲ gets the lowest-index input with ``Fo ⊆ W̲``.

    With ``levels`` (anything with ``append``: a list, or
    :class:`~satsynth.synthesis.certificate.LevelRanks`, which writes ranks at once), the cells
    outside B̲ that enter Z at Kleene iteration j are appended as its j-th entry (a set of the
    algebra, or a cell mask where the algebra answers per-input questions as masks,
    ``apre_cells``; j = 1, 2, …): the μ-levels of the last outer iteration, which are the
    ranks of the certificate of SPEC §10 (B̲ ∩ W̲ has rank 0).
    """
    t0 = time.perf_counter()
    n_u = alg.n_inputs
    view = _MaskView(alg) if callable(getattr(alg, "apre_cells", None)) \
        and callable(getattr(alg, "cpre_cells", None)) else _SetView(alg)
    not_b_set = alg.difference(alg.full(), b_under)
    step = _w_under_step(alg, b_under, not_b_set, _no_fu(alg))(w)
    per_input = [view.of(alg.empty()) for _ in range(n_u)]
    dom = view.of(alg.empty())
    not_b = view.of(not_b_set)
    # per input, the Cpre_Fo term adds only cells whose Fu(x,u) is empty (the rewrite of the
    # module doc, input by input: Fu(x,u) ≠ ∅ and Fo(x,u) ⊆ Z ⊆ W̲ make Apre hold for u)
    no_fu_u: list = [None] * n_u
    z = alg.empty()
    while True:
        outside = alg.difference(alg.full(), z)
        new = apply(alg, step, z, outside, seed=alg.is_empty(z))
        if alg.is_empty(new):
            break
        fresh = view.intersection(view.of(new), not_b)
        if levels is not None:
            levels.append(fresh)
        for u in range(n_u):
            if view.is_empty(fresh):
                break
            if no_fu_u[u] is None:
                no_fu_u[u] = view.of(alg.cpre("fu", alg.empty(), u=u))
            got = view.apre(w, z, u, fresh)
            cw = view.intersection(fresh, no_fu_u[u])
            if not view.is_empty(cw):
                got = view.union(got, view.cpre("fo", z, u, cw))
            got = view.intersection(got, fresh)
            per_input[u] = view.union(per_input[u], got)
            dom = view.union(dom, got)
            fresh = view.difference(fresh, got)
        if not view.is_empty(fresh):
            raise InternalError("controller: a cell entered Z without an input that puts it "
                                f"there: cells {view.members(fresh)[:10]}")
        z = alg.union(z, new)
    if not alg.equal(z, w):
        raise InternalError("controller: the replayed iteration did not reproduce W̲ (is the "
                            "given set a fixed point?)")
    w_view = view.of(w)
    rest = view.intersection(view.of(b_under), w_view)
    for u in range(n_u):
        if view.is_empty(rest):
            break
        got = view.intersection(view.cpre("fo", w, u, rest), rest)
        per_input[u] = view.union(per_input[u], got)
        dom = view.union(dom, got)
        rest = view.difference(rest, got)
    if not view.is_empty(rest):
        raise InternalError("controller: a target cell of W̲ has no input keeping it in W̲: "
                            f"cells {view.members(rest)[:10]}")
    if not view.equal(dom, w_view):
        raise InternalError("controller: the controller's domain is not W̲")
    log.info("controller: %.3fs", time.perf_counter() - t0)
    return [view.mask(s) if masks else view.result(s) for s in per_input]
