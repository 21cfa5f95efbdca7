"""Boolean encoding of abstract states, inputs and successors (shared by the SAT and BDD backends).

Backend-neutral: no solver or BDD package is imported here. Everything is described with
numpy arrays, integer codes, and *cubes* (tuples of signed 1-based variable numbers, DIMACS
style, over :attr:`Encoding.all_vars`).

Bit order
---------
A state code is the concatenation, dimension 0 first, of the per-dimension cell indices in
binary, **least significant bit first**, followed by one sink bit::

    state_vars = [x1_0, x1_1, ..., x1_{b1-1}, x2_0, ..., x{D}_{b_D-1}, s]

``x{i}_{k}`` is bit k (weight 2^k) of the index of the state variable ``x{i}`` of the spec
(dimension d = i − 1; :meth:`Encoding.bit_name`); ``b = max(1, ceil(log2 n))`` bits each.
The integer *code* of a state has bit j equal to ``state_vars[j]``; a cell with multi-index
``(i_0, ..., i_{D-1})`` has code ``Σ_d i_d << off_d`` (sink bit 0). The sink φ has the code
with only ``s`` set (all index bits 0). Inputs: ``u_0 .. u_{m-1}`` (LSB first,
``m = ceil(log2 |U|)``, 0 bits when |U| = 1). The successor (primed) copy has the same layout
with names ``x{i}_{k}p`` and ``sp``.

Variable numbering (1-based, for cubes and DIMACS): ``state_vars``, then ``input_vars``,
then ``next_vars``.

Validity — the phantom codes
----------------------------
Not every code names a state. A state code is *valid* iff ``s = 0``, every index is below
``n_d`` (sizes need not be powers of two) and the cell is not removed (an obstacle cell is not
a state). An input code is valid iff it is below |U|. A successor code is valid iff it is a
valid state code or exactly the sink code. Every query of a solver backend must conjoin these
constraints; :meth:`valid_state_cubes`, :meth:`valid_input_cubes`, :meth:`valid_code_mask`
describe them.

A finite abstraction without a grid is encoded as a one-dimensional, non-periodic grid of
``n_cells`` cells.

The automaton state of a product (SPEC §11)
-------------------------------------------
:class:`ProductEncoding` adds ``k = max(1, ceil(log2 |Q|))`` bits ``q_0 .. q_{k-1}`` (LSB first)
for the automaton state: state q has code q, codes ≥ |Q| are phantom. A product formula is
numbered state bits ``1..S``, then the q bits ``S+1..S+k``, then the input bits.
"""
from __future__ import annotations

import functools

import math
from fractions import Fraction
from typing import Iterable, Sequence

import numpy as np

from ..errors import InternalError
from .aig import bits_as_int


def _bits(n: int) -> int:
    return max(1, math.ceil(math.log2(n))) if n > 1 else 1


Cube = tuple  # of signed ints (DIMACS-style literals)


class Encoding:
    """The bit-level layout of one abstraction (see the module docstring for the bit order)."""

    def __init__(self, abstraction):
        a = abstraction
        self.abstraction = a
        self.grid = a.grid
        if a.grid is not None:
            self.n = tuple(int(k) for k in a.grid.n)
            self.periodic = tuple(bool(p) for p in a.grid.periodic)
        else:
            self.n = (int(a.n_cells),)
            self.periodic = (False,)
        self.dim = len(self.n)
        self.n_cells = int(a.n_cells)
        self.n_inputs = int(a.n_inputs)
        self.valid = np.asarray(a.valid, dtype=bool).copy()
        self.bits = tuple(_bits(k) for k in self.n)
        self.offsets = tuple(int(v) for v in np.concatenate([[0], np.cumsum(self.bits)[:-1]]))
        self.n_index_bits = int(sum(self.bits))
        self.n_state_bits = self.n_index_bits + 1          # + sink bit
        self.sink_bit = self.n_index_bits
        self.n_input_bits = math.ceil(math.log2(self.n_inputs)) if self.n_inputs > 1 else 0
        self.state_vars = [self.bit_name(d, k) for d in range(self.dim)
                           for k in range(self.bits[d])] + ["s"]
        self.input_vars = [f"u_{k}" for k in range(self.n_input_bits)]
        self.next_vars = [self.bit_name(d, k, True) for d in range(self.dim)
                          for k in range(self.bits[d])] + ["sp"]
        self.all_vars = self.state_vars + self.input_vars + self.next_vars
        self._index = {v: i + 1 for i, v in enumerate(self.all_vars)}
        self.sink_code = 1 << self.sink_bit

    # -- variables -----------------------------------------------------------------------------
    @staticmethod
    def bit_name(d: int, k: int, primed: bool = False) -> str:
        """The name of bit k of dimension d (0-based): ``x{d+1}_{k}``, after the spec's state
        variable ``x{d+1}``; ``p`` appended for the successor copy."""
        return f"x{d + 1}_{k}" + ("p" if primed else "")

    def var(self, name: str) -> int:
        """1-based number of a variable (DIMACS numbering of this encoding)."""
        return self._index[name]

    def state_var(self, d: int, k: int, primed: bool = False) -> int:
        base = 1 + (self.n_state_bits + self.n_input_bits if primed else 0)
        return base + self.offsets[d] + k

    def sink_var(self, primed: bool = False) -> int:
        return 1 + self.sink_bit + (self.n_state_bits + self.n_input_bits if primed else 0)

    def input_var(self, k: int) -> int:
        return 1 + self.n_state_bits + k

    def var_map(self) -> list[dict]:
        """One entry per variable: number, name, role, dimension, bit (weight 2^bit)."""
        out = []
        for primed, role in ((False, "state"), (True, "next")):
            for d in range(self.dim):
                for k in range(self.bits[d]):
                    v = self.state_var(d, k, primed)
                    out.append({"var": v, "name": self.all_vars[v - 1], "role": role,
                                "state": f"x{d + 1}", "dim": d, "bit": k, "n": self.n[d],
                                "periodic": self.periodic[d]})
            v = self.sink_var(primed)
            out.append({"var": v, "name": self.all_vars[v - 1], "role": role + "_sink"})
        for k in range(self.n_input_bits):
            v = self.input_var(k)
            out.append({"var": v, "name": self.all_vars[v - 1], "role": "input", "bit": k,
                        "n": self.n_inputs})
        return sorted(out, key=lambda e: e["var"])

    # -- codes ---------------------------------------------------------------------------------
    def unflat(self, ids) -> np.ndarray:
        ids = np.asarray(ids, dtype=np.int64)
        if self.grid is not None:
            return self.grid.unflat(ids)
        return ids[..., None]

    def flat(self, idx) -> np.ndarray:
        idx = np.asarray(idx, dtype=np.int64)
        if self.grid is not None:
            return self.grid.flat(idx)
        return idx[..., 0]

    def code_of_cells(self, ids) -> np.ndarray:
        """Integer state codes of cell ids."""
        idx = self.unflat(ids)
        code = np.zeros(idx.shape[:-1], dtype=np.int64)
        for d in range(self.dim):
            code |= idx[..., d] << self.offsets[d]
        return code

    def cells_of_codes(self, codes) -> np.ndarray:
        """Cell ids of integer state codes; −1 for codes naming no state (phantom or sink)."""
        codes = np.asarray(codes, dtype=np.int64)
        idx = np.empty(codes.shape + (self.dim,), dtype=np.int64)
        bad = (codes >> self.sink_bit) != 0
        for d in range(self.dim):
            i = (codes >> self.offsets[d]) & ((1 << self.bits[d]) - 1)
            bad |= i >= self.n[d]
            idx[..., d] = np.minimum(i, self.n[d] - 1)
        ids = self.flat(idx)
        out = np.where(bad, -1, ids)
        ok = out >= 0
        out[ok] = np.where(self.valid[out[ok]], out[ok], -1)
        return out

    def encode_cells(self, ids) -> np.ndarray:
        """Bit matrix (len(ids), n_state_bits): column j is ``state_vars[j]``."""
        codes = self.code_of_cells(np.atleast_1d(ids))
        return ((codes[:, None] >> np.arange(self.n_state_bits)) & 1).astype(bool)

    def decode_bits(self, bits) -> np.ndarray:
        """Inverse of :meth:`encode_cells` (−1 for phantom codes and the sink code)."""
        bits = np.atleast_2d(np.asarray(bits, dtype=np.int64))
        codes = (bits << np.arange(bits.shape[1])).sum(axis=1)
        return self.cells_of_codes(codes)

    def encode_input(self, u: int) -> list[bool]:
        return [bool((u >> k) & 1) for k in range(self.n_input_bits)]

    def input_cube(self, u: int) -> Cube:
        return tuple(self.input_var(k) if (u >> k) & 1 else -self.input_var(k)
                     for k in range(self.n_input_bits))

    def cell_cube(self, cell: int, primed: bool = False) -> Cube:
        """The full cube (every state bit, sink bit 0) of one cell."""
        code, v0 = int(self.code_of_cells([cell])[0]), self.state_var(0, 0, primed)
        return tuple(v0 + j if (code >> j) & 1 else -(v0 + j)    # index bit j is v0 + j
                     for j in range(self.n_index_bits)) + (-self.sink_var(primed),)

    def sink_cube(self, primed: bool = True) -> Cube:
        lits = [-self.state_var(d, k, primed) for d in range(self.dim) for k in range(self.bits[d])]
        return tuple(lits + [self.sink_var(primed)])

    # -- code-space masks (truth tables over the state code) -----------------------------------
    @property
    def code_space(self) -> int:
        """Number of index codes (sink bit excluded): 2^n_index_bits."""
        return 1 << self.n_index_bits

    def code_mask(self, mask: np.ndarray) -> np.ndarray:
        """A cell mask as a bool array over index codes (phantom codes False)."""
        out = np.zeros(self.code_space, dtype=bool)
        ids = np.flatnonzero(np.asarray(mask, dtype=bool))
        out[self.code_of_cells(ids)] = True
        return out

    def valid_code_mask(self) -> np.ndarray:
        """Which index codes name a state (the validity constraint, sink bit = 0 implied)."""
        return self.code_mask(self.valid)

    def mask_of_code_mask(self, cm: np.ndarray) -> np.ndarray:
        """Bool array over index codes → cell mask (phantom codes ignored)."""
        ids = self.cells_of_codes(np.flatnonzero(cm))
        out = np.zeros(self.n_cells, dtype=bool)
        out[ids[ids >= 0]] = True
        return out

    # -- integer ranges as aligned cubes -------------------------------------------------------
    @staticmethod
    def range_blocks(lo: int, hi: int, nbits: int) -> list[tuple[int, int]]:
        """[lo, hi] (0 ≤ lo ≤ hi < 2^nbits) as disjoint aligned blocks (value, free_low_bits).

        Block (v, k) is the integers v .. v + 2^k − 1 with v divisible by 2^k, i.e. a cube
        fixing the bits k.. nbits−1 to those of v and leaving bits 0..k−1 free.
        """
        out = []
        x = lo
        while x <= hi:
            k = 0
            while k < nbits and x % (1 << (k + 1)) == 0 and x + (1 << (k + 1)) - 1 <= hi:
                k += 1
            out.append((x, k))
            x += 1 << k
        return out

    def index_ranges(self, d: int, lo: int, hi: int) -> list[tuple[int, int]]:
        """An unwrapped index range of dimension d as plain ranges inside [0, n_d)."""
        n = self.n[d]
        if hi < lo:
            return []
        if self.periodic[d]:
            if hi - lo + 1 >= n:
                return [(0, n - 1)]
            lo2 = lo % n
            hi2 = lo2 + (hi - lo)
            if hi2 >= n:
                return [(lo2, n - 1), (0, hi2 - n)]
            return [(lo2, hi2)]
        lo, hi = max(lo, 0), min(hi, n - 1)
        return [(lo, hi)] if lo <= hi else []

    def range_cubes(self, d: int, lo: int, hi: int, primed: bool = False) -> list[Cube]:
        """Cubes over the bits of dimension d covering exactly the indices lo..hi (wrapping on a
        periodic dimension). Only codes < n_d are covered, so no phantom code is included."""
        out = []
        for a, b in self.index_ranges(d, lo, hi):
            for v, k in self.range_blocks(a, b, self.bits[d]):
                lits = []
                for j in range(k, self.bits[d]):
                    var = self.state_var(d, j, primed)
                    lits.append(var if (v >> j) & 1 else -var)
                out.append(tuple(lits))
        return out

    def box_cubes(self, lo: Sequence[int], hi: Sequence[int], primed: bool = False) -> list[Cube]:
        """Cubes covering the index box (product of per-dimension :meth:`range_cubes`), sink
        bit 0. Removed cells inside the box are *not* excluded: conjoin the validity."""
        per = [self.range_cubes(d, int(lo[d]), int(hi[d]), primed) for d in range(self.dim)]
        out = [()]
        for cs in per:
            out = [a + c for a in out for c in cs]
        s = -self.sink_var(primed)
        return [c + (s,) for c in out]

    def leq_const_description(self, d: int, c: int) -> list[tuple[int, int]]:
        """Comparator ``x_d ≤ c`` as the standard prefix decomposition: pairs (bit, value) —
        x_d ≤ c iff for the highest bit k where x_d and c differ, c has 1 there. Returned as the
        list of bits k (MSB first) with c_k = 1: x ≤ c ⟺ x = c ∨ ∃k(c_k=1 ∧ x_k=0 ∧ x_j=c_j ∀j>k).
        """
        return [(k, 1) for k in reversed(range(self.bits[d])) if (c >> k) & 1]

    # -- sets as cube covers -------------------------------------------------------------------
    def code_mask_cubes(self, cm: np.ndarray, primed: bool = False) -> list[Cube]:
        """An exact cube cover of a bool array over index codes (sink bit 0 added): a Shannon
        split on the index bits from the most significant code bit down (an explicit stack): a
        block all True becomes one cube, an all-False block nothing; if both halves share True
        codes, their common part is covered once without the split variable."""
        nb = self.n_index_bits
        cm = np.asarray(cm, dtype=bool)
        if cm.shape != (1 << nb,):
            raise InternalError(f"a code mask of shape {cm.shape}, expected ({1 << nb},)")
        lit_of = [self.state_var(*self.bit_owner(j), primed) for j in range(nb)]
        sink = -self.sink_var(primed)
        out: list[Cube] = []
        stack: list[tuple[int, int, tuple[int, ...]]] = [(bits_as_int(cm), nb, ())]
        while stack:
            w, k, lits = stack.pop()
            if not w:
                continue
            if w == (1 << (1 << k)) - 1:
                out.append(lits + (sink,))
                continue
            half = 1 << (k - 1)
            # w is the block as an integer (bit i = code i): bit k-1 = 0 is the low half
            f0, f1 = w & ((1 << half) - 1), w >> half
            both = f0 & f1
            v = lit_of[k - 1]
            if both:
                stack.append((both, k - 1, lits))
                stack.append((f0 & ~f1, k - 1, lits + (-v,)))
                stack.append((f1 & ~f0, k - 1, lits + (v,)))
            else:
                stack.append((f0, k - 1, lits + (-v,)))
                stack.append((f1, k - 1, lits + (v,)))
        return out

    def mask_cubes(self, mask: np.ndarray, primed: bool = False) -> list[Cube]:
        """An exact cube cover of a set of cells (phantom codes and removed cells excluded)."""
        return self.code_mask_cubes(self.code_mask(np.asarray(mask) & self.valid), primed)

    def valid_state_cubes(self, primed: bool = False) -> list[Cube]:
        """The validity constraint of a state code as a cube cover (every cube has ¬s)."""
        return self.code_mask_cubes(self.valid_code_mask(), primed)

    def valid_input_cubes(self) -> list[Cube]:
        """Input codes below |U| as cubes (``[()]`` when every code is an input)."""
        if self.n_input_bits == 0 or self.n_inputs == 1 << self.n_input_bits:
            return [()]
        out = []
        for v, k in self.range_blocks(0, self.n_inputs - 1, self.n_input_bits):
            out.append(tuple(self.input_var(j) if (v >> j) & 1 else -self.input_var(j)
                             for j in range(k, self.n_input_bits)))
        return out

    def bit_owner(self, j: int) -> tuple[int, int]:
        """``(d, k)``: index bit j of the code is bit k of dimension d."""
        if not 0 <= j < self.n_index_bits:
            raise IndexError(j)
        return self._bit_of_var[j + 1]

    # -- decoding cubes ------------------------------------------------------------------------
    @functools.cached_property
    def _bit_of_var(self) -> dict[int, tuple[int, int]]:
        """State (or next) variable → (dimension, bit), for :meth:`cube_ranges`."""
        return {self.state_var(d, k, p): (d, k) for d in range(self.dim)
                for k in range(self.bits[d]) for p in (False, True)}

    @functools.cached_property
    def bit_rank(self) -> dict[int, int]:
        """State index variable → k·D + d (bit k of dimension d): covers drop low bits first."""
        return {v: k * self.dim + d for v, (d, k) in self._bit_of_var.items()
                if v <= self.n_index_bits}

    def cube_ranges(self, cube: Iterable[int]) -> list[list[tuple[int, int]]] | None:
        """The index box(es) of a cube over state (or next) bits: per dimension a list of
        inclusive index ranges (a cube fixing non-top bits is a union of strided ranges),
        clipped to [0, n_d). ``None`` if the cube requires the sink bit."""
        owner = self._bit_of_var
        fixed: list[dict[int, bool]] = [{} for _ in range(self.dim)]
        for lit in cube:
            v = abs(lit)
            name = self.all_vars[v - 1]
            if name in ("s", "sp"):
                if lit > 0:
                    return None
                continue
            if name.startswith("u_"):
                continue
            d, k = owner[v]
            if fixed[d].setdefault(k, lit > 0) != (lit > 0):
                fixed[d][-1] = True          # x_k and x′_k fixed apart: no index
        out: list[list[tuple[int, int]]] = []
        for d in range(self.dim):
            fd, n, free = fixed[d], self.n[d], self.bits[d] - len(fixed[d])
            if -1 in fd:
                out.append([])
                continue
            if all(k >= free for k in fd):       # only top bits fixed: one aligned range
                lo = sum(1 << k for k, val in fd.items() if val)
                out.append([(lo, min(lo + (1 << free) - 1, n - 1))] if lo < n else [])
                continue
            vals = np.arange(n)      # fixed low bits: a union of strided ranges
            keep = np.all([((vals >> k) & 1) == val for k, val in fd.items()], axis=0)
            idx = np.flatnonzero(keep)
            ranges = []
            if len(idx):
                starts = np.flatnonzero(np.r_[True, np.diff(idx) != 1])
                ends = np.r_[starts[1:] - 1, len(idx) - 1]
                ranges = [(int(idx[a]), int(idx[b])) for a, b in zip(starts, ends)]
            out.append(ranges)
        return out

    def cube_boxes(self, cube) -> list[tuple[tuple[int, ...], tuple[int, ...]]]:
        """A cube as a list of index boxes (lo, hi) per dimension, inclusive."""
        rng = self.cube_ranges(cube)
        if rng is None or any(len(r) == 0 for r in rng):
            return []
        boxes: list[tuple[tuple[int, ...], tuple[int, ...]]] = [((), ())]
        for r in rng:
            boxes = [(lo + (a,), hi + (b,)) for lo, hi in boxes for a, b in r]
        return boxes

    def cube_real_boxes(self, cube) -> list[tuple[tuple[Fraction, ...], tuple[Fraction, ...]]]:
        """A cube as exact real boxes [line(lo), line(hi+1)] (requires a grid)."""
        if self.grid is None:
            raise ValueError("a finite abstraction has no geometry")
        g = self.grid
        return [(tuple(g.line(d, a) for d, a in enumerate(lo)),
                 tuple(g.line(d, b + 1) for d, b in enumerate(hi)))
                for lo, hi in self.cube_boxes(cube)]

    def cube_cells(self, cube) -> np.ndarray:
        """The valid cells of a cube over state bits (phantom codes dropped)."""
        out = np.zeros(self.n_cells, dtype=bool)
        for lo, hi in self.cube_boxes(cube):
            if self.grid is not None:
                out |= self.grid.box_mask(list(zip(lo, hi)))
            else:
                out[lo[0]:hi[0] + 1] = True
        return out & self.valid

    def describe(self) -> dict:
        return {"dims": list(self.n), "bits": list(self.bits), "periodic": list(self.periodic),
                "inputs": self.n_inputs, "input_bits": self.n_input_bits,
                "state_vars": list(self.state_vars), "input_vars": list(self.input_vars),
                "next_vars": list(self.next_vars), "bit_order": "per dimension, LSB first; "
                "dimension 0 first; then the sink bit s"}


class ProductEncoding:
    """The automaton-state bits of a product ``(x, q)`` beside an :class:`Encoding`'s cell bits
    (module docstring): the one place that says how q is encoded, for every export."""

    def __init__(self, enc: Encoding, n_states: int):
        self.enc = enc
        self.n_states = int(n_states)
        self.n_q_bits = _bits(self.n_states)
        self.q_vars = [f"q_{k}" for k in range(self.n_q_bits)]
        self.n_set_vars = enc.n_state_bits + self.n_q_bits
        self.n_controller_vars = self.n_set_vars + enc.n_input_bits

    def q_var(self, k: int) -> int:
        """1-based number of q bit k in a product formula."""
        return self.enc.n_state_bits + 1 + k

    def renumber(self, v: int) -> int:
        """A variable of the cell encoding (state or input bit) in the product numbering."""
        return v if v <= self.enc.n_state_bits else v + self.n_q_bits

    def q_cube(self, q: int) -> Cube:
        """The full cube of automaton state q over the q bits."""
        if not 0 <= q < self.n_states:
            raise InternalError(f"automaton state {q} outside 0..{self.n_states - 1}")
        return tuple(self.q_var(k) if (q >> k) & 1 else -self.q_var(k)
                     for k in range(self.n_q_bits))

    def input_cube(self, u: int) -> Cube:
        """The full cube of input u, renumbered past the q bits."""
        return tuple(self.renumber(v) if v > 0 else -self.renumber(-v)
                     for v in self.enc.input_cube(u))

    def names(self, kind: str) -> list[str]:
        """Variable names of a product ``set`` or ``controller`` formula, in numbering order."""
        e = self.enc
        out = list(e.state_vars) + self.q_vars
        return out + list(e.input_vars) if kind == "controller" else out

    def var_map(self, kind: str) -> list[dict]:
        """One entry per variable of a product formula (:meth:`Encoding.var_map`'s entries
        renumbered, and the q bits with role ``automaton``)."""
        e = self.enc
        out = [dict(m, var=self.renumber(m["var"])) for m in e.var_map()
               if m["role"] in ("state", "state_sink") or (kind == "controller"
                                                          and m["role"] == "input")]
        out += [{"var": self.q_var(k), "name": n, "role": "automaton", "bit": k,
                 "n": self.n_states} for k, n in enumerate(self.q_vars)]
        return sorted(out, key=lambda m: m["var"])

    def q_codes(self, names: Sequence[str] = (), priorities: Sequence[int] = ()) -> list[dict]:
        """The table of automaton state codes: per state its code and the values of its bits."""
        return [{"q": q, "code": q, **({"name": names[q]} if names else {}),
                 **({"priority": int(priorities[q])} if len(priorities) else {}),
                 "bits": {n: (q >> k) & 1 for k, n in enumerate(self.q_vars)}}
                for q in range(self.n_states)]

    def decode(self, bits) -> tuple[np.ndarray, np.ndarray]:
        """Rows of values of the first :attr:`n_set_vars` variables → (q, cell); −1 where the
        code names no automaton state or no cell."""
        bits = np.atleast_2d(np.asarray(bits, dtype=np.int64))
        S = self.enc.n_state_bits
        cells = self.enc.decode_bits(bits[:, :S])
        q = (bits[:, S:self.n_set_vars] << np.arange(self.n_q_bits)).sum(axis=1)
        return np.where(q < self.n_states, q, -1), cells

