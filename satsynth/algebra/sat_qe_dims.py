"""sat-qe's eliminations one dimension at a time (docs/sat-backend.md "sat-qe"; SPEC §4's
``Pre``/``Cpre`` parts ``∃x′. F(x,u,x′) ∧ T(x′)`` and ``∀x′. F(x,u,x′) → T(x′)``).

A box relation is a product over the dimensions: ``F_u(x,x′) = ne(x) ∧ ⋀_d in_d(x,x′_d)``,
``in_d`` the comparators of ``x′_d`` against the bound vectors ``lo_d(x)``, ``hi_d(x)`` and the
wrap flag ``w_d(x)`` (:meth:`Circuits.inside <satsynth.algebra.sat_circuits.Circuits.inside>`).
A target given by its exact cube cover is a union of products ``⋁_c ⋀_d c_d(x′_d)``. ∃x′
distributes over ∨ and, the x′_d being disjoint, over that ∧:

    ∃x′. F_u ∧ T = ne ∧ ⋁_c ⋀_d E_d[c_d](lo_d, hi_d, w_d),
    E_d[f] = ∃x′_d. in(lo, hi, w; x′_d) ∧ f(x′_d),

and ``E_d[f]`` is eliminated by z3 **once**, over placeholder variables for the bounds, then
evaluated on every (relation, input)'s bound tables. ``Fo ∖ Fu`` is the union of products
``Fo ∧ ¬ne_Fu`` and, per dimension k, ``Fo`` with ``in^Fo_k`` replaced by
``in^Fo_k ∧ ¬in^Fu_k`` (a second placeholder set). ``∀x′. (F ∧ cell(x′)) → T(x′)`` is
``¬∃x′. F ∧ (cells ∖ T)(x′)``. Before it is used, the product form is checked on the circuits
themselves: the placeholders substituted by a relation's bound circuits must give back its
``box`` literal (hash-consed, so equal literals are equal formulas) or a formula shown
equivalent to it by a SAT miter; a relation that fails
(a finite abstraction's decision diagram) keeps the whole-formula elimination.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..errors import InternalError
from .aig import AIG, neg
from .encoding import Encoding
from .sat_circuits import Circuits

#: the first variable number of the bound placeholders (far above any encoding variable)
_BASE = 1 << 24
#: placeholder roles: lo/hi bits and the wrap flag of the first and of the second relation
_ROLES = ("lo", "hi", "w", "lo2", "hi2", "w2")
_SPAN = 64


def _ph(role: str, k: int = 0) -> int:
    """The variable number of a bound placeholder (role, bit k)."""
    return _BASE + _ROLES.index(role) * _SPAN + k


class DimensionQE:
    """``∃x′`` of a box relation (or Fo ∖ Fu) against an exact cube cover as a truth table over
    the index codes, one z3 elimination per (dimension, cube factor) (module docstring).

    ``eliminate(lit, qvars)``: ∃qvars of the AIG literal by z3, as an AIG literal;
    ``declare(var, name)``: a placeholder variable made known to the z3 translation;
    ``codes``: per index variable its value on every code (the code space);
    ``equivalent(a, b)``: are two AIG literals the same function (a SAT miter)."""

    def __init__(self, enc: Encoding, aig: AIG, c: Circuits,
                 eliminate: Callable[[int, Sequence[int]], int],
                 declare: Callable[[int, str], None], codes: dict[int, np.ndarray],
                 n_inputs: int, equivalent: Callable[[int, int], bool]):
        self.enc, self.aig, self.c = enc, aig, c
        self._eliminate = eliminate
        self._codes = codes
        self.n_inputs = n_inputs
        self._equivalent = equivalent
        nb = max(enc.bits)
        if nb > _SPAN:
            raise InternalError(f"{nb} bits in one dimension")
        for role in _ROLES:
            for k in range(nb if role[0] != "w" else 1):
                declare(_ph(role, k), f"qe_{role}_{k}")
        self._var_dim = {enc.state_var(d, k, True): d
                         for d in range(enc.dim) for k in range(enc.bits[d])}
        self._inside = [self._inside_ph(d, "") for d in range(enc.dim)]
        self._inside2 = [self._inside_ph(d, "2") for d in range(enc.dim)]
        #: the relations whose box literal is the product form (checked, not assumed)
        self.product = {r for r in ("fo", "fu") if self._is_product(r)}
        if {"fo", "fu"} <= self.product and self._same(c.box["fo-fu"],
                                                       aig.AND(c.box["fo"], neg(c.box["fu"]))):
            self.product.add("fo-fu")
        self._elim: dict[tuple, int] = {}          # (kind, d, factor) -> E over placeholders
        self._tables: dict[tuple, np.ndarray] = {}  # (rel, u, kind, d, factor) -> table
        self._bounds: dict[tuple, dict[int, np.ndarray]] = {}
        self._ne: dict[tuple, np.ndarray] = {}
        self.eliminations = 0

    # -- the product form, checked ---------------------------------------------------------
    def _inside_ph(self, d: int, suffix: str) -> int:
        e, aig = self.enc, self.aig
        lo = [aig.var(_ph("lo" + suffix, k)) for k in range(e.bits[d])]
        hi = [aig.var(_ph("hi" + suffix, k)) for k in range(e.bits[d])]
        xp = [aig.var(e.state_var(d, k, True)) for k in range(e.bits[d])]
        return self.c.inside(lo, hi, aig.var(_ph("w" + suffix)), xp)

    def _sub(self, r: str, d: int, suffix: str = "", u: int | None = None) -> dict[int, int]:
        """Placeholders → the relation's bound circuits of dimension d (cofactored at u)."""
        lo_bits, hi_bits, w = self.c.bounds[r][d]
        fix = (lambda b: b) if u is None else (lambda b: self.c.fix_u(b, u))
        sub = {_ph("lo" + suffix, k): fix(b) for k, b in enumerate(lo_bits)}
        sub.update({_ph("hi" + suffix, k): fix(b) for k, b in enumerate(hi_bits)})
        sub[_ph("w" + suffix)] = fix(w)
        return sub

    def _is_product(self, r: str) -> bool:
        c, aig = self.c, self.aig
        if r not in c.bounds:
            return False
        members = [c.nonempty[r]] + [aig.compose(self._inside[d], self._sub(r, d))
                                     for d in range(self.enc.dim)]
        return self._same(c.box[r], aig.and_all(members))

    def _same(self, a: int, b: int) -> bool:
        """Equal literals, or a miter shown unsatisfiable (constant bounds fold differently
        when built directly than when substituted)."""
        return a == b or self._equivalent(a, b)

    # -- eliminations and their tables -----------------------------------------------------
    def _factors(self, cube) -> list[tuple[int, ...]]:
        """A cube over (x′, s′) (s′ = 0) split into its per-dimension literal tuples."""
        out: list[list[int]] = [[] for _ in range(self.enc.dim)]
        for lit in cube:
            d = self._var_dim.get(abs(lit))
            if d is not None:
                out[d].append(lit)
            elif lit != -self.enc.sink_var(True):
                raise InternalError(f"literal {lit} in a successor cube")
        return [tuple(sorted(f)) for f in out]

    def _e(self, kind: str, d: int, factor: tuple[int, ...]) -> int:
        """``E_d[f]`` over the placeholders: ``∃x′_d. in(x′_d) ∧ f(x′_d)`` (kind "box") or
        ``∃x′_d. in(x′_d) ∧ ¬in2(x′_d) ∧ f(x′_d)`` (kind "diff"), by z3, remembered."""
        key = (kind, d, factor)
        got = self._elim.get(key)
        if got is None:
            aig, e = self.aig, self.enc
            body = aig.AND(self._inside[d], aig.cube(factor))
            if kind == "diff":
                body = aig.AND(body, neg(self._inside2[d]))
            got = self._elim[key] = self._eliminate(
                body, [e.state_var(d, k, True) for k in range(e.bits[d])])
            self.eliminations += 1
        return got

    def _bound_values(self, r: str, u: int, d: int, suffix: str) -> dict[int, np.ndarray]:
        key = (r, u, d, suffix)
        got = self._bounds.get(key)
        if got is None:
            sub = self._sub(r, d, suffix, u)
            vals = self.aig.evaluate(list(sub.values()), self._codes)
            got = self._bounds[key] = dict(zip(sub, vals))
        return got

    def _table(self, rels: tuple[str, ...], u: int, kind: str, d: int, factor) -> np.ndarray:
        key = (rels, u, kind, d, factor)
        got = self._tables.get(key)
        if got is None:
            values = dict(self._bound_values(rels[0], u, d, ""))
            if kind == "diff":
                values.update(self._bound_values(rels[1], u, d, "2"))
            got = self._tables[key] = self.aig.evaluate([self._e(kind, d, factor)], values)[0]
        return got

    def _nonempty(self, r: str, u: int) -> np.ndarray:
        got = self._ne.get((r, u))
        if got is None:
            got = self._ne[(r, u)] = self.aig.evaluate([self.c.fix_u(self.c.nonempty[r], u)],
                                                       self._codes)[0]
        return got

    def exists(self, rel: str, u: int, cubes) -> np.ndarray:
        """``{x | ∃x′. F_rel(x,u,x′) ∧ cubes(x′)}`` as a truth table over the index codes, for
        an exact cover ``cubes`` over (x′, s′) of valid successor codes (module docstring)."""
        if rel not in self.product:
            raise InternalError(f"{rel} is not a product of dimensions")
        e = self.enc
        acc = np.zeros(e.code_space, dtype=bool)
        base = "fo" if rel == "fo-fu" else rel
        ne = self._nonempty(base, u)
        for cube in cubes:
            fs = self._factors(cube)
            parts = [self._table((base,), u, "box", d, f) for d, f in enumerate(fs)]
            if rel != "fo-fu":
                acc |= ne & np.logical_and.reduce(parts)
                continue
            # Fo ∖ Fu = (Fo ∧ ¬ne_Fu) ∨ ⋁_k (Fo with in_k ∧ ¬in^Fu_k)
            alts = [~self._nonempty("fu", u) & np.logical_and.reduce(parts)]
            for k, f in enumerate(fs):
                diff = self._table(("fo", "fu"), u, "diff", k, f)
                alts.append(np.logical_and.reduce(parts[:k] + [diff] + parts[k + 1:]))
            acc |= ne & np.logical_or.reduce(alts)
        return acc

    def stats(self) -> dict:
        return {"qe_dim_eliminations": self.eliminations, "qe_dim_tables": len(self._tables)}

