"""A small hash-consed And-Inverter Graph (AIG): the store of every formula of the SAT backend.

Literals are integers ``2·node + negated``; node 0 is the constant, so literal 0 is FALSE and 1
is TRUE. Input nodes carry a variable number (the DIMACS numbering of
:class:`satsynth.encoding.Encoding`). AND nodes are hash-consed on their (ordered) children, and
constants, ``x ∧ x`` and ``x ∧ ¬x`` fold on construction.

Every traversal (cofactor, composition, Tseitin, simulation, writers) is iterative — AIGs of
fixed-point iterates are deep, and Python recursion would overflow.
"""
from __future__ import annotations

from typing import Callable, Iterable, Sequence

import numpy as np

from ..errors import InternalError

FALSE = 0
TRUE = 1


def neg(a: int) -> int:
    """The negation of an AIG literal."""
    return a ^ 1


def bits_as_int(bits: np.ndarray) -> int:
    """A bool array as one Python integer, bit i = entry i: the word of a bit-parallel
    simulation (sat's cell simulation, sat-qe's truth tables)."""
    return int.from_bytes(np.packbits(np.asarray(bits, dtype=bool), bitorder="little").tobytes(),
                          "little")


def int_as_bits(word: int, n: int) -> np.ndarray:
    """The first n bits of a Python integer as a bool array, entry i = bit i (the inverse of
    :func:`bits_as_int`)."""
    raw = np.frombuffer(word.to_bytes((n + 7) // 8, "little"), dtype=np.uint8)
    return np.unpackbits(raw, bitorder="little")[:n].astype(bool)


class AIG:
    """A hash-consed And-Inverter Graph (module docstring): nodes are lists of children,
    literals integers ``2·node + negated``; every Boolean formula of the SAT backends lives in
    one of these."""

    def __init__(self):
        self.left: list[int] = [-1]     # node 0 = constant
        self.right: list[int] = [-1]
        self.input_var: dict[int, int] = {}   # node -> variable number
        self.var_node: dict[int, int] = {}    # variable number -> node
        self._hash: dict[tuple[int, int], int] = {}
        #: node -> (cubes, parity): the node is the union of the cubes (parity 0) or its
        #: complement (parity 1), as built by :meth:`cover`
        self.covers: dict[int, tuple[tuple, int]] = {}
        self._cubes: dict[tuple, int] = {}          # DIMACS cube -> its literal (cube)

    # -- construction ----------------------------------------------------------------------
    @property
    def n_nodes(self) -> int:
        return len(self.left)

    def var(self, v: int) -> int:
        """The (positive) literal of input variable v (created on first use)."""
        n = self.var_node.get(v)
        if n is None:
            n = len(self.left)
            self.left.append(-1)
            self.right.append(-1)
            self.input_var[n] = v
            self.var_node[v] = n
        return 2 * n

    def lit(self, dimacs: int) -> int:
        """AIG literal of a signed variable number (DIMACS style)."""
        return self.var(abs(dimacs)) ^ (1 if dimacs < 0 else 0)

    def is_and(self, node: int) -> bool:
        return self.left[node] >= 0

    def AND(self, a: int, b: int) -> int:
        if a > b:
            a, b = b, a
        if a <= TRUE:                 # FALSE ∧ b = FALSE, TRUE ∧ b = b
            return b if a else FALSE
        if a == b:
            return a
        if a ^ 1 == b:
            return FALSE
        key = (a, b)
        n = self._hash.get(key)
        if n is None:
            n = len(self.left)
            self.left.append(a)
            self.right.append(b)
            self._hash[key] = n
        return 2 * n

    def OR(self, a: int, b: int) -> int:
        return neg(self.AND(neg(a), neg(b)))

    def XOR(self, a: int, b: int) -> int:
        return self.OR(self.AND(a, neg(b)), self.AND(neg(a), b))

    def MUX(self, s: int, t: int, e: int) -> int:
        """s ? t : e."""
        if t == e:
            return t
        if s == TRUE:
            return t
        if s == FALSE:
            return e
        if t == TRUE:
            return self.OR(s, e)
        if t == FALSE:
            return self.AND(neg(s), e)
        if e == TRUE:
            return self.OR(neg(s), t)
        if e == FALSE:
            return self.AND(s, t)
        if t == neg(e):
            return neg(self.XOR(s, t))
        return self.OR(self.AND(s, t), self.AND(neg(s), e))

    def and_all(self, lits: Iterable[int]) -> int:
        """Balanced conjunction (keeps depth logarithmic)."""
        xs = list(lits)
        if not xs:
            return TRUE
        while len(xs) > 1:
            nxt = [self.AND(xs[i], xs[i + 1]) for i in range(0, len(xs) - 1, 2)]
            if len(xs) % 2:
                nxt.append(xs[-1])
            xs = nxt
        return xs[0]

    def or_all(self, lits: Iterable[int]) -> int:
        return self.and_all([a ^ 1 for a in lits]) ^ 1

    def cube(self, dimacs_lits: Iterable[int]) -> int:
        """The conjunction of DIMACS literals (remembered per tuple: covers repeat cubes)."""
        key = tuple(dimacs_lits)
        got = self._cubes.get(key)
        if got is None:
            var_node = self.var_node
            lits = []
            for l in key:
                n = var_node.get(abs(l))
                lits.append(self.lit(l) if n is None else 2 * n + (l < 0))
            got = self._cubes[key] = self.and_all(lits)
        return got

    def cover(self, cubes: Iterable[Iterable[int]]) -> int:
        """The union of cubes (DIMACS literals each); the node of a union of two or more is
        remembered in :attr:`covers` with its cubes, so that a solver can encode it natively
        (:meth:`tseitin`'s ``native``)."""
        cubes = [tuple(c) for c in cubes]
        out = self.or_all(self.cube(c) for c in cubes)
        if len(cubes) > 1 and out >> 1 and out >> 1 not in self.covers:
            self.covers[out >> 1] = (tuple(cubes), out & 1)
        return out

    def leq(self, a: Sequence[int], b: Sequence[int]) -> int:
        """a ≤ b for unsigned bit vectors given LSB first (equal lengths)."""
        le = TRUE
        for ak, bk in zip(a, b):
            diff = self.XOR(ak, bk)
            le = self.MUX(diff, bk, le)
        return le

    def leq_const(self, a: Sequence[int], c: int) -> int:
        """a ≤ c for an unsigned bit vector a (LSB first) and an integer constant c ≥ 0."""
        if c >= (1 << len(a)) - 1:
            return TRUE
        if c < 0:
            return FALSE
        # leq against constant bits, folded by hand: at a bit where c has 1, ``a ≤ c`` holds
        # if a has 0 there or the lower bits compare ≤ (OR(¬a_k, le)); where c has 0, only if
        # a has 0 there and the lower bits compare ≤ (AND(¬a_k, le)) — the very nodes
        # :meth:`leq`'s XOR/MUX chain folds to, with a fraction of the calls
        le = TRUE
        for k, ak in enumerate(a):
            le = neg(self.AND(ak, neg(le))) if (c >> k) & 1 else self.AND(neg(ak), le)
        return le

    def geq_const(self, a: Sequence[int], c: int) -> int:
        if c <= 0:
            return TRUE
        return neg(self.leq_const(a, c - 1))

    def from_truth_table(self, table: np.ndarray, var_lits: Sequence[int]) -> int:
        """The function with truth table ``table`` (bool, length 2^k; index bit j is the value
        of ``var_lits[j]``) as a reduced, shared decision diagram turned into multiplexers: the
        lowest index bit is the bottom variable. Identical sub-functions become one node."""
        return self.from_truth_tables([table], var_lits)[0]

    def from_truth_tables(self, tables: Sequence[np.ndarray], var_lits: Sequence[int]) -> list[int]:
        k = len(var_lits)
        cur = np.stack([np.asarray(t, dtype=bool).astype(np.int64) for t in tables])  # 0/1 = lits
        if cur.shape[1] != 1 << k:
            raise InternalError(f"truth tables of shape {cur.shape} for {k} variables")
        # entries are ids into ``lits`` (id -> AIG literal), so a level's distinct pairs are
        # found by a table of id pairs when there are few ids (the wide bottom levels), by
        # sorting otherwise; the MUXes are made in the order of their literal pairs either way
        cur = cur.reshape(-1)
        lits = np.array([FALSE, TRUE], dtype=np.int64)
        m = len(tables)
        for j in range(k):
            nl = len(lits)
            keys = cur[0::2] * nl + cur[1::2]
            if nl * nl <= 4 * len(keys) + 1024:
                seen = np.zeros(nl * nl, dtype=bool)
                seen[keys] = True
                uniq = np.flatnonzero(seen)
                inv = (np.cumsum(seen) - 1)[keys]
            else:
                uniq, inv = np.unique(keys, return_inverse=True)
            lo_lit, hi_lit = lits[uniq // nl], lits[uniq % nl]
            v = var_lits[j]
            out = np.empty(len(uniq), dtype=np.int64)
            for i in np.argsort(lo_lit * (1 << 31) + hi_lit, kind="stable").tolist():
                out[i] = self.MUX(v, int(hi_lit[i]), int(lo_lit[i]))
            lits, cur = out, inv.reshape(-1)
        return [int(x) for x in lits[cur.reshape(m)]]

    def from_codes(self, codes: np.ndarray, values: np.ndarray, var_lits: Sequence[int],
                   dont_care: bool = False) -> list[int]:
        """Functions given at some codes only, as reduced decision diagrams turned into
        multiplexers (the lowest code bit, ``var_lits[0]``, the bottom variable; bit j of a
        code is ``var_lits[j]``): row f of the 0/1 matrix ``values`` ``(F, len(codes))`` is
        function f's value at each code. Elsewhere a function is FALSE, or with
        ``dont_care`` anything: a node with one child given is that child. Built bottom-up
        over the codes given only, O(F · |codes| · |var_lits|), not 2^|var_lits|."""
        m = len(var_lits)
        codes = np.asarray(codes, dtype=np.int64).reshape(-1)
        vals = np.asarray(values, dtype=np.int64)
        if vals.ndim != 2 or vals.shape[1] != len(codes):
            raise InternalError(f"values of shape {vals.shape} for {len(codes)} codes")
        F = len(vals)
        if len(codes) and (codes.min() < 0 or codes.max() >> m):
            raise InternalError(f"codes outside the {m} variables")
        if len(np.unique(codes)) != len(codes):
            raise InternalError("a code given twice")
        key = ((np.arange(F, dtype=np.int64)[:, None] << m) | codes[None, :]).reshape(-1)
        order = np.argsort(key, kind="stable")
        key, lit = key[order], vals.reshape(-1)[order]      # literals: 0 FALSE, 1 TRUE
        for j in range(m):
            up = key >> 1
            first = np.r_[True, up[1:] != up[:-1]] if len(up) else np.zeros(0, dtype=bool)
            gid = np.cumsum(first) - 1
            n = int(first.sum())
            odd = (key & 1).astype(bool)
            absent = -1 if dont_care else FALSE
            lo, hi = np.full(n, absent, np.int64), np.full(n, absent, np.int64)
            lo[gid[~odd]], hi[gid[odd]] = lit[~odd], lit[odd]
            out = np.where(lo < 0, hi, lo)
            both = (lo >= 0) & (hi >= 0) & (lo != hi)
            if both.any():
                K = int(max(lo.max(), hi.max())) + 1
                uniq, inv = np.unique(lo[both] * K + hi[both], return_inverse=True)
                v = var_lits[j]
                made = np.array([self.MUX(v, h, l) for l, h in
                                 (divmod(k, K) for k in uniq.tolist())], dtype=np.int64)
                out[both] = made[inv.reshape(-1)]
            key, lit = up[first], out
        roots = [FALSE] * F
        for f, x in zip(key.tolist(), lit.tolist()):
            roots[f] = int(x)
        return roots

    # -- traversal -------------------------------------------------------------------------
    def cone(self, roots: Iterable[int], stop=None) -> list[int]:
        """The AND nodes in the cone of the root literals, children before parents; nodes in
        ``stop`` (a set or dict) are treated as leaves and left out."""
        seen: set[int] = set()
        skip = () if stop is None else stop
        left, right = self.left, self.right
        order = []
        stack = [(r >> 1, False) for r in roots]
        while stack:
            n, expanded = stack.pop()
            if expanded:
                order.append(n)
                continue
            if n in seen or left[n] < 0 or n in skip:
                continue
            seen.add(n)
            stack.append((n, True))
            for c in (left[n] >> 1, right[n] >> 1):
                if c not in seen and left[c] >= 0 and c not in skip:
                    stack.append((c, False))
        return order

    def size(self, roots: Iterable[int], limit: int | None = None) -> int:
        """Number of AND gates in the cone; with ``limit``, counting stops past it (the
        answer is then ``limit + 1``: "larger than the limit"). A plain count (no order: twice
        as fast as :meth:`cone`)."""
        seen: set[int] = set()
        add, left, right = seen.add, self.left, self.right
        stack = [r >> 1 for r in roots if left[r >> 1] >= 0]
        pop, push = stack.pop, stack.append
        while stack:
            n = pop()
            if n in seen:
                continue
            add(n)
            if limit is not None and len(seen) > limit:
                break
            a, b = left[n] >> 1, right[n] >> 1
            if left[a] >= 0 and a not in seen:
                push(a)
            if left[b] >= 0 and b not in seen:
                push(b)
        return len(seen)

    def support(self, roots: Iterable[int]) -> list[int]:
        """Variable numbers the roots depend on."""
        out = set()
        stack = [r >> 1 for r in roots]
        seen = set()
        while stack:
            n = stack.pop()
            if n in seen:
                continue
            seen.add(n)
            if n in self.input_var:
                out.add(self.input_var[n])
            elif self.is_and(n):
                stack.append(self.left[n] >> 1)
                stack.append(self.right[n] >> 1)
        return sorted(out)

    def compose(self, root: int, sub: dict[int, int], memo: dict | None = None) -> int:
        """Substitute literals for variables (``sub``: variable number → literal)."""
        memo = {} if memo is None else memo
        for n in self.cone([root], stop=memo):
            if n in memo:
                continue
            a, b = self.left[n], self.right[n]
            memo[n] = self.AND(self._map(a, sub, memo), self._map(b, sub, memo))
        return self._map(root, sub, memo)

    def _map(self, lit: int, sub, memo) -> int:
        n = lit >> 1
        if n == 0:
            return lit
        if n in self.input_var:
            v = self.input_var[n]
            base = sub.get(v, 2 * n)
        else:
            base = memo[n]
        return base ^ (lit & 1)

    def cofactor(self, root: int, var: int, value: bool, memo: dict | None = None) -> int:
        return self.compose(root, {var: TRUE if value else FALSE}, memo)

    def evaluate(self, roots: Sequence[int], values: dict[int, np.ndarray]) -> list[np.ndarray]:
        """Bit-parallel simulation: ``values`` maps variable → bool array (all the same length);
        variables not given are False. Intermediate arrays are freed after their last use."""
        length = len(next(iter(values.values()))) if values else 1
        order = self.cone(roots)
        last = {}
        for i, n in enumerate(order):
            last[self.left[n] >> 1] = i
            last[self.right[n] >> 1] = i
        val: dict[int, np.ndarray] = {}
        zeros = np.zeros(length, dtype=bool)

        def get(lit):
            n = lit >> 1
            if n == 0:
                x = zeros
            elif n in self.input_var:
                x = values.get(self.input_var[n], zeros)
            else:
                x = val[n]
            return ~x if lit & 1 else x

        keep = {r >> 1 for r in roots}
        for i, n in enumerate(order):
            val[n] = get(self.left[n]) & get(self.right[n])
            for c in (self.left[n] >> 1, self.right[n] >> 1):
                if last.get(c) == i and c in val and c not in keep:
                    del val[c]
        return [np.asarray(get(r), dtype=bool) for r in roots]

    # -- CNF -------------------------------------------------------------------------------
    def tseitin(self, roots: Iterable[int], var_of: dict[int, int], new_var: Callable[[], int],
                emit: Callable[[list[int]], None], const_var: int, guard: int = 0,
                native: bool = False) -> list[int]:
        """Tseitin clauses (full equivalence, 3 per AND) for every gate of the cone of ``roots``
        not yet in ``var_of`` (node → CNF variable; inputs map to their own variable number):
        the encoded nodes are the stop set, so an incremental solver pays only for new gates.
        Gates are numbered children first (right child before left, as a depth-first walk from
        the last root); ``const_var`` is a variable forced TRUE (node 0 is FALSE). Returns the
        CNF literals of the roots. Iterative. The one Tseitin encoder: :func:`to_cnf` and the
        SAT backend's solvers (:class:`~satsynth.algebra.sat_solver.SolverContext`) use it.
        A non-zero ``guard`` literal is added to every clause (the clauses hold while it is
        false: a solver's retirable group of query gates). With ``native``, a node of
        :attr:`covers` is encoded as its union of cubes (:meth:`_native_cover`), not gate by
        gate — equisatisfiable and the node's variable still determined by the inputs, but
        the cube selectors are not, so not for model counting (:func:`to_cnf` does not)."""
        roots = list(roots)
        left, right, input_var = self.left, self.right, self.input_var
        stack = [r >> 1 for r in roots]
        covers = self.covers if native else {}
        while stack:                       # gates not yet encoded, children first
            n = stack[-1]
            if n in var_of or left[n] < 0:   # encoded, an input or the constant
                stack.pop()
                continue
            if n in covers:
                stack.pop()
                var_of[n] = self._native_cover(n, new_var, emit, guard)
                continue
            a, b = left[n], right[n]
            a_n, b_n = a >> 1, b >> 1
            pend_b = left[b_n] >= 0 and b_n not in var_of
            if left[a_n] >= 0 and a_n not in var_of:
                stack.append(a_n)
                if pend_b:
                    stack.append(b_n)
                continue
            if pend_b:
                stack.append(b_n)
                continue
            stack.pop()
            v = new_var()
            var_of[n] = v
            va = var_of[a_n] if a_n in var_of else (input_var[a_n] if a_n else -const_var)
            vb = var_of[b_n] if b_n in var_of else (input_var[b_n] if b_n else -const_var)
            if a & 1:
                va = -va
            if b & 1:
                vb = -vb
            if guard:
                emit([-v, va, guard])
                emit([-v, vb, guard])
                emit([v, -va, -vb, guard])
            else:
                emit([-v, va])
                emit([-v, vb])
                emit([v, -va, -vb])
        return [self.cnf_lit(r, var_of, const_var) for r in roots]

    def _native_cover(self, n: int, new_var: Callable[[], int],
                      emit: Callable[[list[int]], None], guard: int) -> int:
        """A variable v equivalent to node n of :attr:`covers` by clauses over its cubes:
        with ``U = ∨_k cube_k`` and node n ≡ U (parity 0) or ¬U (parity 1), ``p = v`` or
        ``¬v`` accordingly: ``cube_k → p`` (one clause per cube) and ``p → ∨_k s_k`` with
        selectors ``s_k → cube_k`` (one binary clause per literal). ``guard`` as in
        :meth:`tseitin`."""
        cubes, parity = self.covers[n]
        v = new_var()
        p = -v if parity else v
        g = [guard] if guard else []
        sels = []
        for cube in cubes:
            emit([p] + [-l for l in cube] + g)
            s = new_var()
            sels.append(s)
            for l in cube:
                emit([-s, l] + g)
        emit([-p] + sels + g)
        return v

    def cnf_lit(self, lit: int, var_of: dict[int, int], const_var: int) -> int:
        """The CNF literal of an AIG literal whose gate is already in ``var_of``."""
        n = lit >> 1
        if n == 0:
            v = -const_var       # node 0 is FALSE; const_var is forced TRUE
        elif n in self.input_var:
            v = self.input_var[n]
        else:
            v = var_of[n]
        return -v if lit & 1 else v


# -- CNF -------------------------------------------------------------------------------------------
def to_cnf(aig: AIG, root: int, n_vars: int) -> tuple[int, list[list[int]]]:
    """A CNF equisatisfiable with ``root`` whose models, projected on variables 1..n_vars, are
    exactly the root's models (Tseitin gates are functionally determined, so the model count is
    preserved as long as every one of 1..n_vars is declared). Returns (total variables, clauses)."""
    clauses: list[list[int]] = []
    nxt = [n_vars]

    def new_var():
        nxt[0] += 1
        return nxt[0]

    const = new_var()
    clauses.append([const])
    var_of: dict[int, int] = {}
    (out,) = aig.tseitin([root], var_of, new_var, clauses.append, const)
    clauses.append([out])
    return nxt[0], clauses
