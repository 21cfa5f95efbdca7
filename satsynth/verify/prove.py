"""z3-certified reachable boxes: prove, and tighten, Φ for every cell and input (issue 4).

For a cell x̂ (the *closed* box between its exact rational grid lines) and an input u, the claim
``f(s, u) ∈ Φ(x̂, u) for every s ∈ cl(x̂)`` is split into one query per output dimension i and
bound: assert the box and the violation ``f_i(s) > Φ_hi[i]`` (or ``< Φ_lo[i]``) and require z3's
nonlinear real arithmetic (the ``qfnra-nlsat`` tactic) to answer ``unsat``. Only ``unsat`` is a
proof; ``unknown`` and timeouts are failures, reported and never counted as passes.

The encoding is an interpretation of :mod:`satsynth.expr` (:class:`Z3Ops`), so the dynamics are
never written twice:

* every number enters z3 as the exact rational it is (a float ``x`` as ``Fraction(x)``, written
  ``n/d``; never a decimal string);
* ``+ - *`` and integer powers are exact polynomials; ``a / b`` is a fresh real ``q`` with
  ``q·b = a, b ≠ 0``; ``sqrt(a)`` a fresh ``y`` with ``y ≥ 0, y² = a``;
* ``sin cos exp`` of an argument ``t`` are fresh reals ``y`` with ``|y − P(t − c)| ≤ R``: ``P`` the
  Taylor polynomial about a dyadic rational ``c`` of a rational enclosure ``[a, b]`` of ``t``'s
  range (from the interval interpretation), its coefficients the midpoints of rigorous rational
  enclosures of ``f^(k)(c)/k!`` (exact rational series with their own Lagrange bounds), and
  ``R = M·r^(N+1)/(N+1)! + Σ δ_k r^k`` (Lagrange remainder with ``M ≥ sup |f^(N+1)|`` on
  ``[a, b]``, ``r = max(b − c, c − a)``, plus the coefficient radii ``δ_k``). ``y`` is also kept in
  the interval enclosure of ``f([a, b])`` (and ``[−1, 1]``).

A ``sat`` answer of a relaxed query (one with a Taylor relaxation) may be spurious: its model is
evaluated at 60 digits with mpmath. A genuine violation is a *refutation* (named with the cell,
input, dimension, bound and point); a spurious one is retried with a higher degree and then by
splitting the cell; if that does not settle it, the query is *unknown* — a failure.

Tightening (:func:`tightened_phi`) shrinks each face of Φ by bisection between the interval bound
and a sampled value of f; a shrunk bound is accepted only after an ``unsat`` proof.
"""
from __future__ import annotations

import math
import multiprocessing as mp
import os
import statistics
import sys
import time
from dataclasses import dataclass
from fractions import Fraction
from functools import lru_cache
from typing import Sequence

import numpy as np
import z3

from ..abstraction.phi import METHODS, phi
from ..abstraction.successors import NoiseBounds, successor_boxes
from ..model import expr as E
from ..model import parse as P
from ..errors import SpecError
from ..model.interval import Interval, IntervalOps, fraction_bounds, iv_add, iv_cos, iv_div, iv_exp, \
    iv_mul, iv_neg, iv_pow, iv_sin, iv_sqrt, iv_sub

TACTIC = "qfnra-nlsat"
MP_DIGITS = 60            # mpmath precision used to check z3's counterexamples
COEFF_BITS = 120          # dyadic precision of the Taylor coefficient enclosures
CENTRE_BITS = 30          # the Taylor centre is a dyadic rational with this many fraction bits
MAX_DEGREE = 24
MAX_SPLIT_DEPTH = 4       # a spurious model: split the cell at most this deep before "unknown"

PROVED, REFUTED, UNKNOWN, TRIVIAL = "proved", "refuted", "unknown", "trivial"


# -- exact numbers ----------------------------------------------------------------------------
def to_fraction(x) -> Fraction:
    """The exact rational value of a float / int / Fraction (a float is its binary value)."""
    if isinstance(x, Fraction):
        return x
    if isinstance(x, (int, np.integer)):
        return Fraction(int(x))
    x = float(x)
    if not math.isfinite(x):
        raise ValueError(f"{x!r} is not a finite number")
    return Fraction(x)


def rval(x) -> z3.ArithRef:
    """The exact rational ``x`` as a z3 real numeral (written ``n/d``, never as a decimal)."""
    q = to_fraction(x)
    return z3.RealVal(f"{q.numerator}/{q.denominator}")


def z3_to_fraction(v, digits: int = 40) -> Fraction:
    """A z3 model value as a rational (an algebraic number by a ``digits``-digit rational)."""
    if z3.is_rational_value(v):
        return Fraction(v.numerator_as_long(), v.denominator_as_long())
    if z3.is_algebraic_value(v):
        a = v.approx(digits)
        return Fraction(a.numerator_as_long(), a.denominator_as_long())
    raise ValueError(f"not a numeral: {v}")


def _dyadic_out(lo: Fraction, hi: Fraction, bits: int) -> tuple[Fraction, Fraction]:
    s = 1 << bits
    return Fraction(math.floor(lo * s), s), Fraction(math.ceil(hi * s), s)


def _dyadic_near(q: Fraction, bits: int = CENTRE_BITS) -> Fraction:
    s = 1 << bits
    return Fraction(round(q * s), s)


# -- rigorous rational enclosures of sin, cos, exp at a rational point ---------------------
@lru_cache(maxsize=4096)
def sin_cos_at(c: Fraction, bits: int = COEFF_BITS):
    """Rational enclosures ``((sin_lo, sin_hi), (cos_lo, cos_hi))`` of sin c and cos c.

    Exact rational partial sums of the series about 0, stopped at degree k−1 once the Lagrange
    bound ``|c|^k/k!`` (every derivative of sin and cos is at most 1) is below 2^-(bits+8);
    then rounded outward to multiples of 2^-bits.
    """
    eps = Fraction(1, 1 << (bits + 8))
    s = co = Fraction(0)
    term = Fraction(1)        # c^k / k!
    k = 0
    while True:
        r = k % 4
        if r == 0:
            co += term
        elif r == 1:
            s += term
        elif r == 2:
            co -= term
        else:
            s -= term
        k += 1
        term = term * c / k
        if k > abs(c) and abs(term) <= eps:
            break
    rem = abs(term)
    return _dyadic_out(s - rem, s + rem, bits), _dyadic_out(co - rem, co + rem, bits)


@lru_cache(maxsize=4096)
def exp_at(c: Fraction, bits: int = COEFF_BITS) -> tuple[Fraction, Fraction]:
    """A rational enclosure of exp c (series about 0; remainder ≤ e^|c|·|c|^k/k! ≤ 3^⌈|c|⌉·...)."""
    a = abs(c)
    eps = Fraction(1, 1 << (bits + 8))
    total, term, k = Fraction(0), Fraction(1), 0
    while True:
        total += term
        k += 1
        term = term * a / k
        if k > a and 3 ** math.ceil(a) * term <= eps * max(1, total):
            break
    lo, hi = total, total + 3 ** math.ceil(a) * term
    if c < 0:
        lo, hi = 1 / hi, 1 / lo
    return _dyadic_out(lo, hi, bits)


def _derivatives(fname: str, c: Fraction) -> list[tuple[Fraction, Fraction]]:
    """Enclosures of f(c), f'(c), f''(c), f'''(c) (they repeat with period 4; exp: all e^c)."""
    if fname == "exp":
        e = exp_at(c)
        return [e, e, e, e]
    (sl, sh), (cl, ch) = sin_cos_at(c)
    sin_, cos_, msin, mcos = (sl, sh), (cl, ch), (-sh, -sl), (-ch, -cl)
    if fname == "sin":
        return [sin_, cos_, msin, mcos]
    if fname == "cos":
        return [cos_, msin, mcos, sin_]
    raise ValueError(fname)


@dataclass(frozen=True)
class TaylorModel:
    """``f(t) ∈ P(t − c) ± R`` for every t in [lo, hi]; ``coeffs[k]`` of ``(t − c)^k``."""

    fname: str
    lo: Fraction
    hi: Fraction
    centre: Fraction
    coeffs: tuple[Fraction, ...]
    remainder: Fraction

    def poly(self, t: Fraction) -> Fraction:
        h = t - self.centre
        acc = Fraction(0)
        for a in reversed(self.coeffs):
            acc = acc * h + a
        return acc


def taylor_model(fname: str, lo: Fraction, hi: Fraction, tol: Fraction) -> TaylorModel:
    """The Taylor model of ``fname`` on ``[lo, hi]`` (rationals) with remainder about ``≤ tol``.

    The degree N is the least with ``M r^(N+1)/(N+1)! ≤ tol`` (capped at :data:`MAX_DEGREE`);
    the returned remainder is rigorous whatever the degree.
    """
    if not lo <= hi:
        raise ValueError("empty interval")
    c = _dyadic_near((lo + hi) / 2)
    c = min(max(c, lo), hi)
    r = max(hi - c, c - lo)
    if fname == "exp":
        M = exp_at(_dyadic_out(hi, hi, 8)[1])[1]       # sup of every derivative on [lo, hi]
    else:
        M = Fraction(1)
    ders = _derivatives(fname, c)
    N, bound, fact = 0, M * r, 1
    while N < MAX_DEGREE and bound > tol:
        N += 1
        fact *= N + 1
        bound = M * r ** (N + 1) / fact
    coeffs, slack = [], bound
    kfact = 1
    for k in range(N + 1):
        if k:
            kfact *= k
        dlo, dhi = ders[k % 4]
        mid = (dlo + dhi) / 2                       # dyadic: the enclosure ends are dyadic
        coeffs.append(mid / kfact)
        slack += (dhi - dlo) / 2 / kfact * r ** k   # coefficient error, times |t − c|^k ≤ r^k
    return TaylorModel(fname, lo, hi, c, tuple(coeffs), slack)


# -- the z3 interpretation of an expression ---------------------------------------------------
class _Val:
    """A z3 term, its float interval enclosure, and its exact value when it is a constant."""

    __slots__ = ("t", "iv", "q")

    def __init__(self, t, iv: Interval, q: Fraction | None = None):
        self.t, self.iv, self.q = t, iv, q


def _ivq(iv: Interval) -> tuple[Fraction | None, Fraction | None]:
    lo, hi = float(iv.lo[0]), float(iv.hi[0])
    return (Fraction(lo) if math.isfinite(lo) else None,
            Fraction(hi) if math.isfinite(hi) else None)


class Z3Ops:
    """Interpretation of :mod:`satsynth.expr` as z3 terms (see the module docstring).

    ``side`` collects the constraints of the fresh reals; ``relaxed`` tells whether a Taylor
    relaxation was used (then a model may be spurious); ``tol`` is the target remainder.
    """

    def __init__(self, tol: Fraction = Fraction(1, 10 ** 20), intervals: bool = True):
        self.tol = tol
        self.intervals = intervals    # False: skip the enclosures (no function needs them)
        self.side: list = []
        self.relaxed = False
        self.taylor: list[TaylorModel] = []
        self._n = 0

    def _fresh(self, what):
        self._n += 1
        return z3.Real(f"_{what}{self._n}")

    def const(self, v: Fraction):
        v = Fraction(v)
        return _Val(rval(v), IntervalOps.const(v) if self.intervals else None, v)

    def add(self, a, b):
        q = a.q + b.q if a.q is not None and b.q is not None else None
        return _Val(a.t + b.t, iv_add(a.iv, b.iv) if self.intervals else None, q)

    def sub(self, a, b):
        q = a.q - b.q if a.q is not None and b.q is not None else None
        return _Val(a.t - b.t, iv_sub(a.iv, b.iv) if self.intervals else None, q)

    def mul(self, a, b):
        q = a.q * b.q if a.q is not None and b.q is not None else None
        return _Val(a.t * b.t, iv_mul(a.iv, b.iv) if self.intervals else None, q)

    def neg(self, a):
        return _Val(-a.t, iv_neg(a.iv) if self.intervals else None, None if a.q is None else -a.q)

    def div(self, a, b):
        iv = iv_div(a.iv, b.iv) if self.intervals else None
        if b.q is not None:
            if b.q == 0:
                raise SpecError("dynamics", "division by zero", "fix the expression")
            return _Val(a.t * rval(1 / b.q), iv, None if a.q is None else a.q / b.q)
        q = self._fresh("q")
        self.side += [q * b.t == a.t, b.t != 0]
        return _Val(q, iv)

    def pow(self, a, k: int):
        if k < 0:
            return self.div(self.const(Fraction(1)), self.pow(a, -k))
        if k == 0:
            return self.const(Fraction(1))
        t, base, e = None, a.t, k          # exact product by repeated squaring
        while e:
            if e & 1:
                t = base if t is None else t * base
            e >>= 1
            if e:
                base = base * base
        return _Val(t, iv_pow(a.iv, k) if self.intervals else None,
                    None if a.q is None else a.q ** k)

    def sqrt(self, a):
        y = self._fresh("sqrt")
        self.side += [y >= 0, y * y == a.t]
        iv = iv_sqrt(a.iv)
        self._bounds(y, iv)
        return _Val(y, iv)

    def _bounds(self, y, iv):
        lo, hi = _ivq(iv)
        if lo is not None:
            self.side.append(y >= rval(lo))
        if hi is not None:
            self.side.append(y <= rval(hi))

    def _transcendental(self, fname, a, iv):
        y = self._fresh(fname)
        self._bounds(y, iv)
        if fname != "exp":
            self.side += [y >= -1, y <= 1]
        else:
            self.side.append(y > 0)
        lo, hi = _ivq(a.iv)
        if lo is not None and hi is not None and hi - lo <= 8:
            tm = taylor_model(fname, lo, hi, self.tol)
            self.taylor.append(tm)
            h = a.t - rval(tm.centre)
            p = rval(tm.coeffs[-1])
            for cf in reversed(tm.coeffs[:-1]):
                p = rval(cf) + h * p
            R = rval(tm.remainder)
            self.side += [y - p <= R, p - y <= R]
        self.relaxed = True
        return _Val(y, iv)

    def sin(self, a):
        return self._transcendental("sin", a, iv_sin(a.iv))

    def cos(self, a):
        return self._transcendental("cos", a, iv_cos(a.iv))

    def exp(self, a):
        return self._transcendental("exp", a, iv_exp(a.iv))


def mp_value(e: E.Expr, names: Sequence[str], point: Sequence[Fraction], digits=MP_DIGITS):
    """f(point) at ``digits`` significant digits (mpmath)."""
    import mpmath
    with mpmath.workdps(digits):
        env = {x: E.MpOps.const(Fraction(p)) for x, p in zip(names, point)}
        return +E.evaluate(e, env, E.MpOps)


# -- one query -------------------------------------------------------------------------------
@dataclass
class Query:
    """One face of one box: ``f_dim(s, u_k) ≤ bound`` (side "hi") or ``≥ bound`` ("lo")."""

    cell: int
    input: int
    dim: int
    side: str
    bound: float
    hint: float = math.inf      # estimated slack (bound vs sampled f), only to pick the degree


@dataclass
class QueryResult:
    cell: int
    input: int
    dim: int
    side: str
    bound: float
    status: str
    seconds: float               # z3 wall time (all attempts)
    attempts: int = 1
    point: list | None = None    # counterexample (rationals as strings) for a refutation
    value: str | None = None     # f_dim(point) at 60 digits
    reason: str = ""
    cpu: float = 0.0             # z3 CPU time (all attempts; robust to a loaded machine)

    @property
    def ok(self) -> bool:
        return self.status in (PROVED, TRIVIAL)


def _box_constraints(xs, lo, hi):
    out = []
    for x, a, b in zip(xs, lo, hi):
        out += [x >= rval(a), x <= rval(b)]
    return out


def _float_box(lo, hi):
    return [Interval(np.array([fraction_bounds(a)[0]]), np.array([fraction_bounds(b)[1]]))
            for a, b in zip(lo, hi)]


def check_face(e: E.Expr, names: Sequence[str], lo: Sequence[Fraction], hi: Sequence[Fraction],
               side: str, bound, timeout: float, hint: float = math.inf,
               split_depth: int = MAX_SPLIT_DEPTH, retries: int = 1) -> dict:
    """Prove ``e(s) ≤ bound`` (side "hi") or ``e(s) ≥ bound`` (side "lo") for all s in the closed
    rational box [lo, hi] with z3. Returns a dict with ``status`` (proved / refuted / unknown),
    ``seconds``, ``attempts``, and for a refutation ``point`` and ``value``.
    """
    B = to_fraction(bound)
    if hint is None or not math.isfinite(hint) or hint <= 0:
        tol = Fraction(1, 10 ** 30) if hint is not None and math.isfinite(hint) else Fraction(1, 10 ** 8)
    else:
        tol = min(max(Fraction(hint) / 64, Fraction(1, 10 ** 30)), Fraction(1, 10 ** 6))
    stats = {"seconds": 0.0, "cpu": 0.0, "attempts": 0}
    res = _check_rec(e, names, list(lo), list(hi), side, B, timeout, tol, split_depth, retries,
                     stats)
    res.update(stats)
    return res


_NEEDS_ENCLOSURE = ("sin", "cos", "exp", "sqrt")


@lru_cache(maxsize=256)
def _needs_enclosure(e: E.Expr) -> bool:
    return any(n.op in _NEEDS_ENCLOSURE for n in E.postorder(e))


@lru_cache(maxsize=64)
def _encode(e: E.Expr, names: tuple, lo: tuple, hi: tuple, tol):
    """(box and side constraints, the term of e, relaxed?) — reused by the faces of a box."""
    ops = Z3Ops(tol if tol is not None else Fraction(1, 10 ** 20), intervals=tol is not None)
    xs = [z3.Real(x) for x in names]
    box = _float_box(lo, hi) if tol is not None else [None] * len(names)
    env = {x: _Val(v, iv) for x, v, iv in zip(names, xs, box)}
    f = E.evaluate(e, env, ops)
    return xs, _box_constraints(xs, lo, hi) + ops.side, f.t, ops.relaxed


def _check_rec(e, names, lo, hi, side, B, timeout, tol, depth, retries, stats):
    for attempt in range(retries + 1):
        key_tol = tol if _needs_enclosure(e) else None
        xs, constraints, ft, relaxed = _encode(e, tuple(names), tuple(lo), tuple(hi), key_tol)
        s = z3.Tactic(TACTIC).solver()
        s.set("timeout", max(1, int(math.ceil(timeout * 1000))))
        s.add(constraints)
        s.add(ft > rval(B) if side == "hi" else ft < rval(B))
        t0, c0 = time.perf_counter(), time.process_time()
        r = s.check()
        stats["seconds"] += time.perf_counter() - t0
        stats["cpu"] += time.process_time() - c0
        stats["attempts"] += 1
        if r == z3.unsat:
            return {"status": PROVED}
        if r == z3.unknown:
            return {"status": UNKNOWN, "reason": f"z3: {s.reason_unknown()}"}
        m = s.model()
        point = []
        for x, a, b in zip(xs, lo, hi):
            v = z3_to_fraction(m.eval(x, model_completion=True))
            point.append(min(max(v, a), b))
        val = mp_value(e, names, point)
        import mpmath
        with mpmath.workdps(MP_DIGITS):
            Bm = mpmath.mpf(B.numerator) / B.denominator
            margin = (val - Bm) if side == "hi" else (Bm - val)
            genuine = margin > mpmath.mpf(10) ** (-40) * max(1, abs(Bm))
        if genuine or not relaxed:
            return {"status": REFUTED, "point": [str(p) for p in point],
                    "point_float": [float(p) for p in point],
                    "value": mpmath.nstr(val, 30), "margin": mpmath.nstr(margin, 5),
                    "reason": "" if genuine else "z3 model (exact encoding) on the bound"}
        tol = tol / (1 << 40)            # spurious: a tighter Taylor model
    if depth <= 0:
        return {"status": UNKNOWN, "reason": "Taylor relaxation too weak (spurious models)"}
    d = max(range(len(lo)), key=lambda j: hi[j] - lo[j])
    mid = _dyadic_near((lo[d] + hi[d]) / 2, 60)
    for a, b in ((lo[d], mid), (mid, hi[d])):
        l2, h2 = list(lo), list(hi)
        l2[d], h2[d] = a, b
        r = _check_rec(e, names, l2, h2, side, B, timeout, tol, depth - 1, retries, stats)
        if r["status"] != PROVED:
            return r
    return {"status": PROVED}


# -- the worker side ---------------------------------------------------------------------------
_W: dict = {}


def _init_worker(payload):
    grid, texts, names = payload
    _W["grid"] = grid
    _W["names"] = names
    _W["exprs"] = [[P.parse(t, names, f"dynamics.x{i + 1}") for i, t in enumerate(fs)]
                   for fs in texts]


def _cell_rational_box(grid, cell):
    idx = grid.unflat(np.array([cell]))[0]
    lo = [grid.line(d, int(idx[d])) for d in range(grid.dim)]
    hi = [grid.line(d, int(idx[d]) + 1) for d in range(grid.dim)]
    return lo, hi


def _work_verify(task):
    """task: (cell, k, [(dim, side, bound, hint)], timeout, split_depth) → [result dicts]."""
    cell, k, faces, timeout, depth = task
    lo, hi = _cell_rational_box(_W["grid"], cell)
    out = []
    for dim, side, bound, hint in faces:
        r = check_face(_W["exprs"][k][dim], _W["names"], lo, hi, side, bound, timeout, hint,
                       split_depth=depth)
        out.append(QueryResult(cell, k, dim, side, bound, r["status"], r["seconds"],
                               r["attempts"], r.get("point"), r.get("value"),
                               r.get("reason", ""), r["cpu"]))
    return out


def _work_tighten(task):
    """task: (cell, k, [(dim, side, bound, sampled)], timeout, steps) → (cell, k, bounds, n, s)."""
    cell, k, faces, timeout, steps = task
    lo, hi = _cell_rational_box(_W["grid"], cell)
    out, queries, secs, proofs = [], 0, 0.0, 0
    for dim, side, bound, sampled in faces:
        good, bad = bound, sampled          # good: proved (or the interval bound); bad: not
        for _ in range(steps):
            m = bad + (good - bad) / 2
            if not (min(good, bad) < m < max(good, bad)) or not math.isfinite(m):
                break
            r = check_face(_W["exprs"][k][dim], _W["names"], lo, hi, side, m, timeout,
                           hint=abs(m - bad), split_depth=0, retries=0)
            queries += r["attempts"]
            secs += r["seconds"]
            if r["status"] == PROVED:        # only an unsat proof moves the accepted bound
                good = m
                proofs += 1
            else:
                bad = m
        out.append((dim, side, good))
    return cell, k, out, queries, secs, proofs


def _payload(system):
    texts = [[E.to_text(e) for e in fs] for fs in system.dynamics]
    return system.grid, texts, list(system.state_names)


def _jobs(jobs: int | None) -> int:
    return max(1, os.cpu_count() or 1) if not jobs else int(jobs)


def _run_tasks(system, fn, tasks: list, jobs, progress, weight=lambda t: 1):
    """Run ``fn`` over ``tasks`` in ``jobs`` processes (inline for one), reporting progress."""
    total = sum(weight(t) for t in tasks)
    done = 0
    results = []
    payload = _payload(system)
    if progress:
        progress(0, total)
    n = _jobs(jobs)
    if n == 1 or len(tasks) <= 1:
        saved = dict(_W)
        _init_worker(payload)
        try:
            for t in tasks:
                results.append(fn(t))
                done += weight(t)
                if progress:
                    progress(done, total)
        finally:
            _W.clear()
            _W.update(saved)
        return results
    ctx = mp.get_context("forkserver" if sys.platform != "win32" else "spawn")
    chunk = max(1, min(64, len(tasks) // (8 * n)))
    with ctx.Pool(n, initializer=_init_worker, initargs=(payload,)) as pool:
        for t, r in zip(tasks, pool.imap(fn, tasks, chunksize=chunk)):
            results.append(r)
            done += weight(t)
            if progress:
                progress(done, total)
    return results


# -- choosing boxes, computing Φ and samples --------------------------------------------------
def select_pairs(system, sample: int | None = None, seed: int = 0, cells=None):
    """(cell, input) pairs: every valid cell × input, a seeded sample of ``sample`` of them,
    or the given cells × every input. Sorted."""
    U = len(system.inputs)
    if cells is not None:
        ids = np.asarray(cells, dtype=np.int64)
        pairs = np.stack([np.repeat(ids, U), np.tile(np.arange(U), len(ids))], axis=1)
    else:
        ids = np.flatnonzero(system.valid_mask())
        pairs = np.stack([np.repeat(ids, U), np.tile(np.arange(U), len(ids))], axis=1)
        if sample is not None and sample < len(pairs):
            rng = np.random.default_rng(seed)
            pick = np.sort(rng.choice(len(pairs), size=sample, replace=False))
            pairs = pairs[pick]
    order = np.lexsort((pairs[:, 1], pairs[:, 0]))
    return pairs[order]


def sample_range(system, k: int, ids, per_dim: int = 3, random: int = 8, seed: int = 0):
    """Float min/max of f over sample points of each cell: a grid of ``per_dim`` points per
    dimension (corners included) plus ``random`` random points. Not sound: an estimate of the
    true range, used as the bisection start, the degree hint, the mutation and the ceiling."""
    ids = np.asarray(ids, dtype=np.int64)
    lo, hi = system.grid.cell_box(ids)
    n = system.dim
    g = np.linspace(0.0, 1.0, per_dim)
    mesh = np.stack(np.meshgrid(*([g] * n), indexing="ij"), axis=-1).reshape(-1, n)
    rng = np.random.default_rng(seed)
    t = np.concatenate([mesh, rng.random((random, n))]) if random else mesh
    s_lo = np.full((len(ids), n), np.inf)
    s_hi = np.full((len(ids), n), -np.inf)
    step = max(1, 2_000_000 // max(1, len(t)))
    for a in range(0, len(ids), step):
        L, H = lo[a:a + step, None, :], hi[a:a + step, None, :]
        pts = L + (H - L) * t[None, :, :]
        with np.errstate(all="ignore"):
            v = system.f_float(k, pts)
        s_lo[a:a + step] = np.nanmin(v, axis=1)
        s_hi[a:a + step] = np.nanmax(v, axis=1)
    return s_lo, s_hi


def _phi_for(system, pairs, methods=None, phi_fn=None):
    """Φ (float arrays) for the pairs, computed per input in vectorised chunks."""
    n = system.dim
    P_lo = np.empty((len(pairs), n))
    P_hi = np.empty((len(pairs), n))
    for k in np.unique(pairs[:, 1]):
        sel = np.flatnonzero(pairs[:, 1] == k)
        ids = pairs[sel, 0]
        lo, hi = system.grid.cell_box(ids)
        if phi_fn is not None:
            a, b = phi_fn(int(k), ids, lo, hi)
        else:
            a, b = phi(system, int(k), lo, hi, methods or METHODS)
        P_lo[sel], P_hi[sel] = a, b
    return P_lo, P_hi


def _samples_for(system, pairs, **kw):
    n = system.dim
    S_lo = np.empty((len(pairs), n))
    S_hi = np.empty((len(pairs), n))
    for k in np.unique(pairs[:, 1]):
        sel = np.flatnonzero(pairs[:, 1] == k)
        S_lo[sel], S_hi[sel] = sample_range(system, int(k), pairs[sel, 0], **kw)
    return S_lo, S_hi


def mutate(P_lo, P_hi, S_lo, S_hi, dim: int, side: str):
    """Φ shrunk slightly on one face so that it is *wrong*: the face moved just inside the
    sampled range of f (past a point where f is known to be), by 1e-9 of the box width."""
    P_lo, P_hi = P_lo.copy(), P_hi.copy()
    width = np.maximum(P_hi[:, dim] - P_lo[:, dim], 1e-6)
    eps = np.maximum(1e-9 * width, 1e-12)
    if side == "hi":
        P_hi[:, dim] = np.minimum(P_hi[:, dim], S_hi[:, dim] - eps)
    else:
        P_lo[:, dim] = np.maximum(P_lo[:, dim], S_lo[:, dim] + eps)
    return P_lo, P_hi


# -- verification --------------------------------------------------------------------------------
@dataclass
class Report:
    name: str
    boxes: int
    total_boxes: int
    results: list[QueryResult]
    seconds: float
    jobs: int
    mutation: str | None = None

    def count(self, status) -> int:
        return sum(1 for r in self.results if r.status == status)

    @property
    def proved(self): return self.count(PROVED) + self.count(TRIVIAL)
    @property
    def refuted(self): return self.count(REFUTED)
    @property
    def unknown(self): return self.count(UNKNOWN)

    @property
    def all_proved(self) -> bool:
        return bool(self.results) and all(r.ok for r in self.results)

    @property
    def all_refuted(self) -> bool:
        return bool(self.results) and all(r.status == REFUTED for r in self.results)

    def query_times(self, cpu: bool = False):
        return [r.cpu if cpu else r.seconds for r in self.results if r.status != TRIVIAL]

    def format(self, names, show: int = 10) -> str:
        t = self.query_times()
        what = "all" if self.boxes == self.total_boxes else "a seeded sample"
        lines = [f"verify-reach {self.name}: {self.boxes} of {self.total_boxes} boxes "
                 f"(cell x input; {what}), {len(self.results)} queries"
                 + (f"; MUTATION CHECK: face {self.mutation} shrunk into f's range"
                    if self.mutation else "")]
        lines.append(f"proved {self.proved}, refuted {self.refuted}, unknown {self.unknown}"
                     + (f" (of the proved, {self.count(TRIVIAL)} infinite bounds)"
                        if self.count(TRIVIAL) else "")
                     + f" — {self.seconds:.1f} s wall on {self.jobs} process(es)")
        if t:
            c = self.query_times(cpu=True)
            lines.append(f"z3 time per query: mean {1000 * statistics.fmean(t):.2f} ms, median "
                         f"{1000 * statistics.median(t):.2f} ms, max {1000 * max(t):.1f} ms "
                         f"(CPU: mean {1000 * statistics.fmean(c):.2f} ms, median "
                         f"{1000 * statistics.median(c):.2f} ms, max {1000 * max(c):.1f} ms)")
        bad = [r for r in self.results if not r.ok]
        for r in bad[:show]:
            lines.append("  " + describe(r, names))
        if len(bad) > show:
            lines.append(f"  ... and {len(bad) - show} more")
        return "\n".join(lines)


def describe(r: QueryResult, names, grid=None, inputs=None) -> str:
    face = f"{'upper' if r.side == 'hi' else 'lower'} bound of {names[r.dim]}"
    op = "<=" if r.side == "hi" else ">="
    head = (f"{r.status.upper()}: cell {r.cell}, input {r.input}, {face}: "
            f"{names[r.dim]}+ {op} {r.bound!r} (= {Fraction(r.bound)})")
    if r.status == REFUTED:
        pt = ", ".join(f"{x} = {p} (~{float(Fraction(p)):.17g})" for x, p in zip(names, r.point))
        return head + f"; z3 counterexample {pt}; f_{r.dim + 1} there = {r.value} (mpmath)"
    return head + f"; {r.reason} after {r.attempts} attempt(s), {r.seconds:.3f} s"


def verify(system, *, sample: int | None = None, seed: int = 0, cells=None,
           timeout: float = 10.0, jobs: int | None = 0, progress=None,
           mutation: tuple[int, str] | None = None, methods=None, phi_fn=None,
           split_depth: int = MAX_SPLIT_DEPTH) -> Report:
    """Prove Φ (the abstraction's, or ``phi_fn``'s, or mutated) for the selected boxes."""
    check_options(timeout, sample, jobs)
    t0 = time.perf_counter()
    pairs = select_pairs(system, sample, seed, cells)
    total = int(system.valid_mask().sum()) * len(system.inputs)
    P_lo, P_hi = _phi_for(system, pairs, methods, phi_fn)
    S_lo, S_hi = _samples_for(system, pairs, seed=seed)
    if mutation is not None:
        P_lo, P_hi = mutate(P_lo, P_hi, S_lo, S_hi, *mutation)
    tasks, trivial = [], []
    n = system.dim
    for j, (cell, k) in enumerate(pairs):
        faces = []
        for d in range(n):
            for side in ("lo", "hi"):
                if mutation is not None and (d, side) != tuple(mutation):
                    continue
                b = P_hi[j, d] if side == "hi" else P_lo[j, d]
                if not math.isfinite(b):
                    trivial.append(QueryResult(int(cell), int(k), d, side, float(b), TRIVIAL,
                                               0.0, 0, reason="infinite bound"))
                    continue
                hint = (b - S_hi[j, d]) if side == "hi" else (S_lo[j, d] - b)
                faces.append((d, side, float(b), float(hint)))
        if faces:
            tasks.append((int(cell), int(k), faces, timeout, split_depth))
    out = _run_tasks(system, _work_verify, tasks, jobs, progress)
    results = sorted([r for rs in out for r in rs] + trivial,
                     key=lambda r: (r.cell, r.input, r.dim, r.side))
    return Report(system.name, len(pairs), total, results, time.perf_counter() - t0,
                  _jobs(jobs) if len(tasks) > 1 else 1,
                  None if mutation is None else f"{system.state_names[mutation[0]]}:{mutation[1]}")


def check_options(timeout, sample, jobs):
    if timeout is None or not (isinstance(timeout, (int, float)) and math.isfinite(timeout)
                               and timeout > 0):
        raise SpecError("--timeout", f"{timeout!r} is not a positive number of seconds",
                        "give e.g. --timeout 10")
    if sample is not None and (isinstance(sample, bool) or int(sample) != sample or sample < 1):
        raise SpecError("--sample", f"{sample!r} is not a positive number of boxes",
                        "give e.g. --sample 200, or --all")
    if jobs is not None and (int(jobs) != jobs or jobs < 0):
        raise SpecError("--jobs", f"{jobs!r} is not a number of processes",
                        "give a number >= 1, or 0 for all cores")


def verify_before_run(spec, timeout: float = 10.0, jobs: int | None = 0, progress=None,
                      out=None) -> bool:
    """``satsynth run --verify-reach``: prove every box; print the report; True iff all proved."""
    rep = verify(spec, timeout=timeout, jobs=jobs, progress=progress)
    print(rep.format(spec.state_names), file=out or sys.stdout)
    return rep.all_proved


# -- tightening ----------------------------------------------------------------------------------
def tighten_pairs(system, pairs, P_lo, P_hi, S_lo, S_hi, *, steps: int = 8,
                  timeout: float = 10.0, jobs: int | None = 0, progress=None):
    """Certified tighter Φ for the given pairs: each face bisected ``steps`` times between the
    interval bound and the sampled value, a shrunk bound accepted only after an unsat proof.
    Returns (T_lo, T_hi, stats)."""
    T_lo, T_hi = P_lo.copy(), P_hi.copy()
    n = system.dim
    tasks = []
    for j, (cell, k) in enumerate(pairs):
        faces = []
        for d in range(n):
            for side in ("lo", "hi"):
                b = P_hi[j, d] if side == "hi" else P_lo[j, d]
                sv = S_hi[j, d] if side == "hi" else S_lo[j, d]
                if not (math.isfinite(b) and math.isfinite(sv)):
                    continue
                gap = (b - sv) if side == "hi" else (sv - b)
                if gap <= 4 * np.spacing(abs(b)):      # nothing to gain
                    continue
                faces.append((d, side, float(b), float(sv)))
        if faces:
            tasks.append((int(cell), int(k), faces, timeout, steps))
    t0 = time.perf_counter()
    out = _run_tasks(system, _work_tighten, tasks, jobs, progress)
    index = {(int(c), int(k)): j for j, (c, k) in enumerate(pairs)}
    queries = proofs = 0
    secs = 0.0
    for cell, k, faces, q, s, p in out:
        j = index[(cell, k)]
        queries += q
        secs += s
        proofs += p
        for d, side, b in faces:
            if side == "hi":
                T_hi[j, d] = b
            else:
                T_lo[j, d] = b
    stats = {"pairs": len(pairs), "faces": sum(len(t[2]) for t in tasks), "queries": queries,
             "proofs": proofs, "z3_seconds": secs, "seconds": time.perf_counter() - t0}
    return T_lo, T_hi, stats


def _successors(system, p_lo, p_hi):
    """The successor index boxes and sink flags of S1 and S2 for boxes Φ (as the abstraction
    computes them), to tell where a tighter Φ can change anything."""
    noise = NoiseBounds(system.noise, system.noise_under)
    g = system.grid
    fo = successor_boxes(g, *noise.s1(p_lo, p_hi))
    fu = successor_boxes(g, *noise.s2(p_lo, p_hi))
    return fo + fu


def could_change(system, p_lo, p_hi, s_lo, s_hi) -> np.ndarray:
    """Rows where the successors of the sampled hull [s_lo, s_hi] differ from those of Φ.

    A certified tighter box lies between the two (f(cell) ⊇ the samples, up to their float
    error) and successor boxes are monotone in Φ, so on the other rows tightening cannot change
    Fo or Fu. Only a selection heuristic: it never affects soundness.
    """
    a = _successors(system, p_lo, p_hi)
    b = _successors(system, np.minimum(s_lo, p_hi), np.maximum(s_hi, p_lo))
    out = np.zeros(len(p_lo), dtype=bool)
    for x, y in zip(a, b):
        x, y = np.asarray(x), np.asarray(y)
        out |= (x != y).any(axis=1) if x.ndim > 1 else (x != y)
    return out


def tightened_phi(system, *, sample: int | None = None, cells=None, where: str = "useful",
                  seed: int = 0, steps: int = 8, timeout: float = 10.0, jobs: int | None = 0,
                  methods=None, progress=None):
    """The ``phi_override`` of :func:`satsynth.abstraction.abstract` with z3-tightened boxes.

    Φ is the interval enclosure (``methods``, default all); on the selected (cell, input)
    pairs each face is shrunk by certified bisection (:func:`tighten_pairs`). Selection:
    ``cells`` (ids) or a seeded ``sample`` of cells, each with every input; otherwise
    ``where="all"`` — every valid cell — or ``where="useful"`` (default) — the pairs where
    tightening can change the successors (:func:`could_change`, judged against sampled f
    values). The callable has ``stats`` (cells, pairs, faces, queries, proofs, seconds) and
    ``chosen`` (the cell mask of the explicit selection).
    """
    check_options(timeout, sample, jobs)
    if where not in ("useful", "all"):
        raise SpecError("tighten.where", f"unknown selection {where!r}", "use useful or all")
    if isinstance(steps, bool) or int(steps) != steps or steps < 1:
        raise SpecError("tighten.steps", f"{steps!r} is not a positive number of steps",
                        "give e.g. 8")
    methods = methods or METHODS
    valid = system.valid_mask()
    explicit = cells is not None or sample is not None
    if cells is not None:
        chosen = np.zeros(len(valid), dtype=bool)
        chosen[np.asarray(cells, dtype=np.int64)] = True
        chosen &= valid
    elif sample is not None:
        ids = np.flatnonzero(valid)
        rng = np.random.default_rng(seed)
        chosen = np.zeros(len(valid), dtype=bool)
        chosen[rng.choice(ids, size=min(sample, len(ids)), replace=False)] = True
    else:
        chosen = valid.copy()
    stats = {"pairs": 0, "faces": 0, "queries": 0, "proofs": 0, "z3_seconds": 0.0,
             "seconds": 0.0, "cells": int(chosen.sum()), "selection":
             "cells" if cells is not None else "sample" if sample is not None else where}

    def override(k, ids, lo, hi):
        p_lo, p_hi = phi(system, k, lo, hi, methods)
        sel = np.flatnonzero(chosen[ids])
        if len(sel) == 0:
            return p_lo, p_hi
        s_lo, s_hi = sample_range(system, k, ids[sel], seed=seed)
        if not explicit and where == "useful":
            keep = could_change(system, p_lo[sel], p_hi[sel], s_lo, s_hi)
            sel, s_lo, s_hi = sel[keep], s_lo[keep], s_hi[keep]
            if len(sel) == 0:
                return p_lo, p_hi
        pairs = np.stack([ids[sel], np.full(len(sel), k)], axis=1)
        t_lo, t_hi, st = tighten_pairs(system, pairs, p_lo[sel], p_hi[sel], s_lo, s_hi,
                                       steps=steps, timeout=timeout, jobs=jobs, progress=progress)
        for key in ("pairs", "faces", "queries", "proofs", "z3_seconds", "seconds"):
            stats[key] += st[key]
        p_lo, p_hi = p_lo.copy(), p_hi.copy()
        p_lo[sel], p_hi[sel] = t_lo, t_hi
        return p_lo, p_hi

    override.stats = stats
    override.chosen = chosen
    return override


def hull_phi(system, per_dim: int = 9, random: int = 0, seed: int = 0):
    """UNSOUND ceiling: Φ = the hull of f over a dense grid of sample points of each cell.

    Only for measuring how much any sound tightening could buy; never for synthesis."""
    def override(k, ids, lo, hi):
        return sample_range(system, k, ids, per_dim=per_dim, random=random, seed=seed)
    return override
