"""The fixed points of SPEC §4 and the controller of SPEC §5, written once over the set algebra.

Each function reads like its formula. Two exact rewrites keep the work small:

* A μ-loop asks the backend only for the cells outside the current iterate (``within = ¬Z``):
  the iterates of a monotone operator started at ∅ grow, so ``Z ∪ (F(Z) ∩ ¬Z) = F(Z)``.
* A ν-loop ``νY.μZ.F(Y,Z)`` runs its inner loop inside Y, i.e. computes
  ``H(Y) = μZ.(Y ∩ F(Y,Z))`` instead of ``G(Y) = μZ.F(Y,Z)``. For F monotone in both
  arguments the greatest fixed points agree: at ``Y* = gfp G`` the iterates of G stay inside
  Y*, so ``H(Y*) = Y*`` and ``Y* ⊆ gfp H``; conversely ``H ⊆ G`` makes ``gfp H`` a post-fixed
  point of G, so ``gfp H ⊆ Y*``. H is monotone and ``H(Y) ⊆ Y``, so its iteration shrinks from
  any ``Y₀ ⊇ gfp`` — which is what makes the paper's warm start of W̲ from W̄ exact — and in the
  last iteration (Y = W̲) the inner iterates, hence the controller, are those of Alg. 1.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from typing import Any, Callable

log = logging.getLogger("satsynth.fixpoints")

Progress = Callable[[str, int, int, int], None] | None   # (name, outer, inner, |Y|)


@dataclass
class Result:
    """A fixed point: the set, the iteration counts and the time it took."""

    name: str
    set: Any
    outer: int = 0
    inner: int = 0
    seconds: float = 0.0
    iterates: list = field(default_factory=list)

    def summary(self, alg) -> dict:
        return {"cells": alg.count(self.set), "outer_iterations": self.outer,
                "inner_iterations": self.inner, "seconds": round(self.seconds, 4)}


def mu(alg, step: Callable[[Any, Any], Any], keep: list | None = None) -> tuple[Any, int]:
    """μZ. step(Z) from Z = ∅; ``step(Z, within)`` returns (at least) step(Z) ∩ within."""
    z = alg.empty()
    n = 0
    while True:
        n += 1
        outside = alg.difference(alg.full(), z)
        new = alg.intersection(step(z, outside), outside)
        if alg.is_empty(new):
            return z, n
        z = alg.union(z, new)
        if keep is not None:
            keep.append(z)


def nu_mu(alg, name: str, y0, const: Callable[[Any], Any], step: Callable[[Any, Any, Any], Any],
          progress: Progress = None, keep_iterates: bool = False) -> Result:
    """νY. μZ. const(Y) ∪ step(Y, Z, within) — the shape of every Büchi-type formula here."""
    t0 = time.perf_counter()
    if log.isEnabledFor(logging.INFO):
        log.info("%s: start, |Y0| = %d", name, alg.count(y0))
    res = Result(name, y0)
    y = y0
    while True:
        res.outer += 1
        c = const(y)
        keep = [] if keep_iterates else None
        z, n = mu(alg, lambda z, within: _inside(alg, y, c, step, z, within), keep)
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


def _inside(alg, y, c, step, z, within):
    """(Y ∩ (const ∪ step(Y, Z))) ∩ within — the inner step restricted to Y."""
    w = alg.intersection(within, y)
    return alg.union(alg.intersection(c, w), step(y, z, w))


def _timed_mu(alg, name, step, keep_iterates=False) -> Result:
    t0 = time.perf_counter()
    log.info("%s: start", name)
    keep = [] if keep_iterates else None
    z, n = mu(alg, step, keep)
    res = Result(name, z, outer=1, inner=n, seconds=time.perf_counter() - t0,
                 iterates=keep or [])
    if log.isEnabledFor(logging.INFO):
        log.info("%s: done, %d cells, %d iterations, %.3fs", name, alg.count(z), n, res.seconds)
    return res


# -- the formulas --------------------------------------------------------------------------
def worst_case_reach(alg, b, **kw) -> Result:
    """μZ. Cpre_Fo(Z) ∪ B."""
    return _timed_mu(alg, "worst_case_reach",
                     lambda z, w: alg.union(alg.intersection(b, w), alg.cpre("fo", z, within=w)), **kw)


def worst_case_buchi(alg, b, progress: Progress = None, **kw) -> Result:
    """νY. μZ. (B ∩ Cpre_Fo(Y)) ∪ Cpre_Fo(Z)."""
    return nu_mu(alg, "worst_case_buchi", alg.full(),
                 lambda y: alg.intersection(b, alg.cpre("fo", y)),
                 lambda y, z, w: alg.cpre("fo", z, within=w), progress, **kw)


def almost_sure_reach(alg, b, progress: Progress = None, **kw) -> Result:
    """νY. μZ. (¬B ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ B  (paper eq. 3)."""
    not_b = alg.difference(alg.full(), b)

    def step(y, z, w):
        w = alg.intersection(w, not_b)
        return alg.union(alg.apre(y, z, within=w), alg.cpre("fo", z, within=w))

    return nu_mu(alg, "almost_sure_reach", alg.full(), lambda y: b, step, progress, **kw)


def _w_under_parts(alg, b_under):
    not_b = alg.difference(alg.full(), b_under)

    def const(y):
        return alg.intersection(b_under, alg.cpre("fo", y, within=b_under))

    def step(y, z, w):
        w = alg.intersection(w, not_b)
        return alg.union(alg.apre(y, z, within=w), alg.cpre("fo", z, within=w))

    return const, step


def w_under(alg, b_under, start=None, progress: Progress = None, **kw) -> Result:
    """W̲ = νY. μZ. (¬B̲ ∩ (Apre(Y,Z) ∪ Cpre_Fo(Z))) ∪ (B̲ ∩ Cpre_Fo(Y))  (paper eq. 4, Alg. 1).

    ``start`` warm-starts Y (the paper uses W̄ ⊇ W̲); the result is the same.
    """
    const, step = _w_under_parts(alg, b_under)
    return nu_mu(alg, "w_under", alg.full() if start is None else start, const, step,
                 progress, **kw)


def w_over(alg, b_over, progress: Progress = None, **kw) -> Result:
    """W̄ = νY. μZ. (¬B̄ ∩ Upre(Y,Z)) ∪ (B̄ ∩ (Cpre_Fu(Y) ∪ Pre_{Fo∖Fu}(Y)))  (paper eq. 5)."""
    not_b = alg.difference(alg.full(), b_over)

    def const(y):
        return alg.intersection(b_over, alg.union(alg.cpre("fu", y, within=b_over),
                                                  alg.pre("fo-fu", y, within=b_over)))

    def step(y, z, w):
        return alg.upre(y, z, within=alg.intersection(w, not_b))

    return nu_mu(alg, "w_over", alg.full(), const, step, progress, **kw)


def l_over(alg, w_under_set, **kw) -> Result:
    """L̄ = ¬ μX. (Pre_Fu(X) ∪ W̲)  (paper Sec. 4.5); φ is in L̄ too but never in a set."""
    res = _timed_mu(alg, "l_over_complement",
                    lambda x, w: alg.union(alg.intersection(w_under_set, w),
                                           alg.pre("fu", x, within=w)), **kw)
    res.name = "l_over"
    res.set = alg.difference(alg.full(), res.set)
    return res


# -- the controller (SPEC §5) ----------------------------------------------------------------
def controller(alg, b_under, w) -> list:
    """The canonical abstract controller of Alg. 1 as one set per input (disjoint, union W̲).

    Replays the last outer iteration (Y = W̲): a cell outside B̲ gets, when it first enters Z,
    the lowest-index input with ``Fo ⊆ Y ∧ Fu ∩ Z ≠ ∅`` or ``Fo ⊆ Z`` (Z the previous inner
    iterate); a cell of B̲ ∩ W̲ gets the lowest-index input with ``Fo ⊆ W̲``.
    """
    t0 = time.perf_counter()
    n_u = alg.n_inputs
    per_input = [alg.empty() for _ in range(n_u)]
    dom = alg.empty()
    const, step = _w_under_parts(alg, b_under)
    c = const(w)
    not_b = alg.difference(alg.full(), b_under)
    z = alg.empty()
    while True:
        outside = alg.difference(alg.full(), z)
        new = alg.intersection(alg.union(alg.intersection(c, outside), step(w, z, outside)), outside)
        if alg.is_empty(new):
            break
        fresh = alg.intersection(new, not_b)
        for u in range(n_u):
            if alg.is_empty(fresh):
                break
            got = alg.union(alg.apre(w, z, u=u, within=fresh), alg.cpre("fo", z, u=u, within=fresh))
            got = alg.intersection(got, fresh)
            per_input[u] = alg.union(per_input[u], got)
            dom = alg.union(dom, got)
            fresh = alg.difference(fresh, got)
        assert alg.is_empty(fresh), "a cell entered Z without an input that puts it there"
        z = alg.union(z, new)
    assert alg.equal(z, w), "the replayed iteration did not reproduce W̲ (not a fixed point?)"
    rest = alg.intersection(b_under, w)
    for u in range(n_u):
        if alg.is_empty(rest):
            break
        got = alg.intersection(alg.cpre("fo", w, u=u, within=rest), rest)
        per_input[u] = alg.union(per_input[u], got)
        dom = alg.union(dom, got)
        rest = alg.difference(rest, got)
    assert alg.is_empty(rest), "a target cell of W̲ has no input keeping it in W̲"
    assert alg.equal(dom, w)
    log.info("controller: %.3fs", time.perf_counter() - t0)
    return per_input
