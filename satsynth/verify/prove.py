"""One face query: prove ``f_i(s) ≤ bound`` (or ``≥``) for every s in a closed rational box with
z3 (SPEC §3 "Faces are decided exactly", §8; docs/z3-verification.md, "What one query is").

The query asserts the box, the side constraints of the :class:`~.z3ops.Z3Ops` encoding and the
violation ``f_i(s) > bound`` (``< bound`` for a lower face), and runs z3's nonlinear real
arithmetic (the :data:`TACTIC` ``qfnra-nlsat``):

* ``unsat`` — the face is **proved**; the only way to pass. The query asks for a point where
  f is *undefined* (a domain condition of :class:`~.z3ops.Z3Ops` fails: a sqrt of a negative
  number, a division by 0) *or* violates the bound, so a proof also proves f defined on the
  whole box (SPEC §3); a box of f where f is undefined is refuted, never vacuously proved;
* ``unknown`` (a timeout included) — **unknown**: a failure, never a pass (SPEC §8);
* ``sat`` — z3's model is clamped into the box and f evaluated there at 60 digits. A genuine
  violation is a **refutation** (with the point). A model of a *relaxed* encoding (one with a
  Taylor model) that is no violation is spurious: the query is retried with a tighter Taylor
  model, then the box is bisected along its widest side (:data:`MAX_SPLIT_DEPTH` levels, every
  half must be proved); if that does not settle it, the face is unknown.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import StrEnum
from fractions import Fraction
from functools import lru_cache
from typing import Any, Sequence

import numpy as np
import z3

from ..errors import SpecError
from ..model import expr as E
from ..model.grid import Grid
from ..model.interval import Interval, fraction_bounds
from .enclosures import binary_fraction, dyadic_nearest
from .z3ops import (DEFAULT_TOL, MP_DIGITS, Z3Ops, Z3Value, mp_undefined, mp_value, rval,
                    z3_to_fraction)

#: z3's decision procedure for nonlinear real arithmetic (QF_NRA), complete for polynomials
TACTIC = "qfnra-nlsat"
#: z3 seconds per query unless the caller says otherwise (``--timeout``)
DEFAULT_TIMEOUT = 10.0
#: a spurious model: bisect the box at most this deep before answering unknown
MAX_SPLIT_DEPTH = 4
#: z3 timeouts are whole milliseconds, and a timeout of 0 means none at all: at least 1 ms
MIN_TIMEOUT_MS = 1
#: the Taylor remainder may use this share (1/64) of the face's estimated slack (bound minus
#: the sampled extreme of f), leaving the rest for the true extreme beyond the samples
SLACK_SHARE = 64
#: the tightest target remainder: for a face at or past the sampled extreme (slack ≤ 0 — tight
#: to a few ulps, as at mixed-monotone corners), and the floor of every slack-derived target
TOL_TIGHT = Fraction(1, 10 ** 30)
#: the loosest target remainder: a face with much slack still gets a model this good (the
#: degree stays low, since it grows only with log(1/tol))
TOL_LOOSE = Fraction(1, 10 ** 6)
#: the target remainder of a face whose slack is not known (no, or a non-finite, hint)
TOL_NO_HINT = Fraction(1, 10 ** 8)
#: a spurious model: retry with a Taylor target this many times smaller (2^40 ≈ 1e12)
SPURIOUS_TOL_SHRINK = 1 << 40
#: a model violates the bound *genuinely* only by more than 10^-40 (relative to the bound, or
#: absolute below 1): smaller violations are within the error of reading an algebraic model
#: point to :data:`~.z3ops.MODEL_DIGITS` digits and clamping it into the box
GENUINE_MARGIN_DIGITS = 40
#: a bisected box is split at the dyadic rational with this many fraction bits nearest to the
#: midpoint of its widest side: exact, and the numerals stay short at every depth
SPLIT_BITS = 60
#: digits of f(point) in a refutation's report, and of its margin over the bound
VALUE_DIGITS, MARGIN_DIGITS = 30, 5
#: the two faces of a box in one output dimension
SIDES = ("lo", "hi")
#: the operations whose encoding needs interval enclosures (fresh bounded reals)
NEEDS_ENCLOSURE = ("sin", "cos", "exp", "sqrt")


class Status(StrEnum):
    """The answer to one face query (docs/z3-verification.md, "What counts as a failure").

    A :class:`str` enum: each status compares equal to, prints and serialises as its value.
    Only ``PROVED`` (z3 answered unsat) and ``TRIVIAL`` (an infinite bound, which claims
    nothing) pass; ``UNKNOWN`` is a failure, never a pass (SPEC §8).
    """

    PROVED = "proved"
    REFUTED = "refuted"
    UNKNOWN = "unknown"
    TRIVIAL = "trivial"


@dataclass
class QueryResult:
    """The outcome of one face query of a (cell, input) box, as verify-reach reports it."""

    cell: int
    input: int
    dim: int
    side: str
    bound: float
    status: Status
    seconds: float               # z3 wall time (all attempts)
    attempts: int = 1
    point: list | None = None    # counterexample (rationals as strings) for a refutation
    value: str | None = None     # f_dim(point) at 60 digits
    reason: str = ""
    cpu: float = 0.0             # z3 CPU time (all attempts; robust to a loaded machine)

    @property
    def ok(self) -> bool:
        """Proved, or trivially true."""
        return self.status in (Status.PROVED, Status.TRIVIAL)


def cell_rational_box(grid: Grid, cell: int) -> tuple[list[Fraction], list[Fraction]]:
    """The closed box of a cell between its exact rational grid lines (SPEC §2): the box a
    face query is about (closed, so the faces shared with neighbours are covered)."""
    idx = grid.unflat(np.array([cell]))[0]
    lo = [grid.line(d, int(idx[d])) for d in range(grid.dim)]
    hi = [grid.line(d, int(idx[d]) + 1) for d in range(grid.dim)]
    return lo, hi


def _box_constraints(xs, lo, hi):
    out = []
    for x, a, b in zip(xs, lo, hi):
        out += [x >= rval(a), x <= rval(b)]
    return out


def _float_box(lo, hi):
    return [Interval(np.array([fraction_bounds(a)[0]]), np.array([fraction_bounds(b)[1]]))
            for a, b in zip(lo, hi)]


def _tolerance(hint: float | None) -> Fraction:
    """The target Taylor remainder of a face from its estimated slack ``hint``."""
    if hint is None or not math.isfinite(hint) or hint <= 0:
        return TOL_TIGHT if hint is not None and math.isfinite(hint) else TOL_NO_HINT
    return min(max(Fraction(hint) / SLACK_SHARE, TOL_TIGHT), TOL_LOOSE)


def check_face(e: E.Expr, names: Sequence[str], lo: Sequence[Fraction], hi: Sequence[Fraction],
               side: str, bound: Any, timeout: float, hint: float | None = math.inf,
               split_depth: int = MAX_SPLIT_DEPTH, retries: int = 1, strict: bool = False,
               rlimit: int | None = None) -> dict[str, Any]:
    """Prove ``e(s) ≤ bound`` (side "hi") or ``e(s) ≥ bound`` (side "lo") for all s in the
    closed rational box [lo, hi] with z3 (the module docstring; SPEC §8) — ``<`` / ``>`` when
    ``strict`` (a face of Fu, SPEC §3: the violation asserted is then ``e(s) ≥ bound``).
    ``rlimit`` bounds z3's deterministic resource count per attempt (the same answer on any
    machine load; the face decisions of the abstraction use it), besides ``timeout``.

    ``bound`` enters as its exact binary value; ``hint`` (the estimated slack) only picks the
    Taylor degree; ``timeout`` is z3's budget in seconds per attempt; ``retries`` tighter
    Taylor models, then ``split_depth`` bisections, are tried on a spurious model. Returns a
    dict with ``status`` (a :class:`Status`: proved / refuted / unknown), ``seconds``, ``cpu``
    and ``attempts``; for a refutation also ``point``, ``value`` and ``margin``, and for an
    unknown one a ``reason``.
    """
    if side not in SIDES:
        raise SpecError("side", f"unknown face {side!r}", "use lo or hi")
    B = binary_fraction(bound)
    stats = {"seconds": 0.0, "cpu": 0.0, "attempts": 0}
    res = _check_rec(e, names, list(lo), list(hi), side, B, timeout, _tolerance(hint),
                     split_depth, retries, stats, strict, rlimit)
    res.update(stats)
    return res


@lru_cache(maxsize=256)
def _needs_enclosure(e: E.Expr) -> bool:
    return any(n.op in NEEDS_ENCLOSURE for n in E.postorder(e))


@lru_cache(maxsize=64)
def _encode(e: E.Expr, names: tuple, lo: tuple, hi: tuple, tol):
    """(box and side constraints, the term of e, relaxed?, "e is undefined here" or None) —
    reused by the faces of a box."""
    ops = Z3Ops(tol if tol is not None else DEFAULT_TOL, intervals=tol is not None)
    xs = [z3.Real(x) for x in names]
    box = _float_box(lo, hi) if tol is not None else [None] * len(names)
    env = {x: Z3Value(v, iv) for x, v, iv in zip(names, xs, box)}
    f = E.evaluate(e, env, ops)
    return xs, _box_constraints(xs, lo, hi) + ops.side, f.t, ops.relaxed, ops.undefined()


def _check_rec(e, names, lo, hi, side, B, timeout, tol, depth, retries, stats, strict=False,
               rlimit=None):
    for attempt in range(retries + 1):
        key_tol = tol if _needs_enclosure(e) else None
        xs, constraints, ft, relaxed, undefined = _encode(e, tuple(names), tuple(lo), tuple(hi),
                                                          key_tol)
        s = z3.Tactic(TACTIC).solver()
        s.set("timeout", max(MIN_TIMEOUT_MS, int(math.ceil(timeout * 1000))))
        if rlimit is not None:
            s.set("rlimit", int(rlimit))
        s.add(constraints)
        if strict:   # the face is not even touched (SPEC §3, a face decided exactly)
            violation = ft >= rval(B) if side == "hi" else ft <= rval(B)
        else:
            violation = ft > rval(B) if side == "hi" else ft < rval(B)
        s.add(violation if undefined is None else z3.Or(undefined, violation))
        t0, c0 = time.perf_counter(), time.process_time()
        r = s.check()
        stats["seconds"] += time.perf_counter() - t0
        stats["cpu"] += time.process_time() - c0
        stats["attempts"] += 1
        if r == z3.unsat:
            return {"status": Status.PROVED}
        if r == z3.unknown:
            return {"status": Status.UNKNOWN, "reason": f"z3: {s.reason_unknown()}"}
        m = s.model()
        point = []
        for x, a, b in zip(xs, lo, hi):
            v = z3_to_fraction(m.eval(x, model_completion=True))
            point.append(min(max(v, a), b))
        if undefined is not None and z3.is_true(m.eval(undefined, model_completion=True)):
            why = mp_undefined(e, names, point)
            if why is not None or not relaxed:
                return {"status": Status.REFUTED, "point": [str(p) for p in point],
                        "point_float": [float(p) for p in point],
                        "value": "undefined" + (f" ({why})" if why else ""),
                        "margin": "undefined",
                        "reason": "f is undefined at this point of the box" + (
                            "" if why else " (z3 model, exact encoding)")}
            tol = tol / SPURIOUS_TOL_SHRINK            # spurious: a tighter Taylor model
            continue
        val = mp_value(e, names, point)
        import mpmath
        with mpmath.workdps(MP_DIGITS):
            Bm = mpmath.mpf(B.numerator) / B.denominator
            margin = (val - Bm) if side == "hi" else (Bm - val)
            eps = mpmath.mpf(10) ** (-GENUINE_MARGIN_DIGITS) * max(1, abs(Bm))
            genuine = margin >= -eps if strict else margin > eps
        if genuine or not relaxed:
            return {"status": Status.REFUTED, "point": [str(p) for p in point],
                    "point_float": [float(p) for p in point],
                    "value": mpmath.nstr(val, VALUE_DIGITS),
                    "margin": mpmath.nstr(margin, MARGIN_DIGITS),
                    "reason": "" if genuine else "z3 model (exact encoding) on the bound"}
        tol = tol / SPURIOUS_TOL_SHRINK            # spurious: a tighter Taylor model
    if depth <= 0:
        return {"status": Status.UNKNOWN,
                "reason": "Taylor relaxation too weak (spurious models)"}
    d = max(range(len(lo)), key=lambda j: hi[j] - lo[j])
    mid = dyadic_nearest((lo[d] + hi[d]) / 2, SPLIT_BITS)
    for a, b in ((lo[d], mid), (mid, hi[d])):
        l2, h2 = list(lo), list(hi)
        l2[d], h2[d] = a, b
        r = _check_rec(e, names, l2, h2, side, B, timeout, tol, depth - 1, retries, stats,
                       strict, rlimit)
        if r["status"] != Status.PROVED:
            return r
    return {"status": Status.PROVED}
