"""The BDD manager of the BDD backend: CUDD through ``dd.cudd`` (docs/bdd-backend.md), with
satsynth's variable layout and the conversions between truth tables and BDDs.

Bits come from :class:`~satsynth.algebra.encoding.Encoding` (the layout the SAT backend uses
too): per dimension the cell index in binary, a sink bit ``s``, input bits ``u_k`` and a primed
copy ``x{d}_{k}p``/``sp`` for the successor. Levels, top to bottom (:func:`variable_order`):
the input bits (most significant first), ``s``, ``sp``, then the index bits from the most
significant down with each current bit directly above its primed copy (current/next
interleaved) — by default bit k of every dimension before bit k − 1 of any (dimensions
interleaved), or dimension by dimension (``"blocks"``).

Without ``dd.cudd`` the manager falls back to the pure-Python ``dd.autoref`` (same results,
much slower) and warns.
"""
from __future__ import annotations

import warnings

import numpy as np

from ..errors import InternalError
from .encoding import Encoding

try:
    import dd.cudd as _dd
    HAVE_CUDD = True
except ImportError:  # pragma: no cover - the dd wheel ships dd.cudd
    import dd.autoref as _dd
    HAVE_CUDD = False


#: the initial variable orders (docs/bdd-backend.md "Encoding")
ORDERS = ("interleaved", "blocks")


def variable_order(enc: Encoding, kind: str = "interleaved") -> list[str]:
    """The initial levels, top first: the input bits (most significant first), ``s``, ``sp``,
    then the index bits from the most significant down, each current bit directly above its
    primed copy; ``"interleaved"`` takes bit k of every dimension before bit k − 1 of any,
    ``"blocks"`` dimension by dimension."""
    if kind not in ORDERS:
        raise InternalError(f"unknown variable order {kind!r} (one of {ORDERS})")
    order = [f"u_{k}" for k in reversed(range(enc.n_input_bits))] + ["s", "sp"]
    if kind == "blocks":
        keys = [(d, k) for d in range(enc.dim) for k in reversed(range(enc.bits[d]))]
    else:
        keys = [(d, k) for k in reversed(range(max(enc.bits))) for d in range(enc.dim)
                if k < enc.bits[d]]
    for d, k in keys:
        order += [enc.bit_name(d, k), enc.bit_name(d, k, True)]
    return order


class BddManager:
    """A CUDD manager (through ``dd``) with satsynth's variable layout for an
    :class:`~satsynth.algebra.encoding.Encoding` (module docstring), and the conversions between
    truth tables and BDDs."""

    def __init__(self, enc: Encoding, memory_gb: float | None = None,
                 order_kind: str = "interleaved"):
        if not HAVE_CUDD:
            warnings.warn("dd.cudd is not available: the BDD backend falls back to the pure-"
                          "Python dd.autoref (same results, much slower)", RuntimeWarning)
            self.bdd = _dd.BDD()
        else:
            mem = int((memory_gb or 2.0) * 2 ** 30)
            self.bdd = _dd.BDD(memory_estimate=mem)
        self.enc = enc
        self.order = order = variable_order(enc, order_kind)
        for v in order:
            self.bdd.add_var(v)
        self.bdd.configure(reordering=False)
        self.true, self.false = self.bdd.true, self.bdd.false

    def var(self, name: str):
        """The BDD of one variable."""
        return self.bdd.var(name)

    def level(self, name: str) -> int:
        """The current level of a variable (0 at the top)."""
        return self.bdd.level_of_var(name)

    def and_exists(self, u, v, qvars):
        """∃qvars. u ∧ v (one relational product on CUDD)."""
        if HAVE_CUDD:
            return _dd.and_exists(u, v, qvars)
        return self.bdd.exist(qvars, u & v)  # pragma: no cover

    # -- truth tables ---------------------------------------------------------------------
    def from_table(self, table: np.ndarray, bit_vars: list[str]):
        """The BDD of a boolean truth table; bit j of the table index is variable bit_vars[j].

        Built bottom-up level by level: at each level the pairs (low, high) of sub-functions
        are deduplicated with numpy and one node is made per distinct pair.
        """
        m = len(bit_vars)
        table = np.asarray(table, dtype=bool)
        if table.shape != (1 << m,):
            raise InternalError(f"a truth table of shape {table.shape} for {m} variables")
        # find_or_add needs the variable above its children: no reordering meanwhile
        dyn = self.bdd.configure(reordering=False)["reordering"]
        try:
            return self._from_table(table, bit_vars, m)
        finally:
            if dyn:
                self.bdd.configure(reordering=True)

    def _from_table(self, table, bit_vars, m):
        if m == 0:
            return self.true if table[0] else self.false
        if not table.any():
            return self.false
        if table.all():
            return self.true
        lv = [self.level(v) for v in bit_vars]
        top_first = sorted(range(m), key=lambda j: lv[j])
        # axis i of the C-order reshape is index bit m-1-i; put the top variable first
        t = table.reshape((2,) * m).transpose([m - 1 - j for j in top_first]).reshape(-1)
        ids = t.astype(np.int64)
        nodes = [self.false, self.true]
        for step in range(m):
            ids = self._level_nodes(bit_vars[top_first[m - 1 - step]], ids[0::2], ids[1::2],
                                    nodes)
        return nodes[int(ids[0])]

    def _level_nodes(self, var: str, lo: np.ndarray, hi: np.ndarray, nodes: list) -> np.ndarray:
        """One level of a bottom-up build: per entry the node ``var ? hi : lo`` of the
        sub-functions ``nodes[lo]``, ``nodes[hi]`` (``lo`` where they are equal), the pairs
        deduplicated with numpy, one new node per distinct pair (appended to ``nodes``)."""
        diff = lo != hi
        new = lo.copy()
        if diff.any():
            K = len(nodes)
            key = lo[diff] * K + hi[diff]
            uniq, inv = np.unique(key, return_inverse=True)
            base = len(nodes)
            fa = self.bdd.find_or_add
            for k in uniq.tolist():
                a, b = divmod(k, K)
                lo_f, hi_f = nodes[a], nodes[b]
                # CUDD keeps the then-edge regular: complement both children and the result
                if hi_f.negated:
                    nodes.append(~fa(var, ~lo_f, ~hi_f))
                else:
                    nodes.append(fa(var, lo_f, hi_f))
            new[diff] = base + inv.reshape(-1)
        return new

    def from_codes(self, codes: np.ndarray, bit_vars: list[str]):
        """The BDD of a set of assignments given by their codes (bit j of a code is variable
        ``bit_vars[j]``) — :meth:`from_table` of the table true exactly at ``codes`` — built
        bottom-up over the codes present only (:meth:`from_code_sets`)."""
        return self.from_code_sets([codes], bit_vars)[0]

    def from_code_sets(self, sets, bit_vars: list[str]) -> list:
        """:meth:`from_codes` of several sets of codes over the same variables at once, in
        O(Σ|codes| · |bit_vars|) numpy work and |bit_vars| steps in all, not 2^|bit_vars|:
        each set's number rides above the codes' bits, so one bottom-up pass builds every
        set's BDD (sharing their equal sub-functions). A partition's functions, constant on
        its cells, have one code per cell and input (docs/bdd-backend.md "Partitions")."""
        m = len(bit_vars)
        sets = [np.asarray(c, dtype=np.int64).reshape(-1) for c in sets]
        every = np.concatenate(sets) if sets else np.zeros(0, dtype=np.int64)
        if len(every) and (every.min() < 0 or every.max() >> m):
            raise InternalError(f"codes outside the {m} variables {bit_vars}")
        if m == 0 or not len(every):
            return [self.true if len(c) else self.false for c in sets]
        lv = [self.level(v) for v in bit_vars]
        top_first = sorted(range(m), key=lambda j: lv[j])
        key = np.zeros(len(every), dtype=np.int64)      # the top variable most significant
        for i, j in enumerate(top_first):
            key |= ((every >> j) & 1) << (m - 1 - i)
        key |= np.repeat(np.arange(len(sets), dtype=np.int64), [len(c) for c in sets]) << m
        key = np.sort(key)                              # sorted: so are its prefixes
        key = key[np.r_[True, key[1:] != key[:-1]]]
        ids = np.ones(len(key), dtype=np.int64)
        nodes = [self.false, self.true]
        dyn = self.bdd.configure(reordering=False)["reordering"]
        try:
            for step in range(m):
                up = key >> 1
                first = np.r_[True, up[1:] != up[:-1]]
                inv = np.cumsum(first) - 1
                lo, hi = np.zeros(int(inv[-1]) + 1, np.int64), np.zeros(int(inv[-1]) + 1, np.int64)
                odd = (key & 1).astype(bool)
                lo[inv[~odd]], hi[inv[odd]] = ids[~odd], ids[odd]
                ids = self._level_nodes(bit_vars[top_first[m - 1 - step]], lo, hi, nodes)
                key = up[first]
        finally:
            if dyn:
                self.bdd.configure(reordering=True)
        out = [self.false] * len(sets)
        for k, i in zip(key.tolist(), ids.tolist()):
            out[k] = nodes[i]
        return out

    def to_table(self, u, bit_vars: list[str]) -> np.ndarray:
        """The truth table of u over bit_vars (u must not depend on other variables)."""
        m = len(bit_vars)
        if m == 0:
            return np.array([u == self.true])
        lv = [self.level(v) for v in bit_vars]
        top_first = sorted(range(m), key=lambda j: lv[j])
        levels = [lv[j] for j in top_first]
        t = _TableWalker(self, m, levels, bit_vars).val(u, 0)
        # axis a of the reshape is variable top_first[a]; reorder so axis i is index bit m-1-i
        pos = {j: a for a, j in enumerate(top_first)}
        return t.reshape((2,) * m).transpose([pos[m - 1 - i] for i in range(m)]).reshape(-1)

    def cube(self, lits: dict):
        """The conjunction of the literals ``{name: value}`` (TRUE for none)."""
        return self.bdd.cube(lits) if lits else self.true


    def restrict(self, f, care):
        """A BDD equal to f wherever ``care`` holds (Coudert's restrict; on the pure-Python
        fallback simply ``f ∧ care``)."""
        if not HAVE_CUDD:
            return f & care
        return _dd.restrict(f, care)

    def lits(self, cube) -> dict:
        """A cube of signed variable numbers (:class:`~satsynth.algebra.encoding.Encoding`)
        as ``{name: value}``."""
        names = self.enc.all_vars
        return {names[abs(v) - 1]: v > 0 for v in cube}

    @property
    def library(self) -> str:
        """Which BDD package runs the manager."""
        return "dd.cudd (CUDD)" if HAVE_CUDD else "dd.autoref (pure Python)"

    def statistics(self) -> dict:
        """CUDD's statistics of the manager (empty on the fallback)."""
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return self.bdd.statistics() if HAVE_CUDD else {}


class _TableWalker:
    """Truth tables of BDD nodes over a list of levels (memoised; a class, not a recursive
    closure, so that no reference cycle holds BDD nodes: a cycle collected by the garbage
    collector may free the manager before its nodes)."""

    def __init__(self, mgr, m, levels, bit_vars):
        self.true, self.false = mgr.true, mgr.false
        self.m, self.levels, self.bit_vars = m, levels, bit_vars
        self.memo: dict = {}

    def val(self, f, i):
        """Table over variables top_first[i:], the top one as most significant index bit."""
        size = 1 << (self.m - i)
        if f == self.true:
            return np.ones(size, dtype=bool)
        if f == self.false:
            return np.zeros(size, dtype=bool)
        key = (int(f), i)
        r = self.memo.get(key)
        if r is not None:
            return r
        flev = f.level
        if flev < self.levels[i]:
            raise ValueError(f"the BDD depends on {f.var}, outside {self.bit_vars}")
        if flev == self.levels[i]:
            lo, hi = f.low, f.high
            if f.negated:
                lo, hi = ~lo, ~hi
            r = np.concatenate([self.val(lo, i + 1), self.val(hi, i + 1)])
        else:
            sub = self.val(f, i + 1)
            r = np.concatenate([sub, sub])
        self.memo[key] = r
        return r

