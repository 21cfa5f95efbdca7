"""The iterates of SPEC §11's fixed points, for export (issue 18 item 4): the sequence of the
outermost variable, as ``keep_iterates`` gives the Büchi fixed points' outer iterates
(:mod:`.fixpoints`).

W̲ = νY_d. … and W̄ = νY. […] are both ν-loops outside: their outer iterates
``Y⁽⁰⁾ ⊇ Y⁽¹⁾ ⊇ … ⊇ Y⁽ᵏ⁾`` start at the full set (W̄) or the warm start (W̲ from W̄), and the
last is the fixed point. They are observed, never recomputed, so they are the iterates of the
very run that gives the set, by :mod:`.parity`'s own engine:

* W̲ — :func:`~.parity.solve_level` on :func:`~.parity.w_under_spec` with a variable list
  that records every value given to the outermost level;
* W̄ — :func:`~.parity.w_over_parity` on an algebra that records the first argument of
  every ``Upre(Y, Y_i)`` its body asks (Y is the outer variable, the same set for the whole
  of one outer iteration).

The inner levels' values are not kept.
"""
from __future__ import annotations

from typing import Any

from .fixpoints import Result
from .parity import solve_level, w_over_parity, w_under_spec


class _Recording(list):
    """The variables of a nested fixed point, by level, recording ``level``'s values."""

    def __init__(self, n: int, level: int):
        super().__init__([None] * n)
        self.level = level
        self.values: list = []

    def __setitem__(self, i, value):
        if i == self.level and (not self.values or self.values[-1] is not value):
            self.values.append(value)
        super().__setitem__(i, value)


class _UpreRecorder:
    """``alg`` as it is, but every new first argument of ``upre`` is recorded."""

    def __init__(self, alg):
        self._alg = alg
        self.values: list = []

    def __getattr__(self, name: str) -> Any:
        return getattr(self._alg, name)

    def upre(self, y, z, **kw):
        """``Upre(y, z)`` of the algebra, ``y`` recorded when it is new."""
        if not self.values or self.values[-1] is not y:
            self.values.append(y)
        return self._alg.upre(y, z, **kw)


def w_under_iterates(alg, C, start=None) -> Result:
    """:func:`~.parity.w_under_parity` with ``iterates``: the outer ν-variable's values in
    order (the first is ``start`` or the full set, the last the set)."""
    spec = w_under_spec(alg, C)
    top = len(spec.kinds) - 1
    env = _Recording(len(spec.kinds), top)
    s = solve_level(alg, spec, top, env, start=start)
    return Result("w_under_parity", s, outer=len(env.values), iterates=list(env.values))


def w_over_iterates(alg, C) -> Result:
    """:func:`~.parity.w_over_parity` with ``iterates``: the outer Y's values in order (the
    full set first, the set last)."""
    rec = _UpreRecorder(alg)
    res = w_over_parity(rec, C)
    its = rec.values or [res.set]
    return Result(res.name, res.set, res.outer, res.inner, res.seconds, iterates=list(its))


__all__ = ["w_over_iterates", "w_under_iterates"]
