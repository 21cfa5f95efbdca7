"""Shared helpers of the core test suite (tests/test_core_*.py).

* :func:`succ` — a pair's successor set as (frozenset of valid cells, sink flag);
* :class:`RefSolver` — an independent, deliberately naive implementation of the fixed points
  of SPEC §4 and the controller of SPEC §5 over plain Python sets, used to cross-check
  :mod:`satsynth.fixpoints` on random finite abstractions;
* session-scoped runs of the examples at coarse grids (computed once).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
DATA = Path(__file__).resolve().parent / "data"


def succ(rel, valid, cell, u, n_inputs):
    """Successor set of (cell, u): the valid cells in it and whether φ is in it (a removed
    cell is φ, SPEC §2)."""
    p = cell * n_inputs + u
    members = [int(c) for c in rel.members(p)]
    cells = frozenset(c for c in members if valid[c])
    return cells, bool(rel.sink[p]) or len(cells) < len(members)


def table(a):
    """{(cell, u): ((Fo cells, Fo sink), (Fu cells, Fu sink))} over the valid cells."""
    out = {}
    for x in np.flatnonzero(a.valid):
        for u in range(a.n_inputs):
            out[(int(x), u)] = (succ(a.f_over, a.valid, int(x), u, a.n_inputs),
                                succ(a.f_under, a.valid, int(x), u, a.n_inputs))
    return out


def mask_set(mask):
    return frozenset(int(i) for i in np.flatnonzero(mask))


# -- an independent reference of SPEC §4-5 over Python sets ----------------------------------
class RefSolver:
    """SPEC §4 and §5 literally, over Python sets; ``fo[x][u] = (cells, sink)``, same for fu."""

    def __init__(self, cells, n_inputs, fo, fu, b_under, b_over):
        self.X = frozenset(cells)
        self.U = range(n_inputs)
        self.fo, self.fu = fo, fu
        self.bu, self.bo = frozenset(b_under), frozenset(b_over)

    @staticmethod
    def from_abstraction(a):
        t = table(a)
        fo = {x: {} for x in np.flatnonzero(a.valid).tolist()}
        fu = {x: {} for x in fo}
        for (x, u), (o, un) in t.items():
            fo[x][u], fu[x][u] = o, un
        return RefSolver(fo.keys(), a.n_inputs, fo, fu, mask_set(a.b_under), mask_set(a.b_over))

    # F(x,u) ⊆ T: no sink, every cell in T;  F(x,u) ∩ T ≠ ∅: some cell in T (φ never in T)
    def _sub(self, F, x, u, T):
        cells, sink = F[x][u]
        return not sink and cells <= T

    def _meet(self, F, x, u, T):
        return bool(F[x][u][0] & T)

    def cpre(self, F, T):
        return frozenset(x for x in self.X if any(self._sub(F, x, u, T) for u in self.U))

    def pre(self, F, T):
        return frozenset(x for x in self.X if any(self._meet(F, x, u, T) for u in self.U))

    def pre_diff(self, T):
        return frozenset(x for x in self.X if any((self.fo[x][u][0] - self.fu[x][u][0]) & T
                                                  for u in self.U))

    def apre(self, T, S):
        return frozenset(x for x in self.X if any(
            self._sub(self.fo, x, u, T) and self._meet(self.fu, x, u, S) for u in self.U))

    def upre(self, T, S):
        return frozenset(x for x in self.X if any(
            self._sub(self.fu, x, u, T) and self._meet(self.fo, x, u, S) for u in self.U))

    @staticmethod
    def lfp(f):
        z = frozenset()
        while True:
            n = f(z)
            if n == z:
                return z
            z = n

    @staticmethod
    def gfp(f, y):
        while True:
            n = f(y)
            if n == y:
                return y
            y = n

    def nu_mu(self, g, y0=None):
        return self.gfp(lambda y: self.lfp(lambda z: g(y, z)), self.X if y0 is None else y0)

    def w_under(self, y0=None):
        nb = self.X - self.bu
        return self.nu_mu(lambda y, z: (nb & (self.apre(y, z) | self.cpre(self.fo, z)))
                          | (self.bu & self.cpre(self.fo, y)), y0)

    def w_over(self):
        nb = self.X - self.bo
        return self.nu_mu(lambda y, z: (nb & self.upre(y, z))
                          | (self.bo & (self.cpre(self.fu, y) | self.pre_diff(y))))

    def as_reach(self):
        nb = self.X - self.bu
        return self.nu_mu(lambda y, z: (nb & (self.apre(y, z) | self.cpre(self.fo, z))) | self.bu)

    def wc_reach(self):
        return self.lfp(lambda z: self.cpre(self.fo, z) | self.bu)

    def wc_buchi(self):
        return self.nu_mu(lambda y, z: (self.bu & self.cpre(self.fo, y)) | self.cpre(self.fo, z))

    def l_over(self, wu):
        return self.X - self.lfp(lambda x: self.pre(self.fu, x) | wu)

    def controller(self, w):
        """SPEC §5: replay the last outer iteration with Y = W̲; lowest index first."""
        c = {}
        nb = self.X - self.bu
        z = frozenset()
        while True:
            new = ((nb & (self.apre(w, z) | self.cpre(self.fo, z)))
                   | (self.bu & self.cpre(self.fo, w))) - z
            if not new:
                break
            for x in new & nb:
                c[x] = min(u for u in self.U
                           if (self._sub(self.fo, x, u, w) and self._meet(self.fu, x, u, z))
                           or self._sub(self.fo, x, u, z))
            z = z | new
        assert z == w
        for x in self.bu & w:
            c[x] = min(u for u in self.U if self._sub(self.fo, x, u, w))
        return c


# -- the examples, run once per session --------------------------------------------------------
COARSE = {"robot": [0.1], "vanderpol": [0.25], "dubins-paper": [0.2], "dubins": [0.2],
          "two-cell": None, "two-cell-no-epsilon": None}


def load_example(name, eta=None):
    from satsynth.abstraction import load
    s = load(EXAMPLES / f"{name}.toml")
    if eta is not None:
        s = s.with_eta(eta)
    return s


_RUNS: dict = {}


def example_run(name, eta="coarse", warm_start=True):
    from satsynth.synthesis import pipeline
    eta = COARSE[name] if eta == "coarse" else eta
    key = (name, tuple(eta) if eta else None, warm_start)
    if key not in _RUNS:
        s = load_example(name, eta)
        _RUNS[key] = (s, pipeline.run(s, warm_start=warm_start))
    return _RUNS[key]


@pytest.fixture(scope="session")
def dubins_fine():
    """dubins at η = 0.1: the coarsest grid with a non-empty W̲ (S2 is 0.12 − η wide in x3)."""
    from satsynth.synthesis import pipeline
    s = load_example("dubins", [0.1])
    return s, pipeline.run(s, extras=False)


# -- high-precision evaluation of expressions (mpmath) ---------------------------------------
def mp_ops():
    """The mpmath interpretation of expressions (constants exactly as rationals)."""
    from satsynth.model.expr import MpOps
    return MpOps
